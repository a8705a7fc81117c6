"""How much load a grasp at each AoA of a profile carries, measured in the contact
simulation, so that the hold planner can weigh a hold's load before it commits to it.

The load tests of ``sim.holding`` carry two loads by friction: the force along the member
and the torque about it. For each profile the capacity of each is measured once per
process, lazily, on a 30° AoA grid (one grasp, each sign, a test load ramped to twice its
value), and a hold's use of the grasp is the sum of the two fractions (friction carries
both at once: a conservative, linear interaction). The planner prefers holds with room to
spare; the load test on the robot is still what decides.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from trusstouch.sim.grasp import GraspWorld
from trusstouch.sim.holding import HangLoad
from trusstouch.skills.catalogue import Member, aoa_grid, wrap_aoa

log = logging.getLogger(__name__)

STEP_DEG = 30.0
TEST_AXIAL_N = 20.0
TEST_TORQUE_NM = 5.0
"""Test loads: each is ramped to twice its value (``sim.holding.RAMP_TO``), so capacities
are measured up to 40 N and 10 N m: about twice the robot's weight along a leg, and past
its torque about a member it hangs from at a 0.37 m lever (7.2 N m about the default
tower's third-level diagonals), which some AoAs of a profile carry and others do not."""


@dataclass(frozen=True)
class Capacity:
    """What one grasp carried: along the member (N) and about it (N m), per sign."""

    axial_n: tuple[float, float]
    """Towards -axis, towards +axis."""
    torque_nm: tuple[float, float]
    """Clockwise, anticlockwise about +axis."""

    def use(self, load: HangLoad) -> float:
        """The fraction of this grasp's capacity ``load`` takes (over 1: it slips)."""
        axial = self.axial_n[load.axial_n > 0]
        torque = self.torque_nm[load.torque_nm > 0]
        return abs(load.axial_n) / max(axial, 1e-6) + abs(load.torque_nm) / max(torque, 1e-6)


_MEASURED: dict[tuple[str, str, str], dict[float, Capacity]] = {}
"""(gripper sha256, settings, member id) -> AoA -> capacity, shared by every planner."""


class LoadCapacity:
    """The load capacity per profile and AoA for ``world``'s gripper."""

    def __init__(self, world: GraspWorld) -> None:
        self.world = world

    def table(self, member: Member) -> dict[float, Capacity]:
        """AoA on the 30° grid -> the capacity of a grasp there."""
        key = (self.world.gripper.sha256, repr(self.world.settings), member.id)
        if key not in _MEASURED:
            _MEASURED[key] = self._measure(member)
        return _MEASURED[key]

    def use(self, member: Member, aoa_deg: float, load: HangLoad) -> float:
        """The fraction of a grasp's capacity ``load`` takes at ``aoa_deg``: the larger of
        the two grid AoAs either side (an approach lands within a few degrees of its aim,
        and the capacity changes abruptly between angles)."""
        below = STEP_DEG * np.floor(aoa_deg / STEP_DEG)
        table = self.table(member)
        return max(table[float(wrap_aoa(a))].use(load) for a in (below, below + STEP_DEG))

    def _measure(self, member: Member) -> dict[float, Capacity]:
        out: dict[float, Capacity] = {}
        for aoa in aoa_grid(STEP_DEG):
            held = []
            for k, load in enumerate(
                (
                    HangLoad(-TEST_AXIAL_N, 0.0),
                    HangLoad(TEST_AXIAL_N, 0.0),
                    HangLoad(0.0, -TEST_TORQUE_NM),
                    HangLoad(0.0, TEST_TORQUE_NM),
                )
            ):
                self.world.grasp(member, float(aoa), np.random.SeedSequence([k, 7411]))
                held.append(self.world.load_test(load).margin)
            out[float(aoa)] = Capacity(
                (held[0] * TEST_AXIAL_N, held[1] * TEST_AXIAL_N),
                (held[2] * TEST_TORQUE_NM, held[3] * TEST_TORQUE_NM),
            )
        log.info(
            "%s: load capacity on the %.0f deg grid: median %.1f N along, %.2f N m about",
            member.id,
            STEP_DEG,
            float(np.median([min(c.axial_n) for c in out.values()])),
            float(np.median([min(c.torque_nm) for c in out.values()])),
        )
        return out
