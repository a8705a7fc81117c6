"""The discretised mechanism problem: densities to stiffness, state and adjoint solves and
the sensitivity of the output displacement."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from trusstouch.designer.assembly import Assembler
from trusstouch.designer.filter import DensityFilter
from trusstouch.designer.linsolve import make_solver
from trusstouch.designer.mesh import Grid, element_stiffness
from trusstouch.designer.problem import AXES, DesignProblem, Port, ProblemError, element_mask


@dataclass(frozen=True)
class Evaluation:
    """u_out = Lᵀ U at some physical densities, its gradient w.r.t. them, U (all dofs) and
    the free-dof state and adjoint solutions (n, 2), the next evaluation's starting guess."""

    u_out: float
    gradient: NDArray[np.float64]
    displacement: NDArray[np.float64]
    solution: NDArray[np.float64]


@dataclass(frozen=True)
class PortVectors:
    """A port in reduced-dof form: ``selector`` gives its mean displacement along its
    direction (Lᵀ U) and the spring's CSC data ``spring``."""

    selector: NDArray[np.float64]
    spring: NDArray[np.float64]


class MechanismModel:
    """Finite-element model of a :class:`DesignProblem` with one factorisation per solve."""

    def __init__(self, problem: DesignProblem, backend: str = "auto") -> None:
        p = problem
        self.problem = p
        self.grid = grid = Grid(p.shape)
        self.ke = element_stiffness(grid.dim, p.nu)
        self.assembler = Assembler(grid.edof, self.ke, self._held(p, grid), grid.node_shape)
        self.solver = make_solver(self.assembler.pattern, backend)
        solid = element_mask(p.passive_solid, p.shape).ravel()
        void = element_mask(p.passive_void, p.shape).ravel()
        self.active = ~(solid | void)
        self.filter = DensityFilter(
            p.shape, p.rmin, grid.volumes, self.active, solid.astype(np.float64)
        )
        self.alpha = np.ones(grid.n_elements)
        for region in p.stiff:  # a later region overrides an earlier one where they overlap
            self.alpha[element_mask([region.box], p.shape).ravel()] = region.alpha
        self.input = self._port(p.input_port, "input_port")
        self.output = self._port(p.output_port, "output_port")
        #: Reduced load vector of the input force.
        self.load = p.input_port.force * self.input.selector
        self._last: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None

    @staticmethod
    def _held(p: DesignProblem, grid: Grid) -> NDArray[np.bool_]:
        """Held dofs: the supports' components and the symmetry plane's normal."""
        held = np.zeros(grid.n_dofs, dtype=bool)
        pairs = [(s.box, s.fix) for s in p.supports]
        if p.symmetry is not None:
            pairs.append((p.symmetry.box(p.shape), (p.symmetry.axis,)))
        for box, components in pairs:
            nodes = grid.nodes[np.ix_(*box.node_ranges(p.shape))].ravel()
            for axis in components:
                held[nodes * grid.dim + AXES.index(axis)] = True
        return held

    def _port(self, port: Port, where: str) -> PortVectors:
        grid = self.grid
        nodes = grid.nodes[np.ix_(*port.box.node_ranges(grid.shape))].ravel()
        direction = np.array(port.direction) / np.linalg.norm(port.direction)
        dofs = nodes[:, None] * grid.dim + np.arange(grid.dim)
        selector = np.zeros(grid.n_dofs)
        selector[dofs] = direction / len(nodes)
        reduced = self.assembler.reduce(selector)
        if not reduced.any():
            raise ProblemError(f"{where}: all of the port's dofs along its direction are held")
        block = port.spring / len(nodes) * np.outer(direction, direction)
        spring = self.assembler.springs(dofs, np.broadcast_to(block, (len(nodes), *block.shape)))
        return PortVectors(reduced, spring)

    def moduli(self, xphys: NDArray[np.float64]) -> NDArray[np.float64]:
        """Element Young's moduli by modified SIMP, times the stiff regions' alpha."""
        p = self.problem
        return self.alpha * (p.e_min + xphys**p.penal * (p.e0 - p.e_min))

    def structure(self, xphys: NDArray[np.float64]) -> NDArray[np.float64]:
        """CSC data of the structure's reduced stiffness matrix, without port springs."""
        return self.assembler.assemble(self.moduli(xphys))

    def system(self, xphys: NDArray[np.float64]) -> NDArray[np.float64]:
        """CSC data of the analysed matrix: the structure with both port springs (the last
        one is remembered, for the next evaluation's ``previous``)."""
        if self._last is not None and np.array_equal(self._last[0], xphys):
            return self._last[1]
        data = self.structure(xphys) + self.input.spring + self.output.spring
        self._last = (xphys.copy(), data)
        return data

    def evaluate(
        self,
        xphys: NDArray[np.float64],
        guess: NDArray[np.float64] | None = None,
        previous: NDArray[np.float64] | None = None,
    ) -> Evaluation:
        """Output displacement and its adjoint gradient: with K λ = L (K symmetric, one
        factorisation for both solves), ∂u_out/∂x̃_e = -λ_eᵀ (∂K_e/∂x̃_e) u_e. ``guess``
        (a previous evaluation's ``solution``) starts an iterative solver, and
        ``previous`` (that evaluation's densities) may seed its preconditioner."""
        p = self.problem
        prior = None if previous is None else self.system(previous)
        solution = self.solver.factorise(self.system(xphys), prior).solve(
            np.column_stack((self.load, self.output.selector)), guess
        )
        u = self.assembler.expand(solution[:, 0])
        lam = self.assembler.expand(solution[:, 1])
        edof = self.grid.edof
        coupling = np.einsum("ij,ij->i", lam[edof] @ self.ke, u[edof])
        slope = self.alpha * p.penal * xphys ** (p.penal - 1.0) * (p.e0 - p.e_min)
        u_out = float(self.output.selector @ solution[:, 0])
        return Evaluation(u_out, -slope * coupling, u, solution)
