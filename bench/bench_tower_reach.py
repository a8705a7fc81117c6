"""How far the climbing robot reaches from hold to hold, and how fast its gripper moves:
the figures behind ``sim.tower_graph``'s REACH_M and step cost. Prints; asserts nothing.

    python bench/bench_tower_reach.py [--roots 40] [--targets 30] [--seed 0]

- the arm is rooted at random holds on the default tower (member, t, approach angle) whose
  holding gripper is clear of the other members;
- for random points on other members, IK (``Arm.solve``, the climber's allowed set) is
  tried at 12 approach angles: the share found, per hold-to-hold distance;
- the graph's edges at REACH_M: the share whose edge points have an IK pose;
- the Cartesian speed of straight 0.15 m retreats (``Arm.line``) at the arm's joint speed.
"""

from __future__ import annotations

import argparse
from collections import defaultdict

import numpy as np
import pybullet as pb

from trusstouch.sim.arm import CLEARANCE_M, TIP, Arm, Pose
from trusstouch.sim.grasp import APPROACH_PRELOAD_MM, approach_offset_mm
from trusstouch.sim.gripper_description import load_gripper
from trusstouch.sim.tower_graph import REACH_M, cartesian_speed_m_s, member_graph
from trusstouch.sim.truss import TrussWorld, load_tower
from trusstouch.skills.catalogue import load_catalogue

ANGLES = tuple(float(a) for a in range(-150, 181, 30))
BIN_M = 0.1


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--roots", type=int, default=40)
    p.add_argument("--targets", type=int, default=30)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    tower = load_tower(load_catalogue())
    gripper = load_gripper()
    truss = TrussWorld(tower)
    arm, names = Arm(truss), [m.name for m in tower.members]
    rng = np.random.default_rng(args.seed)

    def pose(i: int, t: float, angle: float) -> Pose:
        """The palm where a gripper closing on member ``i`` first touches (as the climber
        places it)."""
        tm = tower.members[i]
        rot = tm.approach(angle)
        section = tm.member.section.rotated(-tm.section_aoa(angle))
        offset = approach_offset_mm(section, 0.0, gripper.palm.width / 2)
        standoff = (offset + gripper.pads.proud - APPROACH_PRELOAD_MM) * 1e-3
        return Pose(tm.point(t) + rot[:, 1] * standoff, rot)

    def root_at(i: int, t: float, angle: float) -> bool:
        """Root the arm there; whether the holding gripper is clear of other members."""
        arm.set_root(pose(i, t, angle))
        for j, body in enumerate(truss.bodies):
            hit = pb.getClosestPoints(
                arm.body, body, CLEARANCE_M, linkIndexA=-1, physicsClientId=arm.client
            )
            if j != i and hit:
                return False
        return True

    def reaches(i: int, j: int, t: float) -> tuple[bool, float | None]:
        """Whether an IK pose holds member ``j`` at ``t``; and the straight retreat's speed."""
        for angle in ANGLES:
            target = pose(j, t, angle)
            q = arm.solve(target, np.zeros(7), {(-1, i), (TIP, j)}, seed=int(angle) % 997)
            if q is not None:
                line = arm.line(q, target, target.backed_off(0.15), {(-1, i), (TIP, j)})
                if len(line) < 2:
                    return True, None
                moved = float(np.linalg.norm(arm.tip_pose(line[-1]).position - target.position))
                return True, moved / arm.motion_s(q, *line)
        return False, None

    found: dict[int, list[bool]] = defaultdict(list)
    speeds: list[float] = []
    roots = 0
    while roots < args.roots:
        i = int(rng.integers(len(names)))
        t0 = float(rng.uniform(0.15, 0.85))
        if not root_at(i, t0, float(rng.choice(ANGLES))):
            continue
        roots += 1
        here = tower.members[i].point(t0)
        for _ in range(args.targets):
            j = int(rng.integers(len(names)))
            t = float(rng.uniform(0.1, 0.9))
            d = float(np.linalg.norm(tower.members[j].point(t) - here))
            if j == i or d > 1.2:
                continue
            ok, v = reaches(i, j, t)
            found[int(d / BIN_M)].append(ok)
            if v is not None:
                speeds.append(v)
    print("hold-to-hold distance (m)   pairs   IK pose found")
    for b in sorted(found):
        f = found[b]
        band = f"{b * BIN_M:.1f}-{(b + 1) * BIN_M:.1f}"
        print(f"  {band:26s}{len(f):5d}   {np.mean(f):6.0%}")

    graph = member_graph(tower)
    edges = [(a, b, e) for a in graph for b, e in graph[a].items()]
    ok_edges = 0
    tried = 0
    for a, b, e in edges:
        i, j = names.index(a), names.index(b)
        clear = [ang for ang in ANGLES if root_at(i, e.t_from, ang)]
        if not clear:
            continue
        tried += 1
        ok_edges += any(root_at(i, e.t_from, ang) and reaches(i, j, e.t_to)[0] for ang in clear)
    print(f"graph at REACH_M = {REACH_M} m: {len(edges)} directed edges, {tried} with a clear")
    print(f"  root hold, of which {ok_edges} ({ok_edges / max(tried, 1):.0%}) have an IK pose")
    print(
        f"straight 0.15 m retreats: {len(speeds)}, Cartesian speed median "
        f"{np.median(speeds):.3f} m/s (quartiles {np.percentile(speeds, 25):.3f}, "
        f"{np.percentile(speeds, 75):.3f}); model {cartesian_speed_m_s():.3f} m/s"
    )
    truss.close()


if __name__ == "__main__":
    main()
