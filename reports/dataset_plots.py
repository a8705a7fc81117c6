"""Dataset figures in the manner of the thesis's 3.27, 3.29 and 3.31."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from trusstouch.reports.figures import new_figure, save_figure
from trusstouch.skills.dataset import Dataset
from trusstouch.skills.errors import InputError


def mean_pattern(ds: Dataset, member: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """AoAs and the mean FSR counts of ``member`` at each (rows: AoA, columns: sensor)."""
    sel = ds.member == member
    if not sel.any():
        raise InputError(
            f"member {member!r} is not in the dataset; it has {sorted(set(ds.member))}"
        )
    aoas = np.unique(ds.aoa_deg[sel])
    pattern = np.array([ds.fsr[sel & (ds.aoa_deg == a)].mean(axis=0) for a in aoas])
    return aoas.astype(np.float64), pattern


def summed_fsr_figure(ds: Dataset, path: str | Path) -> Path:
    """Summed FSR reading against AoA for each member (mean and one standard deviation)."""
    fig = new_figure(10, 4.5)
    ax = fig.add_subplot(1, 1, 1)
    total = ds.fsr.astype(np.float64).sum(axis=1)
    for m in ds.meta.members:
        sel = ds.member == m
        aoas = np.unique(ds.aoa_deg[sel])
        mu = np.array([total[sel & (ds.aoa_deg == a)].mean() for a in aoas])
        sd = np.array([total[sel & (ds.aoa_deg == a)].std() for a in aoas])
        (line,) = ax.plot(aoas, mu, marker=".", label=m)
        ax.fill_between(aoas, mu - sd, mu + sd, color=line.get_color(), alpha=0.12)
    ax.set_xlabel("angle-of-approach (deg)")
    ax.set_ylabel("summed FSR reading (ADC counts)")
    ax.set_xlim(-180, 180)
    ax.set_xticks(np.arange(-180, 181, 45))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    ax.set_title(
        f"Set {ds.meta.target_set}: summed FSR reading against AoA "
        f"({ds.meta.grasps_per_aoa} grasps per AoA)"
    )
    return save_figure(fig, path)


def pattern_pair_figure(ds: Dataset, member_a: str, member_b: str, path: str | Path) -> Path:
    """Averaged FSR patterns (AoA x sensor) of two members side by side."""
    fig = new_figure(11, 5)
    vmax = float(ds.meta.layout.adc_max)
    for i, m in enumerate((member_a, member_b)):
        aoas, pat = mean_pattern(ds, m)
        ax = fig.add_subplot(1, 2, i + 1)
        im = ax.imshow(
            pat,
            aspect="auto",
            cmap="viridis",
            vmin=0,
            vmax=vmax,
            origin="lower",
            extent=(-0.5, pat.shape[1] - 0.5, aoas[0] - 5, aoas[-1] + 5),
        )
        ax.set_xticks(range(pat.shape[1]))
        ax.set_xticklabels(ds.meta.layout.fsr_names, rotation=90, fontsize=7)
        ax.set_ylabel("angle-of-approach (deg)")
        ax.set_title(m)
    fig.colorbar(im, ax=fig.axes, label="mean FSR reading (ADC counts)")
    return save_figure(fig, path)
