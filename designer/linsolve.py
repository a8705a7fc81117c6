"""Sparse symmetric positive-definite solves with one factorisation per matrix.

Backends, chosen by name:

* ``"multifrontal"``: this package's nested-dissection multifrontal Cholesky on the grid
  (:mod:`multifrontal`), running in the optimised BLAS that numpy ships;
* ``"cholmod"``: CHOLMOD's Cholesky factorisation (through cholespy) of the lower triangle;
* ``"scipy"``: SuperLU (``scipy.sparse.linalg.splu``) in symmetric mode on the full matrix;
* ``"spsolve"``: reference mode, ``scipy.sparse.linalg.spsolve`` on the full matrix once per
  right-hand side (no factorisation kept);
* ``"auto"``: the first available of these, in this order.

cholespy's wheels bundle the reference BLAS, so its CHOLMOD runs slower than the
multifrontal backend here.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from trusstouch.designer.assembly import LowerPattern
from trusstouch.designer.multifrontal import Multifrontal

try:
    import cholespy
except ImportError:  # pragma: no cover - depends on the environment
    cholespy = None

BACKENDS = ("multifrontal", "cholmod", "scipy", "spsolve")
LEAF_NODES = 32  # nested dissection stops at blocks of this many nodes


class Factor(Protocol):
    """A factorised matrix."""

    def solve(self, rhs: NDArray[np.float64]) -> NDArray[np.float64]:
        """Solutions for the columns of ``rhs`` (n, k)."""
        ...


class Solver(Protocol):
    """Factorises matrices of one sparsity pattern."""

    backend: str

    def factorise(self, data: NDArray[np.float64]) -> Factor:
        """Factor of the matrix whose lower-triangle CSC data is ``data``."""
        ...


def available_backends(pattern: LowerPattern) -> tuple[str, ...]:
    """The backends usable here for ``pattern``."""
    missing = {"cholmod"} if cholespy is None else set()
    if pattern.dof_grid is None:
        missing.add("multifrontal")
    return tuple(b for b in BACKENDS if b not in missing)


def make_solver(pattern: LowerPattern, backend: str = "auto") -> Solver:
    """A solver for ``pattern`` using ``backend`` (see the module doc)."""
    available = available_backends(pattern)
    if backend == "auto":
        backend = available[0]
    if backend not in BACKENDS:
        raise ValueError(f"unknown linear-solver backend {backend!r}, expected one of {BACKENDS}")
    if backend not in available:
        reason = "cholespy does not import" if backend == "cholmod" else "the matrix has no grid"
        raise ValueError(f"backend {backend!r} is not available: {reason}")
    if backend == "multifrontal":
        assert pattern.dof_grid is not None
        return Multifrontal(pattern, pattern.dof_grid, LEAF_NODES)
    if backend == "cholmod":
        return _Cholmod(pattern)
    return _SciPy(pattern, factorise=backend == "scipy")


class _CholmodFactor:
    def __init__(self, solver: object) -> None:
        self._solver = solver

    def solve(self, rhs: NDArray[np.float64]) -> NDArray[np.float64]:
        rhs = np.ascontiguousarray(rhs, dtype=np.float64)
        x = np.empty_like(rhs)
        self._solver.solve(rhs, x)  # type: ignore[attr-defined]
        return x


class _Cholmod:
    backend = "cholmod"

    def __init__(self, pattern: LowerPattern) -> None:
        self._pattern = pattern

    def factorise(self, data: NDArray[np.float64]) -> Factor:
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

    def solve(self, rhs: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.asarray(self._lu.solve(rhs))


class _SpsolveFactor:
    def __init__(self, matrix: sp.csc_matrix) -> None:
        self._matrix = matrix

    def solve(self, rhs: NDArray[np.float64]) -> NDArray[np.float64]:
        columns = [spla.spsolve(self._matrix, rhs[:, k]) for k in range(rhs.shape[1])]
        return np.stack(columns, axis=1)


class _SciPy:
    """SciPy backends: they need the full matrix, mirrored from the lower triangle."""

    def __init__(self, pattern: LowerPattern, *, factorise: bool) -> None:
        self.backend = "scipy" if factorise else "spsolve"
        n = pattern.n
        cols = np.repeat(np.arange(n), np.diff(pattern.indptr))
        rows = pattern.indices.astype(np.int64)
        off = np.flatnonzero(rows != cols)
        full_rows = np.concatenate((rows, cols[off]))
        full_cols = np.concatenate((cols, rows[off]))
        source = np.concatenate((np.arange(len(rows)), off))
        order = np.lexsort((full_rows, full_cols))
        self._source = source[order]
        self._indices = full_rows[order].astype(np.int32)
        self._indptr = np.concatenate(([0], np.cumsum(np.bincount(full_cols, minlength=n))))
        self._n = n
        self._factor = _SuperLUFactor if factorise else _SpsolveFactor

    def factorise(self, data: NDArray[np.float64]) -> Factor:
        matrix = sp.csc_matrix(
            (data[self._source], self._indices, self._indptr), shape=(self._n, self._n)
        )
        return self._factor(matrix)
