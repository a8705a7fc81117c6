"""Multifrontal Cholesky factorisation on a geometric nested dissection of a node grid.

The node grid is bisected recursively across its longest axis; each separator plane (and
each final block) is a front: its own dofs and the later dofs they couple to, which on a
grid of elements are the nodes just outside the front's sub-box. Fronts of one depth are
padded to a common size and handled together: assembly and the children's updates are
scatters by index arrays computed once, the dense work runs in the optimised BLAS/LAPACK
that numpy and scipy ship (batched Cholesky and products; a triangular inverse and a
symmetric rank-k update per front). Each front keeps the inverse of its diagonal factor,
so both solve sweeps are batched matrix products.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg.blas import dsyrk
from scipy.linalg.lapack import dtrtri

from trusstouch.designer.assembly import LowerPattern

Index = NDArray[np.int64]


@dataclass(frozen=True)
class _Box:
    """A box of grid nodes."""

    lo: tuple[int, ...]
    hi: tuple[int, ...]  # exclusive

    def slices(self) -> tuple[slice, ...]:
        return tuple(slice(a, b) for a, b in zip(self.lo, self.hi, strict=True))


@dataclass
class _Front:
    """Dofs eliminated at a front, the later ones they couple to, and the tree links."""

    own: Index
    boundary: Index
    depth: int
    parent: int = -1


def _dissect(dof_grid: Index, leaf_nodes: int) -> list[_Front]:
    """Fronts in postorder (children before parents); boundaries not yet sorted."""
    node_shape = dof_grid.shape[:-1]
    fronts: list[_Front] = []

    def dofs(mask_box: _Box, exclude: _Box | None = None) -> Index:
        block = dof_grid[mask_box.slices()]
        if exclude is None:
            values = block.reshape(-1)
        else:
            keep = np.ones(block.shape[:-1], dtype=bool)
            inner = tuple(
                slice(a - o, b - o)
                for a, b, o in zip(exclude.lo, exclude.hi, mask_box.lo, strict=True)
            )
            keep[inner] = False
            values = block[keep].reshape(-1)
        return values[values >= 0]

    def visit(box: _Box, depth: int) -> int:
        size = np.subtract(box.hi, box.lo)
        children: list[int] = []
        own_box = box
        if math.prod(size) > leaf_nodes and size.max() >= 3:
            axis = int(np.argmax(size))
            mid = box.lo[axis] + int(size[axis]) // 2

            def cut(at: tuple[int, ...], value: int) -> tuple[int, ...]:
                return (*at[:axis], value, *at[axis + 1 :])

            own_box = _Box(cut(box.lo, mid), cut(box.hi, mid + 1))
            first, second = _Box(box.lo, cut(box.hi, mid)), _Box(cut(box.lo, mid + 1), box.hi)
            children = [visit(first, depth + 1), visit(second, depth + 1)]
        grown = _Box(
            tuple(max(a - 1, 0) for a in box.lo),
            tuple(min(b + 1, n) for b, n in zip(box.hi, node_shape, strict=True)),
        )
        fronts.append(_Front(dofs(own_box), dofs(grown, exclude=box), depth))
        for c in children:
            fronts[c].parent = len(fronts) - 1
        return len(fronts) - 1

    visit(_Box((0,) * len(node_shape), tuple(node_shape)), 0)
    return fronts


@dataclass(frozen=True)
class _Level:
    """The fronts of one depth, padded to ``k`` own and ``b`` boundary dofs (pad index n).

    A front is kept as its own columns, (k + b, k), and its update matrix, (b, b), stored
    negated (``L21 L21ᵀ`` minus what its children pass on), of which the parents gather
    the lower triangle. The index pairs are (source, destination) flat positions.
    """

    own: Index  # (count, k)
    boundary: Index  # (count, b)
    assemble: tuple[Index, Index]  # CSC data -> own columns
    pad: Index  # own columns: the padded own dofs' unit diagonal
    from_children: tuple[tuple[Index, Index], ...]  # children's updates -> own columns
    passed_on: tuple[tuple[Index, Index], ...]  # children's updates -> this update, per child


def _by_target(src: Index, dst: Index) -> tuple[Index, Index]:
    """The scatter pairs ordered by destination, for memory locality."""
    order = np.argsort(dst)
    return src[order], dst[order]


class Multifrontal:
    """Symbolic analysis of a grid's matrix, done once; :meth:`factorise` per matrix."""

    backend = "multifrontal"

    def __init__(self, pattern: LowerPattern, dof_grid: Index, leaf_nodes: int) -> None:
        n = pattern.n
        self._n = n
        fronts = _dissect(dof_grid, leaf_nodes)
        position = np.empty(n, dtype=np.int64)
        owner = np.empty(n, dtype=np.int64)
        start = 0
        for i, fr in enumerate(fronts):
            position[fr.own] = np.arange(start, start + len(fr.own))
            owner[fr.own] = i
            start += len(fr.own)
        for fr in fronts:
            fr.boundary = fr.boundary[np.argsort(position[fr.boundary])]
        depth = max(fr.depth for fr in fronts)
        by_depth = [[i for i, fr in enumerate(fronts) if fr.depth == d] for d in range(depth + 1)]
        slot = np.empty(len(fronts), dtype=np.int64)  # a front's index within its depth
        for members in by_depth:
            slot[members] = np.arange(len(members))
        k = [max(len(fronts[i].own) for i in m) for m in by_depth]
        b = [max(len(fronts[i].boundary) for i in m) for m in by_depth]

        cols = np.repeat(np.arange(n), np.diff(pattern.indptr))
        rows = pattern.indices.astype(np.int64)
        first = np.where(position[rows] < position[cols], rows, cols)
        later = np.where(position[rows] < position[cols], cols, rows)
        entry_front = owner[first]
        order = np.argsort(entry_front, kind="stable")
        bounds = np.searchsorted(entry_front[order], np.arange(len(fronts) + 1))

        children: list[list[int]] = [[] for _ in fronts]
        for i, fr in enumerate(fronts):
            if fr.parent >= 0:
                children[fr.parent].append(i)
        local = np.full(n, -1, dtype=np.int64)
        levels: list[_Level] = []
        for d, members in enumerate(by_depth):
            f = k[d] + b[d]
            own = np.full((len(members), k[d]), n, dtype=np.int64)
            boundary = np.full((len(members), b[d]), n, dtype=np.int64)
            assemble: tuple[list[Index], list[Index]] = ([], [])
            pad: list[Index] = []
            # per sibling (first, second child): into the own columns and into the update
            into_own: list[tuple[list[Index], list[Index]]] = [([], []), ([], [])]
            into_update: list[tuple[list[Index], list[Index]]] = [([], []), ([], [])]
            for j, i in enumerate(members):
                fr = fronts[i]
                own[j, : len(fr.own)] = fr.own
                boundary[j, : len(fr.boundary)] = fr.boundary
                local[fr.own] = np.arange(len(fr.own))
                local[fr.boundary] = k[d] + np.arange(len(fr.boundary))
                entries = order[bounds[i] : bounds[i + 1]]
                assemble[0].append(entries)
                assemble[1].append(
                    j * f * k[d] + local[later[entries]] * k[d] + local[first[entries]]
                )
                padded = np.arange(len(fr.own), k[d])
                pad.append(j * f * k[d] + padded * (k[d] + 1))
                for which, c in enumerate(children[i]):
                    bc = b[d + 1]
                    t1, t2 = np.tril_indices(len(fronts[c].boundary))
                    source = slot[c] * bc * bc + t1 * bc + t2
                    m1, m2 = local[fronts[c].boundary][t1], local[fronts[c].boundary][t2]
                    to_own = m2 < k[d]
                    into_own[which][0].append(source[to_own])
                    into_own[which][1].append(j * f * k[d] + m1[to_own] * k[d] + m2[to_own])
                    up = ~to_own
                    into_update[which][0].append(source[up])
                    into_update[which][1].append(
                        j * b[d] * b[d] + (m1[up] - k[d]) * b[d] + m2[up] - k[d]
                    )
                local[fr.own] = -1
                local[fr.boundary] = -1
            levels.append(
                _Level(
                    own,
                    boundary,
                    _by_target(np.concatenate(assemble[0]), np.concatenate(assemble[1])),
                    np.concatenate(pad),
                    tuple(
                        _by_target(np.concatenate(a), np.concatenate(t)) for a, t in into_own if a
                    ),
                    tuple(
                        _by_target(np.concatenate(a), np.concatenate(t))
                        for a, t in into_update
                        if a
                    ),
                )
            )
        self._levels = levels[::-1]  # deepest first
        # each level's assembled fronts and update matrices, kept between factorisations:
        # fresh megabyte buffers cost a page fault per page on every factorisation
        self._scratch = [
            (
                np.empty(lv.own.size * (lv.own.shape[1] + lv.boundary.shape[1])),
                np.empty(lv.own.shape[0] * lv.boundary.shape[1] ** 2),
            )
            for lv in self._levels
        ]
        self._busy = threading.Lock()

    def factorise(
        self, data: NDArray[np.float64], previous: NDArray[np.float64] | None = None
    ) -> MultifrontalFactor:
        """Factor of the matrix with lower-triangle CSC data ``data`` (``previous`` is not
        needed: the factor is exact)."""
        with self._busy:
            return self._factorise(data)

    def _factorise(self, data: NDArray[np.float64]) -> MultifrontalFactor:
        factors: list[tuple[NDArray[np.float64], NDArray[np.float64]]] = []
        children = np.zeros(0)
        for level, (columns, flat) in zip(self._levels, self._scratch, strict=True):
            count, k = level.own.shape
            b = level.boundary.shape[1]
            columns.fill(0.0)
            src, dst = level.assemble
            columns[dst] = data[src]
            columns[level.pad] = 1.0
            for src, dst in level.from_children:
                columns[dst] -= children[src]
            front = columns.reshape(count, k + b, k)
            inverse = np.linalg.cholesky(front[:, :k])
            for j in range(count):  # L⁻¹ in place, as the inverse of its transpose
                dtrtri(inverse[j].T, lower=0, overwrite_c=1)
            l21 = front[:, k:] @ inverse.transpose(0, 2, 1)
            update = flat.reshape(count, b, b)
            if count > 4 * b:  # many small fronts: one batched product beats a call each
                np.matmul(l21, l21.transpose(0, 2, 1), out=update)
            else:
                for j in range(count if b else 0):  # lower triangle of L21 L21ᵀ, in place
                    dsyrk(1.0, l21[j].T, beta=0.0, c=update[j].T, trans=1, lower=0, overwrite_c=1)
            for src, dst in level.passed_on:
                flat[dst] += children[src]
            factors.append((inverse, l21))
            children = flat
        return MultifrontalFactor(self._n, self._levels, factors)


class MultifrontalFactor:
    """L = Π (front factors); solves by a forward and a backward sweep over the levels."""

    def __init__(
        self,
        n: int,
        levels: list[_Level],
        factors: list[tuple[NDArray[np.float64], NDArray[np.float64]]],
    ) -> None:
        self._n, self._levels, self._factors = n, levels, factors

    def solve(
        self, rhs: NDArray[np.float64], guess: NDArray[np.float64] | None = None
    ) -> NDArray[np.float64]:
        n, width = self._n, rhs.shape[1]
        x = np.zeros((n + 1, width))  # row n: the padding's zero
        x[:n] = rhs
        for level, (inverse, l21) in zip(self._levels, self._factors, strict=True):
            y = inverse @ x[level.own]
            x[level.own] = y
            delta = (l21 @ y).reshape(-1, width)
            flat = level.boundary.reshape(-1)
            for c in range(width):
                x[:, c] -= np.bincount(flat, weights=delta[:, c], minlength=n + 1)
            x[n] = 0.0
        for level, (inverse, l21) in zip(self._levels[::-1], self._factors[::-1], strict=True):
            z = x[level.own] - l21.transpose(0, 2, 1) @ x[level.boundary]
            x[level.own] = inverse.transpose(0, 2, 1) @ z
            x[n] = 0.0
        return x[:n]
