"""The Climb-to-member subtree: move the free gripper to the next member of the route,
recognise it, hold it securely, check it is the member the map expects, then transfer the
load and open the other gripper.

    Climb to <member>  (parallel: succeeds with the steps, fails with the monitor)
    ├── Safety monitor: never both grippers open (checked every tick)
    └── Steps
        ├── Start step
        ├── Move, shift or detour (the first that succeeds)
        │   ├── Move the free gripper (to a hold from which the next member is in reach)
        │   ├── Shift the hold along the held member (grasp, hold securely, move the
        │   │   load onto it), then move
        │   ├── Move the free gripper to a hold from which the next member is not in reach
        │   └── Detour: climb a route of other members (``bt.route``), then move;
        │       when that move fails, detour again from there
        ├── Recognise the mapped member (the first look, else open, move to another hold
        │   on the member if there is one, and look again)
        │   └── Recognise beam (``recognise_beam``), Hold securely: secure? and the load
        │       test, or (open, next approach, turn, grasp, secure? and the load test) x6,
        │       Is it the mapped member?
        ├── Keep the planned approach: the hold leaves the next step a start, or (open,
        │   turn back to the approach the move planned, grasp, hold securely)
        ├── Transfer the load (open the other gripper, refused unless this one is secure)
        └── Record the step

The load test (``Climber.test_load``) runs on a robot that load-tests its grasps: the
arm shifts the robot's load onto the new grasp in stages, both grippers holding, and a grasp
that slips is let go for another approach. Set up with ``climber=`` (a :class:`Climber`),
``gripper=`` (its :class:`FreeGripper`), ``clock=`` and ``model=``. On FAILURE
``/climb/failure`` says why and the robot still hangs on the gripper that held it.
"""

from __future__ import annotations

import abc
import time
from collections.abc import Callable
from typing import Any

import py_trees
from py_trees.common import Access, Status

from trusstouch.bt.behaviours import (
    NAMESPACE,
    Grasp,
    GripperAction,
    RecogniseBeamLeaf,
    Release,
    Rotate,
)
from trusstouch.bt.blackboard import scoped
from trusstouch.bt.params import (
    Budget,
    Confidence,
    Fraction,
    MemberName,
    Seconds,
    Seed,
    Tolerance,
    checked,
)
from trusstouch.bt.recognise_beam import create_recognise_beam_subtree
from trusstouch.skills.climber_interface import Climber
from trusstouch.skills.climbing_safety import secure_grasp
from trusstouch.skills.gripper_interface import Gripper, Request
from trusstouch.skills.model import TactileModel

CLIMB = "/climb"
HOLD_ATTEMPTS = 6
"""Grasps a hold is given to become secure. On a thin profile few approaches may be reached
and each holds only some grasps (the grasp's pose varies): on generated tower 31's L 40
diagonal, five reachable approaches and three tries at each of two holds all failed, where
six found a secure one."""
DETOUR_TRIES = 2
"""A detour whose move to the member fails is climbed again from where it stopped (round
every member it stopped at or set out from)."""
LOOK_AGAIN_CONFIDENCE = 0.999
"""A second look, after the first disagreed with the map, must be surer."""


def climber_of(name: str, kwargs: dict[str, Any]) -> Climber:
    """The ``climber=`` a behaviour's ``setup()`` was given; a clear error without it."""
    climber = kwargs.get("climber")
    if climber is None:
        raise KeyError(f"{name}: setup() needs climber=... (a Climber driver)")
    return climber  # type: ignore[no-any-return]


class ClimberAction(GripperAction):
    """A request to the climber (moving the arm, opening the holding gripper)."""

    def __init__(self, name: str, timeout_s: float) -> None:
        super().__init__(name, timeout_s, namespace=CLIMB)
        self.climber: Climber | None = None

    def setup(self, **kwargs: Any) -> None:
        super().setup(**kwargs)
        self.climber = climber_of(self.name, kwargs)

    def send(self, gripper: Gripper) -> Request:
        assert self.climber is not None
        return self.request_from(self.climber)

    @abc.abstractmethod
    def request_from(self, climber: Climber) -> Request:
        """Start this action's request to the climber."""


class MoveFreeGripper(ClimberAction):
    """Move the free gripper to a hold on ``member`` (``Climber.move_free``); with
    ``onward``, only to one that leaves ``then`` within reach."""

    def __init__(
        self,
        name: str,
        member: str,
        at: float,
        tolerance: float,
        then: tuple[str, float] | None,
        timeout_s: float,
        onward: bool = False,
    ) -> None:
        super().__init__(name, timeout_s)
        self.member, self.at, self.tolerance, self.then = member, at, tolerance, then
        self.onward = onward

    def request_from(self, climber: Climber) -> Request:
        return climber.move_free(self.member, self.at, self.tolerance, self.then, self.onward)


class MoveToAnotherHold(MoveFreeGripper):
    """Move the open free gripper to another hold on its member before it looks again (the
    climber does not choose a hold whose grasp was not secure again); when there is none,
    SUCCESS all the same: it looks again where it is."""

    def fail(self, reason: str) -> Status:
        self.feedback_message = f"{reason}: looking again here"
        return Status.SUCCESS


class ShiftHold(ClimberAction):
    """Move the free gripper along the held member to a hold from which ``member`` can be
    reached (the recovery when the move there failed)."""

    def __init__(self, name: str, member: str, at: float, timeout_s: float) -> None:
        super().__init__(name, timeout_s)
        self.member, self.at = member, at

    def request_from(self, climber: Climber) -> Request:
        return climber.shift_hold(self.member, self.at)


class TransferLoad(ClimberAction):
    """Open the gripper that holds the robot, once the free one holds securely; the
    climber refuses it otherwise, and so does this leaf, before asking."""

    def initialise(self) -> None:
        climber = self.climber
        assert climber is not None
        ok, why = climber.state.may_open(climber.root)
        self.refusal = None if ok else why
        if ok:
            super().initialise()

    def update(self) -> Status:
        if self.refusal is not None:
            return self.fail(f"{self.name}: {self.refusal}")
        return super().update()

    def request_from(self, climber: Climber) -> Request:
        return climber.gripper(climber.root).release()


class TestLoad(ClimberAction):
    """Shift the robot's load onto the new grasp in stages and watch it slip or hold
    (``Climber.test_load``); SUCCESS at once on a robot that does not load-test."""

    def initialise(self) -> None:
        assert self.climber is not None
        self.skipped = not self.climber.load_tests
        if not self.skipped:
            super().initialise()

    def update(self) -> Status:
        if self.skipped:
            self.feedback_message = "no load test: this robot trusts the rule on the readings"
            return Status.SUCCESS
        status = super().update()
        if status is Status.FAILURE:
            return self.fail(f"not secure: {self.feedback_message.removeprefix(self.name + ': ')}")
        return status

    def request_from(self, climber: Climber) -> Request:
        return climber.test_load()


class ClimberLeaf(RecogniseBeamLeaf):
    """A leaf of the climbing skill's blackboard that asks the climber (``setup(climber=)``)."""

    def __init__(self, name: str) -> None:
        super().__init__(name, namespace=CLIMB)
        self.climber: Climber | None = None

    def setup(self, **kwargs: Any) -> None:
        self.climber = climber_of(self.name, kwargs)


class SafetyMonitor(py_trees.behaviour.Behaviour):
    """RUNNING while a gripper holds the robot; FAILURE the tick both are open."""

    def __init__(self, name: str = "Safety monitor") -> None:
        super().__init__(name)
        self.climber: Climber | None = None
        self.bb = self.attach_blackboard_client(name=name, namespace=scoped(CLIMB))
        self.bb.register_key("failure", access=Access.WRITE)

    def setup(self, **kwargs: Any) -> None:
        self.climber = climber_of(self.name, kwargs)

    def update(self) -> Status:
        assert self.climber is not None
        state = self.climber.state
        if not state.invariant():
            self.bb.failure = "safety invariant violated: both grippers are open"
            self.feedback_message = self.bb.failure
            return Status.FAILURE
        self.feedback_message = f"holding {state.holding}, secure {state.secure}"
        return Status.RUNNING


class IsSecure(RecogniseBeamLeaf):
    """SUCCESS when the last grasp may carry the robot (``secure_grasp``)."""

    def __init__(self, name: str = "Secure?") -> None:
        super().__init__(name, namespace=CLIMB)
        self.reader = self.attach_blackboard_client(
            name=f"{name} reader", namespace=scoped(NAMESPACE)
        )
        self.reader.register_key("observation", access=Access.READ)
        self.fsr_names: tuple[str, ...] = ()

    def setup(self, **kwargs: Any) -> None:
        model: TactileModel | None = kwargs.get("model")
        if model is None:
            raise KeyError(f"{self.name}: setup() needs model=...")
        self.fsr_names = tuple(model.layout.fsr_names)

    def update(self) -> Status:
        obs = self.reader.get("observation")
        if obs is None:
            return self.fail(f"{self.name}: no grasp to judge")
        ok, why = secure_grasp(obs, self.fsr_names)
        if not ok:
            return self.fail(f"not secure: {why}")
        self.feedback_message = why
        return Status.SUCCESS


class NextHoldApproach(ClimberLeaf):
    """Choose the reachable turn for another try at a secure grasp (``Climber.hold_turns``:
    the approach most often secure for the profile; none: the same approach again, the
    grasp's pose varies)."""

    def __init__(self, name: str = "Next approach to hold") -> None:
        super().__init__(name)
        self.bb.register_key("hold_shift_deg", access=Access.WRITE)
        self.writer = self.attach_blackboard_client(
            name=f"{name} writer", namespace=scoped(NAMESPACE)
        )
        self.writer.register_key("next_shift_deg", access=Access.WRITE)

    def choose(self) -> float:
        """The turn to make: the climber's best for holding; with none, grasp again in
        place."""
        assert self.climber is not None
        return [*self.climber.hold_turns(), 0.0][0]

    def update(self) -> Status:
        shift = self.choose()
        self.writer.next_shift_deg = shift
        self.bb.hold_shift_deg = float(self.bb.get("hold_shift_deg") or 0.0) + shift
        self.feedback_message = f"turn {shift:+.0f} deg"
        return Status.SUCCESS


class LeavesNextStep(ClimberLeaf):
    """SUCCESS when the free gripper's hold leaves the next step a start
    (``Climber.planned_turn`` is None); FAILURE with the turn back to the planned approach
    in ``/climb/turn_back_deg`` otherwise (not a failure of the step: the turn follows)."""

    def __init__(self, name: str = "Hold leaves the next step a start?") -> None:
        super().__init__(name)
        self.bb.register_key("turn_back_deg", access=Access.WRITE)

    def update(self) -> Status:
        assert self.climber is not None
        turn = self.climber.planned_turn()
        if turn is None:
            self.feedback_message = "the hold will do"
            return Status.SUCCESS
        self.bb.turn_back_deg = turn
        self.feedback_message = f"turn {turn:+.0f} deg back to the planned approach"
        return Status.FAILURE


class FreeGripperHolds(ClimberLeaf):
    """SUCCESS when the free gripper is closed on its member (a grasp cut short, by a
    silent driver say, ends open: then its last reading is not this hold's)."""

    def __init__(self, name: str = "Free gripper holds?") -> None:
        super().__init__(name)

    def update(self) -> Status:
        assert self.climber is not None
        holds = self.climber.state.holding[1 - self.climber.root]
        self.feedback_message = "holding" if holds else "open"
        return Status.SUCCESS if holds else Status.FAILURE


class TurnBack(NextHoldApproach):
    """Turn by ``/climb/turn_back_deg``: back to the approach the move planned."""

    def __init__(self, name: str = "Back to the planned approach") -> None:
        super().__init__(name)
        self.bb.register_key("turn_back_deg", access=Access.READ)

    def choose(self) -> float:
        return float(self.bb.turn_back_deg)


class IsMappedMember(ClimberLeaf):
    """SUCCESS when the recognised member is the profile the map gives the route member."""

    def __init__(self, name: str, member: str, expect: str | None) -> None:
        super().__init__(name)
        self.member, self.expect = member, expect
        self.reader = self.attach_blackboard_client(
            name=f"{name} reader", namespace=scoped(NAMESPACE)
        )
        self.reader.register_key("member", access=Access.READ)

    def update(self) -> Status:
        assert self.climber is not None
        expected = self.expect or self.climber.map_member(self.member)
        got = self.reader.get("member")
        if got != expected:
            return self.fail(
                f"recognised {got} where the map has {expected} ({self.member}): "
                "not transferring the load"
            )
        self.feedback_message = f"{self.member} is {expected}"
        return Status.SUCCESS


class StartStep(RecogniseBeamLeaf):
    """Mark the step's start time; clear the last step's hold turn."""

    def __init__(self, name: str = "Start step") -> None:
        super().__init__(name, namespace=CLIMB)
        self.bb.register_key("step_started", access=Access.WRITE)
        self.bb.register_key("hold_shift_deg", access=Access.WRITE)
        self.clock: Callable[[], float] = time.monotonic

    def setup(self, **kwargs: Any) -> None:
        self.clock = kwargs.get("clock", time.monotonic)

    def update(self) -> Status:
        self.bb.step_started = self.clock()
        self.bb.hold_shift_deg = 0.0
        return Status.SUCCESS


class RecordStep(StartStep):
    """Append the step (member, recognition, time) to ``/climb/steps``."""

    def __init__(self, name: str, member: str) -> None:
        super().__init__(name)
        self.member = member
        self.bb.register_key("steps", access=Access.WRITE)
        self.reader = self.attach_blackboard_client(
            name=f"{name} reader", namespace=scoped(NAMESPACE)
        )
        for key in ("member", "aoa_deg", "confidence", "grasps"):
            self.reader.register_key(key, access=Access.READ)

    def update(self) -> Status:
        r = self.reader
        step = {
            "member": self.member,
            "recognised": r.get("member"),
            "aoa_deg": float(r.get("aoa_deg")) + float(self.bb.get("hold_shift_deg") or 0.0),
            "confidence": float(r.get("confidence")),
            "grasps": int(r.get("grasps")),
            "time_s": round(self.clock() - float(self.bb.get("step_started")), 3),
        }
        steps = list(self.bb.get("steps") or []) if self.bb.exists("steps") else []
        self.bb.steps = [*steps, step]
        self.feedback_message = f"{self.member}: {step['recognised']} in {step['time_s']:.1f} s"
        return Status.SUCCESS


def _regrasp(
    turn: NextHoldApproach,
    timeout_s: float,
    names: tuple[str, str, str] = ("Open", "Turn", "Grasp again"),
) -> list[py_trees.behaviour.Behaviour]:
    """Open, turn by what ``turn`` chooses, grasp again (the three leaves' ``names``)."""
    return [
        Release(names[0], timeout_s=timeout_s),
        turn,
        Rotate(names[1], timeout_s=timeout_s),
        Grasp(names[2], timeout_s=timeout_s),
    ]


def _hold_securely(timeout_s: float) -> py_trees.behaviour.Behaviour:
    """Secure? and load-tested, or (open, next reachable approach, turn, grasp again,
    secure? and load-tested), up to ``HOLD_ATTEMPTS`` times."""
    retry = py_trees.composites.Sequence(
        "Regrasp to hold",
        memory=True,
        children=[
            *_regrasp(NextHoldApproach(), timeout_s),
            IsSecure("Secure now?"),
            TestLoad("Load test again", timeout_s=timeout_s),
        ],
    )
    first = py_trees.composites.Sequence(
        "Secure under load", memory=True, children=[IsSecure(), TestLoad("Load test", timeout_s)]
    )
    # The grasp in hand is judged (and load-tested) once; each regrasp judges its own.
    regrasps = py_trees.decorators.Retry("Regrasp until secure", retry, num_failures=HOLD_ATTEMPTS)
    return py_trees.composites.Selector("Hold securely", memory=True, children=[first, regrasps])


def _keep_planned_approach(timeout_s: float) -> py_trees.behaviour.Behaviour:
    """The load goes onto a hold that leaves the next step a start: when the regrasps
    turned the free gripper to one that does not, open, turn back to the approach the move
    planned and hold securely there (the other gripper holding all the while); when no grasp
    there is secure, hold securely wherever it can (as without the turn back)."""
    back = py_trees.composites.Sequence(
        "Turn back to the planned approach",
        memory=True,
        children=[
            *_regrasp(
                TurnBack(),
                timeout_s,
                ("Open to turn back", "Turn back", "Grasp at the planned approach"),
            ),
            _hold_securely(timeout_s),
        ],
    )
    return py_trees.composites.Selector(
        "Keep the planned approach",
        memory=True,
        children=[
            LeavesNextStep(),
            back,
            py_trees.composites.Sequence(
                "Hold where it is",
                memory=True,
                children=[FreeGripperHolds(), _hold_securely(timeout_s)],
            ),
        ],
    )


def _move_or_shift(
    member: str,
    at: float,
    tolerance: float,
    then: tuple[str, float] | None,
    timeout_s: float,
    detour: dict[str, Any] | None,
) -> py_trees.behaviour.Behaviour:
    """Move the free gripper to ``member`` (to a hold from which ``then`` is within reach,
    when there is a next member); when there is no way from here, shift the hold along the
    held member first (grasp there, hold securely, move the load onto it), then move;
    failing that, move to the best hold there is (``then`` out of reach from it: the next
    step shifts or detours), then, with ``detour`` (the recognition's parameters), climb a
    route to a member from which there is a way, then move."""

    def move(title: str, onward: bool = False) -> MoveFreeGripper:
        return MoveFreeGripper(title, member, at, tolerance, then, timeout_s, onward)

    shift = py_trees.composites.Sequence(
        "Shift the hold, then move",
        memory=True,
        children=[
            ShiftHold("Shift along the held member", member, at, timeout_s),
            Grasp("Grasp the new hold", timeout_s=timeout_s),
            _hold_securely(timeout_s),
            _keep_planned_approach(timeout_s),
            TransferLoad("Move the load onto it", timeout_s),
            move("Move the free gripper again"),
        ],
    )
    ways: list[py_trees.behaviour.Behaviour] = [
        move("Move the free gripper", onward=then is not None),
        shift,
    ]
    if then is not None:
        ways.append(move("Move the free gripper, the next member out of reach"))
    if detour is not None:
        # Imported here: the route skill builds its steps with this module's subtree.
        from trusstouch.bt.route import ClimbRoute

        around = ClimbRoute(
            f"Detour towards {member}", member, None, tolerance, 2, detour, stop_short=True
        )
        ways.append(
            py_trees.decorators.Retry(
                "Detour, then move (again from where it stopped)",
                py_trees.composites.Sequence(
                    "Detour, then move",
                    memory=True,
                    children=[around, move("Move the free gripper after the detour")],
                ),
                num_failures=DETOUR_TRIES,
            )
        )
    return py_trees.composites.Selector("Move, shift or detour", memory=True, children=ways)


def recognition_params(
    policy: str, confidence: float, budget: int, timeout_s: float, seed: int
) -> dict[str, Any]:
    """The recognition's parameters, as the steps a route or a detour builds take them."""
    return {
        "policy": policy,
        "confidence": confidence,
        "budget": budget,
        "timeout_s": timeout_s,
        "seed": seed,
    }


@checked
def create_climb_to_member(
    name: str = "Climb to member",
    member: MemberName = "",
    at: Fraction = 0.5,
    tolerance: Tolerance = 0.25,
    then: str | None = None,
    then_at: Fraction = 0.5,
    expect: str | None = None,
    policy: str = "info_gain",
    confidence: Confidence = 0.99,
    budget: Budget = 8,
    timeout_s: Seconds = 30.0,
    seed: Seed = 0,
    detour: bool = True,
) -> py_trees.behaviour.Behaviour:
    """Climb to ``member`` at ``at`` along it (0..1), or as near as the robot finds a good
    hold within ``tolerance`` (a fraction of the member's length). ``then`` (at
    ``then_at``) names the member the route goes to next: the hold is chosen so that that
    step can start from it (in a mission, a ``climb_to_member`` followed by another in the
    same sequence looks ahead to it). ``expect`` overrides the profile the climber's map
    gives the member. When the first look does not find the mapped profile (or fails), the
    robot opens and looks again, to ``LOOK_AGAIN_CONFIDENCE``. With ``detour``, a step with
    no way to the member (even after shifting the hold) climbs a route of other members,
    each recognised and checked like this one, to where there is a way."""
    recognition = recognition_params(policy, confidence, budget, timeout_s, seed)
    ahead = None if then is None else (then, then_at)
    looks = [
        py_trees.composites.Sequence(
            title,
            memory=True,
            children=[
                *opening,
                create_recognise_beam_subtree(
                    "Recognise beam", None, policy, sure, budget, timeout_s, seed
                ),
                _hold_securely(timeout_s),
                IsMappedMember("Is it the mapped member?", member, expect),
            ],
        )
        for title, opening, sure in (
            ("First look", [], confidence),
            (
                "Look again",
                [
                    Release("Open to look again", timeout_s=timeout_s),
                    MoveToAnotherHold(
                        "Move to another hold", member, at, tolerance, ahead, timeout_s
                    ),
                ],
                LOOK_AGAIN_CONFIDENCE,
            ),
        )
    ]
    steps = py_trees.composites.Sequence(
        f"{name}: steps",
        memory=True,
        children=[
            StartStep(),
            _move_or_shift(
                member, at, tolerance, ahead, timeout_s, recognition if detour else None
            ),
            py_trees.composites.Selector(
                "Recognise the mapped member", memory=True, children=looks
            ),
            _keep_planned_approach(timeout_s),
            TransferLoad("Transfer the load", timeout_s),
            RecordStep("Record the step", member),
        ],
    )
    return py_trees.composites.Parallel(
        name,
        policy=py_trees.common.ParallelPolicy.SuccessOnSelected([steps], synchronise=False),
        children=[SafetyMonitor(), steps],
    )
