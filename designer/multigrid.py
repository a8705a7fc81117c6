"""Multigrid-preconditioned conjugate gradients on a grid's matrix (backend ``"mgcg"``).

The grid is coarsened by two along every axis whose element count is even, until the
coarse matrix is small; the prolongation P is (bi/tri)linear between the nested grids and
each coarse matrix is Galerkin's Pᵀ A P. That product is linear in A's entries, so it is
precomputed once as a sparse map from a level's CSC data to the next one's: a coarse
matrix then costs one sparse product per factorisation, whatever the densities. The
preconditioner is a V-cycle with Chebyshev smoothing and the coarsest level factorised
directly; the columns of a solve are independent CG runs, on a pool of threads for a large
grid (numpy's and scipy's kernels release the GIL), so state and adjoint share the two
cores.

On a grid whose solves are threaded (``THREADED_MIN_DOFS``), a factorisation given the
``previous`` matrix of a sequence (the design loop's last one) builds its coarse levels from
that matrix, not from its own, and builds its own's ahead of time: while a solve runs, on
the core that its first finished column leaves idle, for the next factorisation to take.
That takes the Galerkin product and the coarsest factorisation (a quarter of the 3D
gripper's iteration) off the loop's path. Any symmetric positive-definite coarse matrix
keeps the V-cycle a symmetric positive-definite preconditioner, so CG converges to the same
tolerance; a coarse matrix one design update old cost the 3D gripper's 200 iterations 1 %
more CG iterations. The rule depends on the grid's size alone, so results do not depend on
the machine's cores; ``lag=False`` turns it off.

The solve is iterative: its relative residual is at most ``rtol``, not exact. The design
loop's, 1e-4, ended the 3D gripper's 200 iterations on the design of 1e-6 in all but 0.06 %
of the elements (solid or void at 0.5) and on its u_out to 1e-4, with 35 % fewer CG
iterations; with the lag, in all but 0.38 % and to 3.2e-4 (``bench/bench_tolerance.py``).
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from trusstouch.designer.assembly import LowerPattern

if TYPE_CHECKING:
    from trusstouch.designer.linsolve import Factor, Solver

Index = NDArray[np.int64]


class ConvergenceError(RuntimeError):
    """Conjugate gradients did not reach the tolerance within the iteration cap."""


def _interpolation_1d(elements: int) -> sp.csr_matrix:
    """Linear interpolation from the nodes of ``elements // 2`` elements to ``elements + 1``
    nodes (``elements`` even)."""
    fine = np.arange(elements + 1)
    rows = np.concatenate((fine, fine[1::2]))
    cols = np.concatenate((fine // 2, fine[1::2] // 2 + 1))
    weights = np.concatenate((np.where(fine % 2 == 0, 1.0, 0.5), np.full(elements // 2, 0.5)))
    return sp.csr_matrix((weights, (rows, cols)), shape=(elements + 1, elements // 2 + 1))


def coarsen(dof_grid: Index) -> tuple[sp.csr_matrix, Index] | None:
    """Prolongation from the coarser grid's free dofs to ``dof_grid``'s and the coarser
    grid's own dof grid; None when no axis has an even element count above one.

    ``dof_grid`` (*node_shape, dim) holds each node component's matrix index, -1 for a held
    one; a coarse dof is held where its coinciding fine dof is.
    """
    *node_shape, dim = dof_grid.shape
    halve = [(n - 1) % 2 == 0 and n > 2 for n in node_shape]
    if not any(halve):
        return None
    factors = [
        _interpolation_1d(n - 1) if h else sp.identity(n, format="csr")
        for n, h in zip(node_shape, halve, strict=True)
    ]
    nodes = factors[0]
    for f in factors[1:]:
        nodes = sp.kron(nodes, f, format="csr")
    full = sp.kron(nodes, sp.identity(dim), format="csr")
    coarse_grid = dof_grid[tuple(slice(None, None, 2) if h else slice(None) for h in halve)]
    fine_index, coarse_index = dof_grid.reshape(-1), coarse_grid.reshape(-1)
    fine_free, coarse_free = np.flatnonzero(fine_index >= 0), np.flatnonzero(coarse_index >= 0)
    numbered = np.full(coarse_index.shape, -1, dtype=np.int64)
    numbered[coarse_free] = np.arange(len(coarse_free))
    # the free dofs' matrix indices run in the order of their full dof numbers
    assert np.all(np.diff(fine_index[fine_free]) > 0)
    prolong = full[fine_free][:, coarse_free].tocsr()
    prolong.eliminate_zeros()
    return prolong, numbered.reshape(coarse_grid.shape)


def _expand(counts: NDArray[np.int32]) -> tuple[NDArray[np.int32], NDArray[np.int32]]:
    """For items with ``counts[i]`` children each: every child's item and its rank (int32:
    the 3D gripper's Galerkin product expands to 20 M pairs, and its setup is memory-bound)."""
    item = np.repeat(np.arange(len(counts), dtype=np.int32), counts)
    starts = np.cumsum(counts, dtype=np.int32) - counts
    return item, np.arange(len(item), dtype=np.int32) - starts[item]


_TABLE_LIMIT = 1 << 26  # the largest key range numbered by a table
THREADED_MIN_DOFS = 20_000  # below, the columns' CG runs one after the other


def _number(keys: Index, size: int) -> tuple[Index, Index]:
    """``np.unique(keys, return_inverse=True)`` for keys in [0, size): through a table of
    ``size`` entries when the keys are dense in it, in linear time and in no more memory
    than the keys take (sorting the 3D gripper's 10 M keys took 1.7 s; the 2D gripper's
    1.5 M keys in a range of 14 M sort faster than the table fills)."""
    if size > min(_TABLE_LIMIT, 2 * len(keys)):
        unique, inverse = np.unique(keys, return_inverse=True)
        return unique, inverse.astype(np.int64)
    present = np.zeros(size, dtype=bool)
    present[keys] = True
    number = np.cumsum(present, dtype=np.int32)
    return np.flatnonzero(present).astype(np.int64), (number[keys] - 1).astype(np.int64)


def galerkin(
    pattern: LowerPattern, prolong: sp.csr_matrix, coarse_grid: Index
) -> tuple[sp.csr_matrix, LowerPattern]:
    """The map G with coarse data = G @ fine data for Pᵀ A P, both matrices as the CSC data
    of their lower triangle, and the coarse pattern."""
    cols = np.repeat(np.arange(pattern.n, dtype=np.int32), np.diff(pattern.indptr))
    rows = pattern.indices
    counts = np.diff(prolong.indptr).astype(np.int32)
    # every (coarse parent k of row i) x (coarse parent l of column j) of each fine entry
    entry, rank = _expand(counts[rows])
    k_pos = prolong.indptr[rows[entry]] + rank
    entry2, rank2 = _expand(counts[cols[entry]])
    l_pos = prolong.indptr[cols[entry[entry2]]] + rank2
    source = entry[entry2]
    pk, pl = prolong.indices[k_pos[entry2]], prolong.indices[l_pos]
    weight = prolong.data[k_pos[entry2]] * prolong.data[l_pos]
    # an off-diagonal fine entry stands for A_ij and A_ji: both land on a coarse diagonal,
    # one of them elsewhere; a fine diagonal entry's pairs (k, l) and (l, k) are one slot
    diagonal = rows[source] == cols[source]
    keep = ~diagonal | (pk >= pl)
    weight = np.where(~diagonal & (pk == pl), 2.0 * weight, weight)[keep]
    source, pk, pl = source[keep], pk[keep], pl[keep]
    n = int(prolong.shape[1])
    keys, slot = _number(np.minimum(pk, pl).astype(np.int64) * n + np.maximum(pk, pl), n * n)
    column_counts = np.bincount(keys // n, minlength=n)
    coarse = LowerPattern(
        n,
        np.concatenate(([0], np.cumsum(column_counts))).astype(np.int32),
        (keys % n).astype(np.int32),
        coarse_grid,
    )
    g = sp.csr_matrix((weight, (slot, source)), shape=(len(keys), len(rows)))
    return g, coarse


class _Symmetric:
    """A symmetric matrix kept as its lower triangle L (CSC, diagonal first in each
    column): A x = L x + Lᵀ x - D x costs what the full matrix's CSR product does, and the
    data needs no mirroring per matrix (a 2 M-entry gather in 3D)."""

    def __init__(self, pattern: LowerPattern, data: NDArray[np.floating]) -> None:
        shape = (pattern.n, pattern.n)
        self._lower = sp.csc_matrix((data, pattern.indices, pattern.indptr), shape=shape)
        self._upper = self._lower.T
        self.diagonal = data[pattern.indptr[:-1]]

    @property
    def n(self) -> int:
        return len(self.diagonal)

    def __matmul__(self, x: NDArray[np.floating]) -> NDArray[np.floating]:
        y: NDArray[np.floating] = self._lower @ x
        y += self._upper @ x
        y -= self.diagonal * x
        return y

    def absolute_row_sums(self) -> NDArray[np.floating]:
        """Σ_j |a_ij| for every row i."""
        lower = abs(self._lower)
        ones = np.ones(self.n, dtype=self.diagonal.dtype)
        sums: NDArray[np.floating] = lower @ ones + lower.T @ ones - abs(self.diagonal)
        return sums


@dataclass(frozen=True)
class _Coarse:
    """The levels below the finest, from one fine matrix: their matrices and smoothers
    (all but the coarsest) and the coarsest level's direct factor."""

    matrices: list[_Symmetric]
    smoothers: list[_Chebyshev]
    factor: Factor


class _Ahead:
    """The coarse levels of one fine matrix, built once by whichever thread first asks:
    a solve's idle worker ahead of time, or the factorisation that needs them."""

    def __init__(
        self, data: NDArray[np.float64], build: Callable[[NDArray[np.float64]], _Coarse]
    ) -> None:
        self.data, self._build = data, build
        self._lock = threading.Lock()
        self._built: _Coarse | None = None

    def holds(self, data: NDArray[np.float64]) -> bool:
        """Whether these are the coarse levels of the matrix with data ``data``."""
        return data is self.data or (
            data.shape == self.data.shape and bool(np.array_equal(data, self.data))
        )

    def result(self) -> _Coarse:
        with self._lock:
            if self._built is None:
                self._built = self._build(self.data)
            return self._built


@dataclass(frozen=True)
class _Level:
    """One level's pattern, the map of its data to the next coarser level's, and the
    prolongation from that level (None on the coarsest)."""

    pattern: LowerPattern
    restrict: sp.csr_matrix | None
    prolong: sp.csr_matrix | None


class Multigrid:
    """Symbolic setup of the level hierarchy, done once; :meth:`factorise` per matrix."""

    backend = "mgcg"

    def __init__(
        self,
        pattern: LowerPattern,
        coarse_solver: Callable[[LowerPattern], Solver],
        *,
        coarse_dofs: int = 6000,
        rtol: float = 1e-4,
        max_iter: int = 500,
        degree: int = 3,
        smoothing_ratio: float = 0.15,
        lag: bool = True,
    ) -> None:
        """``coarse_solver`` makes the direct solver of the coarsest pattern (a linsolve
        Solver); the grid is coarsened while a level has more than ``coarse_dofs`` dofs;
        ``lag=False`` builds every factorisation's coarse levels from its own matrix."""
        if pattern.dof_grid is None:
            raise ValueError("multigrid needs the matrix's grid (pattern.dof_grid)")
        self.rtol, self.max_iter, self.degree = rtol, max_iter, degree
        self.smoothing_ratio = smoothing_ratio
        levels: list[_Level] = []
        current = pattern
        while True:
            assert current.dof_grid is not None
            step = coarsen(current.dof_grid) if current.n > coarse_dofs else None
            restrict: sp.csr_matrix | None = None
            prolong: sp.csr_matrix | None = None
            coarser: LowerPattern | None = None
            if step is not None:
                prolong, coarse_grid = step
                restrict, coarser = galerkin(current, prolong, coarse_grid)
            levels.append(
                _Level(
                    current,
                    restrict,
                    None if prolong is None else prolong.astype(np.float32),
                )
            )
            if coarser is None:
                break
            current = coarser
        self._levels = levels
        self._coarse = coarse_solver(current)
        self.sizes = tuple(level.pattern.n for level in levels)
        #: Whether a factorisation given the previous matrix builds its coarse levels from it
        #: (see the module doc).
        self.lags = lag and len(levels) > 1 and pattern.n >= THREADED_MIN_DOFS
        self._ahead: _Ahead | None = None

    def factorise(
        self, data: NDArray[np.float64], previous: NDArray[np.float64] | None = None
    ) -> MultigridFactor:
        """The preconditioner's levels for the matrix with lower-triangle CSC data ``data``;
        the coarse ones from ``previous``, the last factorised matrix's data, when given on
        a grid that :attr:`lags`. ``data`` is kept, not copied, until the next call."""
        system = _Symmetric(self._levels[0].pattern, data)
        if len(self._levels) == 1:
            return MultigridFactor(self, system, [], [], [], self._coarse.factorise(data), None)
        source = previous if previous is not None and self.lags else data
        ahead = self._ahead
        if ahead is None or not ahead.holds(source):
            ahead = _Ahead(source, self._coarse_levels)
        coarse = ahead.result()
        if self.lags:  # the next factorisation's, unless they are these
            self._ahead = ahead if source is data else _Ahead(data, self._coarse_levels)
        fine = _Symmetric(self._levels[0].pattern, data.astype(np.float32))
        return MultigridFactor(
            self,
            system,
            [fine, *coarse.matrices],
            [_Chebyshev.fit(fine, self), *coarse.smoothers],
            [level.prolong for level in self._levels[:-1]],
            coarse.factor,
            self._ahead,
        )

    def _coarse_levels(self, data: NDArray[np.float64]) -> _Coarse:
        matrices: list[_Symmetric] = []
        smoothers: list[_Chebyshev] = []
        for level, coarser in zip(self._levels[:-1], self._levels[1:-1], strict=False):
            assert level.restrict is not None
            data = level.restrict @ data
            matrix = _Symmetric(coarser.pattern, data.astype(np.float32))
            matrices.append(matrix)
            smoothers.append(_Chebyshev.fit(matrix, self))
        restrict = self._levels[-2].restrict
        assert restrict is not None
        return _Coarse(matrices, smoothers, self._coarse.factorise(restrict @ data))


@dataclass(frozen=True)
class _Chebyshev:
    """Chebyshev polynomial smoothing in the Jacobi-preconditioned matrix D⁻¹A on the
    upper part [lower, upper] of its spectrum, the part coarse levels cannot see."""

    inverse_diagonal: NDArray[np.float32]
    lower: float
    upper: float
    degree: int

    @classmethod
    def fit(cls, matrix: _Symmetric, setup: Multigrid) -> _Chebyshev:
        """The upper bound is Gershgorin's for D⁻¹A's eigenvalues: never below the largest,
        which keeps the smoother stable whatever the densities."""
        inverse = (1.0 / matrix.diagonal).astype(np.float32)
        upper = float((inverse * matrix.absolute_row_sums()).max())
        return cls(inverse, setup.smoothing_ratio * upper, upper, setup.degree)

    def smooth(
        self, a: _Symmetric, b: NDArray[np.float32], x: NDArray[np.float32] | None
    ) -> NDArray[np.float32]:
        """``x`` (zero when None) improved by the polynomial's ``degree`` steps (Saad,
        Iterative Methods, algorithm 12.1)."""
        theta, delta = (self.upper + self.lower) / 2.0, (self.upper - self.lower) / 2.0
        sigma = theta / delta
        rho = 1.0 / sigma
        if x is None:
            r, x = b.copy(), np.zeros_like(b)
        else:
            r = b - a @ x
        d = self.inverse_diagonal * r / np.float32(theta)
        for step in range(self.degree):
            x += d
            if step == self.degree - 1:
                break
            r -= a @ d
            rho_next = 1.0 / (2.0 * sigma - rho)
            d *= np.float32(rho_next * rho)
            d += np.float32(2.0 * rho_next / delta) * (self.inverse_diagonal * r)
            rho = rho_next
        return x


class MultigridFactor:
    """A matrix with its V-cycle; :meth:`solve` runs preconditioned CG per column."""

    def __init__(
        self,
        setup: Multigrid,
        system: _Symmetric,
        matrices: list[_Symmetric],
        smoothers: list[_Chebyshev],
        prolongs: list[sp.csr_matrix | None],
        coarse: Factor,
        ahead: _Ahead | None,
    ) -> None:
        """``ahead``: the next factorisation's coarse levels, which a threaded solve's
        first finished worker builds."""
        self._setup, self._system = setup, system
        self._matrices, self._smoothers = matrices, smoothers
        self._prolongs, self._coarse = prolongs, coarse
        self._ahead = ahead
        #: CG iterations of each column of the last solve.
        self.iterations: tuple[int, ...] = ()

    def _vcycle(self, level: int, b: NDArray[np.float32]) -> NDArray[np.float32]:
        if level == len(self._matrices):
            return self._coarse.solve(b[:, None].astype(np.float64))[:, 0].astype(np.float32)
        a, smoother, p = self._matrices[level], self._smoothers[level], self._prolongs[level]
        assert p is not None
        x = smoother.smooth(a, b, None)
        x += p @ self._vcycle(level + 1, p.T @ (b - a @ x))
        return smoother.smooth(a, b, x)

    def _precondition(self, r: NDArray[np.float64]) -> NDArray[np.float64]:
        return self._vcycle(0, r.astype(np.float32)).astype(np.float64)

    def _cg(
        self, b: NDArray[np.float64], x0: NDArray[np.float64] | None
    ) -> tuple[NDArray[np.float64], int]:
        s, a = self._setup, self._system
        target = s.rtol * float(np.linalg.norm(b))
        if target == 0.0:
            return np.zeros_like(b), 0
        x = np.zeros_like(b) if x0 is None else x0
        r = b.copy() if x0 is None else b - a @ x
        if float(np.linalg.norm(r)) <= target:
            return x, 0
        z = self._precondition(r)
        p = z.copy()
        rz = float(r @ z)
        for iteration in range(1, s.max_iter + 1):
            ap = a @ p
            step = rz / float(p @ ap)
            x += step * p
            r -= step * ap
            if float(np.linalg.norm(r)) <= target:
                return x, iteration
            z = self._precondition(r)
            rz, rz_old = float(r @ z), rz
            p *= rz / rz_old
            p += z
        residual = float(np.linalg.norm(r)) / float(np.linalg.norm(b))
        raise ConvergenceError(
            f"multigrid CG did not reach the relative residual {s.rtol:g} in {s.max_iter}"
            f" iterations (it is at {residual:.2e}): the matrix may be near-singular"
        )

    def _cg_then_ahead(
        self, b: NDArray[np.float64], x0: NDArray[np.float64] | None
    ) -> tuple[NDArray[np.float64], int]:
        result = self._cg(b, x0)
        if self._ahead is not None:
            self._ahead.result()  # the first worker done builds them, the other waits
        return result

    def solve(
        self, rhs: NDArray[np.float64], guess: NDArray[np.float64] | None = None
    ) -> NDArray[np.float64]:
        """Solutions for the columns of ``rhs`` (n, k) to the relative residual rtol,
        starting from the columns of ``guess`` (zero when None)."""
        columns = [np.ascontiguousarray(rhs[:, c], dtype=np.float64) for c in range(rhs.shape[1])]
        starts = [None if guess is None else guess[:, c].copy() for c in range(len(columns))]
        # on a small grid the numpy calls are short and two threads mostly wait for the
        # GIL: the 2D gripper (14 619 dofs) ran 15 % faster on one
        threaded = self._system.n >= THREADED_MIN_DOFS
        workers = min(len(columns), os.cpu_count() or 1) if threaded else 1
        if workers > 1:
            with ThreadPoolExecutor(workers) as pool:
                results = list(pool.map(self._cg_then_ahead, columns, starts))
        else:
            results = [self._cg(c, g) for c, g in zip(columns, starts, strict=True)]
        self.iterations = tuple(it for _, it in results)
        return np.stack([x for x, _ in results], axis=1)
