"""What the climbing skill needs from a biped climbing robot: two grippers, one of which
holds the robot (the arm's root), and an arm that places the free one on a member.

The simulator (``sim.climber``) and the zenoh client (``drivers.climber_client``) implement
:class:`Climber`; :class:`FreeGripper` lets the Recognise-beam subtree grasp with whichever
gripper is free now.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

from trusstouch.skills.climbing_safety import ClimbState
from trusstouch.skills.gripper_interface import Gripper, Request


class Climber(Protocol):
    @property
    def root(self) -> int:
        """The end (0 or 1) whose gripper holds the robot."""
        ...

    @property
    def state(self) -> ClimbState:
        """Which grippers hold, and which report a secure grasp."""
        ...

    def gripper(self, end: int) -> Gripper:
        """The gripper at ``end``. Opening the root is refused unless the other is secure."""
        ...

    def move_free(
        self,
        member: str,
        t: float,
        tolerance: float = 0.25,
        then: tuple[str, float] | None = None,
        onward: bool = False,
    ) -> Request:
        """Move the open free gripper to a hold on ``member`` within ``tolerance`` (a
        fraction of its length) of ``t`` along it, at an approach the arm reaches without
        touching the truss and from which the next step can start (to ``then``, member and
        t, when the route's next member is known). A hold from which ``then`` is out of
        reach is taken only when there is no other; with ``onward`` the move fails instead
        (the robot may shift its own hold first, and then try again)."""
        ...

    def shift_hold(self, toward: str, t: float) -> Request:
        """Move the open free gripper to another hold on the member the robot holds, chosen
        so that the step to ``toward`` (at ``t``) can start once the load is on it: how a
        climber shuffles along a member when the next one is out of reach from here."""
        ...

    def plan_route(
        self, goal: str, avoid: Sequence[tuple[str, str]] = ()
    ) -> list[tuple[str, float]] | None:
        """The holds (member, t) from the member the robot holds now (first) to ``goal``
        (last) on the tower's map, quickest first, never taking a step in ``avoid``; None
        when there is no such route."""
        ...

    def reachable_shifts(self) -> list[float]:
        """The rotations the free gripper can make about its member from where it is."""
        ...

    def hold_turns(self) -> list[float]:
        """The reachable rotations (``reachable_shifts``), best first for another try at a
        secure grasp: on a robot that load-tests, first those whose grasps carry the load
        of its pose there (its measure of the profile's capacity); then by how often a
        grasp at that approach is secure, the robot's own measure for the member's profile
        updated with the grasps made at that very hold on this climb (a grasp that slipped
        under load counts as not secure), then the smaller turn."""
        ...

    def planned_turn(self) -> float | None:
        """The turn that takes the free gripper back to the approach its move planned, when
        the hold the recognition's regrasps turned it to would leave the next step no start
        (the gripper left behind could not back off, or reach the next member, once the
        load is on this one); None when the hold it is at will do, or no turn gets back."""
        ...

    def map_member(self, member: str) -> str:
        """The catalogue profile the robot's map (the tower's drawings) gives ``member``."""
        ...

    @property
    def load_tests(self) -> bool:
        """Whether this robot load-tests a new grasp before the other gripper may open:
        then a grasp is secure only once it has carried the robot's load (``test_load``)."""
        ...

    def test_load(self) -> Request:
        """Shift the robot's load onto the free gripper's grasp in stages (``LOAD_STAGES``),
        both grippers holding, and watch it; the request fails "slipped under load: ..."
        at the first stage the grasp does not carry, and the load goes back to the old
        grasp. After the last stage the grasp reports secure."""
        ...


class FreeGripper:
    """The free end's gripper, whichever end that is now (a :class:`Gripper`)."""

    def __init__(self, climber: Climber) -> None:
        self.climber = climber

    def _free(self) -> Gripper:
        return self.climber.gripper(1 - self.climber.root)

    def grasp(self) -> Request:
        return self._free().grasp()

    def release(self) -> Request:
        return self._free().release()

    def rotate(self, shift_deg: float) -> Request:
        return self._free().rotate(shift_deg)

    @property
    def holding(self) -> bool:
        return self._free().holding

    def reachable_shifts(self) -> list[float]:
        return self.climber.reachable_shifts()
