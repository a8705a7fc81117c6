"""How often a grasp at each AoA of a profile is secure, measured in the contact simulation.

The hold planner prefers approaches whose grasps hold: a gripper closing on an angle's
toe, say, may stall with one finger off the member. For each profile the rate is measured
once per process, lazily, on the AoA grid (a few grasps each, with the simulator's pose
jitter) and kept for every later step and mission with the same gripper.
"""

from __future__ import annotations

import logging

import numpy as np

from trusstouch.sim.grasp import GraspWorld
from trusstouch.skills.catalogue import Member, aoa_grid, wrap_aoa
from trusstouch.skills.climbing_safety import secure_grasp

log = logging.getLogger(__name__)

GRASPS_PER_AOA = 1
STEP_DEG = 10.0
_MEASURED: dict[tuple[str, str, str], dict[float, float]] = {}
"""(gripper sha256, settings, member id) -> AoA -> rate, shared by every planner."""


class SecureRates:
    """The secure-grasp rate per profile and AoA for ``world``'s gripper."""

    def __init__(self, world: GraspWorld, grasps_per_aoa: int = GRASPS_PER_AOA) -> None:
        self.world, self.grasps = world, grasps_per_aoa

    def table(self, member: Member) -> dict[float, float]:
        """AoA on the 10° grid -> the fraction of secure grasps there."""
        key = (self.world.gripper.sha256, repr(self.world.settings), member.id)
        if key not in _MEASURED:
            _MEASURED[key] = self._measure(member)
        return _MEASURED[key]

    def rate(self, member: Member, aoa_deg: float) -> float:
        """The rate about the grid AoA nearest ``aoa_deg`` (it and its two neighbours: an
        approach lands within a few degrees of where it aims)."""
        grid = STEP_DEG * round(aoa_deg / STEP_DEG)
        table = self.table(member)
        return float(np.mean([table[float(wrap_aoa(grid + d))] for d in (-STEP_DEG, 0, STEP_DEG)]))

    def _measure(self, member: Member) -> dict[float, float]:
        names = self.world.gripper.pad_names
        out: dict[float, float] = {}
        for aoa in aoa_grid(STEP_DEG):
            ok = 0
            for k in range(self.grasps):
                obs = self.world.grasp(member, float(aoa), np.random.SeedSequence([k, 5077]))
                ok += secure_grasp(obs, names)[0]
            out[float(aoa)] = ok / self.grasps
        held = sum(v > 0 for v in out.values())
        log.info("%s: secure grasps at %d of %d AoAs", member.id, held, len(out))
        return out
