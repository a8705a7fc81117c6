"""The biped climbing robot on a simulated tower, behind the :class:`Climber` interface.

Its arm (``sim.arm``) moves in the tower's collision world; each grasp of a member is the
contact simulation of ``sim.grasp`` at the section AoA the arm's approach gives. Requests
take simulated time (joint motion at the arm's speed, grasps as long as their closing).
The climbing rule is enforced here as well as in the tree: opening the gripper that holds
the robot is refused unless the other reports a secure grasp.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from trusstouch.sim.arm import TIP, Arm, ArmGeometry, Pose, Vec
from trusstouch.sim.grasp import APPROACH_PRELOAD_MM, GraspWorld, approach_offset_mm
from trusstouch.sim.sim_gripper import RELEASE_S, SimRequest
from trusstouch.sim.truss import Tower, TrussMember, TrussWorld
from trusstouch.skills.catalogue import aoa_grid, wrap_aoa
from trusstouch.skills.climbing_safety import ClimbState, secure_grasp
from trusstouch.skills.tactile import Observation

RETRACT_M = 0.15
"""How far the open gripper backs off along its approach before it moves elsewhere."""
STRAIGHT_STEPS = 6
"""A full straight approach or retreat: RETRACT_M in 25 mm steps."""
MIN_RETRACT_STEPS = 3
"""At least this many 25 mm steps back (75 mm) before the gripper may move sideways: the
open fingers then clear the member."""
STEP_DEG = 10.0
T_OFFSETS = (0.0, 0.1, -0.1, 0.2, -0.2)
"""Where along the member the planner may grasp, from the requested ``t``: a climber picks
the nearest clear spot, as a person would."""
T_MIN = 0.05
PLANNED_APPROACHES = 8
"""Paths are searched to at most this many approaches, the nearest in joint space first."""
REVERSED_SIGNS = np.array([1.0, -1.0, 1.0, 1.0, 1.0, -1.0, 1.0])
"""The AoA grid the arm places the gripper on (the model's grid)."""


@dataclass(frozen=True)
class ClimberFaults:
    """Faults injected into the free gripper's grasps from grasp ``after_grasps`` on."""

    dead_fsr: int | None = None
    """This pad's wire is open: the firmware reports it out of range (-1)."""
    slip: bool = False
    """The member slides through the fingers: the actuator runs to the end of its stroke."""
    silent: bool = False
    """The driver stops answering grasps."""
    after_grasps: int = 0


@dataclass(frozen=True)
class Hold:
    """A gripper that came to hold the robot alone: the truth the report compares with."""

    member: str
    profile: str
    t: float
    aoa_deg: float
    """The true section AoA of the holding grasp (before the grasp's pose jitter)."""
    position: tuple[float, float, float]
    sim_s: float


@dataclass
class _Ring:
    """The free gripper's reachable approaches about its member: for each frame angle, the
    backed-off joint waypoints round to it and the joints of the grasp there."""

    route: dict[float, list[Vec]] = field(default_factory=dict)
    grasp: dict[float, list[Vec]] = field(default_factory=dict)
    """The straight approach's waypoints from the backed-off pose to the grasp."""


class SimClimber:
    """Two grippers #6 on a seven-joint arm, starting held at ``start`` (member name, t and
    frame angle) with the other gripper parked."""

    def __init__(
        self,
        tower: Tower,
        grasp_world: GraspWorld,
        clock: Callable[[], float],
        start: tuple[str, float, float],
        seed: int = 0,
        faults: ClimberFaults | None = None,
        geometry: ArmGeometry | None = None,
    ) -> None:
        self.tower = tower
        self.names = [m.name for m in tower.members]
        self.world = grasp_world
        self.clock = clock
        self.seed = seed
        self.faults = faults or ClimberFaults()
        self.truss = TrussWorld(tower)
        self.arm = Arm(self.truss, geometry)
        self._root = 0
        self._holding = [True, False]
        self._secure = [True, False]
        self.at: list[tuple[int, float, float] | None] = [None, None]
        """Per end: (member index, t, frame angle) of the member it is at, or None."""
        self.grasps = 0
        self.denied = 0
        self._ring: _Ring | None = None
        name, t, angle = start
        index = self._index(name)
        self.at[0] = (index, t, float(angle))
        self.arm.set_root(self.pose(index, t, angle))
        self.holds: list[Hold] = []
        self._log_hold()
        self._park()
        self.ends = (ClimberEnd(self, 0), ClimberEnd(self, 1))

    def close(self) -> None:
        self.truss.close()

    def __enter__(self) -> SimClimber:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # The Climber interface.
    @property
    def root(self) -> int:
        return self._root

    @property
    def state(self) -> ClimbState:
        return ClimbState((self._holding[0], self._holding[1]), (self._secure[0], self._secure[1]))

    def gripper(self, end: int) -> ClimberEnd:
        return self.ends[end]

    def map_member(self, member: str) -> str:
        return self.tower.members[self._index(member)].member.id

    def move_free(self, member: str, t: float) -> SimRequest:
        free = 1 - self._root
        now = self.clock()
        if self._holding[free]:
            return SimRequest(self.clock, now, error="the free gripper still holds: release it")
        try:
            index = self._index(member)
        except KeyError as e:
            return SimRequest(self.clock, now, error=str(e.args[0]))
        if not 0.0 <= t <= 1.0:
            return SimRequest(self.clock, now, error=f"t = {t} is not along the member (0..1)")
        plan = self._plan_move(index, t)
        if isinstance(plan, str):
            return SimRequest(self.clock, now, error=plan)
        t, angle, path = plan

        def arrived() -> None:
            self.arm.set_joints(path[-1])
            self.at[free] = (index, t, angle)
            self._ring = None

        return SimRequest(self.clock, now + self.arm.motion_s(self.arm.q, *path), on_done=arrived)

    def reachable_shifts(self) -> list[float]:
        free = 1 - self._root
        here = self.at[free]
        if here is None:
            return []
        ring = self._reachable_ring()
        return sorted(float(wrap_aoa(a - here[2])) for a in ring.route)

    # Kinematics and planning.
    def _index(self, name: str) -> int:
        if name not in self.names:
            raise KeyError(f"the tower has no member {name!r}")
        return self.names.index(name)

    def pose(self, index: int, t: float, angle_deg: float) -> Pose:
        """The palm frame of a gripper closing on member ``index`` at frame angle
        ``angle_deg``: the palm face where the guarded approach first touches."""
        tm = self.tower.members[index]
        rot = tm.approach(angle_deg)
        section = tm.member.section.rotated(-tm.section_aoa(angle_deg))
        g = self.world.gripper
        offset = approach_offset_mm(section, 0.0, g.palm.width / 2)
        standoff = (offset + g.pads.proud - APPROACH_PRELOAD_MM) * 1e-3
        return Pose(tm.point(t) + rot[:, 1] * standoff, rot)

    def _allowed(self, tip_member: int | None) -> set[tuple[int, int]]:
        """The held member may touch the holding gripper; ``tip_member`` the free one."""
        here = self.at[self._root]
        assert here is not None
        allowed = {(-1, here[0])}
        if tip_member is not None:
            allowed.add((TIP, tip_member))
        return allowed

    def _park(self) -> None:
        """Fold the free gripper clear of the truss (the robot's start)."""
        rng = np.random.default_rng([self.seed, 1])
        allowed = self._allowed(None)
        for scale in np.linspace(0.2, 1.0, 40):
            q = rng.uniform(-self.arm.limits, self.arm.limits) * scale
            if self.arm.collision(q, allowed) is None:
                self.arm.set_joints(q)
                return
        raise RuntimeError("no collision-free pose to park the free gripper at the start")

    def _plan_move(self, index: int, t: float) -> tuple[float, float, list[Vec]] | str:
        """Where along member ``index`` (``t``, or up to ``T_WINDOW`` either side), at which
        approach (frame angle), and the joint waypoints there; or why there is no way."""
        q0 = self.arm.q.copy()
        first = None
        try:
            for dt in T_OFFSETS:
                if not T_MIN <= t + dt <= 1.0 - T_MIN:
                    continue
                plan = self._search_move(q0, index, t + dt)
                if not isinstance(plan, str):
                    return (t + dt, *plan)
                first = first or plan
                if plan.startswith("cannot back"):
                    break  # wherever it goes, the gripper cannot leave where it is
            return first or f"t = {t} is too near the member's ends"
        finally:
            self.arm.set_joints(q0)  # planning moves the model, not the robot

    def _search_move(self, q0: Vec, index: int, t: float) -> tuple[float, list[Vec]] | str:
        arm = self.arm
        free = 1 - self._root
        source = self.at[free]
        waypoints = [q0]
        if source is not None:
            allowed = self._allowed(source[0])
            here = arm.tip_pose()
            back = self._retreat(q0, here, allowed)
            if back is None:
                return "cannot back the free gripper off its member"
            waypoints += back
        start = waypoints[-1]
        candidates: list[tuple[float, float, Vec]] = []
        for angle in aoa_grid(STEP_DEG):
            target = self.pose(index, t, float(angle))
            q = arm.solve(target, start, self._allowed(index), seed=int(angle) % 997)
            if q is not None:
                candidates.append((float(np.abs(q - start).max()), float(angle), q))
        name = self.names[index]
        if not candidates:
            return f"{name} at t = {t:.2f}: no approach the arm reaches without touching the truss"
        reasons = []
        for _, angle, q in sorted(candidates, key=lambda c: c[:2])[:PLANNED_APPROACHES]:
            target = self.pose(index, t, angle)
            out = arm.line(q, target, target.backed_off(RETRACT_M), self._allowed(index))
            if len(out) < MIN_RETRACT_STEPS or not self._clear(out[-1]):
                continue
            seed = np.random.SeedSequence([self.seed, index, round(angle) % 360, self.grasps])
            transfer = arm.plan(start, out[-1], self._allowed(None), seed)
            if transfer is not None:
                return angle, [*waypoints[1:], *transfer, *out[::-1][1:], q]
            reasons.append(f"no path round the truss to approach {angle:+.0f} deg")
        why = reasons[0] if reasons else "no clear backed-off pose"
        return f"{name} at t = {t:.2f}: no collision-free path ({why})"

    def _retreat(self, q0: Vec, here: Pose, allowed: set[tuple[int, int]]) -> list[Vec] | None:
        """Joint waypoints off the member the free gripper is at, ending clear of it: a
        straight line back (or sliding, or turned), else a planned path to a backed-off
        pose on which the open fingers may brush the member they leave."""
        for way in self._retreats(here):
            back = self.arm.line(q0, here, way, allowed)
            if len(back) >= MIN_RETRACT_STEPS and self._clear(back[-1]):
                return back
        seed = np.random.SeedSequence([self.seed, self.grasps, 7])
        for way in self._retreats(here):
            for goal in self.arm.solutions(way, q0, self._allowed(None), starts=16)[:3]:
                path = self.arm.plan(q0, goal, allowed, seed, max_nodes=300)
                if path is not None:
                    return path
        return None

    def _clear(self, q: Vec) -> bool:
        """Whether the free gripper at ``q`` is clear of every member (off its member)."""
        return self.arm.collision(q, self._allowed(None)) is None

    @staticmethod
    def _retreats(here: Pose) -> list[Pose]:
        """Ways off a member: straight back, or back and along it, or back turned about
        it (the open fingers slide along or round the member as they leave)."""
        y, z = here.rotation[:, 1], here.rotation[:, 2]
        x = here.rotation[:, 0]
        ways = [y, y + 0.7 * z, y - 0.7 * z, y + 0.7 * x, y - 0.7 * x]
        return [
            Pose(here.position + RETRACT_M * w / np.linalg.norm(w), here.rotation) for w in ways
        ]

    def _reachable_ring(self) -> _Ring:
        """Sweep the backed-off pose round the member both ways from the current approach,
        as far as the arm goes without touching the truss."""
        if self._ring is not None:
            return self._ring
        arm = self.arm
        here = self.at[1 - self._root]
        assert here is not None
        index, t, a0 = here
        ring = _Ring()
        q_here = arm.q.copy()
        near = self._allowed(index)
        out = self._retreat(q_here, arm.tip_pose(), near)
        if out is not None:
            for direction in (1.0, -1.0):
                route = list(out)
                for k in range(1, round(360 / STEP_DEG)):
                    angle = float(wrap_aoa(a0 + direction * STEP_DEG * k))
                    target = self.pose(index, t, angle)
                    back = target.backed_off(RETRACT_M)
                    prev = route[-1]
                    pre = arm.solve(back, prev, self._allowed(None), 2)
                    if pre is None or arm.path_collision(prev, pre, self._allowed(None)):
                        break
                    route = [*route, pre]
                    closing = arm.line(pre, back, target, near)
                    if len(closing) < STRAIGHT_STEPS:
                        continue  # passed on the way round: no straight approach here
                    if angle not in ring.route or len(route) < len(ring.route[angle]):
                        ring.route[angle], ring.grasp[angle] = route, closing
        arm.set_joints(q_here)
        self._ring = ring
        return ring

    def _rotate(self, shift_deg: float) -> tuple[float, list[Vec]] | str:
        here = self.at[1 - self._root]
        if here is None:
            return "the free gripper is not at a member"
        ring = self._reachable_ring()
        target = float(wrap_aoa(here[2] + shift_deg))
        if target not in ring.route:
            return f"the arm cannot turn the gripper {shift_deg:+.0f} deg about this member"
        return target, [*ring.route[target], *ring.grasp[target]]

    def reroot(self) -> None:
        """The free gripper now holds the robot alone: make it the arm's root. The arm is
        symmetric, so the same pose read from the other end is the joints reversed (the yaw
        joints, whose axis the half turn between the grippers keeps, change sign)."""
        new = 1 - self._root
        q = self.arm.q[::-1] * REVERSED_SIGNS
        tip = self.arm.tip_pose()  # where the gripper really is (IK is within 2 mm, 1.5 deg)
        self._root = new
        self.arm.set_root(tip)
        self.arm.set_joints(q)
        self._ring = None
        self._log_hold()

    def _log_hold(self) -> None:
        here = self.at[self._root]
        assert here is not None
        index, t, angle = here
        tm = self.tower.members[index]
        p = self.pose(*here).position
        self.holds.append(
            Hold(
                tm.name,
                tm.member.id,
                t,
                tm.section_aoa(angle),
                (float(p[0]), float(p[1]), float(p[2])),
                self.clock(),
            )
        )

    def sim_grasp(self, end: int) -> SimRequest:
        now = self.clock()
        here = self.at[end]
        if self._holding[end]:
            return SimRequest(self.clock, now, error="already holding: release first")
        if here is None:
            return SimRequest(self.clock, now, error="the gripper is not at a member")
        index, _, angle = here
        tm: TrussMember = self.tower.members[index]
        seed = np.random.SeedSequence([self.seed, index, self.grasps])
        obs = self._inject(self.world.grasp(tm.member, tm.section_aoa(angle), seed))
        silent = self.faults.silent and self.grasps >= self.faults.after_grasps
        self.grasps += 1

        def closed() -> None:
            self._holding[end] = True
            self._secure[end] = secure_grasp(obs, self.world.gripper.pad_names)[0]

        def opened() -> None:
            self._holding[end] = self._secure[end] = False

        done_at = float("inf") if silent else now + (obs.sim_time_s or 0.0)
        return SimRequest(self.clock, done_at, closed, opened, observation=obs)

    def _inject(self, obs: Observation) -> Observation:
        f = self.faults
        if self.grasps < f.after_grasps:
            return obs
        fsr = np.asarray(obs.fsr).copy()
        enc = np.asarray(obs.encoder_mm).copy()
        if f.slip:
            stroke = self.world.gripper.actuator.stroke
            fsr = (fsr * 0.1).astype(fsr.dtype)
            enc[1:] = stroke
        if f.dead_fsr is not None:
            fsr[f.dead_fsr] = -1
        return dataclasses.replace(obs, fsr=fsr, encoder_mm=enc)

    def sim_release(self, end: int) -> SimRequest:
        now = self.clock()
        ok, why = self.state.may_open(end)
        if not ok:
            self.denied += 1
            return SimRequest(self.clock, now, error=why)
        was_root = end == self._root and self._holding[end]

        def opened() -> None:
            self._holding[end] = self._secure[end] = False
            if was_root:
                self.reroot()

        return SimRequest(self.clock, now + RELEASE_S, on_done=opened)

    def sim_rotate(self, end: int, shift_deg: float) -> SimRequest:
        now = self.clock()
        if end == self._root or self._holding[end]:
            return SimRequest(self.clock, now, error="cannot rotate a gripper that holds")
        if shift_deg == 0.0:
            return SimRequest(self.clock, now)  # grasp again where it is
        plan = self._rotate(shift_deg)
        if isinstance(plan, str):
            return SimRequest(self.clock, now, error=plan)
        angle, path = plan
        here = self.at[end]
        assert here is not None

        def turned() -> None:
            self.arm.set_joints(path[-1])
            self.at[end] = (here[0], here[1], angle)
            self._ring = None

        # A cancelled rotation is taken as not made: the arm returns to its start pose.
        return SimRequest(self.clock, now + self.arm.motion_s(self.arm.q, *path), on_done=turned)


class ClimberEnd:
    """One end's gripper of a :class:`SimClimber` (a :class:`Gripper`)."""

    def __init__(self, climber: SimClimber, end: int) -> None:
        self.climber, self.end = climber, end

    @property
    def holding(self) -> bool:
        return self.climber.state.holding[self.end]

    def grasp(self) -> SimRequest:
        return self.climber.sim_grasp(self.end)

    def release(self) -> SimRequest:
        return self.climber.sim_release(self.end)

    def rotate(self, shift_deg: float) -> SimRequest:
        return self.climber.sim_rotate(self.end, shift_deg)
