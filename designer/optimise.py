"""The design loop: filter, analyse (one factorisation for state and adjoint), update by OC
or MMA, until the design settles, the iteration limit, or a cancellation."""

from __future__ import annotations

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
