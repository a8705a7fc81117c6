"""How far one dataset is from another of the same set: a real gripper's readings against
the simulator's, pad by pad and as the summed reading against AoA (the thesis's fig. 3.27),
in figures and in a few numbers."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.stats import ks_2samp

from trusstouch.reports.figures import new_figure, save_figure
from trusstouch.skills.dataset import Dataset, DatasetError, RigSource


@dataclass(frozen=True)
class PadGap:
    pad: str
    mean_a: float
    mean_b: float
    ks: float
    """The two-sample Kolmogorov-Smirnov statistic of the pad's readings (0: the same
    distribution, 1: disjoint)."""


@dataclass(frozen=True)
class Comparison:
    pads: list[PadGap]
    members: list[str]
    """The members both datasets hold."""
    summed_gap: float
    """Mean |difference| of the mean summed reading over the (member, AoA) pairs both
    hold, as a fraction of the second dataset's mean summed reading."""
    scatter_gap: float
    """The gap two datasets of the same gripper would show from grasp-to-grasp scatter
    alone, with these numbers of grasps: E|mean_a - mean_b| = sqrt(2/pi) *
    sqrt(var_a/n_a + var_b/n_b) for normal scatter, on the same scale."""


def _label(ds: Dataset) -> str:
    source = ds.meta.source
    kind = f"rig {source.rig}" if isinstance(source, RigSource) else "simulated"
    return f"{kind} (set {ds.meta.target_set}, {len(ds)} grasps)"


def _summed(ds: Dataset, member: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """AoAs of ``member``, and at each the mean, standard deviation and number of grasps
    of the summed reading."""
    total = ds.fsr.astype(np.float64).sum(axis=1)
    sel = ds.member == member
    aoas = np.unique(ds.aoa_deg[sel])
    rows = [total[sel & (ds.aoa_deg == a)] for a in aoas]
    return (
        aoas,
        np.array([r.mean() for r in rows]),
        np.array([r.std(ddof=1) if len(r) > 1 else 0.0 for r in rows]),
        np.array([len(r) for r in rows]),
    )


def _common(ds: Dataset, members: list[str]) -> np.ndarray:
    """The FSR readings of the grasps of ``members``."""
    return ds.fsr[np.isin(ds.member, members)]


def compare(a: Dataset, b: Dataset) -> Comparison:
    """Compare ``a`` with ``b``: the same sensor layout, at least one member in common."""
    if a.meta.layout != b.meta.layout:
        raise DatasetError(
            f"the datasets' sensor layouts differ: {list(a.meta.layout.fsr_names)} and "
            f"{list(b.meta.layout.fsr_names)}"
        )
    members = [m for m in a.meta.members if m in set(b.meta.members)]
    if not members:
        raise DatasetError("the datasets have no member in common")
    fa, fb = _common(a, members), _common(b, members)
    pads = [
        PadGap(
            pad=name,
            mean_a=float(fa[:, i].mean()),
            mean_b=float(fb[:, i].mean()),
            ks=float(ks_2samp(fa[:, i], fb[:, i]).statistic),
        )
        for i, name in enumerate(a.meta.layout.fsr_names)
    ]
    gaps: list[float] = []
    floor: list[float] = []
    scale: list[float] = []
    for m in members:
        aoa_a, mu_a, sd_a, n_a = _summed(a, m)
        aoa_b, mu_b, sd_b, n_b = _summed(b, m)
        _, ia, ib = np.intersect1d(aoa_a, aoa_b, return_indices=True)
        gaps.extend(np.abs(mu_a[ia] - mu_b[ib]))
        var = sd_a[ia] ** 2 / n_a[ia] + sd_b[ib] ** 2 / n_b[ib]
        floor.extend(np.sqrt(2.0 / np.pi) * np.sqrt(var))
        scale.extend(mu_b[ib])
    if not gaps:
        raise DatasetError("the datasets have no (member, AoA) pair in common")
    norm = max(float(np.mean(scale)), 1e-9)
    return Comparison(pads, members, float(np.mean(gaps)) / norm, float(np.mean(floor)) / norm)


def comparison_figure(a: Dataset, b: Dataset, c: Comparison, path: str | Path) -> Path:
    """Per-pad reading distributions side by side, and the summed reading against AoA of
    each member in common (mean and one standard deviation), ``a`` solid, ``b`` dashed."""
    n = len(c.members)
    cols = min(n, 3)
    rows = 1 + -(-n // cols)
    fig = new_figure(4.2 * max(cols, 2), 3.4 * rows)
    grid = fig.add_gridspec(rows, cols)
    ax = fig.add_subplot(grid[0, :])
    names = list(a.meta.layout.fsr_names)
    x = np.arange(len(names))
    for offset, ds, colour in ((-0.2, a, "tab:red"), (0.2, b, "tab:blue")):
        fsr = _common(ds, c.members)
        parts = ax.boxplot(
            [fsr[:, i] for i in range(len(names))],
            positions=x + offset,
            widths=0.35,
            showfliers=False,
            patch_artist=True,
        )
        for box in parts["boxes"]:
            box.set(facecolor=colour, alpha=0.35)
        ax.plot([], [], color=colour, lw=6, alpha=0.35, label=_label(ds))
    ax.set_xticks(x, [f"{n}\nKS {p.ks:.2f}" for n, p in zip(names, c.pads, strict=True)])
    ax.set_ylabel("FSR reading (ADC counts)")
    ax.set_title(
        f"Per-pad readings of {len(c.members)} members in common "
        "(KS: two-sample Kolmogorov-Smirnov statistic)"
    )
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    for k, m in enumerate(c.members):
        ax = fig.add_subplot(grid[1 + k // cols, k % cols])
        for ds, style, colour in ((a, "-", "tab:red"), (b, "--", "tab:blue")):
            aoas, mu, sd, _ = _summed(ds, m)
            ax.plot(aoas, mu, style, color=colour, marker=".", label=_label(ds))
            ax.fill_between(aoas, mu - sd, mu + sd, color=colour, alpha=0.12)
        ax.set_title(m, fontsize=9)
        ax.set_xlim(-180, 180)
        ax.set_xticks(np.arange(-180, 181, 90))
        ax.set_xlabel("AoA (deg)", fontsize=8)
        ax.set_ylabel("summed reading", fontsize=8)
        ax.grid(alpha=0.3)
    fig.suptitle(f"Summed reading against AoA: mean gap {100 * c.summed_gap:.1f} % of the second's")
    fig.tight_layout()
    return save_figure(fig, path)
