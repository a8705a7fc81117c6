"""What mgcg's tolerance, and in 3D its coarse levels from the previous matrix (the lag),
do to a design: the standard grippers designed for 200 iterations at several relative
residuals, each compared with a reference design. Prints; asserts nothing.

    python bench/bench_tolerance.py [--dims 2 3]

The reference is the direct solver in 2D (where mgcg does not lag) and mgcg at 1e-6
without the lag in 3D (a direct 3D run takes minutes). For each run: the wall time, u_out
and its difference from the reference's, the share of elements on the same side of 0.5
(solid or void), the mean |Δx|, and the mean CG iterations of the state and adjoint solves.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from trusstouch.designer import linsolve
from trusstouch.designer.cases import gripper_finger
from trusstouch.designer.multigrid import MultigridFactor
from trusstouch.designer.optimise import Design, optimise

TOLERANCES = (1e-6, 1e-5, 1e-4)


def design(dim: int, solver: str, rtol: float, lag: bool) -> tuple[Design, float, str]:
    """The 200-iteration design on ``solver`` with mgcg at ``rtol`` (lagging or not), its
    wall time and its solves' mean CG iterations (state, adjoint)."""
    defaults = linsolve.MGCG_RTOL, linsolve.MGCG_LAG, MultigridFactor.solve
    counts: list[tuple[int, ...]] = []

    def counted(self: MultigridFactor, *args: Any, **kwargs: Any) -> Any:
        x = defaults[2](self, *args, **kwargs)
        counts.append(self.iterations)
        return x

    linsolve.MGCG_RTOL, linsolve.MGCG_LAG = rtol, lag
    MultigridFactor.solve = counted  # type: ignore[method-assign]
    try:
        start = time.perf_counter()
        result = optimise(gripper_finger(dim=dim, max_iter=200, tol=0.0), solver=solver)
        seconds = time.perf_counter() - start
    finally:
        linsolve.MGCG_RTOL, linsolve.MGCG_LAG, MultigridFactor.solve = defaults  # type: ignore[method-assign]
    its = "/".join(f"{m:.2f}" for m in np.mean(counts, axis=0)) if counts else "-"
    return result, seconds, its


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dims", type=int, nargs="+", choices=[2, 3], default=[2, 3])
    args = parser.parse_args()
    for dim in args.dims:
        if dim == 2:
            runs = [("direct", "direct", 0.0, False)]
            runs += [(f"mgcg {rtol:.0e}", "mgcg", rtol, False) for rtol in TOLERANCES]
        else:
            runs = [("mgcg 1e-06, no lag", "mgcg", 1e-6, False)]
            runs += [(f"mgcg {rtol:.0e}", "mgcg", rtol, True) for rtol in TOLERANCES]
            runs += [("mgcg 1e-04, no lag", "mgcg", 1e-4, False)]
        print(f"{dim}D gripper, 200 iterations (the reference: {runs[0][0]}):", flush=True)
        reference: Design | None = None
        for name, solver, rtol, lag in runs:
            result, seconds, its = design(dim, solver, rtol, lag)
            reference = reference or result
            x, x0 = result.densities, reference.densities
            du = (result.objective - reference.objective) / abs(reference.objective)
            same = np.mean((x > 0.5) == (x0 > 0.5))
            print(
                f"  {name:18s} {seconds:6.1f} s  u_out {result.objective:.7f} ({du:+.1e})"
                f"  same side of 0.5: {100 * same:6.2f} %  mean |Δx| {np.abs(x - x0).mean():.1e}"
                f"  CG iterations {its}",
                flush=True,
            )


if __name__ == "__main__":
    main()
