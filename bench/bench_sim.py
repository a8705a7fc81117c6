"""Simulation throughput: grasps per second per core, real-time factor, the cost of a grasp
with its load test against one without (a ratio), and the collection of set #3 on 1 and on
2 dask workers with the speed-up. Prints its figures; asserts nothing.

    python bench/bench_sim.py [--grasps-per-aoa 20] [--skip-collection]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from trusstouch.sim.collect import collect, grasp_seed
from trusstouch.sim.grasp import GraspWorld, SimSettings
from trusstouch.sim.gripper_description import load_gripper
from trusstouch.skills.catalogue import load_catalogue


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--grasps-per-aoa", type=int, default=20)
    p.add_argument("--skip-collection", action="store_true")
    args = p.parse_args()
    catalogue, gripper = load_catalogue(), load_gripper()
    target = catalogue.target_set(3)
    pairs = list(target.pairs())

    with GraspWorld(gripper) as world:
        world.grasp(*pairs[0], 0)  # warm up
        t0 = time.perf_counter()
        sim_s = 0.0
        for k in range(2):
            for m, a in pairs:
                sim_s += world.grasp(m, a, grasp_seed(0, m.id, a, k)).sim_time_s or 0.0
        wall = time.perf_counter() - t0
    n = 2 * len(pairs)
    print(
        f"one core, set 3, {n} grasps: {n / wall:.1f} grasps/s ({1000 * wall / n:.2f} ms per "
        f"grasp), real-time factor {sim_s / wall:.1f} (simulated s per wall s)"
    )
    with GraspWorld(gripper, SimSettings(load_test=True)) as world:
        world.grasp(*pairs[0], 0)
        t0 = time.perf_counter()
        for k in range(2):
            for m, a in pairs:
                world.grasp(m, a, grasp_seed(0, m.id, a, k))
        loaded = time.perf_counter() - t0
    print(
        f"one core, the same grasps with the load test: {n / loaded:.1f} grasps/s, "
        f"{loaded / wall:.2f} x the cost of a grasp without it"
    )
    if args.skip_collection:
        return
    times = {}
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "set3.parquet"
            t0 = time.perf_counter()
            r = collect(
                catalogue,
                target,
                gripper,
                out,
                grasps_per_aoa=args.grasps_per_aoa,
                workers=workers,
                progress=False,
            )
            times[workers] = time.perf_counter() - t0
        print(
            f"collect set 3 x {args.grasps_per_aoa} grasps ({r.grasps} grasps) on {workers} "
            f"worker(s): {times[workers]:.1f} s, {r.grasps / times[workers]:.1f} grasps/s "
            "(cluster start-up included)"
        )
    print(f"speed-up 2 workers / 1 worker: {times[1] / times[2]:.2f}x")


if __name__ == "__main__":
    main()
