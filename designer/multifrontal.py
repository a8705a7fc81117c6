"""Multifrontal Cholesky factorisation on a geometric nested dissection of a node grid.

The node grid is bisected recursively across its longest axis; each separator plane (and
each final block) is a front: its own dofs and the later dofs they couple to, which on a
grid of elements are the nodes just outside the front's sub-box. Fronts of one depth are
padded to a common size and factorised together with numpy's batched dense kernels, so the
work runs in the optimised BLAS/LAPACK that numpy ships and the Python overhead grows with
the depth of the tree, not with the number of fronts. Each front keeps the inverse of its
diagonal factor, so both solve sweeps are batched matrix products too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg.lapack import dtrtri

from trusstouch.designer.assembly import LowerPattern

Index = NDArray[np.int64]


@dataclass(frozen=True)
class _Box:
    lo: tuple[int, ...]
    hi: tuple[int, ...]  # exclusive

    def slices(self) -> tuple[slice, ...]:
        return tuple(slice(a, b) for a, b in zip(self.lo, self.hi, strict=True))


@dataclass
class _Front:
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
    """The fronts of one depth, padded to ``k`` own and ``b`` boundary dofs (pad index n)."""

    own: Index  # (count, k)
    boundary: Index  # (count, b)
    assemble_src: Index  # indices in the CSC data of the matrix entries ...
    assemble_dst: Index  # ... and their flat front positions
    pad_dst: Index  # flat positions of the padded own dofs' unit diagonal
    extend: tuple[tuple[Index, Index], ...]  # (src in the children's fronts, dst) per sibling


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
            dst: list[Index] = []
            src: list[Index] = []
            pad: list[Index] = []
            extend: list[tuple[list[Index], list[Index]]] = [([], []), ([], [])]
            for j, i in enumerate(members):
                fr = fronts[i]
                own[j, : len(fr.own)] = fr.own
                boundary[j, : len(fr.boundary)] = fr.boundary
                local[fr.own] = np.arange(len(fr.own))
                local[fr.boundary] = k[d] + np.arange(len(fr.boundary))
                entries = order[bounds[i] : bounds[i + 1]]
                dst.append(j * f * f + local[later[entries]] * f + local[first[entries]])
                src.append(entries)
                padded = np.arange(len(fr.own), k[d])
                pad.append(j * f * f + padded * (f + 1))
                for which, c in enumerate(children[i]):
                    child = fronts[c]
                    kc, fc = k[d + 1], k[d + 1] + b[d + 1]
                    t1, t2 = np.tril_indices(len(child.boundary))
                    target = local[child.boundary]
                    extend[which][0].append(slot[c] * fc * fc + (kc + t1) * fc + kc + t2)
                    extend[which][1].append(j * f * f + target[t1] * f + target[t2])
                local[fr.own] = -1
                local[fr.boundary] = -1
            levels.append(
                _Level(
                    own,
                    boundary,
                    *_by_target(np.concatenate(src), np.concatenate(dst)),
                    np.concatenate(pad),
                    tuple(_by_target(np.concatenate(s), np.concatenate(t)) for s, t in extend if s),
                )
            )
        self._levels = levels[::-1]  # deepest first

    def factorise(self, data: NDArray[np.float64]) -> MultifrontalFactor:
        """Factor of the matrix with lower-triangle CSC data ``data``; the children's update
        matrices stay in their fronts' lower-right blocks, where the parents gather them."""
        factors: list[tuple[NDArray[np.float64], NDArray[np.float64]]] = []
        children = np.zeros(0)
        for level in self._levels:
            count, k = level.own.shape
            f = k + level.boundary.shape[1]
            flat = np.zeros(count * f * f)
            flat[level.assemble_dst] = data[level.assemble_src]
            flat[level.pad_dst] = 1.0
            for src, dst in level.extend:
                flat[dst] += children[src]
            fronts = flat.reshape(count, f, f)
            inverse = np.linalg.cholesky(fronts[:, :k, :k])
            for j in range(count):
                inverse[j] = dtrtri(inverse[j], lower=1)[0]
            l21 = fronts[:, k:, :k] @ inverse.transpose(0, 2, 1)
            fronts[:, k:, k:] -= l21 @ l21.transpose(0, 2, 1)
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

    def solve(self, rhs: NDArray[np.float64]) -> NDArray[np.float64]:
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
