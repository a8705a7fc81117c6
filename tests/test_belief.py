"""Belief predict/update against hand-computed cases."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.discrete_bayes import predict

from trusstouch.skills.belief import Belief
from trusstouch.skills.catalogue import aoa_grid


def _belief(kernel: tuple[float, ...] = (0.0, 1.0, 0.0)) -> Belief:
    return Belief(("A", "B"), aoa_grid(90), kernel)  # AoAs -90, 0, 90, 180


def test_uniform_start_and_marginals() -> None:
    b = _belief()
    assert np.allclose(b.p, 1 / 8)
    assert np.allclose(b.member_marginal(), [0.5, 0.5])
    assert b.entropy() == pytest.approx(3.0)
    assert b.member_entropy() == pytest.approx(1.0)


def test_update_is_bayes_rule() -> None:
    b = _belief()
    lik = np.array([[1, 2, 3, 4], [0, 0, 0, 2]], dtype=float)
    b.update(lik)
    assert np.allclose(b.p, lik / lik.sum())
    b.update(np.array([[1, 1, 1, 1], [3, 3, 3, 3]], dtype=float))
    expected = np.array([[1, 2, 3, 4], [0, 0, 0, 6]]) / 16
    assert np.allclose(b.p, expected)
    assert b.best() == (0, 3)
    assert np.allclose(b.member_marginal(), [10 / 16, 6 / 16])


def test_predict_shifts_each_ring_with_the_kernel() -> None:
    b = _belief((0.1, 0.8, 0.1))
    b.p = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]])
    b.predict(90.0)  # AoA 0 -> 90, spread one step each way, wrapping around the ring
    assert np.allclose(b.p[0], [0.0, 0.1, 0.8, 0.1])
    b.predict(-180.0)
    # roll by -2 steps gives [0.8, 0.1, 0, 0.1]; the kernel spreads it once more
    assert np.allclose(b.p[0], [0.66, 0.16, 0.02, 0.16])
    assert b.p.sum() == pytest.approx(1.0)
    assert np.allclose(b.p[1], 0.0)  # the rings never mix members


def test_predict_equals_filterpys_predict_ring_by_ring() -> None:
    rng = np.random.default_rng(3)
    b = Belief(tuple("ABCDE"), aoa_grid(10), (0.1, 0.7, 0.2))  # a lopsided kernel
    b.p = rng.random(b.p.shape)
    for shift in (-50.0, 0.0, 30.0, 350.0):
        expected = np.stack([predict(ring, b.shift_steps(shift), b.kernel) for ring in b.p])
        b.predict(shift)
        assert np.array_equal(b.p, expected), shift


def test_predict_then_update_follows_a_rotation() -> None:
    b = _belief()
    b.update(np.array([[0, 1, 0, 0], [0, 0, 0, 0.0]]) + 1e-12)
    b.predict(180.0)  # the gripper turned half a turn: AoA 0 became 180
    assert b.best() == (0, 3)
    with pytest.raises(ValueError, match="not a multiple"):
        b.predict(45.0)


def test_bad_likelihoods_and_grids_are_refused() -> None:
    b = _belief()
    with pytest.raises(ValueError, match="shape"):
        b.update(np.ones((3, 4)))
    with pytest.raises(ValueError, match="finite"):
        b.update(np.full((2, 4), np.nan))
    with pytest.raises(ValueError, match="regular grid"):
        Belief(("A",), np.array([0.0, 10.0, 30.0]))
    with pytest.raises(ValueError, match="odd length"):
        Belief(("A",), aoa_grid(90), (0.5, 0.5))
