"""The active-recognition study of thesis chapter 5 (its table 5.2, figures 5.5-5.9).

From every starting (member, AoA) pair of a set, each policy recognises the member: in
offline replay on held-out grasps (the model never saw them) and in closed loop against the
live simulator. Per policy: % correct member, % correct member and AoA (up to the member's
symmetry), mean / median / max grasps. Runs on dask; every number goes to JSON.
"""

from __future__ import annotations

import json
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from trusstouch.jobs.cluster import dask_client
from trusstouch.sim.grasp import SimSettings, cached_world
from trusstouch.sim.gripper_description import GripperDescription, load_gripper
from trusstouch.skills.catalogue import Catalogue, load_catalogue, wrap_aoa
from trusstouch.skills.dataset import Dataset, load_dataset
from trusstouch.skills.errors import InputError
from trusstouch.skills.files import write_text_atomic
from trusstouch.skills.model import TactileModel, train_model
from trusstouch.skills.policies import make_policy
from trusstouch.skills.recogniser import Recogniser, RecognitionResult
from trusstouch.skills.sensor_model import SensorModel
from trusstouch.skills.tactile import Observation

DEFAULT_TAUS = (0.10, 0.15, 0.18, 0.20, 0.25)
FIGURE_CASES = (("T50x50x6", 180.0), ("L50x50x5", -40.0), ("L50x50x5", -100.0))
"""The thesis's worked examples (figs. 5.5-5.9)."""


@dataclass(frozen=True)
class PolicySpec:
    name: str
    params: dict[str, Any] = field(default_factory=dict)

    @property
    def label(self) -> str:
        extra = ", ".join(f"{k}={v}" for k, v in self.params.items())
        return f"{self.name} ({extra})" if extra else self.name


def policy_specs(taus: Sequence[float]) -> list[PolicySpec]:
    return [
        PolicySpec("info_gain"),
        *(PolicySpec("thesis", {"tau": t}) for t in taus),
        PolicySpec("random"),
        PolicySpec("fixed", {"step_deg": 90.0}),
    ]


@dataclass(frozen=True)
class Replay:
    """Held-out grasps: their votes and inputs, by (member, AoA) label."""

    votes: NDArray[np.float64]
    inputs: NDArray[np.float64]
    rows: dict[str, NDArray[np.intp]]

    @classmethod
    def of(cls, model: TactileModel, held_out: Dataset) -> Replay:
        x = held_out.features(encoder=model.use_encoder)
        labels = held_out.labels("pair")
        rows = {str(k): np.flatnonzero(labels == k) for k in np.unique(labels)}
        return cls(model.forest.predict_proba(x), x, rows)


@dataclass(frozen=True)
class Episode:
    member: str
    start_aoa_deg: float
    correct_member: bool
    correct_pair: bool
    grasps: int
    reason: str
    confidence: float
    """The member's posterior when the recognition stopped."""


def _key(member: str, aoa: float) -> str:
    return f"{member}@{round(aoa)}"


def run_episodes(
    model: TactileModel,
    spec: PolicySpec,
    starts: list[tuple[str, float]],
    catalogue: Catalogue,
    seed: int,
    confidence: float,
    budget: int,
    replay: Replay | None,
    gripper: GripperDescription | None,
    keep_history: Sequence[tuple[str, float]] = (),
    settings: SimSettings | None = None,
) -> tuple[list[Episode], dict[str, RecognitionResult]]:
    """Recognise from each start, in replay (``replay``) or live (``gripper``, under
    ``settings``: default the simulator's)."""
    sensor = SensorModel.of(model)
    world = cached_world(gripper, settings or SimSettings()) if gripper is not None else None
    episodes: list[Episode] = []
    kept: dict[str, RecognitionResult] = {}
    for member_id, start in starts:
        member = catalogue.member(member_id)
        ep_seed = [
            seed,
            zlib.crc32(spec.label.encode()),
            zlib.crc32(member_id.encode()),
            round(start % 360),
        ]
        rng = np.random.default_rng(ep_seed)
        rec = Recogniser(
            sensor,
            make_policy(spec.name, **spec.params),
            confidence=confidence,
            budget=budget,
            seed=np.random.SeedSequence(ep_seed),
        )
        rec.start()
        aoa, k = start, 0
        while not rec.done:
            if replay is not None:
                rows = replay.rows[_key(member_id, aoa)]
                i = int(rows[rng.integers(len(rows))])
                rec.observe_votes(replay.votes[i], replay.inputs[i])
            else:
                assert world is not None
                obs = world.grasp(member, aoa, np.random.SeedSequence([*ep_seed, k]))
                rec.observe(Observation(fsr=obs.fsr, encoder_mm=obs.encoder_mm))
            k += 1
            if not rec.done:
                aoa = float(wrap_aoa(aoa + (rec.next_shift_deg or 0.0)))
        r = rec.result
        ok_member = r.member == member_id and r.reason != "unknown"  # recognised, not doubted
        ok_pair = ok_member and member.same_pose(r.aoa_deg, aoa)
        episodes.append(
            Episode(member_id, start, ok_member, ok_pair, r.grasps, r.reason, r.confidence)
        )
        if (member_id, start) in keep_history:
            kept[_key(member_id, start)] = r
    return episodes, kept


def summarise(episodes: list[Episode]) -> dict[str, float]:
    g = np.array([e.grasps for e in episodes])
    return {
        "episodes": len(episodes),
        "correct_member_pct": 100.0 * float(np.mean([e.correct_member for e in episodes])),
        "correct_pair_pct": 100.0 * float(np.mean([e.correct_pair for e in episodes])),
        "mean_grasps": float(g.mean()),
        "median_grasps": float(np.median(g)),
        "max_grasps": int(g.max()),
        "budget_spent_pct": 100.0 * float(np.mean([e.reason == "budget" for e in episodes])),
        "confident_wrong_pct": 100.0
        * float(np.mean([e.reason == "confident" and not e.correct_member for e in episodes])),
        "unknown_pct": 100.0 * float(np.mean([e.reason == "unknown" for e in episodes])),
    }


def _history_json(r: RecognitionResult, model: TactileModel) -> dict[str, Any]:
    sensor_members = list(dict.fromkeys(model.class_member.tolist()))
    return {
        "members": sensor_members,
        "result": {
            "member": r.member,
            "aoa_deg": r.aoa_deg,
            "confidence": r.confidence,
            "grasps": r.grasps,
            "reason": r.reason,
        },
        "steps": [
            {
                "shift_deg": s.shift_deg,
                "top_votes": s.top_votes,
                "member_marginal": s.member_marginal,
                "best_member": s.best_member,
                "best_aoa_deg": s.best_aoa_deg,
                "confidence": s.confidence,
                "next_shift_deg": s.next_shift_deg,
                "scores": {str(k): v for k, v in s.scores.items()},
                "belief": s.belief.round(6).tolist(),
            }
            for s in r.history
        ],
    }


def run_recognition_study(
    dataset: Path,
    out_dir: Path,
    taus: Sequence[float] = DEFAULT_TAUS,
    train_fraction: float = 0.7,
    closed_loop: bool | None = None,
    confidence: float = 0.99,
    budget: int = 8,
    seed: int = 0,
    workers: int = 2,
    scheduler: str | None = None,
    progress: bool = True,
    stride: int = 1,
    conditions: Callable[[SimSettings], SimSettings] | None = None,
    robustness: bool = False,
    train_also: Sequence[Path] = (),
) -> dict[str, Any]:
    """Train on part of each pair's grasps, then recognise from every starting pair (every
    ``stride``-th one, for quick runs): offline, replaying held-out grasps, and in closed
    loop, grasping in the simulator (by default only for a simulated dataset: the
    simulator cannot stand in for a real gripper), under the dataset's own settings or
    those ``conditions`` makes of them. Every grasp of the datasets ``train_also`` (of the
    same gripper, at other conditions, say: domain randomisation) is trained on too. With
    ``robustness``, also the robustness study (:mod:`studies.robustness`)."""
    ds = load_dataset(dataset)
    if closed_loop is None:
        closed_loop = ds.meta.simulated
    elif closed_loop and not ds.meta.simulated:
        raise InputError(
            f"{dataset} was recorded on a rig: its closed loop needs that gripper, which the "
            "simulator cannot stand in for; replay it (--no-closed-loop)"
        )
    catalogue = load_catalogue()
    if ds.meta.catalogue["sha256"] != catalogue.sha256:
        raise InputError(f"{dataset} was collected with another catalogue than the packaged one")
    gripper = load_gripper()
    n_train = round(train_fraction * ds.meta.grasps_per_aoa)
    if not 1 <= n_train < ds.meta.grasps_per_aoa:
        raise InputError(
            f"{ds.meta.grasps_per_aoa} grasps per pair cannot be split "
            f"{train_fraction:.0%} / {1 - train_fraction:.0%}"
        )
    extra = [load_dataset(p) for p in train_also]
    model = train_model([ds.subset(ds.grasp < n_train), *extra], seed=seed)
    if closed_loop:
        model.check_compatible(ds.meta)
        if ds.meta.gripper["sha256"] != gripper.sha256:
            raise InputError(f"{dataset} was collected with another gripper than gripper #6")
    replay = Replay.of(model, ds.subset(ds.grasp >= n_train))
    base = SimSettings.from_dict(ds.meta.settings) if ds.meta.simulated else SimSettings()
    base = replace(base, record_series=False, load_test=False)  # what the loop needs
    live = conditions(base) if conditions is not None else base
    target = catalogue.target_set(ds.meta.target_set)
    held = set(replay.rows)
    starts = [(m.id, a) for m, a in target.pairs() if _key(m.id, a) in held][::stride]
    chunks = [starts[i::4] for i in range(4)]
    specs = policy_specs(taus)
    modes = ["replay", "closed_loop"] if closed_loop else ["replay"]
    keep = [c for c in FIGURE_CASES if c in set(starts)]
    jobs = [(mode, s, c) for mode in modes for s in range(len(specs)) for c in range(len(chunks))]
    results: dict[tuple[str, int], list[Episode]] = {}
    histories: dict[str, Any] = {}
    bar = tqdm(total=len(jobs), unit="task", desc="recognition study", disable=not progress)

    def collect(job: tuple[str, int, int], out: tuple[list[Episode], dict[str, Any]]) -> None:
        mode, s, _ = job
        results.setdefault((mode, s), []).extend(out[0])
        for k, r in out[1].items():
            histories[f"{mode}/{specs[s].label}/{k}"] = _history_json(r, model)
        bar.update()

    def args(job: tuple[str, int, int], m: object, r: object) -> tuple[Any, ...]:
        mode, s, c = job
        return (
            m,
            specs[s],
            chunks[c],
            catalogue,
            seed,
            confidence,
            budget,
            r if mode == "replay" else None,
            gripper if mode == "closed_loop" else None,
            keep,
            live,
        )

    try:
        if workers == 0 and not scheduler:
            for job in jobs:
                collect(job, run_episodes(*args(job, model, replay)))
        else:
            from distributed import as_completed

            with dask_client(workers, scheduler) as client:
                m_f, r_f = client.scatter([model, replay], broadcast=True)
                futures = {
                    client.submit(run_episodes, *args(job, m_f, r_f), pure=False): job
                    for job in jobs
                }
                for fut in as_completed(futures):
                    collect(futures[fut], fut.result())
    finally:
        bar.close()
    order = {start: i for i, start in enumerate(starts)}
    for episodes in results.values():  # workers finish in any order; the file must not
        episodes.sort(key=lambda e: order[e.member, e.start_aoa_deg])
    doc: dict[str, Any] = {
        "dataset": str(dataset),
        "target_set": target.name,
        "train_grasps_per_pair": n_train,
        "held_out_grasps_per_pair": ds.meta.grasps_per_aoa - n_train,
        "confidence": confidence,
        "budget": budget,
        "seed": seed,
        "starts": len(starts),
        "calibration": {"vote_power": model.vote_power, "vote_floor": model.vote_floor},
        "closed_loop_settings": live.as_dict() if closed_loop else None,
        "trained_also_on": [
            {"dataset": str(p), "grasps": len(d), "settings": d.meta.settings}
            for p, d in zip(train_also, extra, strict=True)
        ],
        "results": [
            {"mode": mode, "policy": spec.label, **summarise(results[mode, s])}
            for mode in modes
            for s, spec in enumerate(specs)
        ],
        "episodes": {
            f"{mode}/{spec.label}": [e.__dict__ for e in results[mode, s]]
            for mode in modes
            for s, spec in enumerate(specs)
        },
        "histories": histories,
    }
    if robustness:
        from trusstouch.studies.robustness import run_robustness

        doc["robustness"] = run_robustness(
            ds, extra, catalogue, gripper, live, seed, confidence, budget, stride, workers,
            scheduler, progress,
        )  # fmt: skip
    out_dir.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out_dir / "recognition.json", json.dumps(doc, indent=1))
    return doc
