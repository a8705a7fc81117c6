"""The topology designer's speed on the standard gripper problems, each backend beside a
plain ``scipy.sparse.linalg.spsolve`` loop on the same problem. Prints; asserts nothing.

    python bench/bench_designer.py [--full]

2D gripper 120 x 60 (target: 200 iterations in <= 5 s) and 3D gripper 40 x 20 x 10
(target: 200 iterations in <= 40 s). The default backend runs all 200 iterations; the
slow references run a few (``SAMPLED``) and are scaled to 200, which the figure says:
every iteration costs the same (one assembly, one factorisation, two solves), since the
tolerance is 0 and none stops early. ``--full`` runs every backend for all 200. A backend
whose 200 iterations take under a minute runs ``--repeat`` times (3), and its figure is the
median, with the range beside it: the machine's speed drifts by up to 25 % over a day.
"""

from __future__ import annotations

import argparse
import statistics
import time

from trusstouch.designer.cases import gripper_finger
from trusstouch.designer.linsolve import BACKENDS, available_backends, resolve_backend
from trusstouch.designer.model import MechanismModel
from trusstouch.designer.optimise import optimise

ITERATIONS = 200
TARGET_S = {2: 5.0, 3: 40.0}
SAMPLED = {(2, "spsolve"): 20, (3, "spsolve"): 2, (3, "cholmod"): 3, (3, "scipy"): 3}
REPEAT_UNDER_S = 60.0


def per_iteration(dim: int, backend: str, iterations: int) -> float:
    """Mean seconds per iteration over ``iterations`` iterations, setup included."""
    problem = gripper_finger(dim=dim, max_iter=iterations, tol=0.0)
    start = time.perf_counter()
    optimise(problem, solver=backend)
    return (time.perf_counter() - start) / iterations


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--full", action="store_true", help="no sampling: 200 iterations each")
    parser.add_argument("--repeat", type=int, default=3, help="runs of each fast backend")
    args = parser.parse_args()
    for dim in (2, 3):
        problem = gripper_finger(dim=dim)
        pattern = MechanismModel(problem, "scipy").assembler.pattern
        shape = " x ".join(map(str, problem.shape))
        print(f"{dim}D gripper {shape}, {pattern.n} free dofs, {ITERATIONS} iterations:")
        print(f"  (the default backend, auto, is {resolve_backend(pattern, 'auto')} here)")
        times: dict[str, float] = {}
        for backend in ("spsolve", *(b for b in BACKENDS if b != "spsolve")):
            if backend not in available_backends(pattern):
                print(f"  {backend:12s} not available here")
                continue
            n = ITERATIONS if args.full else SAMPLED.get((dim, backend), ITERATIONS)
            runs = [ITERATIONS * per_iteration(dim, backend, n)]
            while n == ITERATIONS and runs[0] < REPEAT_UNDER_S and len(runs) < args.repeat:
                runs.append(ITERATIONS * per_iteration(dim, backend, n))
            times[backend] = statistics.median(runs)
            if n != ITERATIONS:
                note = f" (scaled from {n})"
            elif len(runs) > 1:
                note = f" (median of {len(runs)}: {min(runs):.1f} to {max(runs):.1f})"
            else:
                note = ""
            line = f"  {backend:12s} {times[backend]:8.1f} s{note}"
            if backend != "spsolve":
                verdict = "meets" if times[backend] <= TARGET_S[dim] else "misses"
                line += (
                    f": {times['spsolve'] / times[backend]:5.1f}x the spsolve loop,"
                    f" {verdict} the {TARGET_S[dim]:.0f} s target"
                )
            print(line, flush=True)


if __name__ == "__main__":
    main()
