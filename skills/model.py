"""The tactile model the robot uses: a random forest over (member, AoA) classes plus the
per-class, per-sensor Gaussian statistics (mu_i, sigma^2_i) of the thesis's information
method, with the sensor layout and training metadata.

Stored in a format of our own (a NumPy ``.npz`` read with ``allow_pickle=False`` and a JSON
header with a SHA-256 of every array), so loading a file never runs code from it.
"""

from __future__ import annotations

import hashlib
import io
import json
import logging
import warnings
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from joblib import Parallel, delayed
from numpy.typing import NDArray
from sklearn.ensemble import RandomForestClassifier

from trusstouch.skills.dataset import LABEL_SEPARATOR, Dataset, DatasetMeta, combine
from trusstouch.skills.errors import InputError
from trusstouch.skills.files import atomic_path
from trusstouch.skills.forest import ARRAYS, FlatForest, ForestFormatError
from trusstouch.skills.tactile import Observation, SensorLayout

log = logging.getLogger(__name__)

FORMAT = "trusstouch-model/1"
VARIANCE_FLOOR = 1.0
"""counts^2 (or mm^2): a sensor that never varies within a class still has ADC noise."""


class ModelError(InputError):
    """A model file that is missing, corrupt, or does not fit the data it is given."""


OPEN_SET_PRIOR = 0.01
"""Prior probability that a grasped member is none the model knows."""
OPEN_SET_LLR_CLIP = float(np.log(100.0))
"""At most a factor of 100 in the odds from one grasp (density tails are least certain)."""
OPEN_SET_GRID = 128


@dataclass(frozen=True)
class OpenSet:
    """The open-set test: "a member the model knows" against "a member it does not" as two
    hypotheses of the belief, weighed by each grasp's log-evidence ``e`` (how well the
    belief predicted the grasp, :meth:`Belief.update`).

    ``llr_first`` and ``llr_later`` tabulate ``log p(e | known) - log p(e | unknown)`` over
    ``evidence`` for the first grasp of a recognition (the belief is still uniform: ``e``
    says only how decided the forest's votes are) and for the later ones. Both densities
    are fitted on held-out data (:func:`open_set_replays`): recognitions replayed through
    forests trained without one member each (inner leave-one-member-out), of that member
    (*unknown*) and of the others' grasps the forest was not trained on (*known*). The log
    odds of *known* start at ``logit(1 - prior_unknown)`` and add one (clipped) ratio a
    grasp."""

    evidence: NDArray[np.float64]
    llr_first: NDArray[np.float64]
    llr_later: NDArray[np.float64]
    prior_unknown: float = OPEN_SET_PRIOR

    def __post_init__(self) -> None:
        n = len(self.evidence)
        if (
            n < 2
            or self.llr_first.shape != (n,)
            or self.llr_later.shape != (n,)
            or not np.all(np.diff(self.evidence) > 0)
            or not (np.isfinite(self.llr_first).all() and np.isfinite(self.llr_later).all())
            or not 0.0 < self.prior_unknown < 1.0
        ):
            raise ValueError("open-set test: tables of unequal length, unsorted or not finite")

    @property
    def prior_log_odds(self) -> float:
        """log p(known) / p(unknown) before any grasp."""
        return float(np.log((1.0 - self.prior_unknown) / self.prior_unknown))

    def log_ratio(self, evidence: float, first: bool) -> float:
        """``log p(e | known) / p(e | unknown)`` of one grasp's log-evidence ``e``."""
        table = self.llr_first if first else self.llr_later
        return float(np.interp(evidence, self.evidence, table))

    def as_dict(self) -> dict[str, Any]:
        return {
            "evidence": self.evidence.tolist(),
            "llr_first": self.llr_first.tolist(),
            "llr_later": self.llr_later.tolist(),
            "prior_unknown": self.prior_unknown,
        }

    @classmethod
    def from_dict(cls, d: Any) -> OpenSet | None:
        """The test a model header stores (None: a model made before it)."""
        if d is None:
            return None
        if not isinstance(d, dict):
            raise ValueError(f"open_set must be a mapping, got {type(d).__name__}")
        return cls(
            evidence=np.asarray(d["evidence"], dtype=np.float64),
            llr_first=np.asarray(d["llr_first"], dtype=np.float64),
            llr_later=np.asarray(d["llr_later"], dtype=np.float64),
            prior_unknown=float(d["prior_unknown"]),
        )


@dataclass(frozen=True)
class TactileModel:
    """A trained model: ``classes[i]`` is ``member@aoa``; arrays are indexed by class."""

    classes: NDArray[np.str_]
    class_member: NDArray[np.str_]
    class_aoa_deg: NDArray[np.float64]
    layout: SensorLayout
    use_encoder: bool
    forest: FlatForest
    mean: NDArray[np.float64]
    """Per class and input feature: the mean reading mu_i."""
    var: NDArray[np.float64]
    """Per class and input feature: the variance sigma^2_i (floored)."""
    confusion: NDArray[np.float64]
    """``confusion[c, y]``: how often a grasp of class c makes the forest vote most for class
    y, from out-of-bag votes (rows sum to one): the sensor model for planning."""
    vote_power: float
    vote_floor: float
    """Calibration of the votes as a likelihood: p(class | votes) ~ (vote + floor)^power,
    fitted on the out-of-bag votes (temperature scaling)."""
    training: dict[str, Any]
    evidence_floor: float | None = None
    """The mean log-evidence per grasp below which a recognition is of a member the model
    does not know: the 1st percentile over recognitions of the known members replayed from
    out-of-bag votes (None: no open-set check, as in models made before it). Used only when
    the model has no :attr:`open_set` test."""
    open_set: OpenSet | None = None
    """The open-set test on each grasp's evidence, which decides in place of the floor
    (None in models made before it; without a floor there is no open-set check at all)."""

    @property
    def n_features(self) -> int:
        return self.layout.n_fsr + (len(self.layout.encoder_names) if self.use_encoder else 0)

    def features(self, obs: Observation) -> NDArray[np.float64]:
        """The input vector of one grasp, after validating it against the layout."""
        obs.validate(self.layout)
        x = np.asarray(obs.fsr, dtype=np.float64)
        if self.use_encoder:
            x = np.concatenate([x, np.asarray(obs.encoder_mm, dtype=np.float64)])
        return x

    def vote_fractions(self, obs: Observation) -> NDArray[np.float64]:
        """The forest's vote fraction for every class, for one grasp (fast path)."""
        return self.forest.vote_fractions(self.features(obs))

    def check_compatible(self, meta: DatasetMeta) -> None:
        """Refuse data from another sensor layout or another gripper."""
        if meta.layout != self.layout:
            raise ModelError(
                f"the model's sensor layout {list(self.layout.fsr_names)} does not match "
                f"the data's {list(meta.layout.fsr_names)}"
            )
        gripper = self.training.get("gripper", {})
        if meta.gripper.get("sha256") != gripper.get("sha256"):
            raise ModelError(
                f"the model was trained on gripper {gripper.get('id')!r} "
                f"({str(gripper.get('sha256'))[:12]}), the data comes from "
                f"{meta.gripper.get('id')!r} ({meta.gripper.get('sha256', '')[:12]})"
            )

    # -- storage ---------------------------------------------------------------------------

    def _arrays(self) -> dict[str, NDArray[Any]]:
        out: dict[str, NDArray[Any]] = {f"forest_{k}": v for k, v in self.forest.arrays().items()}
        out.update(
            classes=self.classes,
            class_member=self.class_member,
            class_aoa_deg=self.class_aoa_deg,
            mean=self.mean,
            var=self.var,
            confusion=self.confusion,
        )
        return out

    def save(self, path: str | Path) -> Path:
        """Write the model atomically."""
        arrays = self._arrays()
        header = {
            "format": FORMAT,
            "layout": self.layout.as_dict(),
            "use_encoder": self.use_encoder,
            "n_classes": len(self.classes),
            "vote_power": self.vote_power,
            "vote_floor": self.vote_floor,
            "evidence_floor": self.evidence_floor,
            "open_set": None if self.open_set is None else self.open_set.as_dict(),
            "training": self.training,
            "sha256": _digests(arrays),
        }
        buf = io.BytesIO()
        payload: dict[str, Any] = {
            "header": np.frombuffer(json.dumps(header).encode(), np.uint8),
            **arrays,
        }
        np.savez_compressed(buf, **payload)
        with atomic_path(path) as tmp:
            tmp.write_bytes(buf.getvalue())
        log.info("%s: model of %d classes written", path, len(self.classes))
        return Path(path)

    @classmethod
    def load(cls, path: str | Path, expected_layout: SensorLayout | None = None) -> TactileModel:
        """Read a model file; a missing, truncated or altered file raises :class:`ModelError`."""
        source = str(path)
        try:
            with np.load(path, allow_pickle=False) as npz:
                arrays = {k: npz[k] for k in npz.files}
        except FileNotFoundError:
            raise ModelError(f"{source}: no such model file") from None
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as e:
            raise ModelError(f"{source}: not a readable model file ({e})") from e
        try:
            header = json.loads(bytes(arrays.pop("header")).decode())
        except (KeyError, ValueError, UnicodeDecodeError) as e:
            raise ModelError(f"{source}: model header missing or malformed") from e
        if not isinstance(header, dict) or header.get("format") != FORMAT:
            raise ModelError(f"{source}: not a {FORMAT} file")
        if header.get("sha256") != _digests(arrays):
            raise ModelError(f"{source}: model arrays do not match their checksums (corrupt)")
        try:
            layout = SensorLayout.from_dict(header["layout"])
            use_encoder = bool(header["use_encoder"])
            n_features = layout.n_fsr + (len(layout.encoder_names) if use_encoder else 0)
            forest = FlatForest.from_arrays(
                {k: arrays[f"forest_{k}"] for k in ARRAYS}, int(header["n_classes"]), n_features
            )
            model = cls(
                classes=arrays["classes"],
                class_member=arrays["class_member"],
                class_aoa_deg=arrays["class_aoa_deg"].astype(np.float64),
                layout=layout,
                use_encoder=use_encoder,
                forest=forest,
                mean=arrays["mean"],
                var=arrays["var"],
                confusion=arrays["confusion"],
                vote_power=float(header["vote_power"]),
                vote_floor=float(header["vote_floor"]),
                training=dict(header["training"]),
                evidence_floor=_optional_float(header.get("evidence_floor")),
                open_set=OpenSet.from_dict(header.get("open_set")),
            )
        except (KeyError, TypeError, ValueError, ForestFormatError) as e:
            raise ModelError(f"{source}: inconsistent model file ({e})") from e
        n = len(model.classes)
        shape = (n, n_features)
        if (
            forest.n_classes != n
            or model.mean.shape != shape
            or model.var.shape != shape
            or model.confusion.shape != (n, n)
        ):
            raise ModelError(f"{source}: inconsistent model file (class or feature counts)")
        if expected_layout is not None and expected_layout != layout:
            raise ModelError(
                f"{source}: the model's sensor layout {list(layout.fsr_names)} does not match "
                f"{list(expected_layout.fsr_names)}"
            )
        return model


def _optional_float(v: Any) -> float | None:
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v):
        raise ValueError(f"evidence_floor must be a finite number, got {v!r}")
    return float(v)


EVIDENCE_QUANTILE = 0.01
"""The share of known members' recognitions the open-set check may call unknown."""


def evidence_floor(
    model: TactileModel,
    votes: NDArray[np.float64],
    y: NDArray[np.int64],
    quantile: float = EVIDENCE_QUANTILE,
    confidence: float = 0.99,
    budget: int = 8,
    seed: int = 0,
) -> float:
    """The ``quantile`` of the mean log-evidence per grasp over recognitions of the known
    members (two from every class, turning 90 deg between grasps, each grasp drawn from
    the out-of-bag ``votes`` of the class it is at), as :class:`Recogniser` computes it."""
    from trusstouch.skills.catalogue import wrap_aoa
    from trusstouch.skills.sensor_model import SensorModel

    sensor = SensorModel.of(model)
    rows = {c: np.flatnonzero(y == c) for c in np.unique(y)}
    index = {
        (str(m), round(float(a))): c
        for c, (m, a) in enumerate(zip(model.class_member, model.class_aoa_deg, strict=True))
    }
    rng = np.random.default_rng(seed)
    means = []
    for c in rows:
        for _ in range(2):
            member, aoa = str(model.class_member[c]), float(model.class_aoa_deg[c])
            belief, evidence = sensor.new_belief(), []
            for _ in range(budget):
                at = rows.get(index.get((member, round(aoa)), -1))
                if at is None or len(at) == 0:
                    break
                evidence.append(belief.update(sensor.grid_likelihood(votes[rng.choice(at)])))
                if belief.member_marginal().max() >= confidence:
                    break
                belief.predict(90.0)
                aoa = float(wrap_aoa(aoa + 90.0))
            if evidence:
                means.append(float(np.mean(evidence)))
    return float(np.quantile(means, quantile))


def replay_evidence(
    model: TactileModel,
    votes: NDArray[np.float64],
    member: NDArray[np.str_],
    aoa_deg: NDArray[np.float64],
    repeats: int = 2,
    budget: int = 8,
    seed: int = 0,
) -> list[list[float]]:
    """Each grasp's log-evidence in recognitions replayed from ``votes`` (one row a grasp
    of ``member`` at ``aoa_deg``): ``repeats`` from every (member, AoA) the rows hold, each
    ``budget`` grasps long (never stopping early), the next AoA chosen by the info_gain
    policy, every grasp drawn from the rows at the AoA the gripper is then at."""
    from trusstouch.skills.catalogue import wrap_aoa
    from trusstouch.skills.policies import make_policy
    from trusstouch.skills.recogniser import Recogniser
    from trusstouch.skills.sensor_model import SensorModel

    sensor = SensorModel.of(replace(model, open_set=None, evidence_floor=None))
    keys = [(str(m), round(float(a))) for m, a in zip(member, aoa_deg, strict=True)]
    rows: dict[tuple[str, int], list[int]] = {}
    for i, k in enumerate(keys):
        rows.setdefault(k, []).append(i)
    rng = np.random.default_rng(seed)
    rec = Recogniser(sensor, make_policy("info_gain"), confidence=1.0 - 1e-12, budget=budget)
    out = []
    for m, a in sorted(rows):
        for _ in range(repeats):
            rec.start()
            aoa, evidence = float(a), []
            while not rec.done:
                at = rows.get((m, round(aoa)))
                if not at:
                    break
                rec.observe_votes(votes[int(rng.choice(at))])
                evidence.append(rec.last_evidence)
                aoa = float(wrap_aoa(aoa + (rec.next_shift_deg or 0.0)))
            out.append(evidence)
    return out


def fit_open_set(
    known: Sequence[Sequence[float]],
    unknown: Sequence[Sequence[float]],
    prior_unknown: float = OPEN_SET_PRIOR,
) -> OpenSet:
    """The open-set test from the per-grasp log-evidence of replayed recognitions of known
    members and of members the replaying model was not trained on (kernel density
    estimates, first grasps apart from later ones; the log ratio non-decreasing in the
    evidence)."""
    from scipy.stats import gaussian_kde

    def split(recs: Sequence[Sequence[float]]) -> tuple[NDArray[np.float64], ...]:
        first = np.array([r[0] for r in recs if len(r)], dtype=np.float64)
        later = np.array([e for r in recs for e in r[1:]], dtype=np.float64)
        return first, later

    kf, kl = split(known)
    uf, ul = split(unknown)
    if min(len(kf), len(kl), len(uf), len(ul)) < 2:
        raise InputError("the open-set test needs replays of at least two grasps each")
    every = np.concatenate([kf, kl, uf, ul])
    grid = np.linspace(every.min() - 1.0, every.max() + 1.0, OPEN_SET_GRID)

    def log_ratio(k: NDArray[np.float64], u: NDArray[np.float64]) -> NDArray[np.float64]:
        tiny = 1e-300
        r = np.log(gaussian_kde(k)(grid) + tiny) - np.log(gaussian_kde(u)(grid) + tiny)
        r = np.clip(r, -OPEN_SET_LLR_CLIP, OPEN_SET_LLR_CLIP)
        # A grasp the belief predicted better is never more a sign of an unknown member:
        # the ratio is made non-decreasing (the kernels' tails, fitted on a few grasps each,
        # would otherwise turn it down beyond the best-predicted grasps seen).
        return np.asarray(np.maximum.accumulate(r), dtype=np.float64)

    return OpenSet(grid, log_ratio(kf, uf), log_ratio(kl, ul), prior_unknown)


def _digests(arrays: dict[str, NDArray[Any]]) -> dict[str, str]:
    return {
        k: hashlib.sha256(np.ascontiguousarray(v).tobytes()).hexdigest()
        for k, v in sorted(arrays.items())
    }


def class_stats(
    X: NDArray[np.float64], y: NDArray[np.int64], n_classes: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per-class mean and (floored) variance of every input feature."""
    counts = np.bincount(y, minlength=n_classes).astype(np.float64)[:, None]
    if np.any(counts == 0):
        raise InputError("every class needs at least one grasp")
    mean = np.zeros((n_classes, X.shape[1]))
    np.add.at(mean, y, X)
    mean /= counts
    sq = np.zeros_like(mean)
    np.add.at(sq, y, (X - mean[y]) ** 2)
    return mean, np.maximum(sq / counts, VARIANCE_FLOOR)


def oob_confusion(
    oob_votes: NDArray[np.float64], y: NDArray[np.int64], n_classes: int
) -> NDArray[np.float64]:
    """Row-normalised counts of (true class, class the out-of-bag votes favour)."""
    voted = np.argmax(oob_votes, axis=1)
    counts = np.zeros((n_classes, n_classes))
    np.add.at(counts, (y, voted), 1.0)
    return np.asarray(counts / np.maximum(counts.sum(axis=1, keepdims=True), 1.0))


CALIBRATION_POWERS = tuple(np.arange(0.5, 4.01, 0.25))
CALIBRATION_FLOORS = (0.001, 0.002, 0.005, 0.01, 0.02, 0.05)


def calibrate_votes(oob_votes: NDArray[np.float64], y: NDArray[np.int64]) -> tuple[float, float]:
    """The (power, floor) under which (vote + floor)^power, normalised, best predicts the true
    class of out-of-bag grasps (least negative log-likelihood)."""
    best = (np.inf, 1.0, 0.01)
    rows = np.arange(len(y))
    for floor in CALIBRATION_FLOORS:
        logv = np.log(oob_votes + floor)
        for power in CALIBRATION_POWERS:
            z = power * logv
            zmax = z.max(axis=1)
            lse = zmax + np.log(np.exp(z - zmax[:, None]).sum(axis=1))
            nll = float(np.mean(lse - z[rows, y]))
            if nll < best[0]:
                best = (nll, float(power), float(floor))
    return best[1], best[2]


def train_model(
    data: Dataset | Sequence[Dataset],
    n_trees: int = 100,
    use_encoder: bool = True,
    seed: int = 0,
    n_jobs: int = -1,
    open_set: bool = True,
) -> TactileModel:
    """Fit the recogniser's model on every grasp of ``data`` (labels: member@AoA): one
    dataset, or several of one gripper and catalogue (real and simulated, say), each
    recorded in the model's training metadata. With ``open_set`` (and three members or
    more, two grasps a pair or more) it also fits the open-set test (:class:`OpenSet`,
    :func:`open_set_replays`), training one more forest, on half the grasps, without each
    member in turn."""
    if n_trees < 1:
        raise InputError(f"the forest needs at least one tree, got {n_trees}")
    parts = [data] if isinstance(data, Dataset) else list(data)
    ds = combine(parts)
    model, oob, y = _fit(ds, n_trees, use_encoder, seed, n_jobs)
    meta = ds.meta
    model = replace(
        model,
        training={
            "target_set": meta.target_set,
            "aoa_step_deg": meta.aoa_step_deg,
            "catalogue": meta.catalogue,
            "gripper": meta.gripper,
            "dataset_seed": meta.seed,
            "datasets": [
                {
                    "source": d.meta.source.kind,
                    "target_set": d.meta.target_set,
                    "seed": d.meta.seed,
                    "grasps": len(d),
                }
                for d in parts
            ],
            "grasps": len(ds),
            "n_trees": n_trees,
            "random_state": seed,
            "versions": meta.versions,
        },
    )
    seen = oob.sum(axis=1) > 0  # grasps that were out of bag for at least one tree
    floor = evidence_floor(model, oob[seen], y[seen], seed=seed)
    model = replace(model, evidence_floor=floor)
    if not open_set or len(np.unique(ds.member)) < 3 or np.all(ds.grasp % 2 == 0):
        return model
    calibration = (model.vote_power, model.vote_floor)
    known, unknown = open_set_replays(ds, n_trees, use_encoder, seed, n_jobs, calibration)
    log.info("open-set test fitted on %d known, %d unknown replays", len(known), len(unknown))
    return replace(model, open_set=fit_open_set(known, unknown))


def open_set_replays(
    ds: Dataset,
    n_trees: int,
    use_encoder: bool,
    seed: int,
    n_jobs: int,
    calibration: tuple[float, float],
) -> tuple[list[list[float]], list[list[float]]]:
    """Held-out evidence for the open-set test: for each member in turn, a forest trained
    on half the grasps of the others (even or odd grasp numbers, alternately) replays
    recognitions of the other half (*known*: members it was trained on, grasps it never
    saw) and of the member it was trained without (*unknown*). Both are fresh grasps
    through a whole forest, as a recognition meets them (out-of-bag votes, from about a
    third of the trees, would make known members look less familiar than they are). The
    inner forests' votes are read with the ``calibration`` (vote power and floor) of the
    model the test is for, so that the evidence is on that model's scale. The members are
    left out in parallel, ``n_jobs`` at a time."""
    X = ds.features(encoder=use_encoder)
    tasks = (
        delayed(_left_out_replays)(ds, X, str(m), i, n_trees, use_encoder, seed, calibration)
        for i, m in enumerate(np.unique(ds.member))
    )
    known: list[list[float]] = []
    unknown: list[list[float]] = []
    for k, u in Parallel(n_jobs=n_jobs)(tasks):
        known += k
        unknown += u
    return known, unknown


def _left_out_replays(
    ds: Dataset,
    X: NDArray[np.float64],
    member: str,
    i: int,
    n_trees: int,
    use_encoder: bool,
    seed: int,
    calibration: tuple[float, float],
) -> tuple[list[list[float]], list[list[float]]]:
    """The known and unknown replays of :func:`open_set_replays` without ``member`` (the
    ``i``-th), from a forest trained on one half of the other members' grasps (``X``: the
    inputs of ``ds``'s grasps)."""
    aoa = ds.aoa_deg.astype(np.float64)
    half = ds.grasp % 2
    others = ds.member != member
    train = ds.subset(others & (half == i % 2))
    inner, _, _ = _fit(train, n_trees, use_encoder, seed, n_jobs=1, calibration=calibration)
    out: tuple[list[list[float]], list[list[float]]] = ([], [])
    for rows, repeats, replays in ((others & (half != i % 2), 1, out[0]), (~others, 2, out[1])):
        votes = inner.forest.predict_proba(X[rows])
        replays += replay_evidence(
            inner, votes, ds.member[rows], aoa[rows], repeats=repeats, seed=seed + i
        )
    return out


def _fit(
    ds: Dataset,
    n_trees: int,
    use_encoder: bool,
    seed: int,
    n_jobs: int,
    calibration: tuple[float, float] | None = None,
) -> tuple[TactileModel, NDArray[np.float64], NDArray[np.int64]]:
    """The forest, class statistics and vote calibration (fitted, or ``calibration``'s
    vote power and floor) of ``ds``; its out-of-bag votes and the class index of every
    grasp."""
    X = ds.features(encoder=use_encoder)
    labels = ds.labels("pair")
    rf = RandomForestClassifier(
        n_estimators=n_trees, random_state=seed, n_jobs=n_jobs, oob_score=True
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # with few trees some grasps are never out of bag
        rf.fit(X, labels)
    classes = np.asarray(rf.classes_, dtype=np.str_)
    split = np.char.partition(classes, LABEL_SEPARATOR)
    y = np.searchsorted(classes, labels)
    mean, var = class_stats(X, y, len(classes))
    oob = np.nan_to_num(rf.oob_decision_function_)
    seen = oob.sum(axis=1) > 0
    confusion = oob_confusion(oob[seen], y[seen], len(classes))
    power, floor = calibration or calibrate_votes(oob[seen], y[seen])
    model = TactileModel(
        classes=classes,
        class_member=split[:, 0],
        class_aoa_deg=split[:, 2].astype(np.float64),
        layout=ds.meta.layout,
        use_encoder=use_encoder,
        forest=FlatForest.from_sklearn(rf),
        mean=mean,
        var=var,
        confusion=confusion,
        vote_power=power,
        vote_floor=floor,
        training={"aoa_step_deg": ds.meta.aoa_step_deg},
    )
    return model, oob, y
