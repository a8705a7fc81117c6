"""Structured grids of unit Q4 (2D, plane stress) or H8 (3D) elements.

Coordinates are in element units with the origin at the domain's lower corner. Nodes,
elements and the per-element arrays are numbered in C order of the (x, y[, z]) grid
indices, so an element array reshaped to ``shape`` is indexed ``[ix, iy(, iz)]``; a node's
dofs are ``dim * node + component``.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from numpy.typing import NDArray


def corner_offsets(dim: int) -> NDArray[np.int64]:
    """The unit cell's corners as grid offsets, in C order: the element's local node order."""
    return np.array(list(itertools.product((0, 1), repeat=dim)), dtype=np.int64)


def _elasticity(dim: int, nu: float) -> NDArray[np.float64]:
    """Voigt elasticity matrix for E = 1: plane stress in 2D, isotropic solid in 3D."""
    if dim == 2:
        return np.array([[1.0, nu, 0.0], [nu, 1.0, 0.0], [0.0, 0.0, (1.0 - nu) / 2.0]]) / (
            1.0 - nu * nu
        )
    lam = nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
    mu = 1.0 / (2.0 * (1.0 + nu))
    d = np.zeros((6, 6))
    d[:3, :3] = lam
    d[range(3), range(3)] += 2.0 * mu
    d[range(3, 6), range(3, 6)] = mu
    return d


def _voigt_pairs(dim: int) -> list[tuple[int, int]]:
    """Strain components as (i, j) pairs: the normals, then the shears in Voigt order."""
    shears = [(0, 1)] if dim == 2 else [(1, 2), (0, 2), (0, 1)]
    return [(i, i) for i in range(dim)] + shears


def element_stiffness(dim: int, nu: float) -> NDArray[np.float64]:
    """Stiffness matrix of the unit element for E = 1 (unit thickness in 2D).

    Integrated exactly by 2-point Gauss quadrature per axis; dofs in the local node order
    of :func:`corner_offsets`, components interleaved.
    """
    corners = corner_offsets(dim)
    n_dof = dim * len(corners)
    d = _elasticity(dim, nu)
    pairs = _voigt_pairs(dim)
    gauss = (0.5 - 0.5 / math.sqrt(3.0), 0.5 + 0.5 / math.sqrt(3.0))
    ke = np.zeros((n_dof, n_dof))
    for point in itertools.product(gauss, repeat=dim):
        xi = np.array(point)
        # 1D shape factors per corner and axis, and their derivatives (±1).
        factor = np.where(corners == 1, xi, 1.0 - xi)
        slope = np.where(corners == 1, 1.0, -1.0)
        grad = np.empty((len(corners), dim))
        for j in range(dim):
            others = np.prod(np.delete(factor, j, axis=1), axis=1)
            grad[:, j] = slope[:, j] * others
        b = np.zeros((len(pairs), n_dof))
        for row, (i, j) in enumerate(pairs):
            b[row, i::dim] += grad[:, j]
            if i != j:
                b[row, j::dim] += grad[:, i]
        ke += b.T @ d @ b / 2.0**dim
    return ke


class Grid:
    """Node, dof and element numbering of a structured grid of unit elements."""

    def __init__(self, shape: tuple[int, ...]) -> None:
        self.shape = shape
        self.dim = len(shape)
        self.node_shape = tuple(n + 1 for n in shape)
        self.n_elements = math.prod(shape)
        self.n_nodes = math.prod(self.node_shape)
        self.n_dofs = self.dim * self.n_nodes
        nodes = np.arange(self.n_nodes).reshape(self.node_shape)
        first = nodes[tuple(slice(0, n) for n in shape)].ravel()
        strides = np.array([nodes.strides[k] // nodes.itemsize for k in range(self.dim)])
        element_nodes = first[:, None] + corner_offsets(self.dim) @ strides
        self.nodes = nodes
        #: Global dofs of each element, (n_elements, dim * 2**dim), in local dof order.
        self.edof = (element_nodes[:, :, None] * self.dim + np.arange(self.dim)).reshape(
            self.n_elements, -1
        )
        #: Element centres, (n_elements, dim).
        self.centres = np.indices(shape).reshape(self.dim, -1).T + 0.5
        #: Element volumes (areas in 2D): all unit.
        self.volumes = np.ones(self.n_elements)
