"""The optimisation loop's state between iterations, and its checkpoint files."""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import astuple, dataclass, fields
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from trusstouch.designer.mma import MMAState
from trusstouch.designer.problem import DesignProblem
from trusstouch.skills.errors import InputError


@dataclass(frozen=True)
class IterationRecord:
    """One iteration: ``objective`` is u_out at the iteration's (pre-update) densities,
    ``volume`` their volume fraction, ``change`` the largest design-variable update,
    ``grayness`` 4 Σ x̃(1 - x̃) / n over the design elements (0 black and white, 1 all
    grey), ``elapsed`` the seconds since the run (first run, when resumed) started."""

    iteration: int
    objective: float
    volume: float
    change: float
    grayness: float
    elapsed: float


@dataclass(frozen=True)
class LoopState:
    """Everything the next iteration depends on; ``objective_scale`` normalises MMA's
    objective (fixed at its first iteration, 0 before); ``guess`` is the last state and
    adjoint solution, where an iterative solver starts, and ``previous`` the physical
    densities they were solved at, which may seed its preconditioner (both None before the
    first)."""

    iteration: int
    x: NDArray[np.float64]
    mma: MMAState | None
    history: tuple[IterationRecord, ...]
    objective_scale: float
    guess: NDArray[np.float64] | None = None
    previous: NDArray[np.float64] | None = None


def _fingerprint(problem: DesignProblem) -> str:
    return json.dumps(problem.to_dict(), sort_keys=True)


def save_state(path: Path, state: LoopState, problem: DesignProblem) -> None:
    """Write ``state`` to the .npz ``path`` atomically (a temporary file, then a rename)."""
    arrays: dict[str, NDArray[np.generic]] = {
        "problem": np.array(_fingerprint(problem)),
        "iteration": np.array(state.iteration),
        "x": state.x,
        "history": np.array([astuple(r) for r in state.history], dtype=np.float64).reshape(
            -1, len(fields(IterationRecord))
        ),
        "objective_scale": np.array(state.objective_scale),
    }
    for name in ("guess", "previous"):
        if (value := getattr(state, name)) is not None:
            arrays[name] = value
    if state.mma is not None:
        arrays |= {
            f"mma_{f.name}": np.asarray(getattr(state.mma, f.name)) for f in fields(MMAState)
        }
    path = Path(path)
    with tempfile.NamedTemporaryFile(
        dir=path.parent, prefix=path.name, suffix=".tmp", delete=False
    ) as f:
        np.savez(f, **arrays)  # type: ignore[arg-type]
        f.flush()
        os.fsync(f.fileno())
    os.replace(f.name, path)


def load_state(path: Path, problem: DesignProblem) -> LoopState:
    """The state saved at ``path``; refuses a checkpoint of a different problem."""
    with np.load(Path(path)) as data:
        if str(data["problem"]) != _fingerprint(problem):
            raise InputError(f"checkpoint {path} belongs to a different design problem")
        mma = None
        if "mma_iteration" in data:
            mma = MMAState(
                int(data["mma_iteration"]),
                *(data[f"mma_{f.name}"] for f in fields(MMAState)[1:]),
            )
        history = tuple(
            IterationRecord(int(row[0]), *map(float, row[1:])) for row in data["history"]
        )
        return LoopState(
            int(data["iteration"]),
            data["x"],
            mma,
            history,
            float(data["objective_scale"]),
            data.get("guess"),
            data.get("previous"),
        )
