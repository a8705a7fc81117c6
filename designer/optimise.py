"""The design loop: filter, analyse (one factorisation for state and adjoint), update by OC
or MMA, until the design settles, the iteration limit, or a cancellation; and what a run
takes in memory, known before it starts."""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from trusstouch.designer.linsolve import one_blas_thread
from trusstouch.designer.mma import MMAState, mma_step
from trusstouch.designer.model import MechanismModel
from trusstouch.designer.oc import oc_update
from trusstouch.designer.problem import DesignProblem
from trusstouch.designer.state import IterationRecord, LoopState, load_state, save_state


@dataclass(frozen=True)
class Checkpoint:
    """Save the loop state to the .npz ``path`` every ``every`` iterations (and on cancel)."""

    path: Path
    every: int = 10


@dataclass(frozen=True)
class Design:
    """An optimised (or cancelled) design.

    ``densities`` are the physical densities x̃ shaped ``problem.shape`` and indexed
    ``[ix, iy(, iz)]`` (x right, y up, origin at the domain's lower corner); ``objective``
    is u_out at them. ``iterations`` counts all iterations done (across resumes),
    ``wall_time`` the seconds this call took.
    """

    problem: DesignProblem
    densities: NDArray[np.float64]
    objective: float
    history: tuple[IterationRecord, ...]
    converged: bool
    cancelled: bool
    iterations: int
    backend: str
    wall_time: float


BASE_BYTES = 256 * 1024**2
"""What a run takes besides its grid: the interpreter, numpy, scipy, matplotlib, exports."""
ASSEMBLY_BYTES = 100.0
"""Peak bytes of the stiffness assembly per element-matrix entry of the lower triangle."""
FILTER_BYTES = 72.0
"""Peak bytes of building the density filter per (element, neighbour) pair."""
DIRECT_FIT = {2: (1750.0, 1.136), 3: (520.0, 1.5)}
"""The direct (multifrontal) factorisation's peak bytes, ``c * dofs**e`` per dimension:
fitted, with a margin of 10 %, to the peak resident memory of whole runs (2D grippers of
120 x 60 to 1000 x 200 elements; 3D ones of 40 x 20 x 10 to 50 x 25 x 12, and the cube
24 x 24 x 24, whose separators are the largest for its size, which sets the constant)."""


@dataclass(frozen=True)
class MemoryEstimate:
    """The peak memory of a design run (bytes), by part: the stiffness assembly, the density
    filter and the direct factorisation, besides ``BASE_BYTES``."""

    assembly: float
    filter: float
    factorisation: float

    @property
    def total(self) -> float:
        return BASE_BYTES + self.assembly + self.filter + self.factorisation


def estimate_memory(problem: DesignProblem) -> MemoryEstimate:
    """What :func:`optimise` and the figures of merit after it take at their peak, from the
    grid's size and the filter radius alone (nothing is allocated). The figures are always
    solved on the direct backend, whose factor outgrows every other backend's at every
    size measured, so it stands for the solver whichever the loop takes. On the runs it was
    fitted to (7 200 to 260 000 elements) it errs high, by 10 % to 80 %."""
    shape = problem.shape
    dim = len(shape)
    elements = math.prod(shape)
    dofs = dim * math.prod(n + 1 for n in shape)
    entries = dim * 2**dim * (dim * 2**dim + 1) // 2  # an element matrix's lower triangle
    c, e = DIRECT_FIT[dim]
    return MemoryEstimate(
        assembly=ASSEMBLY_BYTES * elements * entries,
        filter=FILTER_BYTES * elements * filter_reach(problem.rmin, dim),
        factorisation=c * float(dofs) ** e,
    )


def filter_reach(rmin: float, dim: int) -> float:
    """How many elements the density filter averages over (the integer offsets closer than
    ``rmin``, as :func:`filter.filter_matrix` takes them); beyond a reach of 256 elements,
    the volume of the ball."""
    reach = math.ceil(rmin) - 1
    if reach > 256:
        return math.pi * rmin**2 if dim == 2 else 4.0 / 3.0 * math.pi * rmin**3
    squares = np.arange(-reach, reach + 1, dtype=np.float64) ** 2
    rest = rmin**2 - functools.reduce(np.add.outer, [squares] * (dim - 1))
    return float(np.sum(2.0 * np.ceil(np.sqrt(rest[rest > 0.0])) - 1.0))


def _grayness(xphys: NDArray[np.float64]) -> float:
    return float(4.0 * np.mean(xphys * (1.0 - xphys)))


@one_blas_thread
def optimise(
    problem: DesignProblem,
    *,
    solver: str = "auto",
    on_iteration: Callable[[IterationRecord], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
    checkpoint: Checkpoint | None = None,
    resume: Path | None = None,
) -> Design:
    """Design the mechanism of ``problem``; deterministic, and a run resumed from a
    checkpoint ends bit-identical to an uninterrupted one.

    ``solver`` names the linear-solver backend (see :mod:`linsolve`); ``on_iteration`` is
    called after each iteration; ``should_stop`` is asked before each and, when it returns
    True, ends the run cleanly with the current design (``cancelled``).
    """
    started = time.perf_counter()
    p = problem
    model = MechanismModel(p, solver)
    dfilter, volumes = model.filter, model.grid.volumes
    limit = p.volfrac * volumes.sum()
    cost = dfilter.chain(volumes)  # material volume per unit of each design variable
    budget = limit - volumes @ dfilter.offset
    if resume is not None:
        state = load_state(resume, p)
    else:
        x0 = np.full(len(cost), np.clip(budget / cost.sum(), 0.0, 1.0))
        state = LoopState(0, x0, MMAState.start(x0) if p.optimiser == "mma" else None, (), 0.0)
    elapsed0 = state.history[-1].elapsed if state.history else 0.0
    converged = cancelled = False
    while state.iteration < p.max_iter:
        if should_stop is not None and should_stop():
            cancelled = True
            break
        xphys = dfilter.physical(state.x)
        evaluation = model.evaluate(xphys, state.guess, state.previous)
        gain = dfilter.chain(evaluation.gradient)
        mma, scale = state.mma, state.objective_scale
        if mma is None:
            x_new = oc_update(state.x, gain, cost, budget, p.move)
        else:
            scale = scale or 1.0 / max(abs(evaluation.u_out), 1e-30)
            x_new, mma = mma_step(
                mma,
                state.x,
                -scale * gain,
                np.array([(cost @ state.x - budget) / limit]),
                (cost / limit)[None, :],
                np.zeros_like(state.x),
                np.ones_like(state.x),
                p.move,
            )
        record = IterationRecord(
            state.iteration + 1,
            evaluation.u_out,
            float(volumes @ xphys / volumes.sum()),
            float(np.abs(x_new - state.x).max()),
            _grayness(xphys[model.active]),
            elapsed0 + time.perf_counter() - started,
        )
        state = LoopState(
            record.iteration,
            x_new,
            mma,
            (*state.history, record),
            scale,
            evaluation.solution,
            xphys,
        )
        if on_iteration is not None:
            on_iteration(record)
        if checkpoint is not None and state.iteration % checkpoint.every == 0:
            save_state(checkpoint.path, state, p)
        if record.change < p.tol:
            converged = True
            break
    if cancelled and checkpoint is not None:
        save_state(checkpoint.path, state, p)
    xphys = dfilter.physical(state.x)
    return Design(
        problem=p,
        densities=xphys.reshape(p.shape),
        objective=model.evaluate(xphys, state.guess).u_out,
        history=state.history,
        converged=converged,
        cancelled=cancelled,
        iterations=state.iteration,
        backend=model.solver.backend,
        wall_time=time.perf_counter() - started,
    )
