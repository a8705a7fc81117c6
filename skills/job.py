"""Long actions a link starts on command (a recognition, a mission, a gripper action) and
runs a step at a time from its own loop, so that the link keeps answering while they run."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable


@dataclass(frozen=True)
class Recognition:
    """A member recognised by touch: what the ground station is told."""

    member: str
    aoa_deg: float
    confidence: float
    grasps: int
    at: str = ""
    """The tower member it was recognised on (a mission step), or "" on its own."""
    step: int = 0
    """The mission step (1-based), or 0 for a recognition on its own."""

    def text(self) -> str:
        where = f"{self.at}: " if self.at else ""
        return (
            f"{where}{self.member} at {self.aoa_deg:+.0f} deg p={self.confidence:.3f} "
            f"{self.grasps} grasps"
        )


@dataclass(frozen=True)
class JobResult:
    ok: bool
    text: str


class Job(Protocol):
    """``step()`` advances the action by one tick: None while it runs (``progress`` is
    0-100), then its result. ``recognitions()`` gives those made since the last call."""

    progress: int

    def step(self) -> JobResult | None: ...

    def recognitions(self) -> list[Recognition]: ...

    def abort(self, reason: str) -> None:
        """Stop now, leaving the grippers in a known state; the next step gives the result."""
        ...


@runtime_checkable
class Pausable(Job, Protocol):
    paused: bool
    """While set, ``step()`` holds the action between ticks."""


class JobFactory(Protocol):
    """The jobs a ground station may start on a climbing robot."""

    def recognise(self) -> Job:
        """Recognise the member in the free gripper."""
        ...

    def mission(self) -> Pausable:
        """Run the robot's mission from where it is; ValueError when it has none."""
        ...

    def gripper(self, end: int, grab: bool) -> Job:
        """Close (``grab``) or open the gripper at ``end``. The caller checks the safety rule
        first; the robot refuses an unsafe opening regardless."""
        ...
