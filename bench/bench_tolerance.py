"""What mgcg's tolerance does to a design: the standard grippers designed for 200 iterations
at several relative residuals, each compared with a reference design. Prints; asserts
nothing.

    python bench/bench_tolerance.py [--dims 2 3]

The reference is the direct solver in 2D and mgcg at 1e-6 in 3D (a direct 3D run takes
minutes). For each run: the wall time, u_out and its difference from the reference's, the
share of elements on the same side of 0.5 (solid or void) and the mean |Δx|.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from trusstouch.designer import linsolve
from trusstouch.designer.cases import gripper_finger
from trusstouch.designer.optimise import Design, optimise

TOLERANCES = (1e-6, 1e-5, 1e-4)


def design(dim: int, solver: str, rtol: float) -> tuple[Design, float]:
    """The 200-iteration design on ``solver`` with mgcg at ``rtol``, and its wall time."""
    default = linsolve.MGCG_RTOL
    linsolve.MGCG_RTOL = rtol
    try:
        start = time.perf_counter()
        result = optimise(gripper_finger(dim=dim, max_iter=200, tol=0.0), solver=solver)
        return result, time.perf_counter() - start
    finally:
        linsolve.MGCG_RTOL = default


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dims", type=int, nargs="+", choices=[2, 3], default=[2, 3])
    args = parser.parse_args()
    for dim in args.dims:
        runs = [("direct", "direct", 0.0)] if dim == 2 else []
        runs += [(f"mgcg {rtol:.0e}", "mgcg", rtol) for rtol in TOLERANCES]
        print(f"{dim}D gripper, 200 iterations (the reference: {runs[0][0]}):", flush=True)
        reference: Design | None = None
        for name, solver, rtol in runs:
            result, seconds = design(dim, solver, rtol)
            reference = reference or result
            x, x0 = result.densities, reference.densities
            du = (result.objective - reference.objective) / abs(reference.objective)
            same = np.mean((x > 0.5) == (x0 > 0.5))
            print(
                f"  {name:11s} {seconds:6.1f} s  u_out {result.objective:.7f} ({du:+.1e})"
                f"  same side of 0.5: {100 * same:6.2f} %  mean |Δx| {np.abs(x - x0).mean():.1e}",
                flush=True,
            )


if __name__ == "__main__":
    main()
