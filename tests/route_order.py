"""How a climbed route is checked in the tests: the mission's members in order, with any
detour members the robot climbed between them."""

from __future__ import annotations

from collections.abc import Sequence


def climbs_in_order(climbed: Sequence[str], route: Sequence[str]) -> bool:
    """Whether ``climbed`` holds every member of ``route`` in order, ending on the last."""
    rest = iter(climbed)
    return bool(climbed) and climbed[-1] == route[-1] and all(m in rest for m in route)
