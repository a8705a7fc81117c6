"""The climbing robot's first rule: a gripper that holds the robot is never opened unless
the other one reports a secure grasp. Pure decisions, shared by the behaviour tree and the
ground-station link."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trusstouch.skills.tactile import Observation


@dataclass(frozen=True)
class SecureGraspCriteria:
    """When a grasp may carry the robot: the actuator stalled on the member (it did not run
    to the end of its stroke) and enough pads on both fingers press on it."""

    stroke_mm: float = 85.0
    stall_margin_mm: float = 3.0
    pad_counts: int = 150
    """ADC counts (~0.5 N on an FSR 400 through 10 kOhm) for a pad to count as pressing."""
    pads_per_finger: int = 1
    min_pads: int = 3


def secure_grasp(
    obs: Observation, fsr_names: tuple[str, ...], criteria: SecureGraspCriteria | None = None
) -> tuple[bool, str]:
    """Whether ``obs`` is a grasp that may hold the robot, and why (or why not)."""
    c = criteria or SecureGraspCriteria()
    fsr = np.asarray(obs.fsr, dtype=np.float64)
    if not np.isfinite(fsr).all():
        return False, "sensor fault: non-finite FSR reading"
    if (fsr < 0).any():
        return False, "sensor fault: an FSR reads below zero (open wire)"
    stall = float(np.asarray(obs.encoder_mm)[1])
    if not np.isfinite(stall) or stall >= c.stroke_mm - c.stall_margin_mm:
        return False, f"no stall: the actuator ran to {stall:.1f} of {c.stroke_mm:.0f} mm"
    pressing = {n for n, v in zip(fsr_names, fsr, strict=True) if v >= c.pad_counts}
    left = sum(n.startswith("left") for n in pressing)
    right = sum(n.startswith("right") for n in pressing)
    if len(pressing) < c.min_pads or min(left, right) < c.pads_per_finger:
        return False, (
            f"weak grasp: {len(pressing)} pads pressing ({left} left, {right} right), "
            f"need {c.min_pads} with {c.pads_per_finger} per finger"
        )
    return True, f"secure: {len(pressing)} pads pressing, stalled at {stall:.1f} mm"


LOAD_STAGES = (0.3, 1.0)
"""A load test shifts these fractions of the robot's load onto a new grasp in turn, both
grippers holding: a grasp that slips at the first stage has slipped under a load the old
grasp still carries (as a climber weights a new hold before trusting it)."""


@dataclass
class ClimbState:
    """What the safety rule needs to know of the two grippers."""

    holding: tuple[bool, bool] = (False, False)
    secure: tuple[bool, bool] = (False, False)

    def may_open(self, gripper: int) -> tuple[bool, str]:
        """Whether gripper 0 or 1 may open now, and why not."""
        other = 1 - gripper
        if not self.holding[gripper]:
            return True, "not holding"
        if self.holding[other] and self.secure[other]:
            return True, f"gripper {other} holds securely"
        return False, (
            f"denied: gripper {gripper} holds the robot and gripper {other} "
            "does not report a secure grasp"
        )

    def invariant(self) -> bool:
        """Never both open once climbing (at least one gripper holds)."""
        return self.holding[0] or self.holding[1]
