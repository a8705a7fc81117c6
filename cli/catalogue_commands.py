"""`trusstouch catalogue list | figure`."""

from __future__ import annotations

import argparse

from trusstouch.skills.catalogue import load_catalogue


def list_members(args: argparse.Namespace) -> int:
    catalogue = load_catalogue(args.catalogue)
    for m in catalogue.members.values():
        s = m.section
        print(
            f"{m.id:14s} {m.family.name:16s} {m.standard:11s} "
            f"A = {s.area_mm2 / 100:6.2f} cm2  {s.mass_kg_m:6.2f} kg/m"
        )
    for t in catalogue.sets.values():
        n = sum(1 for _ in t.pairs())
        print(
            f"set {t.name}: {t.title} ({n} member-AoA pairs): " + ", ".join(m.id for m in t.members)
        )
    return 0


def figure(args: argparse.Namespace) -> int:
    from trusstouch.reports.aoa_convention import aoa_convention_figure

    print(aoa_convention_figure(load_catalogue(args.catalogue), args.out))
    return 0
