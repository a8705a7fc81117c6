"""The climbing robot's planning costs on the default tower, and the tower-inspection
mission end to end, on one core. Prints; asserts nothing.

    python bench/bench_climb.py [--dataset set3.parquet]

- a collision query of one arm pose: through Bullet's broadphase (members as convex hulls
  and pieces), the same on the members' meshes alone, and against every member;
- inverse kinematics of one pose (8 seeded starts, collision-checked);
- the mission: wall time per climbing step (planning, recognition, the secure hold),
  simulated time, ticks and the grasps spent.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import pybullet as pb
from bench_data import set3_dataset

from trusstouch.bt.missions import load_mission
from trusstouch.cli.compose import run_mission
from trusstouch.sim.arm import CLEARANCE_M, LINKS, Arm
from trusstouch.sim.climber import SimClimber
from trusstouch.sim.grasp import GraspWorld
from trusstouch.sim.gripper_description import load_gripper
from trusstouch.sim.hold_planner import Placement
from trusstouch.sim.sim_gripper import SimClock
from trusstouch.sim.truss import load_tower
from trusstouch.skills.catalogue import load_catalogue
from trusstouch.skills.model import train_model

MISSION = Path(__file__).resolve().parents[1] / "missions" / "tower_inspection.yaml"


def every_member(arm: Arm, q: np.ndarray, allowed: set[tuple[int, int]]) -> bool:
    """The exhaustive collision query the broadphase replaces (for the ratio; the arm's
    self-collision check is the same in both)."""
    arm.set_joints(q)
    for j, body in enumerate(arm.truss.bodies):
        for c in pb.getClosestPoints(arm.body, body, CLEARANCE_M, physicsClientId=arm.client):
            if (int(c[3]), j) not in allowed:
                return True
    return arm._self_hit() is not None


def meshes_only(arm: Arm, q: np.ndarray, allowed: set[tuple[int, int]]) -> bool:
    """The broadphase's pairs asked of the members' triangle meshes alone (the query before
    the convex hulls and pieces, for the ratio)."""
    arm.set_joints(q)
    for link, j in arm._near(arm.body, LINKS, CLEARANCE_M):
        if (link, j) not in allowed and pb.getClosestPoints(
            arm.body, arm.truss.bodies[j], CLEARANCE_M, linkIndexA=link, physicsClientId=arm.client
        ):
            return True
    return arm._self_hit() is not None


def timed(fn: object, n: int) -> float:
    t = time.perf_counter()
    for _ in range(n):
        fn()  # type: ignore[operator]
    return (time.perf_counter() - t) / n


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--dataset", type=Path)
    args = p.parse_args()
    catalogue = load_catalogue()
    mission = load_mission(MISSION)
    assert mission.start is not None
    tower = load_tower(catalogue, mission.tower_path())
    with GraspWorld(load_gripper()) as world:
        s = mission.start
        climber = SimClimber(tower, world, SimClock(), (s.member, s.at, s.angle_deg))
        root = climber.at[climber.root]
        assert root is not None
        arm, allowed = climber.arm, climber.planner.allowed(root, None)
        rng = np.random.default_rng(0)
        poses = [rng.uniform(-arm.limits, arm.limits) for _ in range(200)]
        it = iter(poses * 10)
        broad = timed(lambda: arm.collision(next(it), allowed), 400)
        it = iter(poses * 10)
        meshes = timed(lambda: meshes_only(arm, next(it), allowed), 400)
        it = iter(poses * 10)
        full = timed(lambda: every_member(arm, next(it), allowed), 400)
        print(
            f"collision query of one pose: broadphase {broad * 1e3:.3f} ms, broadphase on the "
            f"meshes alone {meshes * 1e3:.3f} ms ({meshes / broad:.1f}x), every member "
            f"{full * 1e3:.3f} ms ({full / broad:.1f}x)"
        )
        target = climber.planner.pose(Placement(4, 0.3, 90.0))
        it = iter(poses)  # a start of its own each time: no answer from memory
        ik = timed(lambda: arm.solutions(target, next(it), allowed), 20)
        print(f"inverse kinematics, 8 seeded starts with collision checks: {ik * 1e3:.1f} ms")
        climber.close()
    model = train_model(set3_dataset(args.dataset), seed=0, n_jobs=1)
    t = time.perf_counter()
    result = run_mission(mission, model)
    wall = time.perf_counter() - t
    steps = result.results.get("/climb/steps", [])
    grasps = [s["grasps"] for s in steps]
    print(
        f"{mission.name}: {result.status} ({result.reason}), {len(steps)} members in "
        f"{wall:.1f} s wall ({wall / max(1, len(steps)):.2f} s per member), "
        f"{result.sim_s:.1f} s simulated, {result.ticks} ticks, grasps per member "
        f"mean {np.mean(grasps):.2f} max {max(grasps, default=0)}"
    )


if __name__ == "__main__":
    main()
