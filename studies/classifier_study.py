"""The classifier study of thesis chapter 4 on our datasets, run on dask.

For each dataset: five classifiers x labels (member@AoA, member) x inputs (FSR, FSR +
encoder) x with / without symmetric AoAs, over repeated stratified 90/10 splits; the RF's
out-of-bag error against its number of trees; predictor importance (impurity and
permutation); and confusion matrices of one trained k-NN. Every number goes to a JSON file.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from itertools import product
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from sklearn.ensemble import RandomForestClassifier
from sklearn.inspection import permutation_importance
from sklearn.metrics import confusion_matrix
from tqdm import tqdm

from trusstouch.jobs.cluster import dask_client
from trusstouch.skills.classifiers import CLASSIFIERS, evaluate, make_classifier, split_indices
from trusstouch.skills.dataset import Dataset, load_dataset
from trusstouch.skills.errors import InputError
from trusstouch.skills.files import write_text_atomic

OOB_TREES = (10, 20, 50, 100, 150, 200)
METRICS = ("accuracy", "precision", "recall", "f1", "train_s", "classify_ms_per_grasp")


@dataclass(frozen=True)
class Config:
    labels: str
    """``pair`` (member@AoA) or ``member``."""
    encoder: bool
    symmetric: bool
    """Whether AoAs that repeat a symmetric member's geometry are included."""

    @property
    def inputs(self) -> str:
        return "FSR + encoder" if self.encoder else "FSR"

    def as_dict(self) -> dict[str, object]:
        return {"labels": self.labels, "inputs": self.inputs, "symmetric": self.symmetric}


CONFIGS = tuple(
    Config(lab, enc, sym)
    for sym, lab, enc in product((False, True), ("pair", "member"), (False, True))
)


@dataclass(frozen=True)
class StudyData:
    """The arrays a worker needs for one dataset."""

    fsr_x: NDArray[np.float64]
    full_x: NDArray[np.float64]
    pair: NDArray[np.str_]
    member: NDArray[np.str_]
    unique_rows: NDArray[np.intp]
    """Rows whose AoA is its orbit's representative: the data 'without symmetric AoAs'."""
    feature_names: tuple[str, ...]

    @classmethod
    def of(cls, ds: Dataset) -> StudyData:
        unique = np.flatnonzero(np.isclose(ds.aoa_deg, ds.canonical_aoa_deg))
        return cls(
            ds.features(False),
            ds.features(True),
            ds.labels("pair"),
            ds.labels("member"),
            unique,
            (*ds.meta.layout.fsr_names, *ds.meta.layout.encoder_names),
        )

    def select(self, cfg: Config) -> tuple[NDArray[np.float64], NDArray[np.str_]]:
        rows = np.arange(len(self.pair)) if cfg.symmetric else self.unique_rows
        X = self.full_x if cfg.encoder else self.fsr_x
        y = self.pair if cfg.labels == "pair" else self.member
        return X[rows], y[rows]


def round_task(data: StudyData, cfg: Config, round_: int, seed: int) -> dict[str, dict[str, float]]:
    """Every classifier on the same split of one round."""
    X, y = data.select(cfg)
    train, test = split_indices(y, round_, seed)
    return {
        name: evaluate(name, X, y, train, test, seed + round_).as_dict() for name in CLASSIFIERS
    }


def oob_task(data: StudyData, seed: int) -> list[dict[str, float]]:
    """RF out-of-bag error (and held-out accuracy) as trees are added (thesis tables 4.2, 4.3)."""
    X, y = data.select(Config("pair", False, True))
    train, test = split_indices(y, 0, seed)
    rf = RandomForestClassifier(
        n_estimators=OOB_TREES[0], oob_score=True, warm_start=True, random_state=seed, n_jobs=1
    )
    out = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # few trees: some samples are never out of bag
        for n in OOB_TREES:
            rf.set_params(n_estimators=n)
            rf.fit(X[train], y[train])
            out.append(
                {
                    "trees": n,
                    "oob_error": 1.0 - float(rf.oob_score_),
                    "test_accuracy": float(rf.score(X[test], y[test])),
                }
            )
    return out


def importance_task(data: StudyData, seed: int) -> dict[str, list[float]]:
    """Impurity and permutation importance of each input for the 100-tree RF."""
    X, y = data.select(Config("pair", True, True))
    train, test = split_indices(y, 0, seed)
    rf = make_classifier("Random Forest", seed).fit(X[train], y[train])
    perm = permutation_importance(rf, X[test], y[test], n_repeats=5, random_state=seed, n_jobs=1)
    return {
        "impurity": rf.feature_importances_.tolist(),
        "permutation_mean": perm.importances_mean.tolist(),
        "permutation_std": perm.importances_std.tolist(),
    }


def confusion_task(data: StudyData, seed: int) -> dict[str, Any]:
    """Confusion matrices of one trained k-NN, FSR only (thesis figs. 4.9, 4.10, 4.14, 4.15)."""
    out: dict[str, Any] = {}
    for labels in ("pair", "member"):
        X, y = data.select(Config(labels, False, True))
        train, test = split_indices(y, 0, seed)
        pred = make_classifier("k-NN", seed).fit(X[train], y[train]).predict(X[test])
        classes = np.unique(y)
        out[labels] = {
            "classes": classes.tolist(),
            "matrix": confusion_matrix(y[test], pred, labels=classes).tolist(),
            "accuracy": float(np.mean(pred == y[test])),
        }
    return out


def _summary(rounds: list[dict[str, float]]) -> dict[str, dict[str, float]]:
    arr = {m: np.array([r[m] for r in rounds]) for m in METRICS}
    return {
        "mean": {m: float(a.mean()) for m, a in arr.items()},
        "std": {m: float(a.std()) for m, a in arr.items()},
    }


Task = tuple[str, int, Callable[..., Any], tuple[Any, ...]]


def _tasks(datas: list[StudyData], rounds: int, seed: int) -> Iterable[Task]:
    for d, data in enumerate(datas):
        yield "oob", d, oob_task, (data, seed)
        yield "importance", d, importance_task, (data, seed)
        yield "confusion", d, confusion_task, (data, seed)
        for i, cfg in enumerate(CONFIGS):
            for r in range(rounds):
                yield f"round:{i}:{r}", d, round_task, (data, cfg, r, seed)


def run_classifier_study(
    datasets: list[Path],
    out_dir: Path,
    rounds: int = 10,
    seed: int = 0,
    workers: int = 2,
    scheduler: str | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Run the study; write ``classifiers.json`` (and return it) in ``out_dir``."""
    if rounds < 1:
        raise InputError(f"the study needs at least one round, got {rounds}")
    loaded = [load_dataset(p) for p in datasets]
    datas = [StudyData.of(ds) for ds in loaded]
    tasks = list(_tasks(datas, rounds, seed))
    results: dict[tuple[str, int], Any] = {}
    bar = tqdm(total=len(tasks), unit="task", desc="classifier study", disable=not progress)
    try:
        if workers == 0 and not scheduler:
            for key, d, fn, args in tasks:
                results[key, d] = fn(*args)
                bar.update()
        else:
            from distributed import as_completed

            with dask_client(workers, scheduler) as client:
                shared = [client.scatter(data, broadcast=True) for data in datas]
                futures = {}
                for key, d, fn, args in tasks:
                    args = (shared[d], *args[1:])
                    futures[client.submit(fn, *args, pure=False)] = (key, d)
                for fut in as_completed(futures):
                    results[futures[fut]] = fut.result()
                    bar.update()
    finally:
        bar.close()
    doc: dict[str, Any] = {
        "seed": seed,
        "rounds": rounds,
        "test_size": 0.1,
        "classifiers": list(CLASSIFIERS),
        "datasets": [],
    }
    for d, (path, ds, data) in enumerate(zip(datasets, loaded, datas, strict=True)):
        entries = []
        for i, cfg in enumerate(CONFIGS):
            for name in CLASSIFIERS:
                per_round = [results[f"round:{i}:{r}", d][name] for r in range(rounds)]
                entries.append(
                    {
                        **cfg.as_dict(),
                        "classifier": name,
                        **_summary(per_round),
                        "rounds": per_round,
                    }
                )
        doc["datasets"].append(
            {
                "path": str(path),
                "target_set": ds.meta.target_set,
                "grasps": len(ds),
                "grasps_without_symmetric": len(data.unique_rows),
                "features": list(data.feature_names),
                "results": entries,
                "oob": results["oob", d],
                "importance": results["importance", d],
                "confusion": results["confusion", d],
            }
        )
    out_dir.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out_dir / "classifiers.json", json.dumps(doc, indent=1))
    return doc
