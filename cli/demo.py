"""`make demo`: the tower-inspection mission, and everything it stands on.

A biped climbing robot climbs a route of eight members of a lattice-tower section in the
embedded PyBullet simulation, recognising each member by touch before it transfers its
weight. The model it recognises with is trained here from scratch: the AoA convention,
example grasps, a resumable dataset of target set #3 on dask, its plots and realism
report, the model, the recognition study (every starting pair, replay and closed loop), and
the mission with its report (truth beside recognition, the path on the tower), all linked
from one HTML page.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from markupsafe import Markup

from trusstouch.bt.missions import load_mission, route_targets
from trusstouch.bt.runner import RunResult, jsonl_sink, read_log
from trusstouch.cli.compose import run_mission
from trusstouch.reports.aoa_convention import aoa_convention_figure
from trusstouch.reports.dataset_plots import pattern_pair_figure, summed_fsr_figure
from trusstouch.reports.grasp_figure import show_grasp
from trusstouch.reports.html import Section, write_report
from trusstouch.reports.monitor_page import write_replay
from trusstouch.reports.realism import realism_report
from trusstouch.reports.tower_report import (
    STEP_HEADER,
    ClimbRecord,
    member_rows,
    write_tower_report,
)
from trusstouch.sim.collect import collect
from trusstouch.sim.grasp import GraspWorld
from trusstouch.sim.gripper_description import load_gripper
from trusstouch.skills.catalogue import load_catalogue
from trusstouch.skills.dataset import load_dataset
from trusstouch.skills.model import TactileModel, train_model
from trusstouch.studies.recognition_report import write_recognition_report
from trusstouch.studies.recognition_study import run_recognition_study

INTRO = Markup(
    "A biped climbing robot (two soft grippers #6 on a seven-joint arm) climbs the route of "
    "<code>{mission}</code> up a lattice-tower section in the embedded PyBullet simulation. "
    "At each member it recognises the profile and the angle-of-approach by touch, regrasping "
    "at the most informative reachable angle, holds securely, checks the profile against the "
    "map and only then opens the other gripper. Below it: the simulated tactile data of "
    "target set #{target}, its realism check, the trained model and the recognition study."
)
DEFAULT_MISSION = Path("missions/tower_inspection.yaml")


DEMO_TAUS = (0.15,)
"""The thesis policy's threshold in the demo's study: the one of the thesis's worked examples
(``trusstouch study recognition`` sweeps five)."""
EXAMPLE_GRASPS = (("L50x50x5", 40.0), ("T50x50x6", 0.0), ("IPE80", 90.0), ("SHS50x50x4", 30.0))


def climb_mission(
    mission_file: Path, model_file: Path, log_file: Path
) -> tuple[RunResult, ClimbRecord, float]:
    """The tower mission with its log: its result, the robot's record and the wall time."""
    records: list[ClimbRecord] = []
    t0 = time.perf_counter()
    with open(log_file, "w") as log:
        run = run_mission(
            load_mission(mission_file),
            TactileModel.load(model_file),
            [jsonl_sink(log)],
            on_climber=lambda c: records.append(ClimbRecord.of(c)),
        )
    return run, records[0], time.perf_counter() - t0


def run_demo(
    out_dir: Path,
    target_set: str,
    grasps_per_aoa: int,
    workers: int,
    recognition_stride: int = 1,
    mission_file: Path = DEFAULT_MISSION,
) -> Path:
    """Run every step into ``out_dir`` and return the index page."""
    out_dir.mkdir(parents=True, exist_ok=True)
    catalogue = load_catalogue()
    gripper = load_gripper()
    target = catalogue.target_set(target_set)
    print(f"[1/8] AoA convention of every shape family -> {out_dir / 'aoa_convention.png'}")
    aoa_convention_figure(catalogue, out_dir / "aoa_convention.png")
    print("[2/8] example grasps")
    shown: list[str] = []
    with GraspWorld(gripper) as world:
        for member_id, aoa in EXAMPLE_GRASPS:
            g, f, _ = show_grasp(world, catalogue.member(member_id), aoa, 0, out_dir)
            shown += [g.name, f.name]
    data = out_dir / f"set{target.name}.parquet"
    print(
        f"[3/8] collecting set {target.name}, {grasps_per_aoa} grasps per (member, AoA), "
        f"{workers} dask workers -> {data} (rerun to resume if interrupted)"
    )
    t0 = time.perf_counter()
    r = collect(catalogue, target, gripper, data, grasps_per_aoa=grasps_per_aoa, workers=workers)
    elapsed = time.perf_counter() - t0
    ds = load_dataset(data)
    print("[4/8] dataset plots")
    a, b = target.members[0].id, target.members[1].id
    summed = summed_fsr_figure(ds, out_dir / f"set{target.name}_summed_fsr.png")
    pattern = pattern_pair_figure(ds, a, b, out_dir / f"set{target.name}_patterns.png")
    print("[5/8] realism report")
    realism = realism_report(ds, catalogue, out_dir / "realism")
    print(f"[6/8] training the recogniser's model -> {out_dir / 'model.model'}")
    # Without the open-set test (half a minute more on set 3, over the budget): the tower
    # holds only members the model knows; the study below fits and measures the test.
    model = train_model(ds, open_set=False)
    model.save(out_dir / "model.model")
    # The mission plans on one core; the study keeps both busy only part of the time. The
    # mission climbs in a process of its own beside it (in simulated time, so the same).
    print(
        f"[7/8] tower-inspection mission {mission_file} on the embedded simulator, in a "
        "process of its own"
    )
    mission = load_mission(mission_file)
    spawn = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=1, mp_context=spawn) as pool:
        climb = pool.submit(
            climb_mission, mission_file, out_dir / "model.model", out_dir / "mission.jsonl"
        )
        print("[8/8] recognition study: every starting pair, replay and closed loop")
        rec = run_recognition_study(
            data,
            out_dir / "recognition",
            workers=workers,
            stride=recognition_stride,
            taus=DEMO_TAUS,
        )
        write_recognition_report(rec, out_dir / "recognition")
        run, record, climb_wall_s = climb.result()
    route = [(t.member, t.at) for t in route_targets(mission)]
    write_replay(read_log(out_dir / "mission.jsonl"), out_dir / "replay.html", mission.name)
    tower_page = write_tower_report(
        out_dir / "tower",
        catalogue,
        mission.name,
        run,
        record,
        climb_wall_s,
        route,
    )
    print(f"       {run.status}: {run.reason} ({run.sim_s:.0f} simulated s) -> {tower_page}")
    tower_rows = member_rows(catalogue, record, run, route)
    rec_rows = [
        [
            r["mode"],
            r["policy"],
            f"{r['correct_member_pct']:.1f}",
            f"{r['mean_grasps']:.2f}",
            r["max_grasps"],
        ]
        for r in rec["results"]
    ]
    index = write_report(
        out_dir / "index.html",
        "trusstouch demo: a climbing robot inspects a tower by touch",
        [
            Section(
                "What this is",
                [INTRO.format(target=target.name, mission=mission_file)],
            ),
            Section("Angle-of-approach convention", images=["aoa_convention.png"]),
            Section("Example grasps", images=shown),
            Section(
                f"Dataset: set {target.name}",
                [
                    Markup(
                        "{} grasps of {} (member, AoA) pairs in {:.1f} s ({} pairs resumed from"
                        " an earlier run); file <code>{}</code>."
                    ).format(r.grasps, r.pairs, elapsed, r.resumed_pairs, data.name)
                ],
                images=[summed.name, pattern.name],
            ),
            Section(
                "Realism",
                [
                    Markup(
                        "Single-grasp k-NN: (member, AoA) accuracy {:.1f} %, member {:.1f} %."
                        " <a href='realism/realism.html'>Full report</a>."
                    ).format(100 * realism.pair_accuracy, 100 * realism.member_accuracy)
                ],
                images=["realism/member_confusion.png"],
            ),
            Section(
                f"Tower inspection: {mission.name}",
                [
                    Markup(
                        "{} after {} ticks, {:.1f} simulated s ({}). Every tick's changed nodes"
                        " and belief are in <code>mission.jsonl</code>."
                        " <a href='tower/tower.html'>The inspection report</a>;"
                        " <a href='replay.html'>the mission replayed</a> (tree, belief, pads,"
                        " tower; a time slider)."
                    ).format(run.status, run.ticks, run.sim_s, run.reason)
                ],
                [(STEP_HEADER, tower_rows)],
                images=["tower/tower_path.png"],
            ),
            Section(
                "Active recognition",
                [
                    Markup(
                        "From every starting (member, AoA) pair until the member is 99 % certain."
                        " <a href='recognition/recognition.html'>Full report</a>."
                    )
                ],
                [(("mode", "policy", "correct member %", "mean grasps", "max grasps"), rec_rows)],
            ),
        ],
    )
    return index


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="trusstouch-demo", description=__doc__)
    p.add_argument("--out-dir", type=Path, default=Path("demo-output"))
    p.add_argument("--set", default="3", dest="target_set")
    p.add_argument("--grasps-per-aoa", type=int, default=20)
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    p.add_argument(
        "--recognition-stride",
        type=int,
        default=1,
        help="recognise from every n-th starting pair only (quick runs)",
    )
    p.add_argument("--mission", type=Path, default=DEFAULT_MISSION, help="a tower mission")
    args = p.parse_args(argv)
    print(
        "trusstouch demo: tactile data and model for target set "
        f"#{args.target_set}, the recognition study, then the tower-inspection mission "
        f"{args.mission} on the embedded simulator."
    )
    index = run_demo(
        args.out_dir,
        args.target_set,
        args.grasps_per_aoa,
        args.workers,
        args.recognition_stride,
        args.mission,
    )
    print(f"done: open {index}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
