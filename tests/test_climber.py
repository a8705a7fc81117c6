"""The simulated climbing robot: kinematics, planning, reachability, the climbing rule and
injected faults, on the two-panel test tower."""

from __future__ import annotations

from collections.abc import Iterator
from itertools import islice, pairwise
from pathlib import Path

import numpy as np
import pybullet as pb
import pytest

from trusstouch.sim.arm import _PAIR_A, _PAIR_B, CLEARANCE_M, LINKS, Arm, Pose, _segment_gap
from trusstouch.sim.bodies import convex_pieces, is_convex
from trusstouch.sim.climber import ClimberFaults, SimClimber
from trusstouch.sim.grasp import GraspWorld
from trusstouch.sim.hold_planner import (
    REVERSED_SIGNS,
    FailureKind,
    MovePlan,
    Placement,
    PlanFailure,
)
from trusstouch.sim.holding import RobotMass, hang_load
from trusstouch.sim.motion import JointPlanner
from trusstouch.sim.sim_gripper import SimClock
from trusstouch.sim.tower_gen import generate_tower
from trusstouch.sim.truss import Tower, TrussWorld, load_tower
from trusstouch.skills.catalogue import Catalogue, wrap_aoa
from trusstouch.skills.climbing_safety import secure_grasp
from trusstouch.skills.gripper_interface import RequestState, TimedRequest
from trusstouch.skills.sections import Section

TOWER = Path(__file__).parent / "data" / "small_tower.yaml"
START = ("leg0", 0.15, 180.0)


@pytest.fixture(scope="module")
def tower(catalogue: Catalogue) -> Tower:
    return load_tower(catalogue, TOWER)


@pytest.fixture
def arm(tower: Tower) -> Iterator[Arm]:
    """The robot's arm alone in the test tower's collision world."""
    truss = TrussWorld(tower)
    try:
        yield Arm(truss)
    finally:
        truss.close()


def _climber(
    tower: Tower, world: GraspWorld, faults: ClimberFaults | None = None
) -> tuple[SimClimber, SimClock]:
    clock = SimClock()
    return SimClimber(tower, world, clock, START, seed=3, faults=faults), clock


@pytest.fixture
def climber(tower: Tower, world: GraspWorld) -> Iterator[tuple[SimClimber, SimClock]]:
    c, clock = _climber(tower, world)
    yield c, clock
    c.close()


def _finish(req: TimedRequest, clock: SimClock, limit_s: float = 60.0) -> TimedRequest:
    end = clock.now + limit_s
    while req.poll() is RequestState.PENDING and clock.now < end:
        clock.advance(0.05)
    return req


def test_inverse_kinematics_and_exact_re_rooting(arm: Arm) -> None:
    root = Pose(np.array([0.3, -0.2, 0.5]), np.eye(3))
    arm.set_root(root)
    rng = np.random.default_rng(0)
    for _ in range(3):
        q = rng.uniform(-1.5, 1.5, 7)
        target = arm.tip_pose(q)
        solved = arm.solve(target, np.zeros(7))
        assert solved is not None
        pose = arm.tip_pose(solved)
        assert np.linalg.norm(pose.position - target.position) < 0.002
        assert np.abs(pose.rotation - target.rotation).max() < 0.03
        # Read from the other end, the same arm is its joints reversed.
        arm.set_root(target)
        back = arm.tip_pose(q[::-1] * REVERSED_SIGNS)
        assert np.allclose(back.position, root.position, atol=1e-6)
        assert np.allclose(back.rotation, root.rotation, atol=1e-6)
        arm.set_root(root)
    far = Pose(np.array([3.0, 0.0, 0.5]), np.eye(3))
    assert arm.solve(far, np.zeros(7)) is None  # beyond the arm's reach


def test_the_self_collision_check_agrees_with_every_pair_measured(arm: Arm) -> None:
    arm.set_root(Pose(np.array([0.3, -0.2, 0.5]), np.eye(3)))
    rng = np.random.default_rng(1)
    verdicts = []
    for _ in range(300):
        arm.set_joints(rng.uniform(-arm.limits, arm.limits))
        ends = arm._capsules().tolist()
        every = any(
            _segment_gap(*ends[a], *ends[b]) < r
            for a, b, r in zip(_PAIR_A, _PAIR_B, arm._pair_radii, strict=True)
        )
        verdicts.append(every)
        assert (arm._self_hit() is not None) == every
    assert 0 < sum(verdicts) < len(verdicts)  # both kinds of pose were checked


def test_the_members_convex_pieces_answer_as_their_meshes(catalogue: Catalogue) -> None:
    """Every profile's convex pieces are exactly its section, and a link near a member
    touches it by the fast test exactly when it touches its mesh (on the default tower: an
    angle, tees, a channel, an I-beam, a hollow section)."""
    for member in catalogue.members.values():
        ring = member.section.outer
        pieces = convex_pieces(ring)
        assert all(is_convex(p) for p in pieces)
        area = sum(Section(p).area_mm2 for p in pieces)
        assert area == pytest.approx(Section(ring).area_mm2, rel=1e-9)  # the outline, solid
        assert (len(pieces) == 1) == is_convex(ring)
    truss = TrussWorld(load_tower(catalogue))
    try:
        arm, cl = Arm(truss), truss.client
        rng = np.random.default_rng(2)
        verdicts: dict[str, list[bool]] = {}
        for root in truss.tower.members[::3]:
            arm.set_root(Pose(root.point(0.5), root.approach(0.0)))
            for _ in range(20):
                arm.set_joints(rng.uniform(-arm.limits, arm.limits) * rng.uniform(0.2, 1.0))
                for link, j in arm._near(arm.body, LINKS, CLEARANCE_M):
                    mesh = pb.getClosestPoints(
                        arm.body, truss.bodies[j], CLEARANCE_M, linkIndexA=link, physicsClientId=cl
                    )
                    verdicts.setdefault(truss.tower.members[j].member.id, []).append(bool(mesh))
                    assert truss.touches(arm.body, link, j, CLEARANCE_M) == bool(mesh)
    finally:
        truss.close()
    assert {"IPE80", "UPN80", "T60x60x7", "L65x65x7", "SHS50x50x4"} <= verdicts.keys()
    assert all(0 < sum(v) < len(v) for v in verdicts.values())  # both kinds of pair, each


def test_the_same_question_is_answered_from_memory(arm: Arm) -> None:
    arm.set_root(Pose(np.array([5.0, 5.0, 5.0]), np.eye(3)))  # clear of the truss
    target = arm.tip_pose(np.full(7, 0.4))
    first = arm.solutions(target, np.zeros(7), set(), starts=3, seed=5)
    first[0][:] = 9.0  # the caller's copy: the memory keeps its own
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(arm, "_solutions", lambda *a: pytest.fail("inverse kinematics again"))
        again = arm.solutions(target, np.zeros(7), set(), starts=3, seed=5)
    assert np.abs(again[0]).max() < 9.0
    arm._memory.clear()
    fresh = arm.solutions(target, np.zeros(7), set(), starts=3, seed=5)
    assert [q.tobytes() for q in again] == [q.tobytes() for q in fresh]
    # A search that failed is charged as it was, and not run again.
    planner = JointPlanner(arm)
    q0 = np.zeros(7)
    rng = np.random.default_rng(0)
    poses = (rng.uniform(-arm.limits, arm.limits) for _ in range(1000))
    q1 = next(q for q in poses if arm.collision(q, set()) is not None)  # folded onto itself
    assert arm.collision(q0, set()) is None
    failed = planner.plan(q0, q1, set(), seed=2, budget=200)
    assert failed.path is None
    assert failed.checks > 0
    repeat = planner.plan(q0, q1, set(), seed=2, budget=200)
    assert repeat.path is None
    assert repeat.checks == failed.checks
    assert len(planner.searches) == 1


def test_moves_are_planned_clear_of_the_truss(climber: tuple[SimClimber, SimClock]) -> None:
    c, clock = climber
    index = c.names.index("h1.0")
    root = c.at[c.root]
    assert root is not None
    plan = c.plan_move(index, 0.2, 0.25)
    assert isinstance(plan, MovePlan), plan
    allowed = c.planner.allowed(root, index)
    q = c.arm.q.copy()
    for a, b in zip([q, *plan.path[:-1]], plan.path, strict=True):
        # Nothing but the target may touch the free gripper, nothing at all the arm.
        assert c.arm.path_collision(a, b, allowed) is None
    assert len(plan.path) > 2  # the transfer, the approach in a straight line, the grasp pose
    assert abs(plan.placement.t - 0.2) <= 0.25 + 1e-9
    assert c.plans[-1].ok
    assert c.plans[-1].member == "h1.0"
    req = _finish(c.move_free("h1.0", 0.2), clock)
    assert req.state is RequestState.DONE
    at = c.at[1 - c.root]
    assert at is not None
    assert at.member == index
    assert abs(at.t - 0.2) <= 0.25 + 1e-9
    pose = c.arm.tip_pose()
    assert np.linalg.norm(pose.position - c.planner.pose(at).position) < 0.003
    assert c.arm.collision(c.arm.q, allowed) is None


def test_a_tight_tolerance_near_a_node_fails_with_a_typed_reason(
    climber: tuple[SimClimber, SimClock],
) -> None:
    c, clock = climber
    # The far end of a diagonal, hard against the top node: nowhere to hold within 1 %.
    index = c.names.index("d1.0b")
    plan = c.plan_move(index, 0.97, 0.01)
    assert isinstance(plan, PlanFailure)
    assert plan.member == "d1.0b"
    assert plan.kind in set(FailureKind)
    assert "move to d1.0b at t = 0.97" in str(plan)
    req = _finish(c.move_free("d1.0b", 0.97, tolerance=0.01), clock)
    assert req.state is RequestState.FAILED
    assert str(plan.kind.value) in str(req.error)
    assert not c.plans[-1].ok
    assert c.state.holding == (True, False)  # a failed plan moves nothing


def test_a_steps_planning_is_cut_off_by_its_effort_budget_not_by_the_clock(
    tower: Tower, world: GraspWorld
) -> None:
    # Nothing within 1 % of t = 0.97 on h1.3: the step looks wider along the member, and
    # with no budget left it does not.
    efforts, failures = [], []
    for budget in (None, None, 0):
        c, _ = _climber(tower, world)
        try:
            if budget is not None:
                c.planner.step_effort = budget
            before = c.arm.effort
            plan = c.plan_move(c.names.index("h1.3"), 0.97, 0.01)
            assert isinstance(plan, PlanFailure)
            efforts.append(c.arm.effort - before)
            failures.append(str(plan))
            assert c.plans[-1].effort == efforts[-1]
        finally:
            c.close()
    assert efforts[0] == efforts[1] > 0  # a seed repeats the effort, unlike the wall time
    assert "budget" not in failures[0]
    assert efforts[2] < efforts[0]
    assert failures[2].endswith("planning budget spent)"), failures[2]


def test_a_move_that_must_go_onward_takes_no_hold_that_leaves_the_next_member_out_of_reach(
    climber: tuple[SimClimber, SimClock],
) -> None:
    c, clock = climber
    far = ("h2.2", 0.5)  # the top horizontal across the tower: beyond reach from h1.0
    refused = _finish(c.move_free("h1.0", 0.2, then=far, onward=True), clock)
    assert refused.state is RequestState.FAILED
    assert FailureKind.NO_ONWARD.value in str(refused.error)
    assert "(h2.2 next)" in str(refused.error)
    assert c.at[1 - c.root] is None  # nothing moved
    assert c.plans[-1].ok  # there was a hold, only not one to go on from
    planned = len(c.plans)
    taken = _finish(c.move_free("h1.0", 0.2, then=far), clock)
    assert taken.state is RequestState.DONE, taken.error
    assert len(c.plans) == planned  # the hold found a moment ago, not planned again
    at = c.at[1 - c.root]
    assert at is not None
    assert at.member == c.names.index("h1.0")
    # Nearby, a hold leaves the next member in reach: onward or not, the same move.
    assert _finish(c.gripper(1 - c.root).grasp(), clock).state is RequestState.DONE
    near = _finish(c.move_free("h1.0", 0.2, then=("d0.0a", 0.5), onward=True), clock)
    assert "still holds" in str(near.error)  # the free gripper must be open first


def test_reachable_turns_are_real(climber: tuple[SimClimber, SimClock]) -> None:
    c, clock = climber
    assert c.reachable_shifts() == []  # parked: not at a member
    _finish(c.move_free("h1.0", 0.2), clock)
    shifts = c.reachable_shifts()
    assert shifts
    assert all(s % 10 == 0 and s != 0 for s in shifts)
    # The turns to try for a secure grasp: the same ones, the most often secure first.
    here, tm = c.at[1 - c.root], c.tower.members[c.names.index("h1.0")]
    assert here is not None
    rates = [c.planner.rates.rate(tm.member, tm.section_aoa(here.angle_deg + s)) for s in shifts]
    turns = c.hold_turns()
    assert sorted(turns) == sorted(shifts)
    assert c.planner.rates.rate(tm.member, tm.section_aoa(here.angle_deg + turns[0])) == max(rates)
    free = c.gripper(1 - c.root)
    for pick in (lambda s: min(s, key=abs), max, min):
        shift = pick(shifts)
        before = c.at[1 - c.root]
        assert before is not None
        req = _finish(free.rotate(shift), clock)
        assert req.state is RequestState.DONE, req.error
        after = c.at[1 - c.root]
        assert after is not None
        assert after.angle_deg == pytest.approx((before.angle_deg + shift + 180) % 360 - 180)
        root = c.at[c.root]
        assert root is not None
        near = c.planner.allowed(root, after.member)
        assert c.arm.collision(c.arm.q, near) is None
        shifts = c.reachable_shifts()
        assert float(wrap_aoa(-shift)) in shifts  # the way back is always open
        # The ring carried through the turn: every way from here is clear and ends at its hold.
        ring = c._reachable_ring()
        for angle, route in ring.route.items():
            way = [c.arm.q, *route, *ring.grasp[angle]]
            assert all(c.arm.path_collision(a, b, near) is None for a, b in pairwise(way))
            goal = c.planner.pose(Placement(after.member, after.t, angle)).position
            with c.arm.kept():
                assert np.linalg.norm(c.arm.tip_pose(way[-1]).position - goal) < 0.003
    assert _finish(free.rotate(float(wrap_aoa(-shift))), clock).state is RequestState.DONE
    assert c.at[1 - c.root] == before
    blocked = _finish(free.rotate(45.0), clock)  # off the AoA grid: never reachable
    assert blocked.state is RequestState.FAILED
    assert "cannot make that turn" in str(blocked.error)


def test_the_turns_to_hold_weigh_the_grasps_made_at_each_hold(
    climber: tuple[SimClimber, SimClock],
) -> None:
    c, clock = climber
    _finish(c.move_free("h1.0", 0.2), clock)
    free = c.gripper(1 - c.root)
    here = c.at[1 - c.root]
    assert here is not None
    tm = c.tower.members[here.member]

    def rate(angle: float) -> float:
        return c.planner.rates.rate(tm.member, tm.section_aoa(angle))

    grasp = _finish(free.grasp(), clock)
    assert grasp.observation is not None
    secure = secure_grasp(grasp.observation, c.world.gripper.pad_names)[0]
    assert _finish(free.release(), clock).state is RequestState.DONE
    shift = c.hold_turns()[0]
    assert _finish(free.rotate(shift), clock).state is RequestState.DONE
    turns = c.hold_turns()
    back = turns.index(float(wrap_aoa(-shift)))  # to the approach grasped at
    others = {s: rate(float(wrap_aoa(here.angle_deg + shift + s))) for s in turns}
    # A secure grasp there ranks it above every untried approach as often secure; an
    # insecure one below every untried approach at least as often secure.
    was = rate(here.angle_deg)
    for k, s in enumerate(turns):
        if k == back:
            continue
        if secure and others[s] <= was < 1.0:
            assert back < k, (turns, others)
        if not secure and others[s] >= was:
            assert k < back, (turns, others)


def test_the_holding_gripper_opens_only_when_the_other_is_secure(
    climber: tuple[SimClimber, SimClock],
) -> None:
    c, clock = climber
    root = c.root
    refused = _finish(c.gripper(root).release(), clock)
    assert refused.state is RequestState.FAILED
    assert "denied" in str(refused.error)
    assert c.denied == 1
    assert c.state.holding[root]
    _finish(c.move_free("h1.0", 0.2), clock)
    grasp = _finish(c.gripper(1 - root).grasp(), clock)
    assert grasp.observation is not None
    ok, why = secure_grasp(grasp.observation, c.world.gripper.pad_names)
    assert ok, why
    assert c.state.secure[1 - root]
    opened = _finish(c.gripper(root).release(), clock)
    assert opened.state is RequestState.DONE
    assert c.root == 1 - root  # the arm re-rooted at the new holder
    assert c.state.invariant()
    assert [h.member for h in c.holds] == ["leg0", "h1.0"]
    assert c.holds[1].profile == "T50x50x6"
    # The tip is still where the old root held: re-rooting moved nothing.
    old = c.at[root]
    assert old is not None
    assert np.linalg.norm(c.arm.tip_pose().position - c.planner.pose(old).position) < 0.003


@pytest.mark.parametrize("turn_back", [True, False])
def test_a_hold_turned_off_its_planned_approach_turns_back_for_the_next_step(
    catalogue: Catalogue, world: GraspWorld, tmp_path: Path, turn_back: bool
) -> None:
    # Generated tower 4 (set 3): from leg0 the planner holds d0.3a at an approach from
    # which the step to h1.0 can start; a regrasp turn of -20 deg leaves none.
    tower_file = tmp_path / "tower.yaml"
    tower_file.write_text(generate_tower(4, target_set="3", seed=4, catalogue=catalogue))
    clock = SimClock()
    c = SimClimber(load_tower(catalogue, tower_file), world, clock, ("leg0", 0.05, 40.0), seed=4)
    try:
        assert c.planned_turn() is None  # parked: no move planned
        done = _finish(c.move_free("d0.3a", 0.85, then=("h1.0", 0.25)), clock)
        assert done.state is RequestState.DONE, done.error
        planned = c.at[1 - c.root]
        assert c.planned_turn() is None  # at the planned hold
        free = c.gripper(1 - c.root)
        assert _finish(free.rotate(-20.0), clock).state is RequestState.DONE
        turn = c.planned_turn()
        assert turn == 20.0
        assert c.plans[-1].kind == "ahead"
        assert not c.plans[-1].ok
        if turn_back:
            assert _finish(free.rotate(turn), clock).state is RequestState.DONE
            assert c.at[1 - c.root] == planned
            assert c.planned_turn() is None
        assert _finish(free.grasp(), clock).state is RequestState.DONE
        assert c.state.secure == (True, True)
        assert _finish(c.gripper(c.root).release(), clock).state is RequestState.DONE
        step = _finish(c.move_free("h1.0", 0.25, then=("d0.0a", 0.5)), clock)
        # Turned back, the look-ahead's way holds; left turned, no way is found.
        assert (step.state is RequestState.DONE) is turn_back, step.error
    finally:
        c.close()


def test_bad_moves_say_why(climber: tuple[SimClimber, SimClock]) -> None:
    c, clock = climber
    assert "no member 'h9.9'" in str(_finish(c.move_free("h9.9", 0.5), clock).error)
    assert "not along the member" in str(_finish(c.move_free("h1.0", 1.5), clock).error)
    assert "not at a member" in str(_finish(c.gripper(1 - c.root).grasp(), clock).error)
    _finish(c.move_free("h1.0", 0.2), clock)
    _finish(c.gripper(1 - c.root).grasp(), clock)
    assert "still holds" in str(_finish(c.move_free("d0.0a", 0.8), clock).error)
    assert "holds" in str(_finish(c.gripper(1 - c.root).rotate(10.0), clock).error)


@pytest.mark.parametrize(
    "faults",
    [ClimberFaults(dead_fsr=4), ClimberFaults(slip=True), ClimberFaults(silent=True)],
    ids=["dead-fsr", "slip", "silent"],
)
def test_injected_faults(tower: Tower, world: GraspWorld, faults: ClimberFaults) -> None:
    c, clock = _climber(tower, world, faults)
    try:
        _finish(c.move_free("h1.0", 0.2), clock)
        free = 1 - c.root
        req = _finish(c.gripper(free).grasp(), clock, limit_s=10.0)
        if faults.silent:
            assert req.state is RequestState.PENDING  # the driver never answers
            req.cancel()
            assert not c.state.holding[free]  # a cancelled grasp ends open
            return
        assert req.observation is not None
        obs = req.observation
        if faults.dead_fsr is not None:
            assert obs.fsr[faults.dead_fsr] == -1
        if faults.slip:
            assert obs.encoder_mm[1] == pytest.approx(c.world.gripper.actuator.stroke)
        assert not c.state.secure[free]
        assert "denied" in str(_finish(c.gripper(c.root).release(), clock).error)
        # A hold whose grasp was not secure is not chosen again.
        held = c.at[free]
        assert held in c.planner.insecure
        assert _finish(c.gripper(free).release(), clock).state is RequestState.DONE
        again = _finish(c.move_free("h1.0", 0.2), clock)
        assert again.state is RequestState.DONE, again.error
        assert c.at[free] not in (None, held)
    finally:
        c.close()


HALF = RobotMass(arm_kg=0.6, gripper_kg=0.25, payload_kg=0.15)
"""A robot the gripper carries on the test tower's first horizontal with room to spare: 1.0 kg,
held to twice its load at the hold the planner chooses. There the robot's own 2.0 kg is held
to 1.44 of it, slips on a slippery member (at 0.85), and 4.0 kg slips (at 0.88)."""
DOUBLE = RobotMass(arm_kg=2.4, gripper_kg=1.0, payload_kg=0.6)


@pytest.mark.parametrize(
    ("robot", "faults", "holds"),
    [
        (DOUBLE, None, False),
        (HALF, None, True),
        (RobotMass(), ClimberFaults(slip=True), False),
    ],
    ids=["a-robot-of-twice-the-mass", "a-robot-of-half-the-mass", "a-slippery-member"],
)
def test_a_new_grasp_is_secure_only_once_it_has_carried_the_load(
    tower: Tower, world: GraspWorld, robot: RobotMass, faults: ClimberFaults | None, holds: bool
) -> None:
    clock = SimClock()
    c = SimClimber(tower, world, clock, START, seed=3, faults=faults, load_test=True, robot=robot)
    try:
        assert c.load_tests
        assert "holds no member" in str(_finish(c.test_load(), clock).error)
        _finish(c.move_free("h1.0", 0.2), clock)
        free, root = 1 - c.root, c.root
        grasp = _finish(c.gripper(free).grasp(), clock)
        assert grasp.observation is not None
        assert secure_grasp(grasp.observation, c.world.gripper.pad_names)[0]  # the readings
        assert not c.state.secure[free]  # ... are not enough: the load has not been on it
        assert "denied" in str(_finish(c.gripper(root).release(), clock).error)
        started = clock.now
        test = _finish(c.test_load(), clock)
        record = c.loads[-1]
        assert record.member == "h1.0"
        assert record.held == holds
        assert abs(record.axial_n) < 1.0  # a horizontal: the weight acts about it, not along
        if holds:
            assert test.state is RequestState.DONE, test.error
            assert record.margin >= 1.0
            assert c.state.secure[free]
            assert _finish(c.gripper(root).release(), clock).state is RequestState.DONE
            assert c.root == free
        else:
            assert test.state is RequestState.FAILED
            stages = 1 if record.margin < 0.3 else 2  # it slipped at 30 %, or between it and 100
            assert str(test.error).startswith(f"slipped under load at {(0.3, 1.0)[stages - 1]:.0%}")
            assert record.margin < 1.0
            assert clock.now - started == pytest.approx(stages * 1.0, abs=0.06)
            assert not c.state.secure[free]
            assert c.state.holding[root]  # the old grasp still carries the robot
            # Not chosen again, and the next tries go first to approaches that carry the
            # pose's load by the profile's measured capacity.
            here = c.at[free]
            assert here is not None
            assert here in c.planner.insecure
            tm = tower.members[here.member]
            capacity = c.planner.capacity
            assert capacity is not None
            load = hang_load(c.arm.joint_positions(), robot, tm.start, tm.axis)
            turns = c.hold_turns()
            assert turns
            fits = [
                capacity.use(tm.member, tm.section_aoa(here.angle_deg + t), load) <= 1.0
                for t in turns
            ]
            assert fits == sorted(fits, reverse=True)
    finally:
        c.close()


def test_the_robots_load_on_a_grasp() -> None:
    """The weight's torque about a horizontal member is the weight times the centre of mass's
    horizontal offset from the member's axis; along a vertical one it is all axial."""
    chain = np.zeros((9, 3))
    chain[:, 0] = 0.1  # every mass 10 cm beside the axis (y) through the origin
    robot = RobotMass()
    flat = hang_load(chain, robot, np.zeros(3), np.array([0.0, 1.0, 0.0]))
    assert flat.axial_n == pytest.approx(0.0)
    assert abs(flat.torque_nm) == pytest.approx(robot.weight_n * 0.1)
    upright = hang_load(chain, robot, np.zeros(3), np.array([0.0, 0.0, 1.0]))
    assert upright.axial_n == pytest.approx(-robot.weight_n)
    assert upright.torque_nm == pytest.approx(0.0)


def test_one_search_towards_several_goals_ends_at_one_of_them(arm: Arm) -> None:
    arm.set_root(Pose(np.array([5.0, 5.0, 5.0]), np.eye(3)))  # only itself to fold onto
    rng = np.random.default_rng(3)
    poses = (rng.uniform(-arm.limits, arm.limits) for _ in range(10_000))
    clear = (q for q in poses if arm.collision(q, set()) is None)
    q0 = next(clear)
    goals = list(islice((q for q in clear if arm.path_collision(q0, q, set()) is not None), 3))
    assert len(goals) == 3  # no straight move to any of them
    planner = JointPlanner(arm)
    k, result = planner.plan_any(q0, goals, set(), seed=1)
    assert result.path is not None
    assert result.checks > 0
    assert np.array_equal(result.path[-1], goals[k])
    for a, b in pairwise([q0, *result.path]):
        assert arm.path_collision(a, b, set()) is None
    assert planner.searches[-1].goals == 3
    # The goal reached is known: a step asking for it alone gets the same path, unsearched.
    assert planner.known(q0, goals[k], set())
    again = planner.plan(q0, goals[k], set(), seed=9)
    assert again.checks == 0
    assert again.path is not None
    assert [q.tobytes() for q in again.path] == [q.tobytes() for q in result.path]
