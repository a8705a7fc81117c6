"""`trusstouch dataset ...`: check, plot and judge the realism of a dataset; and
`trusstouch train`, a model from one."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from trusstouch.skills.catalogue import load_catalogue
from trusstouch.skills.dataset import Dataset, RigSource, load_dataset


def check(args: argparse.Namespace) -> int:
    ds = load_dataset(args.dataset)
    m = ds.meta
    print(
        f"{args.dataset}: valid; {len(ds)} grasps, set {m.target_set}, "
        f"{len(m.members)} members, {len(np.unique(ds.labels('pair')))} (member, AoA) pairs, "
        f"{m.layout.n_fsr} FSRs + {len(m.layout.encoder_names)} encoder readings"
    )
    print(
        f"  catalogue {m.catalogue['id']} ({m.catalogue['sha256'][:12]}), gripper "
        f"{m.gripper['id']} ({m.gripper['sha256'][:12]}), seed {m.seed}, versions {m.versions}"
    )
    if isinstance(m.source, RigSource):
        s = m.source
        print(
            f"  recorded on rig {s.rig!r} ({s.aoa_mode}) with gripper serial "
            f"{s.gripper_serial!r} through {s.driver}; {len(m.skipped)} grasps skipped "
            f"after {s.retries} retries; notes: {s.notes!r}"
        )
    if args.against is not None:
        _compare(ds, args.dataset, args.against, args.out_dir)
    return 0


def _compare(ds: Dataset, path: Path, against: Path, out_dir: Path) -> None:
    from trusstouch.reports.dataset_comparison import compare, comparison_figure

    other = load_dataset(against)
    c = compare(ds, other)
    figure = comparison_figure(ds, other, c, out_dir / f"{path.stem}_vs_{against.stem}.png")
    print(f"{figure}: {path.name} against {against.name}, {len(c.members)} members in common")
    for p in c.pads:
        print(f"  pad {p.pad:12s} mean {p.mean_a:7.1f} against {p.mean_b:7.1f}, KS {p.ks:.2f}")
    print(
        f"  summed reading against AoA: mean gap {100 * c.summed_gap:.1f} % "
        f"({100 * c.scatter_gap:.1f} % expected from grasp-to-grasp scatter alone)"
    )


def plots(args: argparse.Namespace) -> int:
    from trusstouch.reports.dataset_plots import pattern_pair_figure, summed_fsr_figure

    ds = load_dataset(args.dataset)
    a, b = args.pair or ds.meta.members[:2]
    out = args.out_dir
    print(summed_fsr_figure(ds, out / f"set{ds.meta.target_set}_summed_fsr.png"))
    print(pattern_pair_figure(ds, a, b, out / f"set{ds.meta.target_set}_patterns_{a}_{b}.png"))
    return 0


def realism(args: argparse.Namespace) -> int:
    from trusstouch.reports.realism import realism_report

    r = realism_report(load_dataset(args.dataset), load_catalogue(args.catalogue), args.out_dir)
    print(
        f"{args.out_dir / 'realism.html'}: (member, AoA) accuracy {100 * r.pair_accuracy:.1f} %, "
        f"member {100 * r.member_accuracy:.1f} %, {'TOO EASY' if r.too_easy else 'not trivial'}"
    )
    return 0


def train(args: argparse.Namespace) -> int:
    import time

    from trusstouch.skills.model import train_model

    datasets = [load_dataset(d) for d in args.dataset]
    t0 = time.perf_counter()
    model = train_model(datasets, n_trees=args.trees, use_encoder=not args.fsr_only, seed=args.seed)
    fit_s = time.perf_counter() - t0
    model.save(args.out)
    sources = ", ".join(f"{len(d)} {'simulated' if d.meta.simulated else 'real'}" for d in datasets)
    print(
        f"{args.out}: {model.forest.n_trees} trees over {len(model.classes)} classes, "
        f"{model.n_features} inputs, trained on {sources} grasps in {fit_s:.1f} s "
        f"({args.out.stat().st_size / 1e6:.1f} MB)"
    )
    return 0
