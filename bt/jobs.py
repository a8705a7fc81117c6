"""The robot's long actions as step-wise jobs (``skills.job``), for a link that starts them
on command: a recognition, a mission, a gripper action."""

from __future__ import annotations

from collections.abc import Callable

import py_trees
from py_trees.common import Status

from trusstouch.bt.behaviours import NAMESPACE
from trusstouch.bt.blackboard import read, reader, reset, scoped, tree_scope
from trusstouch.bt.climb import CLIMB
from trusstouch.bt.missions import Mission
from trusstouch.bt.recognise_beam import create_recognise_beam_subtree
from trusstouch.bt.runner import MissionRun
from trusstouch.skills.climber_interface import Climber, FreeGripper
from trusstouch.skills.errors import InputError
from trusstouch.skills.gripper_interface import Gripper, Request, RequestState
from trusstouch.skills.job import JobResult, Recognition
from trusstouch.skills.model import TactileModel

Tick = Callable[[], None]
"""Called after every step, e.g. to advance a simulated clock."""
SCOPE = "/recognise_job"
"""The blackboard scope of a recognition job's tree (a mission's is its own)."""


class RecogniseJob:
    """Each ``step()`` ticks the Recognise-beam subtree once; ``progress`` is the share of
    the grasp budget spent."""

    def __init__(
        self,
        gripper: Gripper,
        model: TactileModel,
        clock: Callable[[], float],
        after_tick: Tick = lambda: None,
        budget: int = 8,
    ) -> None:
        self.budget = budget
        self.after_tick = after_tick
        with tree_scope(SCOPE):
            self.root = create_recognise_beam_subtree(budget=budget)
        reset(self.root)
        fields = ("recogniser", "member", "aoa_deg", "confidence", "grasps", "failure")
        self.reader = reader("Recognise job", (self._key(f) for f in fields))
        self.tree = py_trees.trees.BehaviourTree(self.root)
        self.tree.setup(gripper=gripper, clock=clock, model=model)
        self.progress = 0
        self._result: JobResult | None = None
        self._found: list[Recognition] = []

    def step(self) -> JobResult | None:
        if self._result is not None:
            return self._result
        self.tree.tick()
        self.after_tick()
        rec = read(self.reader, self._key("recogniser"))
        grasps = rec.grasps if rec is not None else 0
        self.progress = min(99, round(100 * grasps / self.budget))
        if self.root.status is Status.SUCCESS:
            bb = self.reader
            found = Recognition(
                str(bb.get(self._key("member"))),
                float(bb.get(self._key("aoa_deg"))),
                float(bb.get(self._key("confidence"))),
                int(bb.get(self._key("grasps"))),
            )
            self._found.append(found)
            self._finish(JobResult(True, found.text()))
        elif self.root.status is Status.FAILURE:
            failure = read(self.reader, self._key("failure"), "recognition failed")
            self._finish(JobResult(False, str(failure)))
        return self._result

    @staticmethod
    def _key(field: str) -> str:
        return scoped(f"{NAMESPACE}/{field}", SCOPE)

    def recognitions(self) -> list[Recognition]:
        found, self._found = self._found, []
        return found

    def abort(self, reason: str) -> None:
        if self._result is None:
            self.root.stop(Status.INVALID)  # the running leaf cancels: a grasp ends open
            self._finish(JobResult(False, f"aborted: {reason}"))

    def _finish(self, result: JobResult) -> None:
        self.tree.shutdown()
        self._result = result
        self.progress = 100


class MissionJob:
    """A mission on a climbing robot, from where the robot is, one tick per step; it holds
    between ticks while ``paused`` (a running grasp finishes on the gripper and waits)."""

    def __init__(
        self,
        mission: Mission,
        climber: Climber,
        model: TactileModel,
        clock: Callable[[], float],
        after_tick: Tick = lambda: None,
        max_s: float = 1800.0,
    ) -> None:
        drivers = {"climber": climber, "gripper": FreeGripper(climber)}
        self.run = MissionRun(mission, model, drivers, clock, max_s=max_s)
        self.steps = self.run.key(f"{CLIMB}/steps")
        self.reader = reader("Mission job", [self.steps])
        self.after_tick = after_tick
        self.paused = False
        self.progress = 0
        self._reported = 0

    def step(self) -> JobResult | None:
        if self.paused:
            return None
        result = self.run.tick()
        self.after_tick()
        self.progress = self.run.progress
        if result is None:
            return None
        return JobResult(result.status == "SUCCESS", result.reason)

    def recognitions(self) -> list[Recognition]:
        steps = read(self.reader, self.steps) or []
        new = [
            Recognition(
                str(s["recognised"]),
                float(s["aoa_deg"]),
                float(s["confidence"]),
                int(s["grasps"]),
                at=str(s["member"]),
                step=i,
            )
            for i, s in enumerate(steps[self._reported :], start=self._reported + 1)
        ]
        self._reported = len(steps)
        return new

    def abort(self, reason: str) -> None:
        self.run.abort(reason)


class RequestJob:
    """One gripper request, polled each step."""

    def __init__(self, request: Request, label: str, after_tick: Tick = lambda: None) -> None:
        self.request, self.label, self.after_tick = request, label, after_tick
        self.progress = 0
        self._aborted: str | None = None

    def step(self) -> JobResult | None:
        state = self.request.poll()
        if self._aborted is not None:
            return JobResult(False, f"{self.label}: aborted: {self._aborted}")
        if state is RequestState.PENDING:
            self.after_tick()
            return None
        self.progress = 100
        if state is RequestState.DONE:
            return JobResult(True, f"{self.label}: done")
        return JobResult(False, f"{self.label}: {self.request.error or state.value}")

    def recognitions(self) -> list[Recognition]:
        return []

    def abort(self, reason: str) -> None:
        self.request.cancel()
        self._aborted = reason


class ClimberJobs:
    """The jobs a ground station may start on one climbing robot (``skills.job``): the
    recognition and the mission run on its free gripper, in its clock."""

    def __init__(
        self,
        climber: Climber,
        model: TactileModel,
        clock: Callable[[], float],
        after_tick: Tick = lambda: None,
        mission: Mission | None = None,
    ) -> None:
        self.climber, self.model, self.clock = climber, model, clock
        self.after_tick, self._mission = after_tick, mission

    def recognise(self) -> RecogniseJob:
        free = FreeGripper(self.climber)
        return RecogniseJob(free, self.model, self.clock, self.after_tick)

    def mission(self) -> MissionJob:
        if self._mission is None:
            raise InputError("this robot has no mission to run")
        return MissionJob(self._mission, self.climber, self.model, self.clock, self.after_tick)

    def gripper(self, end: int, grab: bool) -> RequestJob:
        g = self.climber.gripper(end)
        request = g.grasp() if grab else g.release()
        return RequestJob(
            request, f"gripper {end + 1} {'grab' if grab else 'release'}", self.after_tick
        )
