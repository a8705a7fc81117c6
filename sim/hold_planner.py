"""Planning the climbing robot's next hold: where along the member, at which approach and
in which arm configuration the free gripper closes, and the motion there.

A climber chooses holds, not just paths. For a step to a member the planner searches
candidate holds (``t`` within the mission's tolerance of the preferred one, every approach
on the 10° grid, every IK branch the arm finds), throws out those whose gripper would touch
a neighbouring member, ranks the rest by motion, nearness to the preferred ``t``, the
secure-grasp rate of the approach for the profile (``SecureRates``) and clearance, and
keeps only those from which the *next* step can start: after the load moves onto the new
hold, the gripper left behind must be able to back off its member (the first step from
the start's parked gripper too). The best survivors get
a straight approach and a joint path from OMPL (``sim.motion``); the first that has both is
the plan. Once a search of the step has failed, the holds left are searched for together,
in one search towards all of them (a failed search mostly means the arm is boxed in, and
one by one each would cost a search's whole budget). A hold on the next member that a
look-ahead found a way to is weighed first when that step is planned from the same start,
before the inverse kinematics of any other: it is the plan when it still leads on.
Failures are typed (:class:`PlanFailure`): the step, the member and why.
"""

from __future__ import annotations

import dataclasses
import enum
import logging
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np

from trusstouch.sim.arm import TIP, Arm, Pose, Vec
from trusstouch.sim.grasp import APPROACH_PRELOAD_MM, approach_offset_mm
from trusstouch.sim.gripper_description import GripperDescription
from trusstouch.sim.holding import RobotMass, hang_load
from trusstouch.sim.load_capacity import LoadCapacity
from trusstouch.sim.motion import JointPlanner
from trusstouch.sim.secure_rates import SecureRates
from trusstouch.sim.truss import Tower
from trusstouch.skills.catalogue import aoa_grid, wrap_aoa
from trusstouch.skills.seeds import derived_seed, seed_stream

log = logging.getLogger(__name__)

RETRACT_M = 0.15
"""How far the open gripper backs off along its approach before it moves elsewhere."""
STRAIGHT_STEPS = 6
"""A full straight approach or retreat: RETRACT_M in 25 mm steps."""
MIN_RETRACT_STEPS = 3
"""At least this many 25 mm steps back (75 mm) before the gripper may move sideways: the
open fingers then clear the member."""
SLIDE_M = 0.06
"""A retreat's fallback: slide the open gripper this far (or twice) along the member
first."""
STEP_DEG = 10.0
T_GRID = 0.05
"""Candidate holds along the member are this far apart (as a fraction of its length)."""
T_MIN = 0.05
DEFAULT_TOLERANCE = 0.25
"""How far from the mission's ``at`` the robot may hold, as a fraction of the member."""
WIDE_TOLERANCE = 0.45
"""How far a step looks along its member when no hold within the mission's tolerance
leaves the next step a start."""
IK_CANDIDATES = 80
"""Holds (t, approach) ranked best before inverse kinematics that get an IK search."""
IK_STARTS = 4
IK_DEEP_STARTS = 10
"""Starts per hold of a second, deeper IK search when the first finds the arm reaches no
hold (holds near the arm's reach or folded round a node, which few random starts miss)."""
IK_WANTED = 40
"""A step stops its IK search once it has this many arm configurations to weigh."""
PLANNED = 12
"""Ranked candidates whose approach and look-ahead are checked."""
SEARCHES_PER_STEP = 3
"""Joint-path searches (of OMPL's check budget each) a step may spend over every way off
the old member and the wider look along its member before it gives up: the best hold's
alone, then, once a search has failed, one towards every other hold at once (which counts
as ``TOGETHER``). Measured on the heaviest missions (towers 3, 7, 8, 14, 23, 25, 32, 37,
seeds 2 and 14), one at a time the first search solved 23 of 116 transfers and the second
to fifth 12 of 299: a step that fails its first search is mostly boxed in."""
TOGETHER = 2
"""Searches' budget that one search towards several holds may spend."""
STEP_EFFORT = 20_000
"""The arm's effort (IK rounds and configuration checks, ``Arm.effort``; 0.19 ms each on
average in the benchmark's largest steps, one mission at a time) after which a step that
has failed from one way off its member tries no other and looks no wider along the new one.
Measured on the benchmark's 90 missions, every plan found took at most 23 921, the failed
ones up to 40 831 (a failed step and its shift then took 13 s). Counted, not timed, so that
a seed still reproduces a run."""
BOXED_IN = 6
"""Failed joint-path searches from one backed-off start (over every step planned from it)
after which it is taken as boxed in: steps from it take straight moves only. A hold whose
every way out fails otherwise costs every step, shift and detour planned from it a step's
searches to fail again. At three (set when a step searched for one hold at a time), the
shifts and detours of generated tower 3 that came back to such a start were refused every
search and the mission failed; at six it completes (38 of the benchmark's 40 generated
missions, 37 at three)."""
REVERSED_SIGNS = np.array([1.0, -1.0, 1.0, 1.0, 1.0, -1.0, 1.0])
"""Joints read from the other end: the yaw joints, whose axis the half turn between the
grippers keeps, change sign."""
LOOKAHEADS = 6
"""Holds of a step whose look-ahead is weighed (the best of them with a path wins)."""
LOOKAHEAD_HOLDS = 10
"""Holds on the next member a look-ahead weighs (the first the arm reaches)."""
LOOKAHEAD_SEARCHES = 1
"""Holds on the next member a look-ahead searches a path to: one, so that the step's
look-ahead budget is spread over its holds rather than spent on the first."""
LOOKAHEAD_BUDGET = 1000
"""Validity checks a look-ahead's short search may spend."""
LOOKAHEAD_CHECKS = 6000
"""Validity checks the look-aheads of one step may spend in searches together; with none
left, a look-ahead takes only straight moves (through a tucked pose). Without it, six
look-aheads of three searches each cost up to 8 s a step."""
TUCKS = 8
"""Tucked poses a transfer may pass through (see :meth:`HoldPlanner._tucks`)."""
MOTION_RAD = np.pi / 4
"""Joint travel (largest joint) from the start that costs as much as a whole tolerance's
distance from the preferred ``t``: far configurations are often on another side of the
truss that no path reaches."""
DISTINCT_RAD = np.deg2rad(30.0)
"""Holds weighed for a path differ by at least this in some joint (arm configurations
nearer than that sit on the same side of the truss)."""
PROMISE_RAD = 0.05
"""A look-ahead's hold is weighed first from a start this near (largest joint) the one it
was found from: a turn back to the planned approach lands the arm within IK's tolerance of
the planned configuration, not on it."""
CLEARANCE_M = 0.06
"""Clearance beyond this no longer improves a hold's score."""
LOAD_WEIGHT = 2.0
"""A hold whose grasp the robot's load would take whole costs as much as two tolerances'
distance from the preferred ``t`` (with load tests; holds it would overload go last)."""


class FailureKind(enum.Enum):
    NO_RETREAT = "cannot back the free gripper off its member"
    NO_REACH = "no approach the arm reaches without touching the truss"
    NO_APPROACH = "no straight approach to a clear backed-off pose"
    NO_PATH = "no collision-free path"
    NO_TURN = "the arm cannot make that turn about the member"
    NO_ONWARD = "no hold there leaves the next member within reach"


@dataclass(frozen=True)
class PlanFailure:
    """Why a step has no plan: its kind, the member and step it was for, and detail."""

    kind: FailureKind
    member: str
    step: str
    detail: str = ""

    def __str__(self) -> str:
        more = f" ({self.detail})" if self.detail else ""
        return f"{self.step}: {self.kind.value}{more}"


@dataclass(frozen=True)
class Placement:
    """Where a gripper is: at member ``member`` (index), ``t`` along it, at frame angle
    ``angle_deg`` about it."""

    member: int
    t: float
    angle_deg: float


@dataclass(frozen=True)
class MovePlan:
    """A planned step: the hold and the joint waypoints (from the current pose) there."""

    placement: Placement
    path: list[Vec]
    score: float
    considered: int
    """Candidate holds weighed (after the gripper clearance test)."""
    ahead: bool = True
    """Whether the next step can start from the hold (see the look-ahead)."""


@dataclass(frozen=True)
class TurnPlan:
    angle_deg: float
    path: list[Vec]


@dataclass
class Ring:
    """The free gripper's reachable approaches about its member: for each frame angle, the
    backed-off joint waypoints round to it and the straight approach's waypoints there."""

    route: dict[float, list[Vec]] = field(default_factory=dict)
    grasp: dict[float, list[Vec]] = field(default_factory=dict)


@dataclass(frozen=True)
class _Candidate:
    t: float
    angle: float
    q: Vec
    score: float
    load_use: float = 0.0
    """The fraction of the grasp's load capacity the robot hanging there takes."""


def _move_plan(
    c: _Candidate,
    p: Placement,
    approach: list[Vec],
    transfer: list[Vec],
    considered: int,
    grade: int,
) -> MovePlan:
    """The step to hold ``p`` (candidate ``c``): the transfer to the backed-off pose, the
    straight approach, the grasp; it leads on when its look-ahead ``grade`` is 2."""
    path = [*transfer, *approach[::-1][1:], c.q]
    return MovePlan(p, path, c.score, considered, ahead=grade == 2)


class HoldPlanner:
    """Plans the free gripper's holds and motions for a robot rooted on ``tower``."""

    def __init__(
        self,
        tower: Tower,
        arm: Arm,
        gripper: GripperDescription,
        rates: SecureRates,
        seed: int = 0,
        planner: str | None = None,
        capacity: LoadCapacity | None = None,
        robot: RobotMass | None = None,
        step_effort: int = STEP_EFFORT,
    ) -> None:
        self.tower, self.arm, self.gripper, self.rates = tower, arm, gripper, rates
        self.step_effort = step_effort
        """The arm's effort a step may spend (see ``STEP_EFFORT``)."""
        self.capacity, self.robot = capacity, robot or RobotMass()
        """With a capacity (a robot that load-tests), holds are weighed by their load."""
        self.seed = seed
        self.insecure: set[Placement] = set()
        """Holds whose grasp was not secure on this climb: no step chooses them again."""
        self.motion = JointPlanner(arm) if planner is None else JointPlanner(arm, planner)
        self._searches_left = SEARCHES_PER_STEP
        self._searched_in_vain = False
        """Whether a search of this step failed (the holds after it are searched together)."""
        self._lookahead_checks = LOOKAHEAD_CHECKS
        self._effort_end = 0
        """The arm's effort at which this step's budget is spent."""
        self._cut = False
        """Whether the budget ended this step's search (no other way off, no wider look)."""
        self._frames: dict[tuple[int, float], tuple[Vec, Vec]] = {}
        """(member, frame angle) -> the palm's rotation and its offset from the member's
        axis (m)."""
        self._fits: dict[Placement, bool] = {}
        self._tucked_at: dict[tuple[Placement, bytes], list[Vec]] = {}
        self._ahead: dict[tuple[Placement, Placement, bytes], bool] = {}
        self._failed_from: dict[tuple[Placement, bytes], int] = {}
        """(hold, backed-off start) -> joint-path searches from there that failed."""
        self._promised: dict[tuple[Placement, int, bytes], _Candidate] = {}
        """(hold, next member, backed-off start) -> the hold on the next member that a
        look-ahead found a way to from there: that step weighs it first."""

    # Frames and collision sets.
    def pose(self, p: Placement) -> Pose:
        """The palm frame of a gripper closing on ``p``: the palm face where the guarded
        approach first touches."""
        tm = self.tower.members[p.member]
        key = (p.member, p.angle_deg)
        if key not in self._frames:
            rot = tm.approach(p.angle_deg)
            section = tm.member.section.rotated(-tm.section_aoa(p.angle_deg))
            offset = approach_offset_mm(section, 0.0, self.gripper.palm.width / 2)
            standoff = (offset + self.gripper.pads.proud - APPROACH_PRELOAD_MM) * 1e-3
            self._frames[key] = (rot, rot[:, 1] * standoff)
        rot, off = self._frames[key]
        return Pose(tm.point(p.t) + off, rot)

    @staticmethod
    def allowed(root: Placement, tip_member: int | None) -> set[tuple[int, int]]:
        """The held member may touch the holding gripper; ``tip_member`` the free one."""
        allowed = {(-1, root.member)}
        if tip_member is not None:
            allowed.add((TIP, tip_member))
        return allowed

    def clear(self, q: Vec, root: Placement) -> bool:
        """Whether the free gripper at ``q`` is clear of every member."""
        return self.arm.collision(q, self.allowed(root, None)) is None

    def name(self, index: int) -> str:
        return self.tower.members[index].name

    # Tucked poses.
    def park(self, root: Placement) -> Vec:
        """A pose folding the free gripper clear of the truss (the robot's start)."""
        tucks = self._tucked(root, np.random.default_rng(seed_stream(self.seed, "park")), 1)
        if not tucks:
            raise RuntimeError("no collision-free pose to park the free gripper at the start")
        return tucks[0]

    def _tucks(self, root: Placement) -> list[Vec]:
        """Poses tucking the free gripper in clear of the truss near the holding one: a
        transfer tries two straight moves through one of them before it searches (from
        deep among the members, the way out is often the way in, then round)."""
        key = (root, self.arm.root.position.tobytes())
        if key not in self._tucked_at:
            stream = seed_stream(self.seed, "tucks", root.member, round(root.angle_deg) % 360)
            rng = np.random.default_rng(stream)
            self._tucked_at = {key: self._tucked(root, rng, TUCKS)}
        return self._tucked_at[key]

    def _tucked(self, root: Placement, rng: np.random.Generator, n: int) -> list[Vec]:
        found: list[Vec] = []
        for scale in np.linspace(0.2, 1.0, 40):
            q = np.asarray(rng.uniform(-self.arm.limits, self.arm.limits) * scale, np.float64)
            if self.arm.collision(q, self.allowed(root, None)) is None:
                found.append(q)
                if len(found) >= n:
                    break
        return found

    # A step to another member.
    def plan_move(
        self,
        q0: Vec,
        root: Placement,
        free: Placement | None,
        index: int,
        t: float,
        tolerance: float = DEFAULT_TOLERANCE,
        attempt: int = 0,
        then: tuple[int, float] | None = None,
    ) -> MovePlan | PlanFailure:
        """The best hold on member ``index`` near ``t`` and the path there from ``q0``;
        ``then`` (member, t) is the step after, which the hold should leave reachable."""
        step = f"move to {self.name(index)} at t = {t:.2f}"
        # Shared by every way off, the wider look below and (checks) the look-aheads.
        self._searches_left = SEARCHES_PER_STEP
        self._searched_in_vain = False
        self._lookahead_checks = LOOKAHEAD_CHECKS
        self._effort_end = self.arm.effort + self.step_effort
        self._cut = False
        with self.arm.kept():
            plan = self._plan_move(q0, root, free, index, t, tolerance, attempt, step, then)
            if (isinstance(plan, MovePlan) and plan.ahead) or tolerance >= WIDE_TOLERANCE:
                return self._noted(plan)
            if self._searches_left <= 0:
                return plan  # a wider look could weigh holds but take no path to one
            if self._spent():
                self._cut = True
                return self._noted(plan)
            # No hold near t leaves the next step a start: look further along the member.
            wide = self._plan_move(q0, root, free, index, t, WIDE_TOLERANCE, attempt, step, then)
            if isinstance(wide, MovePlan) and (wide.ahead or not isinstance(plan, MovePlan)):
                return wide
            return self._noted(plan)

    def _spent(self) -> bool:
        """Whether this step has spent its effort budget."""
        return self.arm.effort >= self._effort_end

    def _noted(self, plan: MovePlan | PlanFailure) -> MovePlan | PlanFailure:
        """A failure says so when the step's budget cut its search short."""
        if isinstance(plan, MovePlan) or not self._cut:
            return plan
        detail = "; ".join(d for d in (plan.detail, "planning budget spent") if d)
        return dataclasses.replace(plan, detail=detail)

    def _plan_move(
        self,
        q0: Vec,
        root: Placement,
        free: Placement | None,
        index: int,
        t: float,
        tolerance: float,
        attempt: int,
        step: str,
        then: tuple[int, float] | None,
    ) -> MovePlan | PlanFailure:
        name = self.name(index)
        if free is None:
            ways: Iterator[list[Vec]] = iter([[]])
        else:
            ways = self.retreats(q0, root, free)
        first_failure: PlanFailure | None = None
        for back in ways:
            start = back[-1] if back else q0
            result = self._plan_from(start, root, free, index, t, tolerance, attempt, step, then)
            if isinstance(result, MovePlan):
                return dataclasses.replace(result, path=[*back, *result.path])
            first_failure = first_failure or result
            if result.kind is FailureKind.NO_REACH or self._searches_left <= 0:
                break  # another way off the old member does not bring the new one nearer
            if self._spent():
                self._cut = True
                break  # no other way off is tried
        if first_failure is None:
            return PlanFailure(FailureKind.NO_RETREAT, name, step)
        return first_failure

    def _holds(self, index: int, t: float, tolerance: float) -> list[float]:
        lo, hi = max(T_MIN, t - tolerance), min(1.0 - T_MIN, t + tolerance)
        ts = {round(float(x), 4) for x in np.arange(lo, hi + 1e-9, T_GRID)} | {
            round(float(np.clip(t, lo, hi)), 4)
        }
        return sorted(ts, key=lambda x: (abs(x - t), x))

    def _ranked(
        self, root: Placement, index: int, t: float, tolerance: float
    ) -> list[tuple[float, float, float]]:
        """The (score, t, approach) pairs on member ``index`` within ``tolerance`` of ``t``
        that pass the cheap tests (within the arm's span, the open gripper fits), best
        first: by nearness to ``t``, the approach's secure-grasp rate, facing the robot."""
        root_pose = self.pose(root)
        member = self.tower.members[index]
        ranked: list[tuple[float, float, float]] = []
        for tt in self._holds(index, t, tolerance):
            for angle in aoa_grid(STEP_DEG):
                hold = Placement(index, tt, float(angle))
                if hold in self.insecure:
                    continue
                target = self.pose(hold)
                if not self._within_reach(root_pose, target) or not self._gripper_fits(hold):
                    continue
                # The arm comes from the holding gripper: approaches facing it come first.
                to_root = root_pose.position - target.position
                facing = float(target.rotation[:, 1] @ to_root / (np.linalg.norm(to_root) + 1e-9))
                secure = self.rates.rate(member.member, member.section_aoa(float(angle)))
                score = abs(tt - t) / max(tolerance, 1e-6) + 2.0 * (1.0 - secure) - 0.5 * facing
                ranked.append((score, tt, float(angle)))
        ranked.sort()
        return ranked

    def _candidates(
        self,
        start: Vec,
        root: Placement,
        index: int,
        ranked: list[tuple[float, float, float]],
        attempt: int,
        starts: int = IK_STARTS,
        wanted: int | None = None,
    ) -> list[_Candidate]:
        """Holds on member ``index`` the arm reaches from ``start``: every IK branch of the
        ``IK_CANDIDATES`` best ``ranked`` pairs (or until ``wanted`` are found), best first."""
        near = self.allowed(root, index)
        candidates: list[_Candidate] = []
        for pre, tt, angle in ranked[:IK_CANDIDATES]:
            if wanted is not None and len(candidates) >= wanted:
                break
            target = self.pose(Placement(index, tt, angle))
            seed = derived_seed(self.seed, "hold ik", index, round(angle) % 360, attempt)
            for q in self.arm.solutions(target, start, near, starts=starts, seed=seed):
                motion = float(np.abs(q - start).max())
                clearance = self._clearance(q, near)
                score = pre + motion / MOTION_RAD + 2.0 * (CLEARANCE_M - clearance) / CLEARANCE_M
                use = self._load_use(q, index, angle)
                score += LOAD_WEIGHT * min(use, 2.0)
                candidates.append(_Candidate(tt, angle, q, score, use))
        candidates.sort(key=lambda c: (c.score, c.t, c.angle))
        return candidates

    def _load_use(self, q: Vec, index: int, angle: float) -> float:
        """The fraction of its grasp's capacity the hold at ``q`` on member ``index`` takes
        once the robot hangs on it (0 without a capacity to weigh it by)."""
        if self.capacity is None:
            return 0.0
        tm = self.tower.members[index]
        with self.arm.kept():
            self.arm.set_joints(q)
            load = hang_load(self.arm.joint_positions(), self.robot, tm.start, tm.axis)
        return self.capacity.use(tm.member, tm.section_aoa(angle), load)

    def _plan_from(
        self,
        start: Vec,
        root: Placement,
        free: Placement | None,
        index: int,
        t: float,
        tolerance: float,
        attempt: int,
        step: str,
        then: tuple[int, float] | None,
    ) -> MovePlan | PlanFailure:
        name = self.name(index)
        ranked = self._ranked(root, index, t, tolerance)
        if not ranked:
            return PlanFailure(FailureKind.NO_REACH, name, step, "every approach touches the truss")
        # The hold a look-ahead vouched for from this very start is weighed before any other
        # is searched for (the inverse kinematics below, seeded by the attempt, need not
        # even find it again); it is the plan when it still leads on.
        promised = self._promise(root, index, start)
        if promised is not None and abs(promised.t - t) > tolerance + 1e-9:
            promised = None
        vouched: MovePlan | PlanFailure | None = None
        if promised is not None and promised.load_use <= 1.0:
            vouched = self._weigh(
                start, root, index, [promised], len(ranked), attempt, step, then, promised
            )
            if isinstance(vouched, MovePlan) and vouched.ahead:
                return vouched
        candidates = self._candidates(start, root, index, ranked, attempt, wanted=IK_WANTED)
        if not candidates:
            candidates = self._candidates(
                start, root, index, ranked, attempt, IK_DEEP_STARTS, IK_WANTED
            )
        if vouched is not None:
            promised = None  # weighed already
        elif promised is not None:
            candidates = [promised, *candidates]
        if not candidates:
            return vouched or PlanFailure(FailureKind.NO_REACH, name, step)
        floor = 1 if isinstance(vouched, MovePlan) else 0
        plan = self._weigh(
            start, root, index, candidates, len(ranked), attempt, step, then, promised, floor
        )
        if isinstance(vouched, MovePlan) and not (isinstance(plan, MovePlan) and plan.ahead):
            return vouched
        return plan

    def _weigh(
        self,
        start: Vec,
        root: Placement,
        index: int,
        candidates: list[_Candidate],
        considered: int,
        attempt: int,
        step: str,
        then: tuple[int, float] | None,
        promised: _Candidate | None = None,
        floor: int = 0,
    ) -> MovePlan | PlanFailure:
        """The first of ``candidates`` (best first; ``promised`` before any) with a straight
        approach, a look-ahead grade above ``floor`` (see below) and a joint path from
        ``start``."""
        name = self.name(index)
        arm = self.arm
        near = self.allowed(root, index)
        viable: list[tuple[_Candidate, Placement, list[Vec]]] = []
        for c in candidates:
            if len(viable) >= PLANNED:
                break
            if any(np.abs(c.q - v[0].q).max() < DISTINCT_RAD for v in viable):
                continue  # one of a kind: if a path fails to one, it fails to its twins
            p = Placement(index, c.t, c.angle)
            approach = self._approach(c.q, self.pose(p), near, root)
            if approach is not None:
                viable.append((c, p, approach))
        if not viable:
            return PlanFailure(
                FailureKind.NO_APPROACH, name, step, f"{len(candidates)} holds tried"
            )
        free_set = self.allowed(root, None)
        # Those the robot's load would not overload, then those with a path known (a
        # look-ahead's) or a straight joint move first, then by score; a hold from which
        # the next step cannot start is kept only in case no other has a path.
        ordered = sorted(
            viable,
            key=lambda v: (
                v[0].load_use > 1.0,
                v[0] is not promised,
                not (
                    self.motion.known(start, v[2][-1], free_set)
                    or arm.path_collision(start, v[2][-1], free_set) is None
                ),
            ),
        )
        # Paths are searched for holds of the best look-ahead grade found so far: the next
        # step can start and reach ``then`` (2), or can only start (1: it may have to shift
        # along the member); a hold the gripper left behind cannot back off from (0) is
        # never taken.
        fallback: tuple[int, MovePlan] | None = None
        looked = int(floor > 0)
        here = (root, start.tobytes())
        boxed = self._failed_from.get(here, 0) >= BOXED_IN
        together: list[tuple[_Candidate, Placement, list[Vec], int]] = []
        for c, p, approach in ordered:
            if self._searches_left <= 0:
                break
            seed = derived_seed(self.seed, "transfer", index, round(c.angle) % 360, attempt)
            transfer = None
            if boxed:  # straight moves only, tried before the look-ahead
                transfer = self.motion.plan(
                    start, approach[-1], free_set, seed, 0, self._tucks(root)
                )
                if transfer.path is None:
                    continue
            grade = self._lookahead(c.q, p, root, then, looked < LOOKAHEADS)
            looked += int(grade > 0 and then is not None)
            if grade <= floor or (fallback is not None and grade <= fallback[0]):
                continue  # a hold the other gripper cannot leave is a dead end: never
            if transfer is None and self._searched_in_vain:
                together.append((c, p, approach, grade))
                continue
            if transfer is None:
                self._searches_left -= 1
                transfer = self.motion.plan(
                    start, approach[-1], free_set, seed, vias=self._tucks(root)
                )
            if transfer.path is None:
                self._failed_from[here] = self._failed_from.get(here, 0) + 1
                self._searched_in_vain = True
                continue
            plan = _move_plan(c, p, approach, transfer.path, considered, grade)
            if grade == 2:
                return plan
            fallback = (grade, plan)
        # The holds left, the best grade first, in one search that explores for them all.
        together.sort(key=lambda v: -v[3])
        while together and self._searches_left > 0:
            units = min(TOGETHER, self._searches_left)
            self._searches_left -= units
            k, transfer = self.motion.plan_any(
                start,
                [v[2][-1] for v in together],
                free_set,
                derived_seed(self.seed, "transfer together", index, len(together), attempt),
                units * self.motion.budget,
                self._tucks(root),
            )
            if transfer.path is None:
                self._failed_from[here] = self._failed_from.get(here, 0) + units
                break
            c, p, approach, grade = together[k]
            plan = _move_plan(c, p, approach, transfer.path, considered, grade)
            if grade == 2:
                return plan
            fallback = (grade, plan)
            together = [v for v in together if v[3] > grade]
        if fallback is not None:
            log.info("%s: no hold with a path reaches the next member from its start", step)
            return fallback[1]
        return PlanFailure(FailureKind.NO_PATH, name, step, f"{len(viable)} holds weighed")

    def _promise(self, root: Placement, index: int, start: Vec) -> _Candidate | None:
        """The hold on member ``index`` a look-ahead found a way to from ``start`` (or from
        within ``PROMISE_RAD`` of it) while the robot holds ``root``."""
        exact = self._promised.get((root, index, start.tobytes()))
        if exact is not None:
            return exact
        for (r, i, s), c in self._promised.items():
            if r == root and i == index and np.abs(np.frombuffer(s) - start).max() <= PROMISE_RAD:
                return c
        return None

    def _within_reach(self, root: Pose, target: Pose) -> bool:
        """Whether the wrist pitch joint at ``target`` is within the two long links' span
        of the shoulder pitch joint at ``root`` (the elbow's limit sets the least span)."""
        g = self.arm.geometry
        to_pitch = g.wrist_m + 2 * g.short_m
        shoulder = root.position + to_pitch * root.rotation[:, 1]
        wrist = target.position + to_pitch * target.rotation[:, 1]
        span = float(np.linalg.norm(wrist - shoulder))
        folded = 2 * g.long_m * np.sin(np.deg2rad(180.0 - g.limits_deg[3]) / 2)
        return bool(folded <= span <= 2 * g.long_m)

    def _gripper_fits(self, hold: Placement) -> bool:
        """The open gripper alone, at the grasp and the backed-off pose, touches only its
        member (a cheap test before any inverse kinematics, and the same on every step)."""
        if hold not in self._fits:
            target = self.pose(hold)
            self._fits[hold] = self.arm.gripper_clear(
                target, {hold.member}
            ) and self.arm.gripper_clear(target.backed_off(RETRACT_M), set())
        return self._fits[hold]

    def _clearance(self, q: Vec, allowed: set[tuple[int, int]]) -> float:
        return self.arm.clearance(q, allowed, CLEARANCE_M)

    def _approach(
        self, q: Vec, target: Pose, near: set[tuple[int, int]], root: Placement
    ) -> list[Vec] | None:
        """Waypoints from the grasp at ``q`` outward along a way off the member, ending
        clear of every member (the approach is this, reversed)."""
        for way in self._ways(target):
            out = self._line_through(q, target, way, near)
            if out is not None and self.clear(out[-1], root):
                return [q, *out]
        return None

    def _line_through(
        self, q: Vec, start: Pose, way: Sequence[Pose], allowed: set[tuple[int, int]]
    ) -> list[Vec] | None:
        """Straight Cartesian segments from ``start`` through the poses of ``way``; None
        when the arm cannot make them at least MIN_RETRACT_STEPS long."""
        out: list[Vec] = []
        here, qq = start, q
        for k, goal in enumerate(way):
            seg = self.arm.line(qq, here, goal, allowed)
            last = k == len(way) - 1
            steps = max(1, int(np.ceil(np.linalg.norm(goal.position - here.position) / 0.025)))
            if (not last and len(seg) < steps) or (last and len(seg) < MIN_RETRACT_STEPS):
                return None
            out += seg
            here, qq = goal, seg[-1]
        return out

    @staticmethod
    def _ways(here: Pose) -> list[list[Pose]]:
        """Ways off a member: straight back, back and along it, back and across, or a short
        slide along the member first (the open fingers slide along or round it)."""
        x, y, z = (here.rotation[:, k] for k in range(3))
        ways: list[list[Pose]] = []
        for w in (y, y + 0.7 * z, y - 0.7 * z, y + 0.7 * x, y - 0.7 * x):
            ways.append([Pose(here.position + RETRACT_M * w / np.linalg.norm(w), here.rotation)])
        for slide in (SLIDE_M, 2 * SLIDE_M):
            for s in (1.0, -1.0):
                slid = Pose(here.position + s * slide * z, here.rotation)
                ways.append([slid, slid.backed_off(RETRACT_M)])
        return ways

    def retreats(self, q0: Vec, root: Placement, free: Placement) -> Iterator[list[Vec]]:
        """Joint waypoints off the member the free gripper is at, each ending clear of it:
        straight ways first, then planned paths to backed-off poses (on which the open
        fingers may brush the member they leave)."""
        here = self.arm.tip_pose(q0)
        near = self.allowed(root, free.member)
        for way in self._ways(here):
            back = self._line_through(q0, here, way, near)
            if back is not None and self.clear(back[-1], root):
                yield back
        for k, way in enumerate(self._ways(here)[:3]):
            ik_seed = derived_seed(self.seed, "back-off ik", free.member, k)
            goals = self.arm.solutions(
                way[-1], q0, self.allowed(root, None), starts=8, seed=ik_seed
            )
            for goal in goals[:2]:
                seed = derived_seed(self.seed, "back-off path", free.member, k)
                result = self.motion.plan(q0, goal, near, seed)
                if result.path is not None:
                    yield result.path

    def leaves_next(self, q: Vec, p: Placement, root: Placement, then: tuple[int, float]) -> bool:
        """Whether, once the load is on the hold ``p`` at ``q`` (the robot holding ``root``
        until then), the gripper left behind can back off and reach a hold on ``then``
        (member, t): the look-ahead a step's planning gave its hold, asked again of the
        hold the free gripper is at now (the recognition's regrasps may have turned it)."""
        self._lookahead_checks = LOOKAHEAD_CHECKS
        with self.arm.kept():
            return self._lookahead(q, p, root, then, True) == 2

    def _next_step_ok(self, q: Vec, p: Placement, root: Placement) -> bool:
        """Whether, once the load is on the hold ``p`` at ``q``, the gripper left on the
        old root member can back off it along a straight way (the next step's start)."""
        return self._lookahead(q, p, root, None, False) == 2

    def _lookahead(
        self,
        q: Vec,
        p: Placement,
        root: Placement,
        then: tuple[int, float] | None,
        reach: bool,
    ) -> int:
        """How well the next step can start from the hold ``p`` at ``q``, once the load is
        on it: 0 when the gripper left on the old root member cannot back off it along a
        straight way; 2 when it can and, with ``then`` (member, t) and ``reach``, a hold
        there is reached from the backed-off pose; 1 when it can but that is not so (or
        not looked at)."""
        arm = self.arm
        old_root = arm.root
        new_root = arm.tip_pose(q)
        q_rev = q[::-1] * REVERSED_SIGNS
        arm.set_root(new_root)
        try:
            here = arm.tip_pose(q_rev)
            near = self.allowed(p, root.member)
            for way in self._ways(here):
                back = self._line_through(q_rev, here, way, near)
                if back is not None and self.clear(back[-1], p):
                    if then is None:
                        return 2
                    return 2 if reach and self._reaches(back[-1], p, *then) else 1
            return 0
        finally:
            arm.set_root(old_root)

    def _ahead_cached(self, q: Vec, p: Placement, root: Placement) -> bool:
        """:meth:`_next_step_ok` without a next member, remembered per hold and arm
        configuration while the robot holds ``root`` (the ring is swept again after every
        turn)."""
        key = (p, root, np.round(q, 9).tobytes())
        if key not in self._ahead:
            self._ahead[key] = self._next_step_ok(q, p, root)
        return self._ahead[key]

    def _reaches(self, start: Vec, root: Placement, index: int, t: float) -> bool:
        """A quick look at the next step: a hold on member ``index`` near ``t`` with a
        straight approach, and a joint path there (a straight move or a short search)."""
        ranked = self._ranked(root, index, t, DEFAULT_TOLERANCE)
        candidates = self._candidates(
            start, root, index, ranked, 0, starts=3, wanted=LOOKAHEAD_HOLDS
        )
        near, free_set = self.allowed(root, index), self.allowed(root, None)
        tried = 0
        seen: list[Vec] = []
        for c in candidates:
            if any(np.abs(c.q - q).max() < DISTINCT_RAD for q in seen):
                continue
            seen.append(c.q)
            approach = self._approach(c.q, self.pose(Placement(index, c.t, c.angle)), near, root)
            if approach is None:
                continue
            budget = min(LOOKAHEAD_BUDGET, self._lookahead_checks)
            look = self.motion.plan(start, approach[-1], free_set, index, budget, self._tucks(root))
            self._lookahead_checks -= look.checks
            if look.path is not None:
                self._promised[(root, index, start.tobytes())] = c
                return True
            tried += 1
            if tried >= LOOKAHEAD_SEARCHES:
                break
        return False

    # Turns about the member the free gripper is at.
    def ring(self, q_here: Vec, root: Placement, here: Placement) -> Ring:
        """Sweep the backed-off pose round the member both ways from the current approach,
        as far as the arm goes without touching the truss; the turns kept are those with a
        straight approach whose hold leaves the other gripper room to back off (the
        recognition's regrasps may end the step at any of them; the next member is not
        weighed here, which would cost seconds a turn: a hold from which it is out of reach
        is left by shifting along the member)."""
        arm = self.arm
        ring = Ring()
        near = self.allowed(root, here.member)
        free_set = self.allowed(root, None)
        with arm.kept():
            out = next(self.retreats(q_here, root, here), None)
            if out is None:
                return ring
            for direction in (1.0, -1.0):
                route = list(out)
                for k in range(1, round(360 / STEP_DEG)):
                    angle = float(wrap_aoa(here.angle_deg + direction * STEP_DEG * k))
                    placed = Placement(here.member, here.t, angle)
                    target = self.pose(placed)
                    back = target.backed_off(RETRACT_M)
                    prev = route[-1]
                    pre = arm.solve(back, prev, free_set, 2)
                    if pre is None or arm.path_collision(prev, pre, free_set):
                        break
                    route = [*route, pre]
                    if angle in ring.route and len(route) >= len(ring.route[angle]):
                        continue
                    closing = arm.line(pre, back, target, near)
                    if len(closing) < STRAIGHT_STEPS:
                        continue  # passed on the way round: no straight approach here
                    if not self._ahead_cached(closing[-1], placed, root):
                        continue  # a hold here would leave the other gripper stuck
                    ring.route[angle], ring.grasp[angle] = route, closing
        return ring

    @staticmethod
    def ring_after(ring: Ring, here: Placement, turn: TurnPlan, start: Vec) -> Ring:
        """The ring about the same hold once the free gripper has made ``turn`` from
        ``start`` (its configuration at ``here``), without a new sweep: the approach it
        turned from by the turn undone, every other one of ``ring`` back along the turn to
        where their ways part (each motion was checked as the ring was swept). A new sweep
        from the new approach could start on another IK branch and miss the way back."""
        path = turn.path
        back = [*path[-2::-1], start]
        after = Ring({here.angle_deg: back}, {here.angle_deg: []})
        taken = ring.route[turn.angle_deg]
        for angle, route in ring.route.items():
            if angle == turn.angle_deg:
                continue
            shared = 0
            for a, b in zip(taken, route, strict=False):
                if a is not b:
                    break
                shared += 1
            if shared and ring.grasp[angle]:
                after.route[angle] = [*path[len(path) - 2 : shared - 1 : -1], *route[shared - 1 :]]
            else:
                after.route[angle] = [*back, *route]
            after.grasp[angle] = ring.grasp[angle]
        return after

    def turn(self, ring: Ring, here: Placement, shift_deg: float) -> TurnPlan | PlanFailure:
        target = float(wrap_aoa(here.angle_deg + shift_deg))
        if target not in ring.route:
            return PlanFailure(
                FailureKind.NO_TURN, self.name(here.member), f"turn {shift_deg:+.0f} deg"
            )
        return TurnPlan(target, [*ring.route[target], *ring.grasp[target]])
