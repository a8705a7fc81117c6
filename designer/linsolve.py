"""Sparse symmetric positive-definite solves with one factorisation per matrix.

Backends, chosen by name:

* ``"multifrontal"``: this package's nested-dissection multifrontal Cholesky on the grid
  (:mod:`multifrontal`), running in the optimised BLAS that numpy ships;
* ``"cholmod"``: CHOLMOD's Cholesky factorisation (through cholespy) of the lower triangle;
* ``"scipy"``: SuperLU (``scipy.sparse.linalg.splu``) in symmetric mode on the full matrix;
* ``"spsolve"``: reference mode, ``scipy.sparse.linalg.spsolve`` on the full matrix once per
  right-hand side (no factorisation kept);
* ``"mgcg"``: conjugate gradients preconditioned by geometric multigrid on the grid
  (:mod:`multigrid`), iterative to a relative residual of ``MGCG_RTOL`` (1e-4), each solve
  starting from the last one's solution and, on a large grid, its coarse levels built from
  the last matrix (``MGCG_LAG``);
* ``"direct"``: the first available direct backend in the order above, for results that
  should not carry an iterative solve's tolerance (a design's figures of merit);
* ``"auto"``: ``"mgcg"`` for a grid of at least ``MGCG_MIN_DOFS`` dofs, where it outruns a
  factorisation per iteration (the 2D gripper's 14 619 dofs: 200 iterations in 3.9 s
  against 6.8 s on ``"multifrontal"``; the 3D one's 27 830: 10 times faster), otherwise
  ``"direct"``.

cholespy's wheels bundle the reference BLAS, so its CHOLMOD runs slower than the
multifrontal backend here.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, ParamSpec, Protocol, TypeVar

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray
from threadpoolctl import ThreadpoolController

from trusstouch.designer.assembly import LowerPattern
from trusstouch.designer.multifrontal import Multifrontal
from trusstouch.designer.multigrid import Multigrid
from trusstouch.skills.errors import InputError

try:
    import cholespy
except ImportError:  # pragma: no cover - depends on the environment
    cholespy = None

BACKENDS = ("multifrontal", "cholmod", "scipy", "spsolve", "mgcg")
SOLVER_NAMES = (*BACKENDS, "direct", "auto")  # every name make_solver takes
MGCG_MIN_DOFS = 10_000
MGCG_RTOL = 1e-4  # mgcg's relative residual (bench/bench_tolerance.py measures its effect)
MGCG_COARSE_DOFS = 6000  # mgcg coarsens while a level has more dofs
MGCG_LAG = True  # mgcg's coarse levels from the previous matrix on a large grid (multigrid doc)
P = ParamSpec("P")
R = TypeVar("R")


@functools.cache
def _threadpools() -> ThreadpoolController:
    return ThreadpoolController()


def one_blas_thread(f: Callable[P, R]) -> Callable[P, R]:
    """Run ``f`` with numpy's and scipy's BLAS held to one thread: the fronts are small dense
    blocks, and on two cores a second BLAS thread made a 2D design 2.6 times slower."""

    @functools.wraps(f)
    def run(*args: P.args, **kwargs: P.kwargs) -> R:
        with _threadpools().limit(limits=1, user_api="blas"):
            return f(*args, **kwargs)

    return run


LEAF_NODES = 16  # nested dissection stops at blocks of this many nodes


class Factor(Protocol):
    """A factorised matrix."""

    def solve(
        self, rhs: NDArray[np.float64], guess: NDArray[np.float64] | None = None
    ) -> NDArray[np.float64]:
        """Solutions for the columns of ``rhs`` (n, k); ``guess`` is a starting point for an
        iterative backend (a direct one needs none)."""
        ...


class Solver(Protocol):
    """Factorises matrices of one sparsity pattern."""

    backend: str

    def factorise(
        self, data: NDArray[np.float64], previous: NDArray[np.float64] | None = None
    ) -> Factor:
        """Factor of the matrix whose lower-triangle CSC data is ``data``; ``previous``, the
        last matrix of a slowly changing sequence, may seed an iterative backend's
        preconditioner (a direct one ignores it)."""
        ...


def available_backends(pattern: LowerPattern) -> tuple[str, ...]:
    """The backends usable here for ``pattern``."""
    missing = {"cholmod"} if cholespy is None else set()
    if pattern.dof_grid is None:
        missing |= {"multifrontal", "mgcg"}
    return tuple(b for b in BACKENDS if b not in missing)


def resolve_backend(pattern: LowerPattern, backend: str) -> str:
    """The backend that ``"auto"`` or ``"direct"`` stands for on ``pattern`` (any other name
    as it is)."""
    available = available_backends(pattern)
    if backend == "auto":
        large = "mgcg" in available and pattern.n >= MGCG_MIN_DOFS
        backend = "mgcg" if large else "direct"
    return available[0] if backend == "direct" else backend


def make_solver(pattern: LowerPattern, backend: str = "auto") -> Solver:
    """A solver for ``pattern`` using ``backend`` (see the module doc)."""
    available = available_backends(pattern)
    backend = resolve_backend(pattern, backend)
    if backend not in BACKENDS:
        raise InputError(
            f"unknown linear-solver backend {backend!r}, expected one of {SOLVER_NAMES}"
        )
    if backend not in available:
        reason = "cholespy does not import" if backend == "cholmod" else "the matrix has no grid"
        raise InputError(f"backend {backend!r} is not available: {reason}")
    if backend == "multifrontal":
        assert pattern.dof_grid is not None
        return Multifrontal(pattern, pattern.dof_grid, LEAF_NODES)
    if backend == "mgcg":
        coarse_solver = functools.partial(make_solver, backend="multifrontal")
        return Multigrid(
            pattern, coarse_solver, coarse_dofs=MGCG_COARSE_DOFS, rtol=MGCG_RTOL, lag=MGCG_LAG
        )
    if backend == "cholmod":
        return _Cholmod(pattern)
    return _SciPy(pattern, factorise=backend == "scipy")


class _CholmodFactor:
    def __init__(self, solver: Any) -> None:
        self._solver = solver

    def solve(
        self, rhs: NDArray[np.float64], guess: NDArray[np.float64] | None = None
    ) -> NDArray[np.float64]:
        rhs = np.ascontiguousarray(rhs, dtype=np.float64)
        x = np.empty_like(rhs)
        self._solver.solve(rhs, x)
        return x


class _Cholmod:
    backend = "cholmod"

    def __init__(self, pattern: LowerPattern) -> None:
        self._pattern = pattern

    def factorise(
        self, data: NDArray[np.float64], previous: NDArray[np.float64] | None = None
    ) -> Factor:
        p = self._pattern
        solver = cholespy.CholeskySolverD(
            p.n, p.indptr, p.indices, np.ascontiguousarray(data), cholespy.MatrixType.CSC
        )
        return _CholmodFactor(solver)


class _SuperLUFactor:
    def __init__(self, matrix: sp.csc_matrix) -> None:
        self._lu = spla.splu(
            matrix,
            permc_spec="MMD_AT_PLUS_A",
            diag_pivot_thresh=0.0,
            options={"SymmetricMode": True},
        )

    def solve(
        self, rhs: NDArray[np.float64], guess: NDArray[np.float64] | None = None
    ) -> NDArray[np.float64]:
        return np.asarray(self._lu.solve(rhs))


class _SpsolveFactor:
    def __init__(self, matrix: sp.csc_matrix) -> None:
        self._matrix = matrix

    def solve(
        self, rhs: NDArray[np.float64], guess: NDArray[np.float64] | None = None
    ) -> NDArray[np.float64]:
        columns = [spla.spsolve(self._matrix, rhs[:, k]) for k in range(rhs.shape[1])]
        return np.stack(columns, axis=1)


class _SciPy:
    """SciPy backends: they need the full matrix, mirrored from the lower triangle."""

    def __init__(self, pattern: LowerPattern, *, factorise: bool) -> None:
        self.backend = "scipy" if factorise else "spsolve"
        self._indptr, self._indices, self._source = pattern.mirrored()
        self._n = pattern.n
        self._factor = _SuperLUFactor if factorise else _SpsolveFactor

    def factorise(
        self, data: NDArray[np.float64], previous: NDArray[np.float64] | None = None
    ) -> Factor:
        matrix = sp.csc_matrix(
            (data[self._source], self._indices, self._indptr), shape=(self._n, self._n)
        )
        return self._factor(matrix)
