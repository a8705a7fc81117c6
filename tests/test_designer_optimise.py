"""The design loop: the force inverter's known topology, OC against MMA, stiff pads,
checkpoints, cancellation, determinism and the performance figures."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from scipy import ndimage

from trusstouch.designer.cases import force_inverter, gripper_finger
from trusstouch.designer.model import MechanismModel
from trusstouch.designer.optimise import Checkpoint, Design, IterationRecord, optimise
from trusstouch.designer.performance import performance
from trusstouch.designer.problem import Box, InputPort, Support
from trusstouch.designer.symmetry import full_density

NX, NY = 60, 30


@pytest.fixture(scope="module")
def inverter() -> Design:
    return optimise(force_inverter(NX, NY))


@pytest.fixture(scope="module")
def inverter_mma() -> Design:
    return optimise(force_inverter(NX, NY, optimiser="mma", move=0.2))


def test_inverter_output_moves_against_the_input(inverter: Design) -> None:
    model = MechanismModel(inverter.problem)
    u = model.evaluate(inverter.densities.ravel()).displacement.reshape(-1, 2)
    assert u[model.grid.nodes[0, NY], 0] > 0.5  # the input corner moves along the force, +x
    assert u[model.grid.nodes[NX, NY], 0] < -0.05  # the output corner moves back, -x
    assert inverter.objective == pytest.approx(-u[model.grid.nodes[NX, NY], 0])


def test_inverter_uses_its_material_and_is_nearly_black_and_white(inverter: Design) -> None:
    last = inverter.history[-1]
    assert abs(last.volume - 0.3) < 0.01 * 0.3
    assert last.grayness < 0.15
    assert [r.iteration for r in inverter.history] == list(range(1, inverter.iterations + 1))


def test_inverter_topology(inverter: Design) -> None:
    """Solid (x̃ > 0.5) joins input, clamp and output in one piece; the middle next to the
    symmetry line is empty, and two separate levers (input and output arms) leave the
    symmetry side and meet only in the lower half, at the hinge."""
    solid = inverter.densities > 0.5
    labels, _ = ndimage.label(solid)
    input_el, clamp_el, output_el = labels[0, NY - 1], labels[0, 0], labels[NX - 1, NY - 1]
    assert input_el > 0
    assert input_el == clamp_el == output_el
    middle = inverter.densities[int(0.35 * NX) : int(0.65 * NX), int(0.6 * NY) :]
    assert middle.mean() < 0.05
    upper, arms = ndimage.label(solid[:, NY // 2 :])
    assert arms == 2
    assert upper[0, -1] != upper[-1, -1]


def test_mma_reaches_the_oc_objective(inverter: Design, inverter_mma: Design) -> None:
    assert inverter_mma.converged
    assert abs(inverter_mma.objective - inverter.objective) < 0.1 * inverter.objective
    assert abs(inverter_mma.history[-1].volume - 0.3) < 0.01 * 0.3


def test_stiff_pad_changes_the_design() -> None:
    """Thesis fig. 3.5: the same gripper with and without a stiffer pad region (alpha = 10)."""
    designs = {a: optimise(gripper_finger(NX, NY, alpha=a)) for a in (1.0, 10.0)}
    plain, stiff = designs[1.0], designs[10.0]
    assert np.abs(plain.densities - stiff.densities).mean() > 0.01

    def pad_spread(design: Design) -> float:
        """Non-uniformity of the pad's closing displacement (std / mean over its nodes)."""
        model = MechanismModel(design.problem)
        u = model.evaluate(design.densities.ravel()).displacement.reshape(-1, 2)
        box = design.problem.output_port.box
        closing = -u[model.grid.nodes[np.ix_(*box.node_ranges(design.problem.shape))].ravel(), 1]
        return float(closing.std() / closing.mean())

    def figures(design: Design) -> float:
        return performance(
            design, u_in=1e-3, element_size=1e-3, youngs_modulus=2e9, thickness=5e-3
        ).output_stiffness

    assert pad_spread(stiff) < 0.75 * pad_spread(plain)
    assert figures(stiff) > 1.3 * figures(plain)
    assert stiff.objective == pytest.approx(plain.objective, rel=0.1)


def _small(optimiser: str) -> Design:
    return optimise(force_inverter(20, 10, optimiser=optimiser, max_iter=30, tol=0.0))


@pytest.mark.parametrize("optimiser", ["oc", "mma"])
def test_checkpoint_resume_is_bit_identical(tmp_path: Path, optimiser: str) -> None:
    problem = force_inverter(20, 10, optimiser=optimiser, max_iter=30, tol=0.0)
    full = optimise(problem)
    path = tmp_path / "state.npz"
    seen: list[IterationRecord] = []
    part = optimise(
        problem,
        checkpoint=Checkpoint(path, every=10),
        on_iteration=seen.append,
        should_stop=lambda: len(seen) >= 17,
    )
    assert part.cancelled
    assert part.iterations == 17
    assert not part.converged
    assert sorted(p.name for p in tmp_path.iterdir()) == ["state.npz"]  # no temporary left
    resumed = optimise(problem, resume=path)
    assert resumed.iterations == 30
    np.testing.assert_array_equal(resumed.densities, full.densities)
    assert [r.objective for r in resumed.history] == [r.objective for r in full.history]
    assert resumed.objective == full.objective
    with pytest.raises(ValueError, match="different design problem"):
        optimise(dataclasses.replace(problem, volfrac=0.25), resume=path)


def test_deterministic() -> None:
    a, b = _small("mma"), _small("mma")
    np.testing.assert_array_equal(a.densities, b.densities)
    assert [r.objective for r in a.history] == [r.objective for r in b.history]


def test_cancel_before_the_first_iteration() -> None:
    design = optimise(force_inverter(20, 10), should_stop=lambda: True)
    assert design.cancelled
    assert design.iterations == 0
    assert design.history == ()
    np.testing.assert_allclose(design.densities, 0.3)


def test_performance_figures(inverter: Design) -> None:
    e, h, t, u_in = 2e9, 1e-3, 5e-3, 1e-4
    perf = performance(inverter, u_in=u_in, element_size=h, youngs_modulus=e, thickness=t)
    assert perf.geometric_advantage == pytest.approx(perf.u_out / u_in)
    assert perf.mechanical_advantage == pytest.approx(perf.f_out / perf.f_in)
    assert perf.f_out == pytest.approx(e * t * inverter.problem.output_port.spring * perf.u_out)
    doubled = performance(inverter, u_in=u_in, element_size=h, youngs_modulus=2 * e, thickness=t)
    assert doubled.f_in == pytest.approx(2 * perf.f_in)
    assert doubled.output_stiffness == pytest.approx(2 * perf.output_stiffness)
    assert doubled.geometric_advantage == pytest.approx(perf.geometric_advantage)

    # Independent checks. Prescribed input displacement by a stiff penalty spring:
    p = inverter.problem
    penalty = 1e8
    u_model = u_in / h
    driven = dataclasses.replace(
        p, input_port=dataclasses.replace(p.input_port, spring=penalty, force=penalty * u_model)
    )
    model = MechanismModel(driven)
    u = model.evaluate(inverter.densities.ravel()).displacement.reshape(-1, 2)
    u_out = -u[model.grid.nodes[NX, NY], 0]
    spring = penalty * (u_model - u[model.grid.nodes[0, NY], 0])  # force into the structure
    assert perf.geometric_advantage == pytest.approx(u_out / u_model, rel=1e-6)
    assert perf.f_in == pytest.approx(e * t * h * spring, rel=1e-5)
    # Output stiffness: input corner held in x, a unit load on the output corner.
    corner = Box(x=(0, 0), y=(NY, NY))
    held = dataclasses.replace(
        p,
        supports=(*p.supports, Support(corner, ("x",))),
        input_port=InputPort(p.output_port.box, p.output_port.direction, 0.0, 1.0),
        output_port=dataclasses.replace(p.output_port, spring=0.0),
    )
    model = MechanismModel(held)
    deflection = model.evaluate(inverter.densities.ravel()).u_out
    assert perf.output_stiffness == pytest.approx(e * t / deflection, rel=1e-8)
    with pytest.raises(ValueError, match="thickness"):
        performance(inverter, u_in=u_in, element_size=h, youngs_modulus=e)


def test_full_density_mirrors_the_half_model(inverter: Design) -> None:
    full = full_density(inverter)  # symmetric about the top edge
    assert full.shape == (NX, 2 * NY)
    np.testing.assert_array_equal(full[:, :NY], inverter.densities)
    np.testing.assert_array_equal(full[:, NY:], inverter.densities[:, ::-1])
