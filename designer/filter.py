"""Density filter: physical densities as volume-weighted averages of the design variables.

x̃_i = Σ_j H_ij v_j x_j / Σ_j H_ij v_j with H_ij = max(0, rmin - |c_i - c_j|) over element
centres c. Passive elements keep their fixed density but still feed their neighbours, so
the map from the design variables (active elements only) to x̃ is affine: x̃ = W x + c.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray


def filter_matrix(
    shape: tuple[int, ...], rmin: float, volumes: NDArray[np.float64]
) -> sp.csr_matrix:
    """Row-normalised filter matrix over all elements of a grid (C order of ``shape``).

    Built from the integer offsets within the radius, without a loop over elements.
    """
    reach = math.ceil(rmin) - 1
    offsets = np.array(list(itertools.product(range(-reach, reach + 1), repeat=len(shape))))
    weights = rmin - np.linalg.norm(offsets, axis=1)
    offsets, weights = offsets[weights > 0], weights[weights > 0]
    cells = np.indices(shape).reshape(len(shape), -1).T
    neighbours = cells[:, None, :] + offsets[None, :, :]
    inside = np.all((neighbours >= 0) & (neighbours < np.array(shape)), axis=2)
    rows = np.broadcast_to(np.arange(len(cells))[:, None], inside.shape)[inside]
    cols = np.ravel_multi_index(tuple(neighbours[inside].T), shape)
    h = sp.csr_matrix(
        (np.broadcast_to(weights, inside.shape)[inside] * volumes[cols], (rows, cols)),
        shape=(len(cells), len(cells)),
    )
    return sp.csr_matrix(sp.diags(1.0 / np.asarray(h.sum(axis=1)).ravel()) @ h)


class DensityFilter:
    """The affine map x̃ = W x + c from design variables to physical densities."""

    def __init__(
        self,
        shape: tuple[int, ...],
        rmin: float,
        volumes: NDArray[np.float64],
        active: NDArray[np.bool_],
        fixed: NDArray[np.float64],
    ) -> None:
        """``active`` flags the design elements; ``fixed`` holds the passive densities."""
        full = filter_matrix(shape, rmin, volumes)
        keep = sp.diags(active.astype(np.float64))
        passive = np.where(active, 0.0, fixed)
        self.weights = sp.csr_matrix((keep @ full)[:, np.flatnonzero(active)])
        self.offset = keep @ (full @ passive) + passive
        self._weights_t = sp.csr_matrix(self.weights.T)

    def physical(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Physical densities of all elements for the design variables ``x``."""
        return np.asarray(self.weights @ x + self.offset)

    def chain(self, grad: NDArray[np.float64]) -> NDArray[np.float64]:
        """Gradient with respect to the design variables from that w.r.t. x̃."""
        return np.asarray(self._weights_t @ grad)
