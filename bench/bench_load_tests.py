"""What the climb's load tests find: the tower mission with every new grasp load-tested,
for the robot's mass and lighter ones. Prints; asserts nothing.

    python bench/bench_load_tests.py [--model set3.model] [--seeds 10]
                                     [--masses 2.0 1.0 0.5] [--workers 1]

For each mass (the robot's arm, other gripper and payload scaled together): missions
complete, members climbed of 8, load tests run and held, and the load at the tests (the
torque about the member and the force along it), the margin (the largest fraction of the
load carried, up to 2) and the reasons the missions stopped. Without ``--model``, set 3 is
collected (10 grasps a pair) and a model trained on it.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from bench_data import set3_dataset

from trusstouch.bt.missions import load_mission
from trusstouch.cli.compose import run_mission
from trusstouch.sim.climber import LoadRecord, SimClimber
from trusstouch.sim.holding import RobotMass
from trusstouch.skills.model import TactileModel, train_model

MISSION = Path(__file__).resolve().parents[1] / "missions" / "tower_inspection.yaml"


def _run(job: tuple[float, int, str]) -> tuple[float, int, str, str, int, list[LoadRecord]]:
    scale, seed, model_path = job
    model = TactileModel.load(Path(model_path))
    mission = dataclasses.replace(load_mission(MISSION), load_test=True)
    full = RobotMass()
    robot = RobotMass(full.arm_kg * scale, full.gripper_kg * scale, full.payload_kg * scale)
    seen: list[SimClimber] = []
    result = run_mission(mission, model, seed=seed, on_climber=seen.append, robot=robot)
    climbed = len(result.results.get("/climb/steps", []))
    return scale, seed, result.status, result.reason, climbed, seen[0].loads


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", type=Path, help="model file (default: train one on set 3)")
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--masses", type=float, nargs="+", default=[2.0, 1.0, 0.5])
    p.add_argument("--workers", type=int, default=1)
    args = p.parse_args()
    model_path = args.model
    if model_path is None:
        model_path = Path("bench-load-tests.model")
        train_model(set3_dataset(None, grasps_per_aoa=10)).save(model_path)
    full = RobotMass().total_kg
    jobs = [(kg / full, seed, str(model_path)) for kg in args.masses for seed in range(args.seeds)]
    by_mass: dict[float, list[tuple[str, str, int, list[LoadRecord]]]] = {}
    with ProcessPoolExecutor(args.workers) as pool:
        for scale, seed, status, reason, climbed, loads in pool.map(_run, jobs):
            print(f"{scale * full:.1f} kg seed {seed}: {status}, {climbed} of 8 climbed; {reason}")
            by_mass.setdefault(scale, []).append((status, reason, climbed, loads))
    print(
        "\nrobot | complete | members climbed (median) | load tests held | torque |N m| "
        "median / 95th | margin median"
    )
    for scale, runs in by_mass.items():
        loads = [r for run in runs for r in run[3]]
        torque = np.abs([r.torque_nm for r in loads]) if loads else np.zeros(1)
        print(
            f"{scale * full:.1f} kg | {sum(r[0] == 'SUCCESS' for r in runs)} of {len(runs)} | "
            f"{np.median([r[2] for r in runs]):.1f} | {sum(r.held for r in loads)} of "
            f"{len(loads)} | {np.median(torque):.2f} / {np.percentile(torque, 95):.2f} | "
            f"{np.median([r.margin for r in loads]) if loads else float('nan'):.2f}"
        )
        stops = Counter(r[1].split(" (")[0] for r in runs if r[0] != "SUCCESS")
        for why, n in stops.most_common(4):
            print(f"    {n} x {why}")
        per_profile: dict[str, list[bool]] = {}
        for r in loads:
            per_profile.setdefault(r.profile, []).append(r.held)
        print(
            "    held per profile: "
            + ", ".join(f"{k} {sum(v)}/{len(v)}" for k, v in sorted(per_profile.items()))
        )


if __name__ == "__main__":
    main()
