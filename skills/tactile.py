"""Tactile observations: what one grasp tells, and the sensor layout it is read through."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from trusstouch.skills.errors import InputError

ENCODER_NAMES = ("stroke_contact_mm", "stroke_stall_mm", "stroke_final_mm")
"""Actuator encoder readings of a grasp: at first finger contact, at stall, at the end."""


class SensorFault(ValueError):
    """A tactile frame that cannot be trusted (NaN, out of range, wrong length)."""


@dataclass(frozen=True)
class SensorLayout:
    """Which sensors a grasp's vectors hold, in order: what a model and a dataset must share."""

    fsr_names: tuple[str, ...]
    encoder_names: tuple[str, ...] = ENCODER_NAMES
    adc_max: int = 1023

    @property
    def n_fsr(self) -> int:
        return len(self.fsr_names)

    def as_dict(self) -> dict[str, object]:
        return {
            "fsr_names": list(self.fsr_names),
            "encoder_names": list(self.encoder_names),
            "adc_max": self.adc_max,
        }

    @classmethod
    def from_dict(cls, d: dict[str, object]) -> SensorLayout:
        fsr, enc, adc = d.get("fsr_names"), d.get("encoder_names"), d.get("adc_max")
        if not isinstance(fsr, list) or not isinstance(enc, list) or not isinstance(adc, int):
            raise InputError(f"not a sensor layout: {d!r}")
        return cls(tuple(map(str, fsr)), tuple(map(str, enc)), adc)


@dataclass(frozen=True)
class Observation:
    """One grasp: FSR counts, encoder strokes and, in simulation, the ground truth."""

    fsr: NDArray[np.int16]
    encoder_mm: NDArray[np.float32]
    member: str | None = None
    aoa_deg: float | None = None
    """The commanded AoA (the class label); ``true_aoa_deg`` includes the pose error."""
    true_aoa_deg: float | None = None
    lateral_mm: float | None = None
    axial_mm: float | None = None
    force_n: NDArray[np.float32] | None = None
    sim_time_s: float | None = None
    series: NDArray[np.float32] | None = None
    """Closing series, one row a sample: time s, stroke mm, then each pad's force N."""
    load_margin: float | None = None
    """In simulation with a load test: the largest fraction of the robot's load the grasp
    held (up to 2), and the palm's slip (mm) and turn (deg) on the member at the full load
    or where it let go."""
    load_slip_mm: float | None = None
    load_rotation_deg: float | None = None
    load_pad_drop: float | None = None
    """What the robot sees of the load test at the full load: the drop of the summed pad
    force, the largest change of one pad (both over the summed force unloaded), and the
    encoder's change (mm)."""
    load_pad_shift: float | None = None
    load_stroke_change_mm: float | None = None

    def validate(self, layout: SensorLayout) -> None:
        """Raise :class:`SensorFault` naming what is wrong with this frame, if anything."""
        fsr = np.asarray(self.fsr, dtype=np.float64)
        enc = np.asarray(self.encoder_mm, dtype=np.float64)
        if fsr.shape != (layout.n_fsr,):
            raise SensorFault(f"FSR frame has {fsr.size} values, layout has {layout.n_fsr}")
        if enc.shape != (len(layout.encoder_names),):
            raise SensorFault(
                f"encoder frame has {enc.size} values, layout has {len(layout.encoder_names)}"
            )
        if not np.isfinite(fsr).all():
            bad = [layout.fsr_names[i] for i in np.flatnonzero(~np.isfinite(fsr))]
            raise SensorFault(f"FSR frame has non-finite readings on {bad}")
        if not np.isfinite(enc).all():
            raise SensorFault("encoder frame has non-finite readings")
        out = (fsr < 0) | (fsr > layout.adc_max)
        if out.any():
            bad = [layout.fsr_names[i] for i in np.flatnonzero(out)]
            raise SensorFault(f"FSR readings outside 0..{layout.adc_max} on {bad}")
