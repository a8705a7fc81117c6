"""`trusstouch mission ...`: validate, render and run mission files."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from trusstouch.bt.missions import build_tree, load_mission
from trusstouch.cli.serve_commands import tls_files


def validate(args: argparse.Namespace) -> int:
    m = load_mission(args.mission)
    tree = build_tree(m)
    nodes = sum(1 for _ in tree.iterate())
    print(
        f"{args.mission}: valid mission {m.name!r}, {nodes} behaviours, "
        f"{len(m.world)} simulated members"
    )
    return 0


def render(args: argparse.Namespace) -> int:
    import py_trees

    from trusstouch.reports.tree_figure import draw_tree
    from trusstouch.skills.files import write_text_atomic

    tree = build_tree(load_mission(args.mission))
    out = args.out
    if out.suffix == ".dot":
        write_text_atomic(out, py_trees.display.dot_tree(tree).to_string())
    elif out.suffix in (".png", ".svg"):
        draw_tree(tree, out)
    else:
        raise ValueError(f"render to .dot, .png or .svg, not {out.suffix!r}")
    print(out)
    return 0


def run(args: argparse.Namespace) -> int:
    import time

    from trusstouch.bt.runner import run_mission_file
    from trusstouch.reports.tower_report import ClimbRecord, write_tower_report
    from trusstouch.sim.climber import SimClimber
    from trusstouch.skills.catalogue import load_catalogue

    mission = load_mission(args.mission)
    if args.report and (mission.start is None or args.driver):
        raise ValueError("--report is for tower missions on the embedded simulator")
    records: list[ClimbRecord] = []

    def keep(climber: SimClimber) -> None:
        records.append(ClimbRecord.of(climber))

    over: dict[str, Any] = {
        "zenoh_connect": args.driver or (),
        "robot": args.robot,
        "tls": tls_files(args),
        "on_climber": keep,
    }
    started = time.perf_counter()
    if args.publish:
        from trusstouch.drivers.snapshot_publisher import SnapshotPublisher

        with SnapshotPublisher(
            args.robot,
            connect=args.connect or (),
            listen=args.listen or (),
            wait_for_viewer_s=args.wait_viewer,
        ) as publisher:
            r = run_mission_file(mission, args.model, args.log, args.seed, [publisher], **over)
        print(f"published {publisher.sent} snapshots on {publisher.key}")
    else:
        r = run_mission_file(mission, args.model, args.log, args.seed, **over)
    print(json.dumps(r.results, indent=1, sort_keys=True))
    if args.report and records:
        page = write_tower_report(
            args.report,
            load_catalogue(),
            mission.name,
            r,
            records[0],
            time.perf_counter() - started,
        )
        print(f"report: {page}")
    print(
        f"{args.mission}: {r.status} after {r.ticks} ticks, {r.sim_s:.1f} s: {r.reason}",
        file=sys.stdout if r.status == "SUCCESS" else sys.stderr,
    )
    return 0 if r.status == "SUCCESS" else 1
