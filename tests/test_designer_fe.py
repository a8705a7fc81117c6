"""Finite elements, assembly, filter and linear solvers against exact answers."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from trusstouch.designer.assembly import Assembler
from trusstouch.designer.cases import gripper_finger
from trusstouch.designer.filter import DensityFilter, filter_matrix
from trusstouch.designer.linsolve import available_backends, make_solver
from trusstouch.designer.mesh import Grid, element_stiffness
from trusstouch.designer.model import MechanismModel
from trusstouch.designer.multigrid import Multigrid


def _dense(assembler: Assembler, data: np.ndarray) -> np.ndarray:
    p = assembler.pattern
    lower = sp.csc_matrix((data, p.indices, p.indptr), shape=(p.n, p.n)).toarray()
    return lower + lower.T - np.diag(np.diag(lower))


@pytest.mark.parametrize(("dim", "rigid_modes"), [(2, 3), (3, 6)])
def test_element_stiffness_is_symmetric_with_rigid_body_modes(dim: int, rigid_modes: int) -> None:
    ke = element_stiffness(dim, 0.3)
    np.testing.assert_allclose(ke, ke.T, atol=1e-15)
    eig = np.linalg.eigvalsh(ke)
    assert np.sum(np.abs(eig) < 1e-12) == rigid_modes
    assert eig.min() > -1e-12


@pytest.mark.parametrize("shape", [(3, 2), (2, 2, 2)])
def test_assembly_matches_naive_dense_sum(shape: tuple[int, ...]) -> None:
    grid = Grid(shape)
    ke = element_stiffness(grid.dim, 0.3)
    rng = np.random.default_rng(1)
    held = np.zeros(grid.n_dofs, dtype=bool)
    held[[0, 1, 4]] = True
    moduli = rng.uniform(0.1, 2.0, grid.n_elements)
    full = np.zeros((grid.n_dofs, grid.n_dofs))
    for e, dofs in enumerate(grid.edof):
        full[np.ix_(dofs, dofs)] += moduli[e] * ke
    assembler = Assembler(grid.edof, ke, held, grid.node_shape)
    dense = _dense(assembler, assembler.assemble(moduli))
    np.testing.assert_allclose(dense, full[np.ix_(~held, ~held)], atol=1e-14)
    np.testing.assert_array_equal(dense, dense.T)


@pytest.mark.parametrize("shape", [(6, 3), (4, 2, 3)])
@pytest.mark.parametrize("backend", ["multifrontal", "scipy"])
def test_uniform_bar_in_tension_is_exact(shape: tuple[int, ...], backend: str) -> None:
    """Uniaxial stress s: u_x = s x / E, lateral contraction -nu s y / E (the patch test)."""
    grid = Grid(shape)
    nu, modulus, sigma = 0.3, 2.0, 1.5
    coords = np.indices(grid.node_shape).reshape(grid.dim, -1).T
    held = np.zeros((grid.n_nodes, grid.dim), dtype=bool)
    held[coords[:, 0] == 0, 0] = True  # rollers on the left face
    origin = np.all(coords == 0, axis=1)
    held[origin] = True
    if grid.dim == 3:  # stop the rotation about x
        held[(coords[:, 0] == 0) & (coords[:, 1] == 0) & (coords[:, 2] == shape[2]), 1] = True
    held = held.reshape(-1)
    load = np.zeros((grid.n_nodes, grid.dim))
    right = coords[:, 0] == shape[0]
    # consistent nodal forces of a uniform traction: half weight at the face's edges
    share = np.prod(
        [
            np.where((c == 0) | (c == n), 0.5, 1.0)
            for c, n in zip(coords[:, 1:].T, shape[1:], strict=True)
        ],
        axis=0,
    )
    load[right, 0] = sigma * share[right]
    assembler = Assembler(grid.edof, element_stiffness(grid.dim, nu), held, grid.node_shape)
    data = assembler.assemble(np.full(grid.n_elements, modulus))
    rhs = assembler.reduce(load.reshape(-1))[:, None]
    u = assembler.expand(make_solver(assembler.pattern, backend).factorise(data).solve(rhs)[:, 0])
    u = u.reshape(grid.n_nodes, grid.dim)
    expected = -nu * sigma / modulus * coords.astype(float)
    expected[:, 0] = sigma / modulus * coords[:, 0]
    np.testing.assert_allclose(u, expected, atol=1e-12)


def test_filter_rows_sum_to_one_and_respect_the_radius() -> None:
    shape, rmin = (7, 5, 3), 1.6
    volumes = np.random.default_rng(2).uniform(0.5, 2.0, 105)
    w = filter_matrix(shape, rmin, volumes)
    np.testing.assert_allclose(np.asarray(w.sum(axis=1)).ravel(), 1.0, atol=1e-14)
    centres = Grid(shape).centres
    rows, cols = w.nonzero()
    assert np.linalg.norm(centres[rows] - centres[cols], axis=1).max() < rmin
    # an interior element sees its 6 face, 12 edge neighbours and itself (√2 < 1.6 < √3)
    assert w[np.ravel_multi_index((3, 2, 1), shape)].nnz == 19


def test_filter_keeps_passive_densities_and_chains_gradients() -> None:
    shape = (6, 4)
    active = np.ones(24, dtype=bool)
    active[:4] = False  # the first column: passive solid
    fixed = np.where(active, 0.0, 1.0)
    f = DensityFilter(shape, 1.5, np.ones(24), active, fixed)
    x = np.random.default_rng(3).uniform(size=20)
    xphys = f.physical(x)
    np.testing.assert_array_equal(xphys[:4], 1.0)
    full = filter_matrix(shape, 1.5, np.ones(24)) @ np.concatenate((np.ones(4), x))
    np.testing.assert_allclose(xphys[4:], full[4:], atol=1e-15)
    g = np.random.default_rng(4).normal(size=24)
    np.testing.assert_allclose(f.chain(g), f.weights.T @ g, atol=1e-15)


@pytest.mark.parametrize("dim", [2, 3])
def test_backends_agree(dim: int) -> None:
    problem = gripper_finger(24, 12, dim=dim, nelz=4)
    model = MechanismModel(problem, "scipy")
    # densities from 0.1 up: at E_min's 1e-9 contrast any two backends differ by ~1e-9
    x = np.random.default_rng(5).uniform(0.1, 1.0, model.grid.n_elements)
    data = model.structure(x) + model.input.spring + model.output.spring
    rhs = np.column_stack((model.load, model.output.selector))
    backends = available_backends(model.assembler.pattern)
    assert {"multifrontal", "scipy", "spsolve"} <= set(backends)
    direct = [b for b in backends if b != "mgcg"]
    results = {
        b: make_solver(model.assembler.pattern, b).factorise(data).solve(rhs) for b in direct
    }
    reference = results["spsolve"]
    for backend, u in results.items():
        assert np.abs(u - reference).max() <= 1e-9 * np.abs(reference).max(), backend
    # the iterative backend: to its relative residual, and u_out to about the same
    mgcg = make_solver(model.assembler.pattern, "mgcg")
    assert isinstance(mgcg, Multigrid)
    u = mgcg.factorise(data).solve(rhs)
    indptr, indices, source = model.assembler.pattern.mirrored()
    full = sp.csr_matrix((data[source], indices, indptr))
    residual = np.linalg.norm(full @ u - rhs, axis=0) / np.linalg.norm(rhs, axis=0)
    assert residual.max() <= mgcg.rtol
    selector = model.output.selector
    error = abs(selector @ u[:, 0] - selector @ reference[:, 0]) / abs(selector @ reference[:, 0])
    print(f"mgcg: residuals {residual}, u_out relative error {error:.1e}")
    assert error <= 10 * mgcg.rtol


def test_unknown_backend() -> None:
    pattern = MechanismModel(gripper_finger(12, 6), "scipy").assembler.pattern
    with pytest.raises(ValueError, match="unknown linear-solver backend 'mumps'"):
        make_solver(pattern, "mumps")
