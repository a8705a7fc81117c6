"""`trusstouch sim ...`: show a grasp, collect a dataset."""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace

import numpy as np

from trusstouch.sim.collect import collect
from trusstouch.sim.grasp import GraspWorld, PoseJitter, SimSettings
from trusstouch.sim.gripper_description import load_gripper
from trusstouch.sim.holding import RobotMass
from trusstouch.skills.catalogue import load_catalogue
from trusstouch.skills.errors import InputError


def show_command(args: argparse.Namespace) -> int:
    from trusstouch.reports.grasp_figure import show_grasp

    member = load_catalogue(args.catalogue).member(args.member)
    with GraspWorld(load_gripper(args.gripper)) as world:
        grasp_png, fsr_png, obs = show_grasp(world, member, args.aoa, args.seed, args.out_dir)
    print(f"{grasp_png}\n{fsr_png}")
    print(f"fsr {obs.fsr.tolist()} encoder_mm {[round(float(v), 1) for v in obs.encoder_mm]}")
    return 0


def conditions(
    base: SimSettings,
    jitter: list[float] | None,
    jitter_scale: float,
    fsr_noise_scale: float,
    gripper_serial: int | None = None,
) -> SimSettings:
    """``base`` with the jitter (lateral mm, AoA deg, axial mm) given, both scaled, and
    another part: the options ``--jitter``, ``--jitter-scale``, ``--fsr-noise-scale``."""
    if jitter is not None:
        if not all(np.isfinite(v) and v >= 0 for v in jitter):
            raise InputError(f"--jitter takes three finite values >= 0, got {jitter}")
        base = replace(base, jitter=PoseJitter(*jitter))
    return base.shifted(jitter_scale, fsr_noise_scale, gripper_serial)


def stopped(parts: str, why: str) -> None:
    """Say that a collection stopped, and how to resume it."""
    print(
        f"trusstouch: {why}; finished pairs are kept in {parts}: rerun the same command to resume",
        file=sys.stderr,
    )


def collect_command(args: argparse.Namespace) -> int:
    catalogue = load_catalogue(args.catalogue)
    target = catalogue.target_set(args.target_set)
    settings = conditions(
        SimSettings(
            gripper_serial=args.gripper_serial,
            record_series=args.series,
            load_test=args.load_test,
            robot=RobotMass() if args.payload_kg is None else RobotMass(payload_kg=args.payload_kg),
        ),
        args.jitter,
        args.jitter_scale,
        args.fsr_noise_scale,
    )
    parts = f"{args.out}.parts"
    try:
        r = collect(
            catalogue,
            target,
            load_gripper(args.gripper),
            args.out,
            grasps_per_aoa=args.grasps_per_aoa,
            seed=args.seed,
            settings=settings,
            workers=args.workers,
            scheduler=args.scheduler,
        )
    except KeyboardInterrupt:
        stopped(parts, "interrupted")
        return 130
    if r.elapsed_s == 0.0:
        print(f"{r.path}: already complete ({r.grasps} grasps)")
    else:
        rate = (r.grasps - r.resumed_pairs * args.grasps_per_aoa) / r.elapsed_s
        print(
            f"{r.path}: {r.grasps} grasps of {r.pairs} pairs ({r.resumed_pairs} resumed) in "
            f"{r.elapsed_s:.1f} s, {rate:.1f} grasps/s, real-time factor "
            f"{r.sim_time_s / r.elapsed_s:.1f}"
        )
    return 0
