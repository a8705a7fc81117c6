"""py_trees leaves of the Recognise-beam skill.

Leaves backed by the gripper send their request in ``initialise()``, poll it in ``update()``
without blocking and cancel it in ``terminate()`` when preempted. Drivers come in through
``setup(gripper=..., clock=...)``; every leaf says why it returns what it returns.
"""

from __future__ import annotations

import abc
import time
from collections.abc import Callable
from typing import Any

import py_trees
from py_trees.common import Access, Status

from trusstouch.bt.blackboard import scoped
from trusstouch.skills.gripper_interface import Gripper, Request, RequestState
from trusstouch.skills.model import TactileModel
from trusstouch.skills.policies import make_policy
from trusstouch.skills.recogniser import Recogniser
from trusstouch.skills.sensor_model import SensorModel
from trusstouch.skills.tactile import SensorFault

NAMESPACE = "/recognise_beam"
RESULTS = ("member", "aoa_deg", "confidence", "grasps", "history")
"""What a recognition publishes under :data:`NAMESPACE` (``history`` is new each time)."""


class RecogniseBeamLeaf(py_trees.behaviour.Behaviour):
    """A leaf with the skill's blackboard; writes ``failure`` when it fails."""

    def __init__(self, name: str, namespace: str = NAMESPACE) -> None:
        super().__init__(name)
        self.bb = self.attach_blackboard_client(name=name, namespace=scoped(namespace))
        self.bb.register_key("failure", access=Access.WRITE)

    def fail(self, reason: str) -> Status:
        self.logger.debug(f"failed: {reason}")
        self.feedback_message = reason
        self.bb.failure = reason
        return Status.FAILURE


class GripperAction(RecogniseBeamLeaf, abc.ABC):
    """Send one gripper request, poll it, time out in the clock's (simulated) time."""

    def __init__(self, name: str, timeout_s: float = 5.0, namespace: str = NAMESPACE) -> None:
        super().__init__(name, namespace)
        self.timeout_s = timeout_s
        self.gripper: Gripper | None = None
        self.clock: Callable[[], float] = time.monotonic
        self.request: Request | None = None
        self.sent_at = 0.0

    def setup(self, **kwargs: Any) -> None:
        gripper = kwargs.get("gripper")
        if gripper is None:
            raise KeyError(f"{self.name}: setup() needs gripper=... (a Gripper driver)")
        self.gripper = gripper
        self.clock = kwargs.get("clock", time.monotonic)

    @abc.abstractmethod
    def send(self, gripper: Gripper) -> Request:
        """Start this action's request."""

    def done(self, request: Request) -> None:
        """Called once when the request finishes."""

    def initialise(self) -> None:
        if self.gripper is None:
            raise RuntimeError(f"{self.name}: not set up with a gripper")
        self.request = self.send(self.gripper)
        self.sent_at = self.clock()

    def update(self) -> Status:
        assert self.request is not None
        state = self.request.poll()
        if state is RequestState.DONE:
            self.done(self.request)
            self.feedback_message = "done"
            return Status.SUCCESS
        if state is RequestState.FAILED:
            return self.fail(f"{self.name}: {self.request.error or 'driver failed'}")
        if state is RequestState.CANCELLED:
            return self.fail(f"{self.name}: cancelled by the driver")
        waited = self.clock() - self.sent_at
        if waited > self.timeout_s:
            self.request.cancel()
            return self.fail(f"{self.name}: driver timeout after {waited:.1f} s (driver lost?)")
        self.feedback_message = f"waiting {waited:.2f} s"
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if new_status is Status.INVALID and self.request is not None:
            self.request.cancel()  # preempted: leave the gripper in a known state
        self.request = None


class Grasp(GripperAction):
    """Close on the member at the current AoA; the reading goes to ``observation``."""

    def __init__(
        self, name: str = "Grasp", timeout_s: float = 5.0, namespace: str = NAMESPACE
    ) -> None:
        super().__init__(name, timeout_s, namespace)
        self.bb.register_key("observation", access=Access.WRITE)

    def send(self, gripper: Gripper) -> Request:
        return gripper.grasp()

    def done(self, request: Request) -> None:
        self.bb.observation = request.observation


class Release(GripperAction):
    def __init__(
        self, name: str = "Release", timeout_s: float = 5.0, namespace: str = NAMESPACE
    ) -> None:
        super().__init__(name, timeout_s, namespace)

    def send(self, gripper: Gripper) -> Request:
        return gripper.release()


class Rotate(GripperAction):
    """Turn the open gripper by ``next_shift_deg`` from the blackboard."""

    def __init__(
        self, name: str = "Rotate", timeout_s: float = 5.0, namespace: str = NAMESPACE
    ) -> None:
        super().__init__(name, timeout_s, namespace)
        self.bb.register_key("next_shift_deg", access=Access.READ)

    def send(self, gripper: Gripper) -> Request:
        return gripper.rotate(float(self.bb.next_shift_deg))


class StartRecognition(RecogniseBeamLeaf):
    """Begin a recognition with a fresh belief. ``setup(model=...)`` (a loaded model) or the
    ``model_path`` parameter gives the model; the recogniser goes to ``recogniser``."""

    def __init__(
        self,
        name: str = "Start recognition",
        namespace: str = NAMESPACE,
        model_path: str | None = None,
        policy: str = "info_gain",
        confidence: float = 0.99,
        budget: int = 8,
        seed: int = 0,
    ) -> None:
        super().__init__(name, namespace)
        self.bb.register_key("recogniser", access=Access.WRITE)
        self.bb.register_key("observation", access=Access.WRITE)
        self.model_path = model_path
        self.policy, self.confidence, self.budget, self.seed = policy, confidence, budget, seed

    def setup(self, **kwargs: Any) -> None:
        model = kwargs.get("model")
        if model is None:
            if self.model_path is None:
                raise KeyError(f"{self.name}: setup() needs model=... or a model_path")
            model = TactileModel.load(self.model_path)
        self.bb.recogniser = Recogniser(
            SensorModel.of(model),
            make_policy(self.policy),
            confidence=self.confidence,
            budget=self.budget,
            seed=self.seed,
        )

    def update(self) -> Status:
        recogniser: Recogniser = self.bb.recogniser
        recogniser.start()
        self.bb.observation = None
        self.feedback_message = "belief reset"
        return Status.SUCCESS


class ClassifyAndUpdate(RecogniseBeamLeaf):
    """Classify the last grasp and update the belief (a bad frame fails: sensor fault)."""

    def __init__(
        self, name: str = "Classify and update belief", namespace: str = NAMESPACE
    ) -> None:
        super().__init__(name, namespace)
        self.bb.register_key("recogniser", access=Access.READ)
        self.bb.register_key("observation", access=Access.READ)
        self.bb.register_key("confidence", access=Access.WRITE)
        self.reach: Callable[[], list[float]] | None = None

    def setup(self, **kwargs: Any) -> None:
        # A gripper on an arm says which turns the truss leaves it (ReachAware).
        self.reach = getattr(kwargs.get("gripper"), "reachable_shifts", None)

    def update(self) -> Status:
        recogniser: Recogniser = self.bb.recogniser
        obs = self.bb.observation
        if obs is None:
            return self.fail(f"{self.name}: no grasp to classify")
        if self.reach is not None:
            recogniser.set_reachable(self.reach())
        try:
            recogniser.observe(obs)
        except SensorFault as e:
            return self.fail(f"sensor fault: {e}")
        step = recogniser.result.history[-1]
        self.bb.confidence = step.confidence
        self.feedback_message = (
            f"best {step.best_member} at {step.best_aoa_deg:+.0f} deg, p = {step.confidence:.3f}"
        )
        return Status.SUCCESS


class IsConfident(RecogniseBeamLeaf):
    """SUCCESS once the member is certain enough."""

    def __init__(self, name: str = "Is confident?", namespace: str = NAMESPACE) -> None:
        super().__init__(name, namespace)
        self.bb.register_key("recogniser", access=Access.READ)

    def update(self) -> Status:
        recogniser: Recogniser = self.bb.recogniser
        r = recogniser.result
        if recogniser.done and r.reason == "confident":
            self.feedback_message = f"{r.member}: {r.confidence:.3f}"
            return Status.SUCCESS
        self.feedback_message = f"not yet: {r.confidence:.3f}"
        return Status.FAILURE


class ChooseNextAoA(RecogniseBeamLeaf):
    """The policy's next rotation to ``next_shift_deg``; fails when the budget is spent."""

    def __init__(self, name: str = "Choose next AoA", namespace: str = NAMESPACE) -> None:
        super().__init__(name, namespace)
        self.bb.register_key("recogniser", access=Access.READ)
        self.bb.register_key("next_shift_deg", access=Access.WRITE)

    def update(self) -> Status:
        recogniser: Recogniser = self.bb.recogniser
        shift = recogniser.next_shift_deg
        if shift is None:
            r = recogniser.result
            if r.reason == "budget":
                return self.fail(
                    f"grasp budget spent: {r.grasps} grasps, best {r.member} at "
                    f"p = {r.confidence:.3f}"
                )
            if r.reason == "unknown":
                floor = recogniser.sensor.model.evidence_floor
                why = (
                    f"evidence {r.evidence:.2f} below {floor:.2f}"
                    if floor is not None and r.evidence < floor
                    else f"P(known member) = {r.known:.2f}"
                )
                return self.fail(
                    f"unknown member: {r.grasps} grasps fit no member the model knows "
                    f"({why}; nearest {r.member} at p = {r.confidence:.3f})"
                )
            return self.fail(f"no next AoA: {r.reason}")
        self.bb.next_shift_deg = shift
        self.feedback_message = f"turn {shift:+.0f} deg"
        return Status.SUCCESS


class PublishResult(RecogniseBeamLeaf):
    """Put member, AoA, confidence and the grasp history on the blackboard."""

    def __init__(self, name: str = "Publish result", namespace: str = NAMESPACE) -> None:
        super().__init__(name, namespace)
        self.bb.register_key("recogniser", access=Access.READ)
        for key in RESULTS:
            self.bb.register_key(key, access=Access.WRITE)

    def update(self) -> Status:
        recogniser: Recogniser = self.bb.recogniser
        r = recogniser.result
        self.bb.member = r.member
        self.bb.aoa_deg = r.aoa_deg
        self.bb.confidence = r.confidence
        self.bb.grasps = r.grasps
        self.bb.history = r.history
        self.feedback_message = f"{r.member} at {r.aoa_deg:+.0f} deg, p = {r.confidence:.3f}"
        return Status.SUCCESS


class UntilConfident(py_trees.decorators.Decorator):
    """Tick the grasp-classify-regrasp child again after each regrasp, until the recogniser
    is confident (SUCCESS) or the child fails (FAILURE, with the child's reason)."""

    def __init__(
        self, name: str, child: py_trees.behaviour.Behaviour, namespace: str = NAMESPACE
    ) -> None:
        super().__init__(name=name, child=child)
        self.bb = self.attach_blackboard_client(name=name, namespace=scoped(namespace))
        self.bb.register_key("recogniser", access=Access.READ)
        self.bb.register_key("failure", access=Access.READ)

    def update(self) -> Status:
        status = self.decorated.status
        if status is Status.FAILURE:
            self.feedback_message = str(self.bb.get("failure"))
            return Status.FAILURE
        if status is Status.SUCCESS:
            recogniser: Recogniser = self.bb.recogniser
            if recogniser.done and recogniser.result.reason == "confident":
                self.feedback_message = "confident"
                return Status.SUCCESS
            self.decorated.stop(Status.INVALID)  # regrasp: run the child again next tick
            self.feedback_message = f"regrasp {len(recogniser.result.history) + 1}"
            return Status.RUNNING
        self.feedback_message = self.decorated.feedback_message
        return Status.RUNNING
