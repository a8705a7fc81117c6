"""How often climbing missions complete, and what planning costs. Prints; asserts nothing.

    python bench/bench_missions.py [--model set3.model] [--seeds 50] [--generated 40]
                                   [--workers 1] [--out bench-missions]
                                   [--only "seed 2" "tower 4" ...]

Without ``--model``, set 3 is collected (10 grasps a pair) and a model trained on it.

- ``missions/tower_inspection.yaml`` over seeds 0..N-1;
- generated towers (3-5 levels, set-3 profiles, seed k) with generated routes of 6-10
  members (``trusstouch tower generate`` / ``tower route``), one mission each;

and for each group: missions complete, members recognised correctly (against the
simulator's truth), the planning wall time per member (median, 95th percentile, worst) and
the safety rule checked from each run's JSONL log. Runs go to ``--workers`` processes, one
by default: a mission alone on the machine, as the robot runs one. Two halve the wall time
but time each mission beside another (its planning took x 1.31 on the 2 cores, for the same
plans). ``--only`` runs just the missions of those labels (as printed), to reproduce them.
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from bench_data import set3_dataset

from trusstouch.bt.missions import load_mission
from trusstouch.bt.runner import check_climber_log
from trusstouch.cli.compose import run_mission
from trusstouch.sim.climber import SimClimber
from trusstouch.sim.tower_gen import generate_route, generate_tower
from trusstouch.sim.truss import load_tower
from trusstouch.skills.catalogue import load_catalogue
from trusstouch.skills.model import TactileModel, train_model

ROOT = Path(__file__).resolve().parents[1]
MISSION = ROOT / "missions" / "tower_inspection.yaml"


@dataclass(frozen=True)
class Outcome:
    group: str
    label: str
    status: str
    reason: str
    members: int
    climbed: int
    correct: int
    plan_s: list[float]
    plan_effort: list[int]
    wall_s: float
    safe: bool
    calls: list[tuple[str, str, bool, float, int]]
    """Every planning: kind, member, whether it found a plan, wall time, effort."""


def _run(job: tuple[str, str, str, int, str]) -> Outcome:
    group, label, mission_path, seed, model_path = job
    model = TactileModel.load(Path(model_path))
    mission = load_mission(mission_path)
    entries: list[dict[str, object]] = []
    seen: list[SimClimber] = []
    t0 = time.perf_counter()
    result = run_mission(mission, model, [entries.append], seed=seed, on_climber=seen.append)
    wall = time.perf_counter() - t0
    climber = seen[0]
    steps = result.results.get("/climb/steps", [])
    truth = [h.profile for h in climber.holds[1:]]
    correct = sum(s["recognised"] == p for s, p in zip(steps, truth, strict=False))
    members = sum(1 for n in _nodes(mission.tree) if n.get("skill") == "climb_to_member")
    return Outcome(
        group,
        label,
        result.status,
        result.reason,
        members,
        len(steps),
        correct,
        *_per_step(climber),
        wall,
        not check_climber_log(entries),
        [(p.kind, p.member, p.ok, p.wall_s, p.effort) for p in climber.plans],
    )


def _per_step(climber: SimClimber) -> tuple[list[float], list[int]]:
    """Planning's wall time and effort (the arm's) per step: a move's, with the shifts and
    regrasp turns after it."""
    walls: list[float] = []
    efforts: list[int] = []
    for p in climber.plans:
        if p.kind == "move" or not walls:
            walls.append(0.0)
            efforts.append(0)
        walls[-1] += p.wall_s
        efforts[-1] += p.effort
    return walls, efforts


def _nodes(tree: dict[str, object]) -> list[dict[str, object]]:
    for kind in ("sequence", "selector"):
        if kind in tree:
            body = tree[kind]
            assert isinstance(body, dict)
            return [n for c in body["children"] for n in _nodes(c)]
    return [tree]


def _generated(out: Path, n: int) -> list[tuple[str, str, str, int]]:
    catalogue = load_catalogue()
    jobs = []
    for k in range(n):
        tower_file = out / f"tower-{k}.yaml"
        tower_file.write_text(
            generate_tower(3 + k % 3, target_set="3", seed=k, catalogue=catalogue)
        )
        tower = load_tower(catalogue, tower_file)
        mission_file = out / f"mission-{k}.yaml"
        mission_file.write_text(generate_route(tower, 6 + k % 5, k, tower_file.name))
        jobs.append(("generated", f"tower {k}", str(mission_file), k))
    return jobs


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--model", type=Path, help="model file (default: train one on set 3)")
    p.add_argument("--seeds", type=int, default=50)
    p.add_argument("--generated", type=int, default=40)
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--out", type=Path, default=Path("bench-missions"))
    p.add_argument("--only", nargs="+", metavar="LABEL", help='e.g. "seed 2" "tower 4"')
    args = p.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    if args.model is None:
        args.model = args.out / "set3.model"
        train_model(set3_dataset(None), seed=0, n_jobs=1).save(args.model)
    jobs = [("tower_inspection", f"seed {s}", str(MISSION), s) for s in range(args.seeds)]
    jobs += _generated(args.out, args.generated)
    if args.only:
        jobs = [j for j in jobs if j[1] in args.only]
    outcomes: list[Outcome] = []
    with ProcessPoolExecutor(args.workers) as pool:
        for o in pool.map(_run, [(*j, str(args.model)) for j in jobs]):
            outcomes.append(o)
            mark = "ok" if o.status == "SUCCESS" else "FAILED"
            print(
                f"{o.group:16s} {o.label:9s} {mark:6s} {o.climbed}/{o.members} members, "
                f"{o.correct} recognised right, planning max {max(o.plan_s, default=0):.1f} s, "
                f"{o.wall_s:.0f} s wall" + ("" if o.status == "SUCCESS" else f": {o.reason}"),
                flush=True,
            )
    (args.out / "outcomes.json").write_text(json.dumps([o.__dict__ for o in outcomes], indent=1))
    for group in dict.fromkeys(o.group for o in outcomes):
        mine = [o for o in outcomes if o.group == group]
        plans = np.concatenate([o.plan_s for o in mine]) if mine else np.zeros(0)
        effort = np.concatenate([o.plan_effort for o in mine]) if mine else np.zeros(0)
        done = sum(o.status == "SUCCESS" for o in mine)
        climbed = sum(o.climbed for o in mine)
        print(
            f"{group}: {done} of {len(mine)} missions complete ({100 * done / len(mine):.0f} %); "
            f"{sum(o.correct for o in mine)} of {climbed} members recognised right; "
            f"planning per member median {np.median(plans):.2f} s, 95th pct "
            f"{np.percentile(plans, 95):.2f} s, max {plans.max():.2f} s over {plans.size} plans "
            f"(effort median {np.median(effort):.0f}, max {effort.max():.0f}); "
            f"safety rule held in {sum(o.safe for o in mine)} of {len(mine)} logs; "
            f"wall per mission median {np.median([o.wall_s for o in mine]):.0f} s"
        )


if __name__ == "__main__":
    main()
