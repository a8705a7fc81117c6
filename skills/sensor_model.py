"""The tactile model laid out on the belief's (member, AoA) grid: what a grasp's votes say
about each pair (the likelihood), and what a grasp at a pair is expected to read."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from trusstouch.skills.belief import DEFAULT_ROTATION_KERNEL, Belief
from trusstouch.skills.catalogue import aoa_difference, aoa_grid
from trusstouch.skills.errors import InputError
from trusstouch.skills.model import TactileModel

LIKELIHOODS = ("votes", "confusion", "gaussian")


@dataclass
class SensorModel:
    """``grid_class[m, a]`` is the model's class index of member ``m`` at AoA ``a`` (-1: none).

    Likelihoods of one grasp over the grid:

    * ``votes``: the forest's vote fractions, calibrated on out-of-bag votes as
      (vote + floor)^power: the floor keeps one noisy grasp from eliminating the true pair;
    * ``confusion``: the out-of-bag rate at which each pair makes the forest vote most for the
      class it voted for most, smoothed;
    * ``gaussian``: the per-sensor Gaussian model (mu_i, sigma^2_i), tempered by the number of
      sensors so that correlated sensors are not counted as independent evidence.
    """

    model: TactileModel
    members: tuple[str, ...]
    aoas_deg: NDArray[np.float64]
    grid_class: NDArray[np.intp]
    likelihood: str = "votes"
    planning: tuple[NDArray[np.int64], NDArray[np.int32], NDArray[np.float64]] = field(
        init=False, repr=False
    )
    """CSR rows (indptr, outcome, probability) per flattened grid cell: the confusion row
    blurred by the rotation kernel, i.e. what the forest votes for most after a commanded
    rotation meant to land on that cell. Sparse: a class has few out-of-bag outcomes."""

    def __post_init__(self) -> None:
        conf = self.grid_confusion()
        kernel = np.asarray(DEFAULT_ROTATION_KERNEL)
        half = len(kernel) // 2
        blurred = sum(w * np.roll(conf, j - half, axis=1) for j, w in enumerate(kernel))
        dense = np.asarray(blurred).reshape(-1, conf.shape[2])
        rows, cols = np.nonzero(dense)
        indptr = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=len(dense)))])
        self.planning = (indptr.astype(np.int64), cols.astype(np.int32), dense[rows, cols])

    @classmethod
    def of(
        cls, model: TactileModel, likelihood: str = "votes", aoa_step_deg: float | None = None
    ) -> SensorModel:
        if likelihood not in LIKELIHOODS:
            raise InputError(f"likelihood must be one of {LIKELIHOODS}, got {likelihood!r}")
        members = tuple(dict.fromkeys(model.class_member.tolist()))
        step = aoa_step_deg or float(model.training.get("aoa_step_deg", 10.0))
        aoas = aoa_grid(step)
        grid = np.full((len(members), len(aoas)), -1, dtype=np.intp)
        for c, (m, a) in enumerate(zip(model.class_member, model.class_aoa_deg, strict=True)):
            j = int(np.argmin(np.abs(aoa_difference(aoas, a))))
            grid[members.index(str(m)), j] = c
        return cls(model, members, aoas, grid, likelihood)

    def new_belief(self) -> Belief:
        return Belief(self.members, self.aoas_deg)

    def on_grid(self, per_class: NDArray[np.float64], missing: float = 0.0) -> NDArray[np.float64]:
        """Spread a per-class array over the grid (pairs without a class get ``missing``)."""
        out = np.where(self.grid_class >= 0, per_class[np.maximum(self.grid_class, 0)], missing)
        return np.asarray(out)

    def grid_likelihood(
        self, votes: NDArray[np.float64], x: NDArray[np.float64] | None = None
    ) -> NDArray[np.float64]:
        """The likelihood of one grasp over the grid, from its votes (and inputs ``x``)."""
        floor = self.model.vote_floor
        if self.likelihood == "votes":
            return np.asarray((self.on_grid(votes) + floor) ** self.model.vote_power)
        if self.likelihood == "confusion":
            column = self.model.confusion[:, int(np.argmax(votes))]
            return self.on_grid(column) + floor
        if x is None:
            raise ValueError("the gaussian likelihood needs the grasp's inputs")
        m, v = self.model.mean, self.model.var
        loglik = -0.5 * (((x - m) ** 2) / v + np.log(2 * np.pi * v)).sum(axis=1) / x.size
        lik = np.exp(loglik - loglik.max())
        return np.asarray(self.on_grid(lik) + floor * float(lik.max()))

    def grid_mean_var(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """mu_i and sigma^2_i of every grid pair (members x AoAs x inputs)."""
        idx = np.maximum(self.grid_class, 0)
        return self.model.mean[idx], self.model.var[idx]

    def grid_confusion(self) -> NDArray[np.float64]:
        """p(forest votes class y | pair): members x AoAs x classes (uniform where the model
        has no class for a pair)."""
        conf = self.model.confusion[np.maximum(self.grid_class, 0)]
        conf[self.grid_class < 0] = 1.0 / conf.shape[-1]
        return np.asarray(conf)
