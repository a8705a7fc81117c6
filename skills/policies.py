"""Next-AoA policies: given the belief and the last grasp's votes, which reachable rotation
of the gripper to make before the next grasp.

* ``thesis``: the information-based method of thesis chapter 5 (tau-pruned candidates, summed
  per-sensor Gaussian divergence between candidates of different members);
* ``info_gain``: the expected reduction of the member-identity entropy over the next grasp,
  from the model's out-of-bag confusion (AoA is a nuisance);
* ``random`` and ``fixed`` baselines.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from trusstouch.skills.belief import Belief
from trusstouch.skills.catalogue import aoa_difference
from trusstouch.skills.errors import InputError
from trusstouch.skills.sensor_model import SensorModel

DIVERGENCES = ("symmetric_kl", "bhattacharyya", "fisher")
PRUNING = ("intersection", "fusion")


@dataclass(frozen=True)
class Decision:
    shift_deg: float
    scores: dict[float, float] = field(default_factory=dict)
    """The policy's score of every candidate shift (higher is better), for plots."""


class Policy(Protocol):
    name: str

    def reset(self) -> None:
        """Forget everything about the previous recognition."""

    def choose(
        self,
        belief: Belief,
        votes: NDArray[np.float64],
        sensor: SensorModel,
        shifts: Sequence[float],
        rng: np.random.Generator,
    ) -> Decision:
        """Pick one of ``shifts`` (degrees, never empty)."""


class _Stateless:
    def reset(self) -> None:
        """Nothing to forget: the choice depends on the arguments only."""


def _best(shifts: Sequence[float], scores: NDArray[np.float64]) -> Decision:
    """The highest score; ties go to the smallest rotation, then the positive one."""
    order = sorted(
        range(len(shifts)), key=lambda i: (-round(float(scores[i]), 12), abs(shifts[i]), -shifts[i])
    )
    return Decision(
        float(shifts[order[0]]), {float(s): float(v) for s, v in zip(shifts, scores, strict=True)}
    )


def _xlogx_per_row(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Sum of x log2 x over all but the first axis (0 log 0 = 0), touching only non-zeros."""
    flat = x.reshape(len(x), -1)
    nz = np.flatnonzero(flat)
    v = flat.ravel()[nz]
    sums = np.bincount(nz // flat.shape[1], weights=v * np.log2(v), minlength=len(x))
    return np.asarray(sums, dtype=np.float64)


def gaussian_divergence(
    kind: str,
    m1: NDArray[np.float64],
    v1: NDArray[np.float64],
    m2: NDArray[np.float64],
    v2: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Per-sensor divergence between N(m1, v1) and N(m2, v2) (elementwise)."""
    d2 = (m1 - m2) ** 2
    if kind == "symmetric_kl":
        return np.asarray((v1 + d2) / (2 * v2) + (v2 + d2) / (2 * v1) - 1.0)
    if kind == "bhattacharyya":
        s = v1 + v2
        return np.asarray(0.25 * d2 / s + 0.5 * np.log(s / (2 * np.sqrt(v1 * v2))))
    if kind == "fisher":
        return np.asarray(d2 / (v1 + v2))
    raise InputError(f"divergence must be one of {DIVERGENCES}, got {kind!r}")


@dataclass
class ThesisPolicy:
    """Keep the pairs with at least ``tau`` of the votes; score each shift by the summed
    divergence of the predicted sensor distributions of candidates of different members."""

    tau: float = 0.15
    divergence: str = "symmetric_kl"
    pruning: str = "intersection"
    name: str = "thesis"
    _previous: set[tuple[int, int]] = field(default_factory=set, repr=False)
    _last_shift_steps: int = field(default=0, repr=False)

    def __post_init__(self) -> None:
        if self.divergence not in DIVERGENCES:
            raise InputError(f"divergence must be one of {DIVERGENCES}, got {self.divergence!r}")
        if self.pruning not in PRUNING:
            raise InputError(f"pruning must be one of {PRUNING}, got {self.pruning!r}")
        if not 0.0 < self.tau < 1.0:
            raise InputError(f"tau must lie in (0, 1), got {self.tau}")

    def reset(self) -> None:
        self._previous = set()
        self._last_shift_steps = 0

    def candidates(
        self, belief: Belief, votes: NDArray[np.float64], sensor: SensorModel
    ) -> list[tuple[int, int]]:
        """(member, AoA) grid cells still in play after pruning."""
        n_aoa = len(belief.aoas_deg)
        if self.pruning == "fusion":
            cells = set(zip(*np.nonzero(belief.p >= self.tau * belief.p.max()), strict=True))
        else:
            share = sensor.on_grid(votes)
            cells = set(zip(*np.nonzero(share >= self.tau), strict=True))
            moved = {(m, (a + self._last_shift_steps) % n_aoa) for m, a in self._previous}
            if moved & cells:
                cells &= moved
        ranked = np.dstack(np.unravel_index(np.argsort(-belief.p, axis=None), belief.p.shape))[0]
        for m, a in ranked:  # need candidates of two members to have anything to separate
            if len({c[0] for c in cells}) >= 2 and len(cells) >= 2:
                break
            cells.add((int(m), int(a)))
        return sorted((int(m), int(a)) for m, a in cells)

    def information(
        self, cells: list[tuple[int, int]], sensor: SensorModel, steps: NDArray[np.intp]
    ) -> NDArray[np.float64]:
        """I_a of every shift (in grid steps) for the candidate cells."""
        mean, var = sensor.grid_mean_var()
        n_aoa = mean.shape[1]
        m = np.array([c[0] for c in cells])
        a = np.array([c[1] for c in cells])
        at = (a[None, :] + steps[:, None]) % n_aoa  # shifts x candidates
        mu, v = mean[m[None, :], at], var[m[None, :], at]  # shifts x candidates x inputs
        d = gaussian_divergence(
            self.divergence, mu[:, :, None], v[:, :, None], mu[:, None, :], v[:, None, :]
        ).sum(axis=3)
        other = (m[:, None] != m[None, :]) & np.triu(np.ones((len(m), len(m)), bool), 1)
        return np.asarray((d * other[None]).sum(axis=(1, 2)))

    def choose(
        self,
        belief: Belief,
        votes: NDArray[np.float64],
        sensor: SensorModel,
        shifts: Sequence[float],
        rng: np.random.Generator,
    ) -> Decision:
        cells = self.candidates(belief, votes, sensor)
        steps = np.array([belief.shift_steps(s) for s in shifts], dtype=np.intp)
        decision = _best(shifts, self.information(cells, sensor, steps))
        self._previous = set(cells)
        self._last_shift_steps = belief.shift_steps(decision.shift_deg)
        return decision


@dataclass
class InfoGainPolicy(_Stateless):
    """Maximise the expected drop in member entropy over the next grasp. The observation
    model is the forest's out-of-bag confusion (which class it votes for at each pair), so
    the expectation is exact over the model's outcomes, with no simulation. For speed only
    the ``max_cells`` most probable pairs (above ``prune_below`` of the best) are carried."""

    max_cells: int = 24
    prune_below: float = 1e-3
    name: str = "info_gain"

    def expected_entropy(
        self, belief: Belief, sensor: SensorModel, steps: NDArray[np.intp]
    ) -> NDArray[np.float64]:
        """Expected member entropy (bits) after a grasp at each shift (in grid steps)."""
        flat = belief.p.ravel()
        order = np.argsort(-flat)[: self.max_cells]
        keep = order[flat[order] >= self.prune_below * flat[order[0]]]
        w = flat[keep] / flat[keep].sum()
        m, a = np.unravel_index(keep, belief.p.shape)
        n_aoa = belief.p.shape[1]
        n_shift, n_keep = len(steps), len(keep)
        cells = (m[None, :] * n_aoa + (a[None, :] + steps[:, None]) % n_aoa).ravel()
        indptr, outcome, prob = sensor.planning
        start = indptr[cells]
        length = indptr[cells + 1] - start
        src = np.repeat(np.arange(len(cells)), length)  # which (shift, cell) an entry is for
        nz = np.repeat(start - np.concatenate([[0], np.cumsum(length)[:-1]]), length)
        nz += np.arange(len(src))
        members, group = np.unique(m, return_inverse=True)
        out = outcome[nz]
        present = np.zeros(sensor.model.confusion.shape[1], dtype=bool)
        present[out] = True  # keep only the outcomes that can occur
        y = (np.cumsum(present) - 1)[out]
        n_y, n_m = int(present.sum()), len(members)
        key = ((src // n_keep) * n_y + y) * n_m + group[src % n_keep]
        weights = prob[nz] * w[src % n_keep]
        counts = np.bincount(key, weights=weights, minlength=n_shift * n_y * n_m)
        joint: NDArray[np.float64] = np.asarray(counts, np.float64).reshape(n_shift, n_y, n_m)
        p_y = joint.sum(axis=2)
        h: NDArray[np.float64] = _xlogx_per_row(p_y) - _xlogx_per_row(joint)
        return h

    def choose(
        self,
        belief: Belief,
        votes: NDArray[np.float64],
        sensor: SensorModel,
        shifts: Sequence[float],
        rng: np.random.Generator,
    ) -> Decision:
        steps = np.array([belief.shift_steps(s) for s in shifts], dtype=np.intp)
        gain = belief.member_entropy() - self.expected_entropy(belief, sensor, steps)
        return _best(shifts, gain)


@dataclass
class RandomPolicy(_Stateless):
    name: str = "random"

    def choose(
        self,
        belief: Belief,
        votes: NDArray[np.float64],
        sensor: SensorModel,
        shifts: Sequence[float],
        rng: np.random.Generator,
    ) -> Decision:
        return Decision(float(shifts[int(rng.integers(len(shifts)))]))


@dataclass
class FixedPolicy(_Stateless):
    """Always the same rotation (the reachable one nearest to it)."""

    step_deg: float = 90.0
    name: str = "fixed"

    def choose(
        self,
        belief: Belief,
        votes: NDArray[np.float64],
        sensor: SensorModel,
        shifts: Sequence[float],
        rng: np.random.Generator,
    ) -> Decision:
        d = [abs(aoa_difference(s, self.step_deg)) for s in shifts]
        return Decision(float(shifts[int(np.argmin(d))]))


def make_policy(name: str, **params: float | str) -> Policy:
    """A policy by name: thesis (tau, divergence, pruning), info_gain, random, fixed (step_deg)."""
    factories: dict[str, type] = {
        "thesis": ThesisPolicy,
        "info_gain": InfoGainPolicy,
        "random": RandomPolicy,
        "fixed": FixedPolicy,
    }
    if name not in factories:
        raise InputError(f"unknown policy {name!r}; known: {list(factories)}")
    policy: Policy = factories[name](**params)
    return policy
