"""The belief over (member, AoA) pairs: a ring of AoAs per member, kept as filterpy's
discrete Bayes filter keeps one.

``predict`` follows a commanded rotation of the gripper (a circular shift of every member's
ring, convolved with the rotation-error kernel); ``update`` multiplies in a likelihood.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from filterpy.discrete_bayes import normalize, update
from numpy.typing import NDArray
from scipy.ndimage import convolve

DEFAULT_ROTATION_KERNEL = (0.05, 0.9, 0.05)
"""Probability that a commanded rotation lands one grid step short, on target, one past."""


class Belief:
    """A discrete distribution over ``members`` x ``aoas_deg`` (a regular ring)."""

    def __init__(
        self,
        members: Sequence[str],
        aoas_deg: NDArray[np.float64],
        kernel: Sequence[float] = DEFAULT_ROTATION_KERNEL,
    ) -> None:
        aoas = np.asarray(aoas_deg, dtype=np.float64)
        steps = np.diff(aoas)
        if (
            len(aoas) < 2
            or not np.allclose(steps, steps[0])
            or not np.isclose(steps[0] * len(aoas), 360.0)
        ):
            raise ValueError("AoAs must be a regular grid around the full circle")
        if len(kernel) % 2 != 1 or not np.isclose(sum(kernel), 1.0) or min(kernel) < 0:
            raise ValueError("the rotation kernel must have odd length and sum to one")
        self.members = tuple(members)
        self.aoas_deg = aoas
        self.step_deg = float(steps[0])
        self.kernel = np.asarray(kernel, dtype=np.float64)
        self.p = np.full((len(self.members), len(aoas)), 1.0 / (len(self.members) * len(aoas)))

    def copy(self) -> Belief:
        b = Belief(self.members, self.aoas_deg, tuple(self.kernel))
        b.p = self.p.copy()
        return b

    def shift_steps(self, shift_deg: float) -> int:
        k = shift_deg / self.step_deg
        n = round(k)
        if abs(k - n) > 1e-6:
            raise ValueError(
                f"shift {shift_deg} deg is not a multiple of the {self.step_deg} deg grid"
            )
        return int(n)

    def predict(self, shift_deg: float) -> None:
        """The gripper turned by ``shift_deg``: every AoA moves by it, give or take a step."""
        k = self.shift_steps(shift_deg)
        # filterpy's predict step (roll, then convolve wrapping round), every ring at once: a
        # kernel one member high never mixes members.
        self.p = convolve(np.roll(self.p, k, axis=1), self.kernel[None, :], mode="wrap")

    def update(self, likelihood: NDArray[np.float64]) -> float:
        """Bayes' rule with a likelihood of the same shape as the belief; the log of the
        evidence, the likelihood the belief predicted for this observation (how well any
        pair it holds explains it)."""
        lik = np.asarray(likelihood, dtype=np.float64)
        if lik.shape != self.p.shape:
            raise ValueError(f"likelihood shape {lik.shape} != belief shape {self.p.shape}")
        if not np.isfinite(lik).all() or lik.min() < 0 or lik.max() <= 0:
            raise ValueError("likelihood must be finite, non-negative and not all zero")
        evidence = float((lik * self.p).sum())
        post = update(lik.ravel(), self.p.ravel())
        if not np.isfinite(post).all() or evidence <= 0:
            raise ValueError("the likelihood leaves no probability on any pair")
        self.p = post.reshape(self.p.shape)
        return float(np.log(evidence))

    def member_marginal(self) -> NDArray[np.float64]:
        return np.asarray(self.p.sum(axis=1))

    def aoa_marginal(self, member: int | None = None) -> NDArray[np.float64]:
        """Over AoAs, for one member (conditional) or all together."""
        if member is None:
            return np.asarray(self.p.sum(axis=0))
        return np.asarray(normalize(self.p[member].copy()))

    def entropy(self) -> float:
        """Entropy of the joint belief, in bits."""
        q = self.p[self.p > 0]
        return float(-(q * np.log2(q)).sum())

    def member_entropy(self) -> float:
        q = self.member_marginal()
        q = q[q > 0]
        return float(-(q * np.log2(q)).sum())

    def best(self) -> tuple[int, int]:
        """The most probable member, and its most probable AoA (indices)."""
        m = int(np.argmax(self.member_marginal()))
        return m, int(np.argmax(self.p[m]))
