"""Svanberg's Method of Moving Asymptotes (MMA), as in his 2007 notes "MMA and GCMMA".

Solves min f0(x) s.t. f_i(x) <= 0 (i = 1..m), xmin <= x <= xmax, one convex separable
approximation per iteration, through the standard form with artificial variables y, z:
min f0 + a0 z + Σ (c_i y_i + d_i y_i² / 2) s.t. f_i - a_i z - y_i <= 0, y, z >= 0,
with a0 = 1, a_i = 0, c_i = 1000, d_i = 1, so that y = z = 0 at a feasible optimum.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from trusstouch.designer.mma_subproblem import Subproblem, solve_subproblem

S_INIT, S_INCREASE, S_DECREASE = 0.5, 1.2, 0.7
_ALBEFA = 0.1  # the move bounds stay this fraction of the way from the asymptotes
_RAA0 = 1e-5


@dataclass(frozen=True)
class MMAState:
    """What MMA carries between iterations: the two previous iterates and the asymptotes."""

    iteration: int
    xold1: NDArray[np.float64]
    xold2: NDArray[np.float64]
    low: NDArray[np.float64]
    upp: NDArray[np.float64]

    @classmethod
    def start(cls, x: NDArray[np.float64]) -> MMAState:
        return cls(0, x.copy(), x.copy(), x.copy(), x.copy())


def _asymptotes(
    state: MMAState, x: NDArray[np.float64], span: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Asymptotes widened where the iterates move steadily, narrowed where they oscillate."""
    if state.iteration < 2:
        return x - S_INIT * span, x + S_INIT * span
    trend = (x - state.xold1) * (state.xold1 - state.xold2)
    gamma = np.where(trend > 0, S_INCREASE, np.where(trend < 0, S_DECREASE, 1.0))
    low = x - gamma * (state.xold1 - state.low)
    upp = x + gamma * (state.upp - state.xold1)
    low = np.clip(low, x - 10.0 * span, x - 0.01 * span)
    upp = np.clip(upp, x + 0.01 * span, x + 10.0 * span)
    return low, upp


def mma_step(
    state: MMAState,
    x: NDArray[np.float64],
    f0_grad: NDArray[np.float64],
    f: NDArray[np.float64],
    f_grad: NDArray[np.float64],
    xmin: NDArray[np.float64],
    xmax: NDArray[np.float64],
    move: float,
) -> tuple[NDArray[np.float64], MMAState]:
    """One MMA iteration at ``x``: the next iterate and state.

    ``f0_grad`` (n) is the objective's gradient, ``f`` (m) and ``f_grad`` (m, n) the
    constraint values and gradients; ``move`` bounds |x_new - x| per variable.
    """
    span = np.maximum(xmax - xmin, 1e-5)
    low, upp = _asymptotes(state, x, span)
    alpha = np.maximum.reduce([xmin, low + _ALBEFA * (x - low), x - move])
    beta = np.minimum.reduce([xmax, upp - _ALBEFA * (upp - x), x + move])
    ux2, xl2 = (upp - x) ** 2, (x - low) ** 2

    def terms(grad: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        pos, neg = np.maximum(grad, 0.0), np.maximum(-grad, 0.0)
        extra = 0.001 * (pos + neg) + _RAA0 / span
        return ux2 * (pos + extra), xl2 * (neg + extra)

    p0, q0 = terms(f0_grad)
    p, q = terms(f_grad)
    b = p @ (1.0 / (upp - x)) + q @ (1.0 / (x - low)) - f
    m = len(f)
    sub = Subproblem(
        low, upp, alpha, beta, p0, q0, p, q, b, np.zeros(m), np.full(m, 1000.0), np.ones(m)
    )
    x_new = solve_subproblem(sub)
    return x_new, MMAState(state.iteration + 1, x.copy(), state.xold1, low, upp)
