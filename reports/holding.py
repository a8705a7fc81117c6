"""Does the secure-grasp rule agree with the physics? The rule (pads pressing, a stall
short of the stroke's end) against the load test of every grasp of a dataset collected with
``--load-test``: agreement per profile, the false-secure grasps (the rule says secure, the
load slips), and the map of holding grasps per profile and AoA."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from markupsafe import Markup

from trusstouch.reports.figures import new_figure, save_figure
from trusstouch.reports.html import Section
from trusstouch.skills.climbing_safety import SecureGraspCriteria, secure_grasp
from trusstouch.skills.dataset import Dataset
from trusstouch.skills.errors import InputError
from trusstouch.skills.tactile import Observation


@dataclass(frozen=True)
class ProfileAgreement:
    member: str
    grasps: int
    secure: int
    """Grasps the rule calls secure."""
    held: int
    """Grasps that held the robot's load in the load test."""
    false_secure: int
    false_insecure: int

    @property
    def agreement(self) -> float:
        return 1.0 - (self.false_secure + self.false_insecure) / max(self.grasps, 1)


@dataclass(frozen=True)
class Holding:
    profiles: list[ProfileAgreement]
    false_secure: list[dict[str, float | str | int]]
    """Each false-secure grasp: member, AoA, grasp, margin, slip, rotation."""
    rates: dict[str, dict[float, float]]
    """member -> AoA -> the fraction of grasps that held."""

    def as_dict(self) -> dict[str, object]:
        return {
            "profiles": [{**asdict(p), "agreement": p.agreement} for p in self.profiles],
            "false_secure": self.false_secure,
            "rates": {m: {str(a): r for a, r in v.items()} for m, v in self.rates.items()},
        }


def holding(ds: Dataset, criteria: SecureGraspCriteria | None = None) -> Holding:
    """The rule against the load tests of ``ds`` (collected with ``--load-test``)."""
    if ds.load is None:
        raise InputError("the dataset has no load tests: collect it with `sim collect --load-test`")
    names = ds.meta.layout.fsr_names
    secure = np.array(
        [
            secure_grasp(Observation(fsr=f, encoder_mm=e), names, criteria)[0]
            for f, e in zip(ds.fsr, ds.encoder_mm, strict=True)
        ]
    )
    held = ds.load.margin >= 1.0
    profiles, rates = [], {}
    for m in ds.meta.members:
        sel = ds.member == m
        profiles.append(
            ProfileAgreement(
                member=m,
                grasps=int(sel.sum()),
                secure=int(secure[sel].sum()),
                held=int(held[sel].sum()),
                false_secure=int((sel & secure & ~held).sum()),
                false_insecure=int((sel & ~secure & held).sum()),
            )
        )
        rates[m] = {
            float(a): float(held[sel & (ds.aoa_deg == a)].mean())
            for a in np.unique(ds.aoa_deg[sel])
        }
    wrong = np.flatnonzero(secure & ~held)
    false_secure: list[dict[str, float | str | int]] = [
        {
            "member": str(ds.member[i]),
            "aoa_deg": float(ds.aoa_deg[i]),
            "grasp": int(ds.grasp[i]),
            "margin": float(ds.load.margin[i]),
            "slip_mm": float(ds.load.slip_mm[i]),
            "rotation_deg": float(ds.load.rotation_deg[i]),
        }
        for i in wrong
    ]
    return Holding(profiles, false_secure, rates)


def holding_map(h: Holding, path: str | Path) -> Path:
    """The fraction of holding grasps per profile (rows) and AoA (columns)."""
    members = list(h.rates)
    aoas = sorted({a for v in h.rates.values() for a in v})
    grid = np.array([[h.rates[m].get(a, np.nan) for a in aoas] for m in members])
    fig = new_figure(max(8.0, 0.28 * len(aoas)), 0.45 * len(members) + 1.8)
    ax = fig.add_subplot(1, 1, 1)
    im = ax.imshow(grid, cmap="RdYlGn", vmin=0, vmax=1, aspect="auto")
    step = max(1, len(aoas) // 12)
    ax.set_xticks(range(0, len(aoas), step), [f"{aoas[i]:.0f}" for i in range(0, len(aoas), step)])
    ax.set_yticks(range(len(members)), members, fontsize=8)
    ax.set_xlabel("angle-of-approach (deg)")
    ax.set_title("Grasps that hold the robot's load, per profile and AoA (load test)")
    fig.colorbar(im, ax=ax, fraction=0.03, label="fraction holding")
    return save_figure(fig, path)


def holding_section(h: Holding, figure: str) -> Section:
    """The report's section: the table per profile, the map, the false-secure grasps."""
    n = len(h.false_secure)
    verdict = (
        Markup("<span class='ok'>No false-secure grasp</span>: every grasp the rule calls "
               "secure held the robot's load.")
        if n == 0
        else Markup("<span class='warn'>{} false-secure grasps</span>: the rule said secure "
                    "and the load slipped (each in <code>holding.json</code>).").format(n)
    )  # fmt: skip
    headers = (
        "profile", "grasps", "rule: secure", "load test: held", "agreement",
        "false secure", "false insecure",
    )  # fmt: skip
    rows = [
        (
            p.member,
            p.grasps,
            f"{100 * p.secure / max(p.grasps, 1):.0f} %",
            f"{100 * p.held / max(p.grasps, 1):.0f} %",
            f"{100 * p.agreement:.1f} %",
            p.false_secure,
            p.false_insecure,
        )
        for p in h.profiles
    ]
    return Section("Secure grasps against the load test", [verdict], [(headers, rows)], [figure])
