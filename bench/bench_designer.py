"""The topology designer's speed on the standard gripper problems, each beside a plain
``scipy.sparse.linalg.spsolve`` loop on the same problem. Prints; asserts nothing.

    python bench/bench_designer.py [--spsolve-iterations N]

- 2D gripper 120 x 60, 200 iterations (target <= 5 s), 3D gripper 40 x 20 x 10, 200
  iterations (target <= 40 s), each with every linear-solver backend available here;
- the spsolve reference runs ``--spsolve-iterations`` iterations (default 200 in 2D, 5 in
  3D) and is scaled to 200 when it ran fewer: the iterations all cost the same (one
  assembly, two solves), and the figure says it was scaled.
"""

from __future__ import annotations

import argparse
import os
import time

from trusstouch.designer.cases import gripper_finger
from trusstouch.designer.linsolve import BACKENDS, available_backends
from trusstouch.designer.model import MechanismModel
from trusstouch.designer.optimise import optimise

ITERATIONS = 200


def timed(dim: int, backend: str, iterations: int) -> tuple[float, float]:
    """Seconds for ``iterations`` iterations (tol 0, so none stop early), and u_out."""
    problem = gripper_finger(dim=dim, max_iter=iterations, tol=0.0)
    start = time.perf_counter()
    design = optimise(problem, solver=backend)
    return time.perf_counter() - start, design.objective


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spsolve-iterations", type=int, nargs=2, default=[ITERATIONS, 5])
    args = parser.parse_args()
    print(f"threads: OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}")
    for dim, target, reference_iterations in zip(
        (2, 3), (5.0, 40.0), args.spsolve_iterations, strict=True
    ):
        problem = gripper_finger(dim=dim)
        model = MechanismModel(problem, "scipy")
        shape = " x ".join(map(str, problem.shape))
        print(f"\n{dim}D gripper {shape}: {model.assembler.pattern.n} free dofs")
        n = min(reference_iterations, ITERATIONS)
        ref_s, _ = timed(dim, "spsolve", n)
        ref_200 = ref_s * ITERATIONS / n
        scaled = "" if n == ITERATIONS else f" (scaled from {n} iterations, {ref_s:.2f} s)"
        print(f"  {'spsolve':12s} {ITERATIONS} iterations {ref_200:8.2f} s{scaled}")
        for backend in (b for b in BACKENDS if b != "spsolve"):
            if backend not in available_backends(model.assembler.pattern):
                print(f"  {backend:12s} not available here")
                continue
            seconds, u_out = timed(dim, backend, ITERATIONS)
            verdict = "meets" if seconds <= target else "misses"
            print(
                f"  {backend:12s} {ITERATIONS} iterations {seconds:8.2f} s, u_out {u_out:.6g}:"
                f" {ref_200 / seconds:6.1f}x spsolve, {verdict} the {target:.0f} s target"
            )


if __name__ == "__main__":
    main()
