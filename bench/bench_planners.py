"""OMPL's planners on the climbing robot's own transfer queries. Prints; asserts nothing.

    python bench/bench_planners.py [--mission missions/tower_inspection.yaml] [--seeds 0,1]

The tower mission is run once per seed with the default planner, keeping every joint-path query
the hold planner searched (start, goal, the allowed contacts and where the arm was
rooted). Each query is then solved again by every
planner in ``sim.motion.PLANNERS`` with the same check budget, and the bench prints per
planner: solved, median and worst wall time, median collision checks, and the median path
length in joint travel, with the ratio to the default planner's median time.
"""

from __future__ import annotations

import argparse
import itertools
import time
from pathlib import Path

import numpy as np
from bench_data import set3_dataset

from trusstouch.bt.missions import load_mission
from trusstouch.cli.compose import run_mission
from trusstouch.sim.climber import SimClimber
from trusstouch.sim.motion import DEFAULT_PLANNER, PLANNERS, JointPlanner, Search
from trusstouch.skills.model import train_model

MISSION = Path(__file__).resolve().parents[1] / "missions" / "tower_inspection.yaml"


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--dataset", type=Path)
    p.add_argument("--mission", type=Path, default=MISSION)
    p.add_argument("--seeds", default="0")
    args = p.parse_args()
    model = train_model(set3_dataset(args.dataset), seed=0, n_jobs=1)
    mission = load_mission(args.mission)
    queries: list[Search] = []

    def record(c: SimClimber) -> None:
        # Each replayed towards its one goal (a search towards several holds is left out).
        queries.extend(q for q in c.planner.motion.searches if q.goals == 1)

    for seed in (int(s) for s in args.seeds.split(",")):
        r = run_mission(mission, model, seed=seed, on_climber=record)
        print(f"seed {seed}: {r.status} ({r.reason}); {len(queries)} searched queries so far")
    # Replay on a fresh robot of the same tower (the mission's climber is closed by now).
    from trusstouch.sim.grasp import GraspWorld
    from trusstouch.sim.gripper_description import load_gripper
    from trusstouch.sim.sim_gripper import SimClock
    from trusstouch.sim.truss import load_tower
    from trusstouch.skills.catalogue import load_catalogue

    tower = load_tower(load_catalogue(), mission.tower_path())
    assert mission.start is not None
    s = mission.start
    figures: dict[str, float] = {}
    with GraspWorld(load_gripper()) as world:
        robot = SimClimber(tower, world, SimClock(), (s.member, s.at, s.angle_deg))
        arm = robot.arm
        for name in PLANNERS:
            planner = JointPlanner(arm, name)
            walls, checks, lengths, solved = [], [], [], 0
            for k, q in enumerate(queries):
                arm.set_root(q.root)
                t = time.perf_counter()
                result = planner.plan(q.q0, q.q1, set(q.allowed), seed=k)
                walls.append(time.perf_counter() - t)
                checks.append(result.checks)
                if result.path is not None:
                    solved += 1
                    way = [q.q0, *result.path]
                    lengths.append(
                        sum(float(np.abs(b - a).max()) for a, b in itertools.pairwise(way))
                    )
            figures[name] = float(np.median(walls)) if walls else 0.0
            print(
                f"{name:12s} solved {solved}/{len(queries)}  wall median {np.median(walls):.3f} s "
                f"max {max(walls, default=0.0):.3f} s  checks median {np.median(checks):.0f}  "
                f"path median {np.degrees(np.median(lengths)) if lengths else float('nan'):.0f} deg"
            )
        robot.close()
    base = figures.get(DEFAULT_PLANNER) or 1.0
    print(
        "median wall time / default's: "
        + ", ".join(f"{n} {v / base:.2f}x" for n, v in figures.items())
    )


if __name__ == "__main__":
    main()
