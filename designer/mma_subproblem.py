"""MMA's convex subproblem, solved by a primal-dual interior-point method (Svanberg's
"subsolv"): Newton steps on the relaxed KKT conditions with the barrier ε shrunk tenfold
until it falls below 1e-7."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

_EPS_MIN = 1e-7
_NEWTON_STEPS = 200
_HALVINGS = 50


@dataclass(frozen=True)
class Subproblem:
    """min Σ_j p0_j/(upp_j - x_j) + q0_j/(x_j - low_j) + z + Σ_i c_i y_i + d_i y_i²/2
    s.t. Σ_j P_ij/(upp_j - x_j) + Q_ij/(x_j - low_j) - a_i z - y_i <= b_i,
    alpha <= x <= beta, y >= 0, z >= 0."""

    low: NDArray[np.float64]
    upp: NDArray[np.float64]
    alpha: NDArray[np.float64]
    beta: NDArray[np.float64]
    p0: NDArray[np.float64]
    q0: NDArray[np.float64]
    p: NDArray[np.float64]
    q: NDArray[np.float64]
    b: NDArray[np.float64]
    a: NDArray[np.float64]
    c: NDArray[np.float64]
    d: NDArray[np.float64]


@dataclass(frozen=True)
class _Point:
    """Primal (x, y, z, s) and dual (lam, xsi, eta, mu, zet) variables; s are the slacks."""

    x: NDArray[np.float64]
    y: NDArray[np.float64]
    z: float
    lam: NDArray[np.float64]
    xsi: NDArray[np.float64]
    eta: NDArray[np.float64]
    mu: NDArray[np.float64]
    zet: float
    s: NDArray[np.float64]

    def moved(self, step: _Point, t: float) -> _Point:
        return _Point(
            self.x + t * step.x,
            self.y + t * step.y,
            self.z + t * step.z,
            self.lam + t * step.lam,
            self.xsi + t * step.xsi,
            self.eta + t * step.eta,
            self.mu + t * step.mu,
            self.zet + t * step.zet,
            self.s + t * step.s,
        )


def _residual(sp: Subproblem, v: _Point, eps: float) -> NDArray[np.float64]:
    """The relaxed KKT residuals, stacked."""
    ux, xl = sp.upp - v.x, v.x - sp.low
    plam, qlam = sp.p0 + sp.p.T @ v.lam, sp.q0 + sp.q.T @ v.lam
    g = sp.p @ (1.0 / ux) + sp.q @ (1.0 / xl)
    return np.concatenate(
        (
            plam / ux**2 - qlam / xl**2 - v.xsi + v.eta,
            sp.c + sp.d * v.y - v.mu - v.lam,
            [1.0 - v.zet - sp.a @ v.lam],
            g - sp.a * v.z - v.y + v.s - sp.b,
            v.xsi * (v.x - sp.alpha) - eps,
            v.eta * (sp.beta - v.x) - eps,
            v.mu * v.y - eps,
            [v.zet * v.z - eps],
            v.lam * v.s - eps,
        )
    )


def _newton(sp: Subproblem, v: _Point, eps: float) -> _Point:
    """Newton direction, eliminated down to an (m + 1) system in (dlam, dz)."""
    ux, xl = sp.upp - v.x, v.x - sp.low
    xa, bx = v.x - sp.alpha, sp.beta - v.x
    plam, qlam = sp.p0 + sp.p.T @ v.lam, sp.q0 + sp.q.T @ v.lam
    g = sp.p @ (1.0 / ux) + sp.q @ (1.0 / xl)
    gg = sp.p / ux**2 - sp.q / xl**2
    delx = plam / ux**2 - qlam / xl**2 - eps / xa + eps / bx
    dely = sp.c + sp.d * v.y - v.lam - eps / v.y
    delz = 1.0 - sp.a @ v.lam - eps / v.z
    dellam = g - sp.a * v.z - v.y - sp.b + eps / v.lam
    diagx = 2.0 * plam / ux**3 + 2.0 * qlam / xl**3 + v.xsi / xa + v.eta / bx
    diagy = sp.d + v.mu / v.y
    m = len(sp.b)
    matrix = np.empty((m + 1, m + 1))
    matrix[:m, :m] = (gg / diagx) @ gg.T + np.diag(v.s / v.lam + 1.0 / diagy)
    matrix[:m, m] = matrix[m, :m] = sp.a
    matrix[m, m] = -v.zet / v.z
    rhs = np.concatenate((dellam + dely / diagy - gg @ (delx / diagx), [delz]))
    solution = np.asarray(np.linalg.solve(matrix, rhs), dtype=np.float64)
    dlam, dz = solution[:m], float(solution[m])
    dx = -(delx + gg.T @ dlam) / diagx
    dy = (dlam - dely) / diagy
    return _Point(
        dx,
        dy,
        dz,
        dlam,
        -v.xsi + eps / xa - v.xsi * dx / xa,
        -v.eta + eps / bx + v.eta * dx / bx,
        -v.mu + eps / v.y - v.mu * dy / v.y,
        -v.zet + eps / v.z - v.zet * dz / v.z,
        -v.s + eps / v.lam - v.s * dlam / v.lam,
    )


def _max_step(sp: Subproblem, v: _Point, d: _Point) -> float:
    """Largest step (<= 1) keeping every positive variable and x - alpha, beta - x positive
    with a 1 % margin."""
    ratios = [
        -1.01 * d.x / (v.x - sp.alpha),
        1.01 * d.x / (sp.beta - v.x),
        -1.01
        * np.concatenate((d.y, [d.z], d.lam, d.xsi, d.eta, d.mu, [d.zet], d.s))
        / np.concatenate((v.y, [v.z], v.lam, v.xsi, v.eta, v.mu, [v.zet], v.s)),
    ]
    return 1.0 / max(1.0, *(float(r.max()) for r in ratios))


def solve_subproblem(sp: Subproblem) -> NDArray[np.float64]:
    """The subproblem's minimiser x."""
    m = len(sp.b)
    x = 0.5 * (sp.alpha + sp.beta)
    v = _Point(
        x,
        np.ones(m),
        1.0,
        np.ones(m),
        np.maximum(1.0, 1.0 / (x - sp.alpha)),
        np.maximum(1.0, 1.0 / (sp.beta - x)),
        np.maximum(1.0, 0.5 * sp.c),
        1.0,
        np.ones(m),
    )
    eps = 1.0
    while eps > _EPS_MIN:
        res = _residual(sp, v, eps)
        for _ in range(_NEWTON_STEPS):
            if np.abs(res).max() <= 0.9 * eps:
                break
            d = _newton(sp, v, eps)
            t = _max_step(sp, v, d)
            norm = np.linalg.norm(res)
            for _ in range(_HALVINGS):
                trial = v.moved(d, t)
                trial_res = _residual(sp, trial, eps)
                if np.linalg.norm(trial_res) < norm:
                    break
                t /= 2.0
            v, res = trial, trial_res
        eps *= 0.1
    return v.x
