"""A scripted test double of the :class:`Gripper` interface, for tests and dry runs.

Each grasp answers with the next scripted step: an observation (after a delay), an error, or
silence (a driver that never answers). Release and rotate succeed after their delays.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

from trusstouch.skills.gripper_interface import TimedRequest
from trusstouch.skills.tactile import Observation

NEVER = float("inf")


@dataclass(frozen=True)
class Step:
    observation: Observation | None = None
    error: str | None = None
    delay_s: float = 0.2
    """How long the grasp takes; ``NEVER`` for a driver that has died."""


class ScriptedGripper:
    """Grasps follow ``script`` in order (the last step repeats)."""

    def __init__(
        self, script: Iterable[Step], clock: Callable[[], float], motion_s: float = 0.1
    ) -> None:
        self.script = list(script)
        if not self.script:
            raise ValueError("a script needs at least one step")
        self.clock = clock
        self.motion_s = motion_s
        self.grasps = 0
        self.rotations: list[float] = []
        self._holding = False
        self.cancelled: list[str] = []

    @property
    def holding(self) -> bool:
        return self._holding

    def _request(
        self, op: str, delay: float, on_done: Callable[[], None], step: Step | None = None
    ) -> TimedRequest:
        def cancelled() -> None:
            self.cancelled.append(op)
            if op == "grasp":
                self._holding = False

        return TimedRequest(
            self.clock,
            self.clock() + delay,
            on_done=on_done,
            on_cancel=cancelled,
            observation=step.observation if step else None,
            error=step.error if step else None,
        )

    def grasp(self) -> TimedRequest:
        step = self.script[min(self.grasps, len(self.script) - 1)]
        self.grasps += 1

        def closed() -> None:
            self._holding = True

        return self._request("grasp", step.delay_s, closed, step)

    def release(self) -> TimedRequest:
        def opened() -> None:
            self._holding = False

        return self._request("release", self.motion_s, opened)

    def rotate(self, shift_deg: float) -> TimedRequest:
        def turned() -> None:
            self.rotations.append(shift_deg)

        return self._request("rotate", self.motion_s, turned)
