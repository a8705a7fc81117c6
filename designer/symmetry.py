"""Mirroring a half-model design back to the full domain."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from trusstouch.designer.optimise import Design
from trusstouch.designer.problem import AXES


def full_density(design: Design) -> NDArray[np.float64]:
    """The densities over the full domain: the half model and its mirror image across the
    symmetry plane (the design itself when it has no symmetry plane)."""
    symmetry = design.problem.symmetry
    x = design.densities
    if symmetry is None:
        return x.copy()
    axis = AXES.index(symmetry.axis)
    mirror = np.flip(x, axis=axis)
    halves = (mirror, x) if symmetry.side == "min" else (x, mirror)
    return np.concatenate(halves, axis=axis)
