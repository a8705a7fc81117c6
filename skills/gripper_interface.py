"""What a behaviour needs from a gripper: non-blocking requests it can poll and cancel.

The in-process simulator, the zenoh client and test doubles implement :class:`Gripper`, so
the same tree runs on all of them. A request is sent once, polled without blocking, and
cancelled when its behaviour is preempted; a cancelled grasp leaves the gripper open.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum
from typing import Protocol

from trusstouch.skills.tactile import Observation


class RequestState(Enum):
    PENDING = "pending"
    DONE = "done"
    FAILED = "failed"
    CANCELLED = "cancelled"


class Request(Protocol):
    def poll(self) -> RequestState:
        """The request's state now (never blocks)."""
        ...

    def cancel(self) -> None:
        """Stop the request; the gripper ends in a known state (a grasp ends open)."""
        ...

    @property
    def observation(self) -> Observation | None:
        """A finished grasp's reading."""
        ...

    @property
    def error(self) -> str | None:
        """Why a request failed (a fault, a dead driver)."""
        ...


class Gripper(Protocol):
    def grasp(self) -> Request:
        """Close on the member at the current angle-of-approach and read the pads."""
        ...

    def release(self) -> Request:
        """Open fully."""
        ...

    def rotate(self, shift_deg: float) -> Request:
        """Turn the (open) gripper about the member's axis by ``shift_deg``."""
        ...

    @property
    def holding(self) -> bool:
        """Whether the gripper is closed on a member."""
        ...


class ReachAware(Protocol):
    """A gripper on an arm that knows which turns about the member the truss leaves it."""

    def reachable_shifts(self) -> list[float]:
        """The rotations (degrees) the gripper can make from where it is."""
        ...


@dataclass
class TimedRequest:
    """A request that completes at ``done_at`` on ``clock``, then applies ``on_done``: the
    simulators' requests and the test doubles', in simulated time."""

    clock: Callable[[], float]
    done_at: float
    on_done: Callable[[], None] = field(default=lambda: None)
    on_cancel: Callable[[], None] = field(default=lambda: None)
    observation: Observation | None = None
    error: str | None = None
    state: RequestState = RequestState.PENDING

    def poll(self) -> RequestState:
        if self.state is RequestState.PENDING and self.clock() >= self.done_at:
            self.state = RequestState.FAILED if self.error else RequestState.DONE
            if self.state is RequestState.DONE:
                self.on_done()
        return self.state

    def cancel(self) -> None:
        if self.state is RequestState.PENDING:
            self.state = RequestState.CANCELLED
            self.on_cancel()
