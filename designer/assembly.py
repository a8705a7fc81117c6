"""Stiffness assembly on a fixed sparsity pattern, computed once.

The reduced matrix (free dofs only) is stored as its lower triangle in CSC form. One
sparse summation matrix ``S`` maps the element moduli to the CSC data, so assembling is
one sparse product per iteration: ``data = S @ moduli + constant``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray


@dataclass(frozen=True)
class LowerPattern:
    """Lower triangle of a symmetric n x n matrix in CSC form (row indices sorted).

    ``dof_grid``, when the matrix lives on a structured grid, holds the matrix index of each
    node's components, shaped (*node_shape, dim), -1 for a held dof.
    """

    n: int
    indptr: NDArray[np.int32]
    indices: NDArray[np.int32]
    dof_grid: NDArray[np.int64] | None = None

    def mirrored(self) -> tuple[NDArray[np.int32], NDArray[np.int32], NDArray[np.int64]]:
        """CSC (= CSR, by symmetry) pattern of the full matrix, as (indptr, indices, source):
        full data = lower data[source]."""
        cols = np.repeat(np.arange(self.n), np.diff(self.indptr))
        rows = self.indices.astype(np.int64)
        off = np.flatnonzero(rows != cols)
        full_rows = np.concatenate((rows, cols[off]))
        full_cols = np.concatenate((cols, rows[off]))
        order = np.lexsort((full_rows, full_cols))
        counts = np.bincount(full_cols, minlength=self.n)
        return (
            np.concatenate(([0], np.cumsum(counts))).astype(np.int32),
            full_rows[order].astype(np.int32),
            np.concatenate((np.arange(len(rows)), off))[order],
        )


class Assembler:
    """Maps element moduli (and point springs) to the CSC data of the reduced matrix."""

    def __init__(
        self,
        edof: NDArray[np.int64],
        ke: NDArray[np.float64],
        held: NDArray[np.bool_],
        node_shape: tuple[int, ...],
    ) -> None:
        """``edof`` (n_elements, nd) lists each element's dofs on a grid of ``node_shape``
        nodes, ``ke`` is the element matrix for unit modulus, ``held`` flags held dofs."""
        self.free = np.flatnonzero(~held)
        self.n_dofs = len(held)
        n = len(self.free)
        self._index = np.full(self.n_dofs, -1)
        self._index[self.free] = np.arange(n)
        a, b = np.tril_indices(edof.shape[1])
        r, c = self._index[edof[:, a]], self._index[edof[:, b]]
        keep = (r >= 0) & (c >= 0)
        element = np.broadcast_to(np.arange(len(edof))[:, None], r.shape)[keep]
        value = np.broadcast_to(ke[a, b], r.shape)[keep]
        row, col = np.maximum(r, c)[keep], np.minimum(r, c)[keep]
        self._keys, slot = np.unique(col.astype(np.int64) * n + row, return_inverse=True)
        counts = np.bincount(self._keys // n, minlength=n)
        self.pattern = LowerPattern(
            n,
            np.concatenate(([0], np.cumsum(counts))).astype(np.int32),
            (self._keys % n).astype(np.int32),
            self._index.reshape(*node_shape, -1),
        )
        self._sum = sp.csr_matrix((value, (slot, element)), shape=(len(self._keys), len(edof)))

    def assemble(self, moduli: NDArray[np.float64]) -> NDArray[np.float64]:
        """CSC data of the lower triangle for element moduli (Young's modulus per element)."""
        return np.asarray(self._sum @ moduli)

    def springs(
        self, dofs: NDArray[np.int64], stiffness: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """CSC data of point springs: ``stiffness[k]`` (dim x dim) acts on node dofs ``dofs[k]``.

        Held dofs are dropped; the entries fall inside the pattern since a node's dofs are
        coupled through its elements.
        """
        n = self.pattern.n
        a, b = np.tril_indices(dofs.shape[1])
        r, c = self._index[dofs[:, a]], self._index[dofs[:, b]]
        keep = (r >= 0) & (c >= 0)
        keys = np.minimum(r, c)[keep].astype(np.int64) * n + np.maximum(r, c)[keep]
        data = np.zeros(len(self._keys))
        np.add.at(data, np.searchsorted(self._keys, keys), stiffness[:, a, b][keep])
        return data

    def reduce(self, full: NDArray[np.float64]) -> NDArray[np.float64]:
        """The free-dof part of a full dof vector (or of each column)."""
        return full[self.free]

    def expand(self, reduced: NDArray[np.float64]) -> NDArray[np.float64]:
        """A full dof vector (columns) from free-dof values, zero on held dofs."""
        full = np.zeros((self.n_dofs, *reduced.shape[1:]))
        full[self.free] = reduced
        return full
