"""The biped climbing robot on a simulated tower, behind the :class:`Climber` interface.

This module holds the robot's state and actions: which gripper holds, where each is,
grasps, releases and turns in simulated time (joint motion at the arm's speed, grasps as
long as their closing). Where to hold and how to get there is the planner's
(``sim.hold_planner``). Each grasp of a member is the contact simulation of ``sim.grasp``
at the section AoA the arm's approach gives. The climbing rule is enforced here as well as
in the tree: opening the gripper that holds the robot is refused unless the other reports
a secure grasp.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from trusstouch.sim.arm import Arm, ArmGeometry
from trusstouch.sim.grasp import GraspWorld
from trusstouch.sim.hold_planner import (
    DEFAULT_TOLERANCE,
    REVERSED_SIGNS,
    WIDE_TOLERANCE,
    FailureKind,
    HoldPlanner,
    MovePlan,
    Placement,
    PlanFailure,
    Ring,
)
from trusstouch.sim.holding import HangLoad, RobotMass, hang_load
from trusstouch.sim.load_capacity import LoadCapacity
from trusstouch.sim.secure_rates import SecureRates
from trusstouch.sim.sim_gripper import RELEASE_S
from trusstouch.sim.tower_graph import hold_route
from trusstouch.sim.truss import Tower, TrussMember, TrussWorld
from trusstouch.skills.catalogue import Member, wrap_aoa
from trusstouch.skills.climbing_safety import LOAD_STAGES, ClimbState, secure_grasp
from trusstouch.skills.gripper_interface import TimedRequest
from trusstouch.skills.seeds import seed_stream
from trusstouch.skills.tactile import Observation

log = logging.getLogger(__name__)

LOAD_STAGE_S = 1.0
"""The arm shifts each stage of a load test onto the new grasp over this long."""
SLIP_FRICTION = 0.1
"""The ``slip`` fault under a load test: the member keeps a tenth of its friction."""
PRIOR_GRASPS = 2.0
"""How many grasps' evidence the secure-grasp rate of an approach (measured for its
profile) counts as against the grasps made at that very hold (see ``hold_turns``)."""


@dataclass(frozen=True)
class ClimberFaults:
    """Faults injected into the free gripper's grasps from grasp ``after_grasps`` on."""

    dead_fsr: int | None = None
    """This pad's wire is open: the firmware reports it out of range (-1)."""
    slip: bool = False
    """The member slides through the fingers: under the load test, a slippery member (its
    grasp reads as usual); a robot that does not load-test sees it only as the fingers
    close (the actuator runs to the end of its stroke)."""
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


@dataclass(frozen=True)
class LoadRecord:
    """One load test of a new grasp: the load of the robot's pose on it, the largest
    fraction of that it carried (up to twice), and the verdict."""

    member: str
    profile: str
    aoa_deg: float
    axial_n: float
    torque_nm: float
    margin: float
    held: bool
    reason: str
    grasp: int
    """Which of the climb's grasps it tested (counted from 0)."""


@dataclass(frozen=True)
class PlanRecord:
    """One planning, for the log and the benchmarks: what for, wall time and outcome."""

    member: str
    wall_s: float
    ok: bool
    reason: str
    kind: str = "move"
    """"move" (a step to ``member``), "shift" (along the held member, towards ``member``),
    "turns" (the regrasp turns about ``member``) or "ahead" (whether a turned hold still
    leaves the step to ``member`` a start)."""
    effort: int = 0
    """The arm's effort it took (see :attr:`Arm.effort`)."""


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
        planner: str | None = None,
        load_test: bool = False,
        robot: RobotMass | None = None,
    ) -> None:
        self.tower = tower
        self.names = [m.name for m in tower.members]
        self.world = grasp_world
        self.clock = clock
        self.seed = seed
        self.faults = faults or ClimberFaults()
        self.robot = robot or RobotMass()
        self._load_test = load_test
        self.truss = TrussWorld(tower)
        self.arm = Arm(self.truss, geometry)
        rates = SecureRates(grasp_world)
        capacity = LoadCapacity(grasp_world) if load_test else None
        for profile in {m.member.id: m.member for m in tower.members}.values():
            rates.table(profile)  # measured once, before the climb (cached per process)
            if capacity is not None:
                capacity.table(profile)
        self.planner = HoldPlanner(
            tower, self.arm, grasp_world.gripper, rates, seed, planner, capacity, self.robot
        )
        self._root = 0
        self._holding = [True, False]
        self._secure = [True, False]
        self._by_rule = [True, False]
        """Per end: whether its grasp is secure by the rule on its readings."""
        self._grasped: list[tuple[Member, float, np.random.SeedSequence, bool, int] | None] = [
            None,
            None,
        ]
        """Per end: the grasp it holds (member, AoA, seed, slippery), to load-test it."""
        self.loads: list[LoadRecord] = []
        name, t, angle = start
        self.at: list[Placement | None] = [Placement(self._index(name), t, float(angle)), None]
        """Per end: where its gripper is at a member, or None (parked)."""
        self.grasps = 0
        self.denied = 0
        self.plans: list[PlanRecord] = []
        self._ring: Ring | None = None
        self._answered: dict[tuple[Any, ...], MovePlan | PlanFailure] = {}
        """The steps planned since the free gripper last moved, by what they were asked (see
        :meth:`plan_move`)."""
        self._tally: dict[Placement, tuple[int, int]] = {}
        """Per hold: its grasps on this climb that were secure (by the rule, and under load
        where the robot load-tests), and all of them."""
        self._planned: tuple[Placement, tuple[int, float] | None] | None = None
        """Where the free gripper's last move planned its hold, and the step a look-ahead
        found a way to from there (None when it found none: no reason to turn back)."""
        self.arm.set_root(self.planner.pose(self._at(0)))
        self.holds: list[Hold] = []
        self._log_hold()
        self.arm.set_joints(self.planner.park(self._at(0)))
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

    def pose(self) -> list[dict[str, Any] | None]:
        """Where each gripper is, for viewers: its member, how far along it, the point
        (metres) and the frame angle; None for a parked gripper."""
        out: list[dict[str, Any] | None] = []
        for here in self.at:
            if here is None:
                out.append(None)
                continue
            member = self.tower.members[here.member]
            point = [round(float(v), 4) for v in member.point(here.t)]
            out.append(
                {
                    "member": member.name,
                    "t": round(here.t, 4),
                    "point": point,
                    "angle_deg": here.angle_deg,
                }
            )
        return out

    def map_member(self, member: str) -> str:
        return self.tower.members[self._index(member)].member.id

    def move_free(
        self,
        member: str,
        t: float,
        tolerance: float = DEFAULT_TOLERANCE,
        then: tuple[str, float] | None = None,
        onward: bool = False,
    ) -> TimedRequest:
        free = 1 - self._root
        now = self.clock()
        if self._holding[free]:
            return TimedRequest(self.clock, now, error="the free gripper still holds: release it")
        try:
            index = self._index(member)
            ahead = None if then is None else (self._index(then[0]), float(then[1]))
        except KeyError as e:
            return TimedRequest(self.clock, now, error=str(e.args[0]))
        if not 0.0 <= t <= 1.0:
            return TimedRequest(self.clock, now, error=f"t = {t} is not along the member (0..1)")
        if not 0.0 <= tolerance <= 0.5:
            return TimedRequest(self.clock, now, error=f"tolerance {tolerance} is not in 0..0.5")
        plan = self.plan_move(index, t, tolerance, ahead, onward=onward)
        if isinstance(plan, PlanFailure):
            return TimedRequest(self.clock, now, error=str(plan))
        return self._moving(free, plan, ahead)

    def _moving(self, free: int, plan: MovePlan, then: tuple[int, float] | None) -> TimedRequest:
        """The free gripper's move along ``plan``, in simulated time; ``then`` is the step
        its hold was chosen for."""
        path = plan.path

        def arrived() -> None:
            self.arm.set_joints(path[-1])
            self.at[free] = plan.placement
            self._planned = (plan.placement, then if plan.ahead else None)
            self._ring = None
            self._answered.clear()

        now = self.clock()
        return TimedRequest(self.clock, now + self.arm.motion_s(self.arm.q, *path), on_done=arrived)

    def shift_hold(self, toward: str, t: float) -> TimedRequest:
        now = self.clock()
        free = 1 - self._root
        if self._holding[free]:
            return TimedRequest(self.clock, now, error="the free gripper still holds: release it")
        try:
            ahead = (self._index(toward), float(t))
        except KeyError as e:
            return TimedRequest(self.clock, now, error=str(e.args[0]))
        held = self._at(self._root)
        plan = self.plan_move(held.member, held.t, WIDE_TOLERANCE, ahead, kind="shift")
        if isinstance(plan, PlanFailure):
            return TimedRequest(self.clock, now, error=f"shifting the hold: {plan}")
        return self._moving(free, plan, ahead)

    def reachable_shifts(self) -> list[float]:
        here = self.at[1 - self._root]
        if here is None:
            return []
        return sorted(float(wrap_aoa(a - here.angle_deg)) for a in self._reachable_ring().route)

    def hold_turns(self) -> list[float]:
        here = self.at[1 - self._root]
        if here is None:
            return []
        tm = self.tower.members[here.member]

        capacity = self.planner.capacity
        load = None if capacity is None else self._hang_load(tm)

        def worse(shift: float) -> tuple[float, float, float, float]:
            angle = float(wrap_aoa(here.angle_deg + shift))
            secure, grasps = self._tally.get(Placement(here.member, here.t, angle), (0, 0))
            rate = self.planner.rates.rate(tm.member, tm.section_aoa(angle))
            held = (PRIOR_GRASPS * rate + secure) / (PRIOR_GRASPS + grasps)
            # A robot that load-tests tries first the approaches whose grasps carry the
            # load of its pose here (the profile's capacity), the least overloaded next.
            use = 0.0
            if capacity is not None and load is not None:
                use = capacity.use(tm.member, tm.section_aoa(angle), load)
            return max(use, 1.0), -held, abs(shift), shift

        return sorted(self.reachable_shifts(), key=worse)

    def planned_turn(self) -> float | None:
        here = self.at[1 - self._root]
        if here is None or self._planned is None:
            return None
        place, then = self._planned
        if then is None or here == place or (here.member, here.t) != (place.member, place.t):
            return None
        t0, e0 = time.perf_counter(), self.arm.effort
        ok = self.planner.leaves_next(self.arm.q.copy(), here, self._at(self._root), then)
        wall, effort = time.perf_counter() - t0, self.arm.effort - e0
        back = float(wrap_aoa(place.angle_deg - here.angle_deg))
        reachable = ok or place.angle_deg in self._reachable_ring().route
        why = "" if ok else f"turn {back:+.0f} deg back" if reachable else "no turn back"
        self.plans.append(PlanRecord(self.names[then[0]], wall, ok, why, "ahead", effort))
        log.info("turned hold, looking ahead to %s: %s", self.names[then[0]], why or "ok")
        return None if ok or not reachable else back

    def plan_route(
        self, goal: str, avoid: Sequence[tuple[str, str]] = ()
    ) -> list[tuple[str, float]] | None:
        here = self._at(self._root)
        start = (self.names[here.member], here.t)
        return hold_route(self.tower, start, goal, avoid, geometry=self.arm.geometry)

    # Planning, through the hold planner.
    def _index(self, name: str) -> int:
        if name not in self.names:
            raise KeyError(f"the tower has no member {name!r}")
        return self.names.index(name)

    def _at(self, end: int) -> Placement:
        here = self.at[end]
        assert here is not None, f"gripper {end} is not at a member"
        return here

    def plan_move(
        self,
        index: int,
        t: float,
        tolerance: float,
        then: tuple[int, float] | None = None,
        kind: str = "move",
        onward: bool = False,
    ) -> MovePlan | PlanFailure:
        """Plan the free gripper's step to member ``index`` near ``t``, leaving ``then``
        (member index, t) reachable (with ``onward``, or fail; the robot does not move); the
        planning's wall time and outcome go to :attr:`plans`. The same step asked again
        before the robot has moved or grasped (after a refusal for ``onward``, or a shift
        that found no way, say) is answered with the same plan, without planning again."""
        name = self.names[index if then is None or kind == "move" else then[0]]
        asked = (self.arm.q.tobytes(), *self.at, self._root, index, t, tolerance, then)
        asked += (self.grasps,)
        if asked in self._answered:
            plan = self._answered[asked]
        else:
            t0, e0 = time.perf_counter(), self.arm.effort
            plan = self.planner.plan_move(
                self.arm.q.copy(),
                self._at(self._root),
                self.at[1 - self._root],
                index,
                t,
                tolerance,
                attempt=self.grasps,
                then=then,
            )
            self._answered[asked] = plan
            wall, effort = time.perf_counter() - t0, self.arm.effort - e0
            reason = "" if isinstance(plan, MovePlan) else str(plan)
            self.plans.append(PlanRecord(name, wall, not reason, reason, kind, effort))
            log.info("%s to %s planned in %.2f s: %s", kind, name, wall, reason or "ok")
        if onward and then is not None and isinstance(plan, MovePlan) and not plan.ahead:
            step = f"move to {self.names[index]} at t = {t:.2f}"
            onto = f"{self.names[then[0]]} next"
            return PlanFailure(FailureKind.NO_ONWARD, self.names[index], step, onto)
        return plan

    def _reachable_ring(self) -> Ring:
        """The planner's ring about the free gripper's member: swept on arrival, and carried
        through the turns made there (see :meth:`HoldPlanner.ring_after`)."""
        if self._ring is None:
            here = self._at(1 - self._root)
            t0, e0 = time.perf_counter(), self.arm.effort
            self._ring = self.planner.ring(self.arm.q.copy(), self._at(self._root), here)
            wall, effort = time.perf_counter() - t0, self.arm.effort - e0
            ok = bool(self._ring.route)
            self.plans.append(PlanRecord(self.names[here.member], wall, ok, "", "turns", effort))
        return self._ring

    def reroot(self) -> None:
        """The free gripper now holds the robot alone: make it the arm's root. The arm is
        symmetric, so the same pose read from the other end is the joints reversed."""
        new = 1 - self._root
        q = self.arm.q[::-1] * REVERSED_SIGNS
        tip = self.arm.tip_pose()  # where the gripper really is (IK is within 2 mm, 1.5 deg)
        self._root = new
        self.arm.set_root(tip)
        self.arm.set_joints(q)
        self._ring = None
        self._planned = None
        self._log_hold()

    def _log_hold(self) -> None:
        here = self._at(self._root)
        tm = self.tower.members[here.member]
        if self.holds and self.holds[-1].member == tm.name:
            return  # a shift of the hold along the same member: not a new member held
        p = self.planner.pose(here).position
        self.holds.append(
            Hold(
                tm.name,
                tm.member.id,
                here.t,
                tm.section_aoa(here.angle_deg),
                (float(p[0]), float(p[1]), float(p[2])),
                self.clock(),
            )
        )

    def sim_grasp(self, end: int) -> TimedRequest:
        now = self.clock()
        here = self.at[end]
        if self._holding[end]:
            return TimedRequest(self.clock, now, error="already holding: release first")
        if here is None:
            return TimedRequest(self.clock, now, error="the gripper is not at a member")
        tm: TrussMember = self.tower.members[here.member]
        seed = seed_stream(self.seed, "grasp", here.member, self.grasps)
        aoa = tm.section_aoa(here.angle_deg)
        obs = self._inject(self.world.grasp(tm.member, aoa, seed))
        faulty = self.grasps >= self.faults.after_grasps
        silent = self.faults.silent and faulty
        slippery = self.faults.slip and faulty and self._load_test
        index = self.grasps
        self.grasps += 1

        def closed() -> None:
            self._holding[end] = True
            self._by_rule[end] = secure_grasp(obs, self.world.gripper.pad_names)[0]
            secure, grasps = self._tally.get(here, (0, 0))
            self._tally[here] = (secure + int(self._by_rule[end]), grasps + 1)
            if not self._by_rule[end]:
                self.planner.insecure.add(here)  # not chosen again: another hold may be
            self._secure[end] = self._by_rule[end] and not self._load_test
            self._grasped[end] = (tm.member, aoa, seed, slippery, index)

        def opened() -> None:
            self._let_go(end)

        done_at = float("inf") if silent else now + (obs.sim_time_s or 0.0)
        return TimedRequest(self.clock, done_at, closed, opened, observation=obs)

    def _let_go(self, end: int) -> None:
        self._holding[end] = self._secure[end] = self._by_rule[end] = False
        self._grasped[end] = None

    @property
    def load_tests(self) -> bool:
        return self._load_test

    def test_load(self) -> TimedRequest:
        now = self.clock()
        free = 1 - self._root
        grasped = self._grasped[free]
        if not self._load_test:
            return TimedRequest(self.clock, now, error="this robot does not load-test grasps")
        if not self._holding[free] or grasped is None:
            return TimedRequest(self.clock, now, error="the free gripper holds no member")
        if not self._by_rule[free]:
            return TimedRequest(self.clock, now, error="not secure by its readings: no load test")
        member, aoa, seed, slippery, index = grasped
        tm = self.tower.members[self._at(free).member]
        load = self._hang_load(tm)
        self.world.grasp(member, aoa, seed)  # the same grasp again: the world keeps only the last
        result = self.world.load_test(load, SLIP_FRICTION if slippery else 1.0)
        failed = next((f for f in LOAD_STAGES if result.margin < f), None)
        carried = f"{load.axial_n:+.1f} N along {tm.name}, {load.torque_nm:+.2f} N m about it"
        if failed is None:
            why = f"held under load: {result.margin:.2f} of the robot's ({carried})"
        else:
            why = (
                f"slipped under load at {failed:.0%} of the robot's on {tm.name} "
                f"({result.reason}; {carried}): the load is back on the old grasp"
            )
        self.loads.append(
            LoadRecord(
                tm.name, member.id, aoa, load.axial_n, load.torque_nm, result.margin,
                failed is None, why, index,
            )
        )  # fmt: skip
        log.info("load test on %s: %s", tm.name, why)
        stages = LOAD_STAGES.index(failed) + 1 if failed is not None else len(LOAD_STAGES)
        if failed is not None:  # secure by its readings, not under load: not again here
            here = self._at(free)
            secure, grasps = self._tally[here]  # counted secure by the rule when it closed
            self._tally[here] = (secure - 1, grasps)
            self.planner.insecure.add(here)

        def carried_all() -> None:
            self._secure[free] = True

        done_at = now + stages * LOAD_STAGE_S
        if failed is not None:
            return TimedRequest(self.clock, done_at, error=why)
        return TimedRequest(self.clock, done_at, on_done=carried_all)

    def _hang_load(self, tm: TrussMember) -> HangLoad:
        """What a grasp on ``tm`` carries once the robot, as it is posed, hangs on it."""
        return hang_load(self.arm.joint_positions(), self.robot, tm.start, tm.axis)

    def _inject(self, obs: Observation) -> Observation:
        f = self.faults
        if self.grasps < f.after_grasps:
            return obs
        fsr = np.asarray(obs.fsr).copy()
        enc = np.asarray(obs.encoder_mm).copy()
        if f.slip and not self._load_test:
            stroke = self.world.gripper.actuator.stroke
            fsr = (fsr * 0.1).astype(fsr.dtype)
            enc[1:] = stroke
        if f.dead_fsr is not None:
            fsr[f.dead_fsr] = -1
        return dataclasses.replace(obs, fsr=fsr, encoder_mm=enc)

    def sim_release(self, end: int) -> TimedRequest:
        now = self.clock()
        ok, why = self.state.may_open(end)
        if not ok:
            self.denied += 1
            return TimedRequest(self.clock, now, error=why)
        was_root = end == self._root and self._holding[end]

        def opened() -> None:
            self._let_go(end)
            if was_root:
                self.reroot()

        return TimedRequest(self.clock, now + RELEASE_S, on_done=opened)

    def sim_rotate(self, end: int, shift_deg: float) -> TimedRequest:
        now = self.clock()
        if end == self._root or self._holding[end]:
            return TimedRequest(self.clock, now, error="cannot rotate a gripper that holds")
        if shift_deg == 0.0:
            return TimedRequest(self.clock, now)  # grasp again where it is
        here = self._at(end)
        ring = self._reachable_ring()
        plan = self.planner.turn(ring, here, shift_deg)
        if isinstance(plan, PlanFailure):
            return TimedRequest(self.clock, now, error=str(plan))
        path = plan.path
        start = self.arm.q.copy()

        def turned() -> None:
            self.arm.set_joints(path[-1])
            self.at[end] = Placement(here.member, here.t, plan.angle_deg)
            self._ring = self.planner.ring_after(ring, here, plan, start)

        # A cancelled rotation is taken as not made: the arm returns to its start pose.
        return TimedRequest(self.clock, now + self.arm.motion_s(self.arm.q, *path), on_done=turned)


class ClimberEnd:
    """One end's gripper of a :class:`SimClimber` (a :class:`Gripper`)."""

    def __init__(self, climber: SimClimber, end: int) -> None:
        self.climber, self.end = climber, end

    @property
    def holding(self) -> bool:
        return self.climber.state.holding[self.end]

    def grasp(self) -> TimedRequest:
        return self.climber.sim_grasp(self.end)

    def release(self) -> TimedRequest:
        return self.climber.sim_release(self.end)

    def rotate(self, shift_deg: float) -> TimedRequest:
        return self.climber.sim_rotate(self.end, shift_deg)
