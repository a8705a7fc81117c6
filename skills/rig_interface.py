"""What a dataset collection needs from a test rig: bring a member to an AoA before the
gripper grasps it. A turntable driver over zenoh and an operator who turns the member by
hand both implement :class:`Rig`."""

from __future__ import annotations

from typing import Literal, Protocol

from trusstouch.skills.catalogue import Member

AoaMode = Literal["turntable", "prompt"]


class PairSkipped(Exception):
    """The rig cannot present this pair (the operator said to skip it): its grasps are
    recorded as skipped with this reason."""


class CollectionStopped(Exception):
    """The rig (or its operator) stopped the collection: the finished pairs are kept, and
    rerunning the collection resumes it."""


class Rig(Protocol):
    name: str
    """The rig's name, recorded in the dataset's source."""
    mode: AoaMode

    def present(self, member: Member, aoa_deg: float) -> None:
        """Have ``member`` mounted and turned to ``aoa_deg`` (the gripper is open); raise
        :class:`PairSkipped` or :class:`CollectionStopped`, or ``ConnectionError`` for a
        rig that is gone."""
        ...
