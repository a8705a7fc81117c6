"""The in-process simulated gripper behind the :class:`Gripper` interface.

Requests take simulated time: a grasp lasts as long as its closing took in PyBullet, a
release 0.3 s, a rotation 90 deg/s. The clock is advanced by whoever ticks the tree, so
timeouts and durations are in simulated time and a run is reproducible.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from trusstouch.sim.grasp import GraspWorld
from trusstouch.skills.catalogue import Member, wrap_aoa
from trusstouch.skills.errors import InputError
from trusstouch.skills.gripper_interface import TimedRequest

RELEASE_S = 0.3
ROTATE_DEG_PER_S = 90.0


class SimClock:
    """Simulated seconds, advanced explicitly (one tick at a time)."""

    def __init__(self, now: float = 0.0) -> None:
        self.now = now

    def __call__(self) -> float:
        return self.now

    def advance(self, dt: float) -> None:
        self.now += dt


@dataclass
class SimMember:
    """A member in the simulated world, and the gripper's true angle-of-approach to it."""

    member: Member
    aoa_deg: float


class SimGripper:
    """Grasps the world's current member at the current AoA; rotations change the AoA."""

    def __init__(
        self,
        world: GraspWorld,
        members: Sequence[SimMember],
        clock: Callable[[], float],
        seed: int = 0,
    ) -> None:
        if not members:
            raise InputError("the simulated world needs at least one member")
        self.world = world
        self.members = list(members)
        self.clock = clock
        self.seed = seed
        self.index = 0
        self.aoa_deg = float(wrap_aoa(members[0].aoa_deg))
        self._holding = False
        self._grasps = 0

    @property
    def holding(self) -> bool:
        return self._holding

    @property
    def member(self) -> Member:
        return self.members[self.index].member

    def set_world(self, members: Sequence[SimMember]) -> None:
        """Replace the world's members (the gripper must be open); start at the first."""
        if not members:
            raise InputError("the simulated world needs at least one member")
        self.members = list(members)
        self.move_to(0)

    def set_aoa(self, aoa_deg: float) -> None:
        """Place the open gripper at ``aoa_deg`` to the current member."""
        if self._holding:
            raise RuntimeError("cannot move while holding a member")
        self.aoa_deg = float(wrap_aoa(aoa_deg))

    def move_to(self, index: int) -> None:
        """Put the gripper, open, at member ``index`` at its starting AoA."""
        if self._holding:
            raise RuntimeError("cannot move while holding a member")
        self.index = index
        self.aoa_deg = float(wrap_aoa(self.members[index].aoa_deg))

    def grasp(self) -> TimedRequest:
        now = self.clock()
        if self._holding:
            return TimedRequest(self.clock, now, error="already holding: release first")
        seed = np.random.SeedSequence([self.seed, self.index, self._grasps])
        self._grasps += 1
        obs = self.world.grasp(self.member, self.aoa_deg, seed)

        def closed() -> None:
            self._holding = True

        def opened() -> None:
            self._holding = False  # a cancelled grasp backs off open: a known state

        return TimedRequest(
            self.clock,
            now + (obs.sim_time_s or 0.0),
            on_done=closed,
            on_cancel=opened,
            observation=obs,
        )

    def release(self) -> TimedRequest:
        def opened() -> None:
            self._holding = False

        return TimedRequest(self.clock, self.clock() + RELEASE_S, on_done=opened)

    def rotate(self, shift_deg: float) -> TimedRequest:
        if self._holding:
            return TimedRequest(self.clock, self.clock(), error="cannot rotate while holding")

        def turned() -> None:
            self.aoa_deg = float(wrap_aoa(self.aoa_deg + shift_deg))

        # A cancelled rotation is taken as not made: the arm returns to its start pose.
        return TimedRequest(
            self.clock, self.clock() + abs(shift_deg) / ROTATE_DEG_PER_S, on_done=turned
        )
