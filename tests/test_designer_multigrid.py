"""The multigrid-preconditioned CG backend: its coarse levels, its solves (coarse levels
from the previous matrix included), and the design loop on it (warm starts and the lag
included) resuming bit-identical."""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

from trusstouch.designer import linsolve, multigrid
from trusstouch.designer.assembly import LowerPattern
from trusstouch.designer.cases import gripper_finger
from trusstouch.designer.linsolve import make_solver
from trusstouch.designer.model import MechanismModel
from trusstouch.designer.multigrid import ConvergenceError, Multigrid, coarsen, galerkin
from trusstouch.designer.optimise import Checkpoint, optimise


def _dense(pattern: LowerPattern, data: np.ndarray) -> np.ndarray:
    lower = sp.csc_matrix((data, pattern.indices, pattern.indptr), shape=(pattern.n,) * 2)
    full = lower.toarray()
    return np.asarray(full + full.T - np.diag(np.diag(full)))


def _system(dim: int) -> tuple[MechanismModel, np.ndarray, np.ndarray]:
    model = MechanismModel(gripper_finger(24, 12, dim=dim, nelz=4), "scipy")
    x = np.random.default_rng(7).uniform(0.05, 1.0, model.grid.n_elements)
    data = model.structure(x) + model.input.spring + model.output.spring
    return model, data, np.column_stack((model.load, model.output.selector))


@pytest.mark.parametrize("table", [True, False], ids=["by-table", "by-sort"])
@pytest.mark.parametrize("dim", [2, 3])
def test_galerkin_map_gives_pt_a_p(dim: int, table: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    if not table:  # the coarse entries numbered by np.unique, as for a large coarse level
        monkeypatch.setattr(multigrid, "_TABLE_LIMIT", 0)
    model, data, _ = _system(dim)
    pattern = model.assembler.pattern
    assert pattern.dof_grid is not None
    step = coarsen(pattern.dof_grid)
    assert step is not None
    prolong, coarse_grid = step
    g, coarse = galerkin(pattern, prolong, coarse_grid)
    expected = prolong.T.toarray() @ _dense(pattern, data) @ prolong.toarray()
    np.testing.assert_allclose(_dense(coarse, g @ data), expected, atol=1e-12 * abs(expected).max())
    assert coarse.n == prolong.shape[1] == int((coarse_grid >= 0).sum())


def test_prolongation_is_linear_interpolation_and_skips_odd_axes() -> None:
    # 4 x 3 elements, nothing held: x is halved (5 -> 3 nodes), y (3 elements) is kept
    dof_grid = np.arange(5 * 4 * 2).reshape(5, 4, 2)
    step = coarsen(dof_grid)
    assert step is not None
    prolong, coarse_grid = step
    assert coarse_grid.shape == (3, 4, 2)
    xs = np.indices((3, 4))[0] * 2.0  # coarse node x coordinates in fine units
    coarse_field = np.stack((xs, 0.5 * xs), axis=-1).reshape(-1)  # linear in x
    fine = (prolong @ coarse_field).reshape(5, 4, 2)
    fine_x = np.indices((5, 4))[0].astype(float)
    np.testing.assert_allclose(fine[..., 0], fine_x)
    np.testing.assert_allclose(fine[..., 1], 0.5 * fine_x)
    assert coarsen(np.arange(2 * 4 * 2).reshape(2, 4, 2)) is None  # 1 x 3 elements


def test_held_dofs_stay_held_on_the_coarse_grid() -> None:
    model, _, _ = _system(3)
    grid = model.assembler.pattern.dof_grid
    assert grid is not None
    step = coarsen(grid)
    assert step is not None
    _, coarse_grid = step
    np.testing.assert_array_equal(coarse_grid < 0, grid[::2, ::2, ::2] < 0)


@pytest.mark.parametrize("dim", [2, 3])
def test_solves_to_its_tolerance_and_a_good_guess_needs_no_iteration(
    dim: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    model, data, rhs = _system(dim)
    pattern = model.assembler.pattern
    mg = Multigrid(pattern, lambda c: make_solver(c, "multifrontal"), coarse_dofs=200, rtol=1e-9)
    assert len(mg.sizes) >= 2
    assert mg.sizes[-1] <= 200 < mg.sizes[-2]
    factor = mg.factorise(data)
    u = factor.solve(rhs)
    full = _dense(pattern, data)
    residual = np.linalg.norm(full @ u - rhs, axis=0) / np.linalg.norm(rhs, axis=0)
    assert residual.max() <= 1e-9
    assert 0 < max(factor.iterations) < 60
    exact = make_solver(pattern, "multifrontal").factorise(data).solve(rhs)
    factor.solve(rhs, guess=exact)
    assert factor.iterations == (0, 0)
    np.testing.assert_array_equal(factor.solve(rhs), u)  # deterministic
    monkeypatch.setattr(multigrid, "THREADED_MIN_DOFS", 0)  # a column per thread
    np.testing.assert_array_equal(factor.solve(rhs), u)


def test_coarse_levels_from_the_previous_matrix_built_ahead_by_the_solve(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    model, first, rhs = _system(3)
    x = np.random.default_rng(8).uniform(0.05, 1.0, model.grid.n_elements)
    second = model.structure(x) + model.input.spring + model.output.spring
    pattern = model.assembler.pattern

    def setup() -> Multigrid:
        direct = functools.partial(make_solver, backend="multifrontal")
        return Multigrid(pattern, direct, coarse_dofs=200, rtol=1e-9)

    unlagged = setup().factorise(second, previous=first).solve(rhs)  # a small grid: no lag
    np.testing.assert_array_equal(unlagged, setup().factorise(second).solve(rhs))
    monkeypatch.setattr(multigrid, "THREADED_MIN_DOFS", 0)  # threaded solves, and the lag
    mg = setup()
    assert mg.lags
    mg.factorise(first).solve(rhs)
    factor = mg.factorise(second, previous=first)
    u = factor.solve(rhs)
    assert mg._ahead is not None
    assert mg._ahead._built is not None  # the second matrix's, by the solve's idle worker
    residual = np.linalg.norm(_dense(pattern, second) @ u - rhs, axis=0)
    assert (residual / np.linalg.norm(rhs, axis=0)).max() <= 1e-9
    assert not np.array_equal(u, unlagged)  # another preconditioner, another CG path
    # built on demand when nothing was built ahead: the same bits
    np.testing.assert_array_equal(setup().factorise(second, previous=first).solve(rhs), u)


def test_not_converging_is_a_clear_error() -> None:
    model, data, rhs = _system(2)
    mg = Multigrid(
        model.assembler.pattern,
        lambda c: make_solver(c, "multifrontal"),
        coarse_dofs=200,
        max_iter=2,
    )
    with pytest.raises(ConvergenceError, match=r"did not reach the relative residual 0\.0001 in 2"):
        mg.factorise(data).solve(rhs)


def test_auto_chooses_multigrid_for_large_grids(monkeypatch: pytest.MonkeyPatch) -> None:
    pattern_3d = MechanismModel(gripper_finger(12, 6, dim=3, nelz=4), "scipy").assembler.pattern
    pattern_2d = MechanismModel(gripper_finger(40, 20), "scipy").assembler.pattern
    assert pattern_3d.n < pattern_2d.n
    monkeypatch.setattr(linsolve, "MGCG_MIN_DOFS", pattern_2d.n)
    assert linsolve.resolve_backend(pattern_2d, "auto") == "mgcg"
    assert make_solver(pattern_2d).backend == "mgcg"
    assert make_solver(pattern_3d).backend == "multifrontal"
    monkeypatch.setattr(linsolve, "MGCG_MIN_DOFS", pattern_3d.n)
    assert make_solver(pattern_3d).backend == "mgcg"
    assert make_solver(pattern_3d, "direct").backend == "multifrontal"  # never iterative
    gridless = LowerPattern(pattern_2d.n, pattern_2d.indptr, pattern_2d.indices)
    assert make_solver(gridless).backend == ("cholmod" if linsolve.cholespy else "scipy")
    with pytest.raises(ValueError, match="'direct', 'auto'"):
        make_solver(pattern_2d, "lu")


@pytest.mark.parametrize("lagged", [False, True], ids=["exact-coarse", "lagged-coarse"])
def test_a_3d_design_on_multigrid_matches_the_direct_one_and_resumes_exactly(
    tmp_path: Path, lagged: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    if lagged:  # coarse levels from the previous iteration's matrix, as on a large grid;
        # three levels and the lag take another CG path, on which this small design drifts
        # 1e-3 from the direct one at 1e-4: compared at 1e-8, it ends within 1e-6
        monkeypatch.setattr(multigrid, "THREADED_MIN_DOFS", 0)
        monkeypatch.setattr(linsolve, "MGCG_COARSE_DOFS", 500)
        monkeypatch.setattr(linsolve, "MGCG_RTOL", 1e-8)
    problem = gripper_finger(16, 8, dim=3, nelz=4, max_iter=12, tol=0.0)
    direct = optimise(problem, solver="multifrontal")
    iterative = optimise(problem, solver="mgcg")
    assert iterative.backend == "mgcg"
    assert abs(iterative.objective - direct.objective) <= 1e-4 * abs(direct.objective)
    np.testing.assert_allclose(iterative.densities, direct.densities, atol=1e-3)

    path = tmp_path / "state.npz"
    stop_at = iter(range(100))
    optimise(
        problem,
        solver="mgcg",
        checkpoint=Checkpoint(path, every=1),
        should_stop=lambda: next(stop_at) == 5,
    )
    resumed = optimise(problem, solver="mgcg", resume=path)
    np.testing.assert_array_equal(resumed.densities, iterative.densities)
    assert resumed.objective == iterative.objective
