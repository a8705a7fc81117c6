"""How recognition holds up away from its training conditions: a model trained on all of a
dataset's grasps recognises, in closed loop with the info_gain policy, under the
conditions it was trained at and under shifted ones (pose jitter x1.5 and x2, FSR noise x3,
another simulated part), and members it never saw (each member of the set left out of
the model in turn: every answer is then wrong, and the question is how often it is
confidently wrong, and how often it says "unknown member"). Each condition gives member %,
member + AoA %, mean and maximum grasps, the confident-wrong % (stopped at the confidence
threshold on the wrong member), the unknown-member % and a reliability table (stated
confidence against observed accuracy).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any

import numpy as np
from tqdm import tqdm

from trusstouch.jobs.cluster import dask_client
from trusstouch.sim.grasp import SimSettings
from trusstouch.sim.gripper_description import GripperDescription
from trusstouch.skills.catalogue import Catalogue
from trusstouch.skills.dataset import Dataset
from trusstouch.skills.model import TactileModel, train_model
from trusstouch.studies.recognition_study import Episode, PolicySpec, run_episodes, summarise

POLICY = PolicySpec("info_gain")
LEFT_OUT_TREES = 60
"""Trees of each leave-one-member-out model (nine of them: fewer than the main model's)."""
BINS = (0.0, 0.5, 0.9, 0.99, 0.999, 1.0 + 1e-9)
"""Stated-confidence bins of the reliability table."""
Job = tuple[str, TactileModel, list[tuple[str, float]], SimSettings]
"""A condition's name, the model, the starts and the closed loop's settings."""


def conditions(base: SimSettings) -> dict[str, SimSettings]:
    """The closed-loop conditions, by name, from the ones trained at."""
    return {
        "as trained": base,
        "jitter x1.5": base.shifted(jitter=1.5),
        "jitter x2": base.shifted(jitter=2.0),
        "FSR noise x3": base.shifted(fsr_noise=3.0),
        "another part": base.shifted(gripper_serial=base.gripper_serial + 1),
    }


def reliability(episodes: list[Episode]) -> list[dict[str, float]]:
    """Per stated-confidence bin: episodes, mean stated confidence, observed accuracy, over
    the episodes that named a member (an "unknown member" answer states no member)."""
    named = [e for e in episodes if e.reason != "unknown"]
    conf = np.array([e.confidence for e in named])
    right = np.array([e.correct_member for e in named])
    rows = []
    for lo, hi in itertools.pairwise(BINS):
        sel = (conf >= lo) & (conf < hi)
        if sel.any():
            rows.append(
                {
                    "from": lo,
                    "to": min(hi, 1.0),
                    "episodes": int(sel.sum()),
                    "stated": float(conf[sel].mean()),
                    "observed": float(right[sel].mean()),
                }
            )
    return rows


def run_robustness(
    ds: Dataset,
    extra: Sequence[Dataset],
    catalogue: Catalogue,
    gripper: GripperDescription,
    base: SimSettings,
    seed: int,
    confidence: float,
    budget: int,
    stride: int,
    workers: int,
    scheduler: str | None,
    progress: bool,
) -> dict[str, Any]:
    """The robustness section of the recognition study (see the module's docstring); the
    models are trained on ``ds`` and ``extra`` (the study's ``train_also``)."""
    target = catalogue.target_set(ds.meta.target_set)
    starts = [(m.id, a) for m, a in target.pairs() if m.id in ds.meta.members][::stride]
    model = train_model([ds, *extra], seed=seed, n_jobs=1)
    jobs: list[Job] = [
        (name, model, starts[i::4], settings)
        for name, settings in conditions(base).items()
        for i in range(4)
    ]
    for member in ds.meta.members:
        without = [d.subset(d.member != member) for d in (ds, *extra)]
        left_out = train_model(without, n_trees=LEFT_OUT_TREES, seed=seed, n_jobs=1)
        own = [s for s in starts if s[0] == member]
        jobs.append((f"left out: {member}", left_out, own, base))
    results: dict[str, list[Episode]] = {}
    bar = tqdm(total=len(jobs), unit="task", desc="robustness", disable=not progress)

    def args(
        job: tuple[str, TactileModel, list[tuple[str, float]], SimSettings],
    ) -> tuple[Any, ...]:
        _, m, chunk, settings = job
        return (m, POLICY, chunk, catalogue, seed, confidence, budget, None, gripper, (), settings)

    try:
        if workers == 0 and not scheduler:
            for job in jobs:
                results.setdefault(job[0], []).extend(run_episodes(*args(job))[0])
                bar.update()
        else:
            from distributed import as_completed

            with dask_client(workers, scheduler) as client:
                models = {id(j[1]): j[1] for j in jobs}  # each model sent once, not per job
                sent = dict(zip(models, client.scatter(list(models.values())), strict=True))
                futures = {
                    client.submit(
                        run_episodes, *args((j[0], sent[id(j[1])], j[2], j[3])), pure=False
                    ): j
                    for j in jobs
                }
                for fut in as_completed(futures):
                    results.setdefault(futures[fut][0], []).extend(fut.result()[0])
                    bar.update()
    finally:
        bar.close()
    left = [e for name, eps in results.items() if name.startswith("left out") for e in eps]
    rows = [
        {"condition": name, **summarise(eps), "reliability": reliability(eps)}
        for name, eps in results.items()
        if not name.startswith("left out")
    ]
    order = list(conditions(base))
    rows.sort(key=lambda r: order.index(str(r["condition"])))
    rows.append({"condition": "members left out", **summarise(left), "reliability": []})
    return {
        "policy": POLICY.label,
        "starts": len(starts),
        "left_out": [
            {"member": m, **summarise(results[f"left out: {m}"])}
            for m in ds.meta.members
            if results.get(f"left out: {m}")
        ],
        "settings": {name: s.as_dict() for name, s in conditions(base).items()},
        "results": rows,
    }
