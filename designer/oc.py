"""Optimality-criteria update for compliant mechanisms (gradient of either sign)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

DAMPING = 0.3
_FLOOR = 1e-10


def oc_update(
    x: NDArray[np.float64],
    gain: NDArray[np.float64],
    cost: NDArray[np.float64],
    budget: float,
    move: float,
) -> NDArray[np.float64]:
    """Next design in [0, 1] for maximising an objective with gradient ``gain`` under the
    linear constraint ``cost @ x <= budget`` (``cost`` > 0).

    x_new = x * max(ε, gain / (λ cost))^η, clipped to the move limit and to [0, 1], with the
    multiplier λ found by bisection so that the constraint holds with equality when it can;
    the floor ε lets a variable with a negative gain shrink at the move limit.
    """
    lower, upper = np.maximum(x - move, 0.0), np.minimum(x + move, 1.0)
    ratio = gain / cost
    # max(ε, ratio / λ)^η = max(ε^η, ratio^η λ^-η): the powers taken once, not per step
    floor = x * _FLOOR**DAMPING
    raised = x * np.maximum(ratio, 0.0) ** DAMPING

    def update(lam: float) -> NDArray[np.float64]:
        scaled: NDArray[np.float64] = np.maximum(floor, raised * lam**-DAMPING)
        return np.clip(scaled, lower, upper)

    # λ = scale ε raises the largest-gain variables by the move limit, λ = scale / ε lowers
    # all by it: bisect geometrically in between, to 1e-10 relative.
    scale = max(float(ratio.max()), np.finfo(float).tiny / _FLOOR)
    lo, hi = scale * _FLOOR, scale / _FLOOR
    while hi > lo * (1.0 + 1e-10):
        mid = math.sqrt(lo * hi)
        if cost @ update(mid) > budget:
            lo = mid
        else:
            hi = mid
    return update(hi)
