"""Adjoint sensitivities of u_out against central finite differences, through the filter."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from trusstouch.designer.cases import force_inverter, gripper_finger
from trusstouch.designer.model import MechanismModel
from trusstouch.designer.problem import Box, DesignProblem, StiffRegion


def _inverter_with_regions() -> DesignProblem:
    return dataclasses.replace(
        force_inverter(12, 6),
        stiff=(StiffRegion(Box(x=(8, 12), y=(4, 6)), 8.0),),
        passive_solid=(Box(x=(0, 2), y=(5, 6)),),
        passive_void=(Box(x=(5, 7), y=(0, 2)),),
    )


@pytest.mark.parametrize(
    "problem",
    [_inverter_with_regions(), gripper_finger(8, 6, dim=3, nelz=3, alpha=6.0)],
    ids=["2d", "3d"],
)
def test_gradient_matches_central_differences(problem: DesignProblem) -> None:
    model = MechanismModel(problem)
    dfilter = model.filter
    rng = np.random.default_rng(7)
    x = rng.uniform(0.2, 0.8, int(model.active.sum()))

    def u_out(design: np.ndarray) -> float:
        return model.evaluate(dfilter.physical(design)).u_out

    gradient = dfilter.chain(model.evaluate(dfilter.physical(x)).gradient)
    assert np.ptp(model.alpha) > 0  # a stiff region takes part
    candidates = np.flatnonzero(np.abs(gradient) > 1e-3 * np.abs(gradient).max())
    h = 1e-6
    for j in rng.choice(candidates, size=8, replace=False):
        step = np.zeros_like(x)
        step[j] = h
        fd = (u_out(x + step) - u_out(x - step)) / (2 * h)
        assert abs(fd - gradient[j]) < 1e-5 * abs(gradient[j]), j
