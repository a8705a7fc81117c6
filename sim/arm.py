"""The climbing robot's arm in the truss world: a seven-joint serial arm (roll, yaw, pitch,
elbow, pitch, yaw, roll) between two grippers, in the spirit of Climbot.

The gripper that holds the truss is the arm's root (a fixed base); after each step the
robot re-roots at the other end, as an inchworm does. Inverse kinematics is PyBullet's
damped least squares from several seeded starts, each answer checked by forward
kinematics; poses and the joint-space paths between them are checked for collisions with
the truss's members and between the robot's own links (the paths themselves are planned by
``sim.motion``, on OMPL).
"""

from __future__ import annotations

import contextlib
import itertools
import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np
import pybullet as pb
from numpy.typing import NDArray

from trusstouch.sim.truss import TrussWorld, quaternion

Vec = NDArray[np.float64]
Point = Sequence[float]


@dataclass(frozen=True)
class ArmGeometry:
    """Link lengths (m) of the arm from the root gripper's back to the tip gripper's."""

    wrist_m: float = 0.04
    """From a gripper's palm face to its roll joint (the palm and actuator housing)."""
    short_m: float = 0.06
    """Between the roll, yaw and pitch joints at each end."""
    long_m: float = 0.36
    """Upper arm and forearm, either side of the elbow."""
    link_half_m: float = 0.03
    """Half the side of the arm links' square section."""
    gripper_box_m: tuple[float, float, float] = (0.16, 0.14, 0.05)
    """The open gripper's envelope: across, along the approach (fingers and housing),
    along the member; it spans from 0.10 m below the palm face to the housing's back."""
    joint_speed_dps: float = 60.0
    limits_deg: tuple[float, ...] = (270, 175, 160, 150, 160, 175, 270)
    """The rolls turn three quarters either way (a cable wrap), the others less than half."""

    @property
    def axes(self) -> tuple[tuple[float, float, float], ...]:
        x, y, z = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)
        return (y, z, x, x, x, z, y)

    @property
    def offsets_m(self) -> tuple[float, ...]:
        """Distance along the chain from each joint (and the root's palm) to the next."""
        s, lo = self.short_m, self.long_m
        return (self.wrist_m, s, s, lo, lo, s, s, self.wrist_m)


N_JOINTS = 7
TIP = N_JOINTS  # link index of the tip gripper (fixed to the last roll link)
LINKS = tuple(range(-1, TIP + 1))
"""The robot's parts for Bullet: the root gripper (the base, -1), the arm links, the tip."""
_JOINTS = list(range(N_JOINTS))
_CHAIN = list(range(TIP + 1))
POS_TOL_M = 0.002
ANGLE_TOL_RAD = np.deg2rad(1.5)
CONVERGED_M, CONVERGED_RAD = 0.0003, np.deg2rad(0.3)
"""IK stops refining once this near the target (a quarter of the tolerance or less)."""
PATH_STEP_RAD = np.deg2rad(4.0)
LINE_STARTS = 4
"""A straight line's step that leaves the arm's branch tries this many other starts."""
REMEMBERED = 20_000
"""Answers (inverse kinematics, straight lines) remembered before the memory starts again:
about 15 MB (measured 0.6-0.8 kB an answer; a tower mission asks about 8000)."""
CLEARANCE_M = 0.005
SELF_PAIRS = tuple((i, j) for i in range(8) for j in range(i + 3, 8))
"""Capsules (root gripper, six links, tip gripper) that can fold onto each other: those
three or more apart along the chain (nearer ones meet only at their joint housings)."""
GRIPPER_CAPSULES = tuple((x, -0.075, 0.015, 0.025) for x in (-0.055, 0.0, 0.055))
"""A gripper as three capsules along its approach (across offset, from, to, radius): they
fill the 160 x 140 x 50 mm envelope of its fingers and housing."""
_GRIPPER_ENDS = np.asarray([[(x, y0, 0.0), (x, y1, 0.0)] for x, y0, y1, _ in GRIPPER_CAPSULES])
_CAPSULE_GROUP = np.asarray([0] * 3 + list(range(1, N_JOINTS)) + [N_JOINTS] * 3)
"""Which group each capsule is of: 0 the root gripper, 1-6 the arm links, 7 the tip's."""
_PAIR_A, _PAIR_B = (
    np.asarray(side)
    for side in zip(
        *(
            (a, b)
            for a in range(len(_CAPSULE_GROUP))
            for b in range(len(_CAPSULE_GROUP))
            if (int(_CAPSULE_GROUP[a]), int(_CAPSULE_GROUP[b])) in SELF_PAIRS
        ),
        strict=True,
    )
)
_GROUP_NAMES = (
    "the holding gripper",
    *(f"arm link {k}" for k in range(1, N_JOINTS)),
    "the free gripper",
)


@dataclass(frozen=True)
class Pose:
    """A gripper's palm frame in the world: origin at the palm face's centre, columns
    across, approach (from the member towards the palm) and the member axis."""

    position: Vec
    rotation: Vec

    def backed_off(self, distance_m: float) -> Pose:
        return Pose(self.position + self.rotation[:, 1] * distance_m, self.rotation)


class Arm:
    """The robot in a :class:`TrussWorld`'s PyBullet client, rooted at one gripper."""

    def __init__(self, truss: TrussWorld, geometry: ArmGeometry | None = None) -> None:
        self.truss = truss
        self.geometry = geometry or ArmGeometry()
        self.client = truss.client
        self.limits = np.deg2rad(np.asarray(self.geometry.limits_deg, dtype=np.float64))
        self.body, self.probe = self._build()
        self.q = np.zeros(N_JOINTS)
        self.root = Pose(np.zeros(3), np.eye(3))
        """Where the root gripper holds (its palm frame)."""
        self._root_ends = self._read_root_ends()
        grippers = [c[3] for c in GRIPPER_CAPSULES]
        radii = np.asarray([*grippers, *[self.geometry.link_half_m] * (N_JOINTS - 1), *grippers])
        gripper_half = [abs(y1 - y0) / 2 for _, y0, y1, _ in GRIPPER_CAPSULES]
        link_half = [length / 2 for length in self.geometry.offsets_m[1:N_JOINTS]]
        half = np.asarray([*gripper_half, *link_half, *gripper_half])
        self._pair_radii = radii[_PAIR_A] + radii[_PAIR_B]
        self._pair_reach2 = (self._pair_radii + half[_PAIR_A] + half[_PAIR_B] + 1e-6) ** 2
        """Per capsule pair, the squared distance between their midpoints from which they
        cannot touch (radii and half lengths, with a margin for rounding): most pairs in a
        pose are settled by this alone."""
        self._memory: dict[tuple[object, ...], list[Vec]] = {}
        """Inverse kinematics and straight lines answered, by the whole question."""
        self.effort = 0
        """Inverse-kinematics rounds and configuration checks computed so far (answers from
        memory are free): planning's effort, which unlike wall time a seed reproduces, so
        that a step's planning budget is counted in it. Each counts one, though a round costs
        about twice a check (0.26 ms against 0.12 ms about the default tower)."""

    def _build(self) -> tuple[int, int]:
        g, cl = self.geometry, self.client
        bx, by, bz = (v / 2 for v in g.gripper_box_m)
        centre_y = g.gripper_box_m[1] / 2 - 0.10  # from 0.10 below the palm face upwards
        gripper = pb.createCollisionShape(
            pb.GEOM_BOX,
            halfExtents=[bx, by, bz],
            collisionFramePosition=[0, centre_y, 0],
            physicsClientId=cl,
        )
        shapes, positions, orientations = [], [], []
        offsets = g.offsets_m
        for k in range(N_JOINTS):
            length = offsets[k + 1]
            h = g.link_half_m
            shapes.append(
                pb.createCollisionShape(
                    pb.GEOM_BOX,
                    halfExtents=[h, max(length / 2 - 0.005, 0.005), h],
                    collisionFramePosition=[0, length / 2, 0],
                    physicsClientId=cl,
                )
            )
            positions.append([0.0, offsets[k], 0.0])
            orientations.append([0.0, 0.0, 0.0, 1.0])
        # The tip gripper: its palm faces back along the chain (turned half a turn about z).
        shapes.append(gripper)
        positions.append([0.0, offsets[-1], 0.0])
        orientations.append([0.0, 0.0, 1.0, 0.0])
        n = N_JOINTS + 1
        body = pb.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=gripper,
            basePosition=[0, 0, 50.0],
            linkMasses=[1.0] * n,
            linkCollisionShapeIndices=shapes,
            linkVisualShapeIndices=[-1] * n,
            linkPositions=positions,
            linkOrientations=orientations,
            linkInertialFramePositions=[[0, 0, 0]] * n,
            linkInertialFrameOrientations=[[0, 0, 0, 1]] * n,
            linkParentIndices=list(range(n)),
            linkJointTypes=[pb.JOINT_REVOLUTE] * N_JOINTS + [pb.JOINT_FIXED],
            linkJointAxis=[list(a) for a in g.axes] + [[0, 0, 1]],
            physicsClientId=cl,
        )
        # A lone gripper envelope, for testing where the gripper fits before any IK.
        probe = pb.createMultiBody(0.0, gripper, -1, [0, 0, -50.0], physicsClientId=cl)
        return int(body), int(probe)

    def set_root(self, pose: Pose) -> None:
        """Root the arm at a gripper holding the truss at ``pose``."""
        self.root = pose
        pb.resetBasePositionAndOrientation(
            self.body,
            pose.position.tolist(),
            quaternion(pose.rotation),
            physicsClientId=self.client,
        )
        self._root_ends = self._read_root_ends()

    def _read_root_ends(self) -> Vec:
        """The root gripper's capsule ends as Bullet places the base (fixed until the arm
        is rooted again)."""
        pos, orn = pb.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        rot = np.asarray(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)
        return np.asarray(np.asarray(pos) + _GRIPPER_ENDS @ rot.T)

    @contextlib.contextmanager
    def kept(self) -> Iterator[None]:
        """Queries move the model's joints; this puts them back where they were."""
        q = self.q.copy()
        try:
            yield
        finally:
            self.set_joints(q)

    def set_joints(self, q: Vec) -> None:
        pb.resetJointStatesMultiDof(
            self.body,
            _JOINTS,
            targetValues=np.reshape(q, (N_JOINTS, 1)).tolist(),
            physicsClientId=self.client,
        )
        self.q = np.asarray(q, dtype=np.float64).copy()

    def tip_pose(self, q: Vec | None = None) -> Pose:
        if q is not None:
            self.set_joints(q)
        st = pb.getLinkState(
            self.body, TIP, computeForwardKinematics=True, physicsClientId=self.client
        )
        rot = np.asarray(pb.getMatrixFromQuaternion(st[5])).reshape(3, 3)
        return Pose(np.asarray(st[4], dtype=np.float64), rot)

    def joint_positions(self) -> Vec:
        """World positions of the root palm, every joint and the tip palm (for drawings)."""
        cl = self.client
        base = pb.getBasePositionAndOrientation(self.body, physicsClientId=cl)[0]
        joints = [
            pb.getLinkState(self.body, k, computeForwardKinematics=True, physicsClientId=cl)[4]
            for k in range(TIP + 1)
        ]
        return np.asarray([base, *joints], dtype=np.float64)

    def solutions(
        self,
        target: Pose,
        near: Vec,
        allowed: set[tuple[int, int]] | None = None,
        starts: int = 8,
        seed: int = 0,
    ) -> list[Vec]:
        """Joint angles putting the tip gripper at ``target`` from ``starts`` seeded starts
        (the first from ``near``), nearest ``near`` first; with ``allowed``, only those free of
        collisions but the allowed ones. Empty when the arm cannot reach ``target``.
        (Remembered.)"""
        key = (
            "ik",
            self._asked(target.position, target.rotation, near),
            None if allowed is None else frozenset(allowed),
            starts,
            seed,
        )

        def solve() -> list[Vec]:
            with self.kept():
                return self._solutions(target, near, allowed, starts, seed)

        return self._remembered(key, solve)

    def _asked(self, *parts: Vec) -> bytes:
        """A query's arrays, with the arm's root, as a key for :meth:`_remembered`."""
        return b"".join(a.tobytes() for a in (self.root.position, self.root.rotation, *parts))

    def _remembered(self, key: tuple[object, ...], compute: Callable[[], list[Vec]]) -> list[Vec]:
        """The joint waypoints ``compute`` gives, from memory when the same question was
        asked before (a planner weighs the same holds from the same start more than once)."""
        if key not in self._memory:
            if len(self._memory) >= REMEMBERED:
                self._memory.clear()
            self._memory[key] = compute()
        return [q.copy() for q in self._memory[key]]

    def _solutions(
        self,
        target: Pose,
        near: Vec,
        allowed: set[tuple[int, int]] | None,
        starts: int,
        seed: int,
    ) -> list[Vec]:
        rng = np.random.default_rng(seed)
        quat = quaternion(target.rotation)
        found: list[Vec] = []
        for k in range(starts):
            q = near if k == 0 else rng.uniform(-self.limits, self.limits)
            self.set_joints(q)
            for _ in range(4):
                self.effort += 1
                sol = pb.calculateInverseKinematics(
                    self.body,
                    TIP,
                    target.position.tolist(),
                    quat,
                    maxNumIterations=100,
                    residualThreshold=1e-6,
                    physicsClientId=self.client,
                )
                # Of the turns that give the same pose, the one nearest the reference.
                raw = np.asarray(sol[:N_JOINTS])
                q = near + (raw - near + np.pi) % (2 * np.pi) - np.pi
                self.set_joints(q)
                if self._at(target, CONVERGED_M, CONVERGED_RAD):
                    break  # converged well inside the tolerance: no more rounds
            if np.any(np.abs(q) > self.limits) or not self._at(target):
                continue
            if any(np.abs(q - f).max() < 1e-3 for f in found):
                continue
            if allowed is not None and self._hits(q, allowed) is not None:
                continue
            found.append(q)
        return sorted(found, key=lambda f: float(np.abs(f - near).max()))

    def solve(
        self,
        target: Pose,
        near: Vec,
        allowed: set[tuple[int, int]] | None = None,
        starts: int = 8,
        seed: int = 0,
    ) -> Vec | None:
        """The solution nearest ``near`` (see :meth:`solutions`), or None."""
        found = self.solutions(target, near, allowed, starts, seed)
        return found[0] if found else None

    def line(
        self, q0: Vec, start: Pose, end: Pose, allowed: set[tuple[int, int]], step_m: float = 0.025
    ) -> list[Vec]:
        """Joint waypoints moving the tip in a straight line from ``start`` (where it is at
        ``q0``) towards ``end`` with the same orientation, staying on the arm's branch; they
        stop short where the line leaves the workspace or touches anything not ``allowed``.
        (Remembered.)"""
        key = (
            "line",
            self._asked(q0, start.position, end.position, end.rotation),
            frozenset(allowed),
            step_m,
        )
        return self._remembered(key, lambda: self._line(q0, start, end, allowed, step_m))

    def _line(
        self, q0: Vec, start: Pose, end: Pose, allowed: set[tuple[int, int]], step_m: float
    ) -> list[Vec]:
        n = max(1, int(np.ceil(np.linalg.norm(end.position - start.position) / step_m)))
        path, q = [], q0
        for k in range(1, n + 1):
            p = start.position + (end.position - start.position) * k / n
            target = Pose(p, end.rotation)
            # The nearest answer first; else swing the elbow to another clear answer.
            options = self.solutions(target, q, allowed, starts=1) or self.solutions(
                target, q, allowed, starts=LINE_STARTS, seed=k
            )
            clear = [o for o in options if self.path_collision(q, o, allowed) is None]
            if not clear:
                break
            q = clear[0]
            path.append(q)
        return path

    def _at(self, target: Pose, tol_m: float = POS_TOL_M, tol_rad: float = ANGLE_TOL_RAD) -> bool:
        pose = self.tip_pose()
        if np.linalg.norm(pose.position - target.position) > tol_m:
            return False
        cos = (np.trace(pose.rotation.T @ target.rotation) - 1) / 2
        return bool(np.arccos(np.clip(cos, -1.0, 1.0)) <= tol_rad)

    def collision(self, q: Vec, allowed: set[tuple[int, int]]) -> str | None:
        """What the robot at ``q`` hits, or None. ``allowed`` holds (link, member index)
        pairs that may touch: a gripper and the member it holds or is closing on."""
        with self.kept():
            return self._hits(q, allowed)

    def gripper_clear(self, pose: Pose, members: set[int]) -> bool:
        """Whether the open gripper's envelope alone, with its palm at ``pose``, is clear of
        every member but ``members``."""
        cl = self.client
        pb.resetBasePositionAndOrientation(
            self.probe, pose.position.tolist(), quaternion(pose.rotation), physicsClientId=cl
        )
        for _, j in self._near(self.probe, (-1,), CLEARANCE_M):
            if j not in members and self.truss.touches(self.probe, -1, j, CLEARANCE_M):
                return False
        return True

    def clearance(self, q: Vec, allowed: set[tuple[int, int]], up_to: float) -> float:
        """The least distance (at most ``up_to``) from the robot at ``q`` to a member it
        may not touch."""
        cl = self.client
        least = up_to
        with self.kept():
            self.set_joints(q)
            for link, j in self._near(self.body, LINKS, up_to):
                if (link, j) in allowed:
                    continue
                for c in pb.getClosestPoints(
                    self.body, self.truss.bodies[j], up_to, linkIndexA=link, physicsClientId=cl
                ):
                    least = min(least, float(c[8]))
        return max(least, 0.0)

    def _near(self, body: int, links: tuple[int, ...], margin: float) -> list[tuple[int, int]]:
        """The (link, member) pairs whose bounding boxes come within ``margin`` of each
        other, link by link and members in order: only those are measured. (The members'
        boxes are fixed; the links' are Bullet's, for the pose they were last set to.)"""
        cl = self.client
        boxes = [pb.getAABB(body, link, physicsClientId=cl) for link in links]
        return [(links[i], j) for i, j in self.truss.near(boxes, margin)]

    def _hits(self, q: Vec, allowed: set[tuple[int, int]]) -> str | None:
        self.effort += 1
        self.set_joints(q)
        for link, j in self._near(self.body, LINKS, CLEARANCE_M):
            if (link, j) not in allowed and self.truss.touches(self.body, link, j, CLEARANCE_M):
                return f"{_link_name(link)} hits {self.truss.tower.members[j].name}"
        return self._self_hit()

    def _capsules(self) -> Vec:
        """The robot as capsules along the chain (segment ends n x 2 x 3): the root
        gripper's three, the six arm links between the joints, the tip gripper's three.
        (Bullet does not measure a body against itself, so the arm's folding is checked
        here.)"""
        states = pb.getLinkStates(
            self.body, _CHAIN, computeForwardKinematics=True, physicsClientId=self.client
        )
        joints = np.asarray([s[4] for s in states], dtype=np.float64)
        rot = np.asarray(pb.getMatrixFromQuaternion(states[TIP][5])).reshape(3, 3)
        tip = np.asarray(states[TIP][4]) + _GRIPPER_ENDS @ rot.T
        links = np.stack([joints[: N_JOINTS - 1], joints[1:N_JOINTS]], axis=1)
        return np.concatenate([self._root_ends, links, tip])

    def _self_hit(self) -> str | None:
        ends = self._capsules()
        mid = ends.mean(axis=1)
        apart = mid[_PAIR_A] - mid[_PAIR_B]
        close = np.flatnonzero(np.einsum("ij,ij->i", apart, apart) < self._pair_reach2)
        if not close.size:
            return None
        points = ends.tolist()
        for k in close.tolist():
            a, b = points[_PAIR_A[k]], points[_PAIR_B[k]]
            if _segment_gap(a[0], a[1], b[0], b[1]) < self._pair_radii[k]:
                i, j = _CAPSULE_GROUP[_PAIR_A[k]], _CAPSULE_GROUP[_PAIR_B[k]]
                return f"{_GROUP_NAMES[i]} hits {_GROUP_NAMES[j]}"
        return None

    def path_collision(
        self, q0: Vec, q1: Vec, allowed: set[tuple[int, int]], check_start: bool = False
    ) -> str | None:
        """The first collision on the straight joint-space path q0 -> q1, or None."""
        with self.kept():
            return self._path_hits(q0, q1, allowed, check_start)

    def _path_hits(
        self, q0: Vec, q1: Vec, allowed: set[tuple[int, int]], check_start: bool
    ) -> str | None:
        steps = max(1, int(np.ceil(np.abs(q1 - q0).max() / PATH_STEP_RAD)))
        for k in range(0 if check_start else 1, steps + 1):
            hit = self._hits(q0 + (q1 - q0) * k / steps, allowed)
            if hit is not None:
                return hit
        return None

    def motion_s(self, *qs: Vec) -> float:
        """How long the arm takes through the joint-space waypoints ``qs``."""
        speed = np.deg2rad(self.geometry.joint_speed_dps)
        return float(sum(np.abs(b - a).max() for a, b in itertools.pairwise(qs)) / speed)


def _link_name(link: int) -> str:
    if link == -1:
        return "the holding gripper"
    if link == TIP:
        return "the free gripper"
    return f"arm link {link}"


def _segment_gap(p0: Point, p1: Point, q0: Point, q1: Point) -> float:
    """The least distance between segments p0-p1 and q0-q1 (3-vectors; in plain floats, as
    few pairs of a pose are near enough to need it)."""
    (x0, y0, z0), (x1, y1, z1), (u0, v0, w0), (u1, v1, w1) = p0, p1, q0, q1
    d1 = (x1 - x0, y1 - y0, z1 - z0)
    d2 = (u1 - u0, v1 - v0, w1 - w0)
    r = (x0 - u0, y0 - v0, z0 - w0)
    a = d1[0] * d1[0] + d1[1] * d1[1] + d1[2] * d1[2]
    e = d2[0] * d2[0] + d2[1] * d2[1] + d2[2] * d2[2]
    b = d1[0] * d2[0] + d1[1] * d2[1] + d1[2] * d2[2]
    c = d1[0] * r[0] + d1[1] * r[1] + d1[2] * r[2]
    f = d2[0] * r[0] + d2[1] * r[1] + d2[2] * r[2]
    denom = a * e - b * b
    s = min(max((b * f - c * e) / denom, 0.0), 1.0) if denom > 1e-12 else 0.0
    t = (b * s + f) / max(e, 1e-12)
    if t < 0.0:
        s, t = min(max(-c / max(a, 1e-12), 0.0), 1.0), 0.0
    elif t > 1.0:
        s, t = min(max((b - c) / max(a, 1e-12), 0.0), 1.0), 1.0
    gap = [r[k] + d1[k] * s - d2[k] * t for k in range(3)]
    return math.sqrt(gap[0] * gap[0] + gap[1] * gap[1] + gap[2] * gap[2])
