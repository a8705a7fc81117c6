"""MMA on small constrained problems with known optima."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.optimize import minimize

from trusstouch.designer.mma import MMAState, mma_step

CENTRES = np.array([[5.0, 2.0, 1.0], [3.0, 4.0, 3.0]])


Objective = Callable[[np.ndarray], tuple[float, np.ndarray]]
Constraints = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


def _run(
    objective: Objective,
    constraints: Constraints,
    x0: np.ndarray,
    lo: float,
    hi: float,
    iterations: int,
) -> np.ndarray:
    """``iterations`` MMA steps from ``x0`` within [lo, hi] (no move limit beyond it)."""
    x, state = x0.copy(), MMAState.start(x0)
    for _ in range(iterations):
        _, g0 = objective(x)
        f, g = constraints(x)
        x, state = mma_step(state, x, g0, f, g, np.full_like(x, lo), np.full_like(x, hi), hi - lo)
    return x


def test_svanberg_two_spheres() -> None:
    """min |x|² inside two spheres of radius 3 (Svanberg's toy problem, m = 2)."""

    def objective(x: np.ndarray) -> tuple[float, np.ndarray]:
        return float(x @ x), 2 * x

    def constraints(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        d = x - CENTRES
        return np.sum(d * d, axis=1) - 9.0, 2 * d

    x = _run(objective, constraints, np.array([4.0, 3.0, 2.0]), 0.0, 5.0, 30)
    reference = minimize(
        lambda v: v @ v,
        [4.0, 3.0, 2.0],
        method="SLSQP",
        bounds=[(0, 5)] * 3,
        constraints=[
            {"type": "ineq", "fun": lambda v, c=c: 9 - (v - c) @ (v - c)} for c in CENTRES
        ],
        tol=1e-12,
    )
    np.testing.assert_allclose(x, reference.x, atol=1e-6)
    np.testing.assert_allclose(x, [2.0175, 1.7800, 1.2375], atol=1e-4)
    assert np.all(constraints(x)[0] < 1e-6)


def test_reciprocal_constraint_closed_form() -> None:
    """min x1 + x2 s.t. 1/x1 + 1/x2 <= 1: the optimum is (2, 2)."""

    def objective(x: np.ndarray) -> tuple[float, np.ndarray]:
        return float(x.sum()), np.ones(2)

    def constraints(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.array([1 / x[0] + 1 / x[1] - 1.0]), np.array([[-1 / x[0] ** 2, -1 / x[1] ** 2]])

    x = _run(objective, constraints, np.array([5.0, 1.5]), 1.1, 10.0, 40)
    np.testing.assert_allclose(x, [2.0, 2.0], atol=1e-5)


def test_inactive_constraint_and_bounds() -> None:
    """min (x - 3)² over [0, 2] with a slack constraint: the bound x = 2 binds."""

    def objective(x: np.ndarray) -> tuple[float, np.ndarray]:
        return float(((x - 3.0) ** 2).sum()), 2 * (x - 3.0)

    def constraints(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.array([x.sum() - 10.0]), np.ones((1, x.size))

    x = _run(objective, constraints, np.array([0.5, 1.0]), 0.0, 2.0, 20)
    np.testing.assert_allclose(x, [2.0, 2.0], atol=1e-6)
