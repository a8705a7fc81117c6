"""`trusstouch mission ...`: validate, render and run mission files, and check run logs.

The world a mission names is checked here, where the simulator's parts may be loaded
(``bt`` knows the file, not the tower): :func:`load_checked_mission`.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from pathlib import Path
from typing import Any

from trusstouch.bt.missions import (
    Mission,
    MissionError,
    build_tree,
    load_mission,
    parse_fault,
    registered_skills,
    route_targets,
    unknown_members,
)
from trusstouch.cli.serve_commands import tls_files
from trusstouch.skills.errors import InputError


def _pad_problem(index: int) -> str | None:
    from trusstouch.sim.gripper_description import load_gripper

    pads = load_gripper().pad_names
    return None if index < len(pads) else f"the gripper's pads are 0..{len(pads) - 1}"


def load_checked_mission(path: Path) -> Mission:
    """The mission file, validated (``bt.missions.load_mission``) and checked against its
    world: the tower loads, has every member the mission names, and the gripper has the
    pad a ``dead_fsr`` fault names.

    Raises:
        MissionError: one ``FILE:LINE: key: message`` line per problem.
    """
    from trusstouch.sim.truss import TowerDescriptionError, load_tower
    from trusstouch.skills.catalogue import load_catalogue

    mission = load_mission(path)
    if mission.start is None:
        return mission
    try:
        tower = load_tower(load_catalogue(), mission.tower_path())
    except TowerDescriptionError as e:
        raise MissionError([mission.problem(("world", "tower"), p) for p in e.problems]) from None
    problems = unknown_members(mission, [m.name for m in tower.members], tower.id)
    pad = mission.faults.get("dead_fsr")
    why = None if pad is None else _pad_problem(int(pad))
    if why is not None:
        problems.append(mission.problem(("world", "faults", "dead_fsr"), why))
    if problems:
        raise MissionError(problems)
    return mission


def with_cli_faults(mission: Mission, options: list[str] | None) -> Mission:
    """The mission with ``--fault NAME=VALUE`` options over its ``world.faults``.

    Raises:
        ValueError: a malformed option, or faults for a mission without a climbing robot.
    """
    if not options:
        return mission
    given = dict(parse_fault(o) for o in options)
    if mission.start is None:
        raise InputError(f"--fault: {mission.source} has no climbing robot (world.tower)")
    pad = given.get("dead_fsr")
    why = None if pad is None else _pad_problem(int(pad))
    if why is not None:
        raise InputError(f"--fault dead_fsr={pad}: {why}")
    return dataclasses.replace(mission, faults={**mission.faults, **given})


def validate(args: argparse.Namespace) -> int:
    m = load_checked_mission(args.mission)
    tree = build_tree(m)
    nodes = sum(1 for _ in tree.iterate())
    world = f"{len(m.world)} simulated members"
    if m.start is not None:
        world = f"tower {m.tower}, {len(route_targets(m))} route members"
        world += ", every new grasp load-tested" if m.load_test else ""
    faults = "".join(f", fault {k}={v}" for k, v in m.faults.items())
    print(f"{args.mission}: valid mission {m.name!r}, {nodes} behaviours, {world}{faults}")
    return 0


def check_log(args: argparse.Namespace) -> int:
    """Exit 0 when the log shows the safety rule held, 1 (and each violation) when not."""
    from trusstouch.bt.runner import check_climber_log, read_log

    entries = read_log(args.log)
    problems = check_climber_log(entries)
    for p in problems:
        print(f"{args.log}: {p}", file=sys.stderr)
    if problems:
        return 1
    states = sum(1 for e in entries if "climber" in e)
    print(f"{args.log}: the safety rule held over {states} climber states")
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
        raise InputError(f"render to .dot, .png or .svg, not {out.suffix!r}")
    print(out)
    return 0


def export(args: argparse.Namespace) -> int:
    """Write the mission as BT.CPP v4 XML (with its TreeNodesModel) or as YAML."""
    import yaml

    from trusstouch.bt.btcpp import export_mission
    from trusstouch.skills.files import write_text_atomic

    mission = load_mission(args.mission)
    data = mission.document.data
    tower = mission.tower_path()
    if tower is not None and args.out is not None:  # the path stays right from --out's folder
        moved = os.path.relpath(tower, args.out.parent)
        data = {**data, "world": {**data["world"], "tower": moved}}
    if args.format == "btcpp":
        text = export_mission(data, registered_skills())
    else:
        text = yaml.safe_dump(data, sort_keys=False, allow_unicode=True)
    if args.out is None:
        sys.stdout.write(text)
    else:
        write_text_atomic(args.out, text)
        print(f"{args.out}: {mission.name!r} as {args.format}")
    return 0


def run(args: argparse.Namespace) -> int:
    import time

    from trusstouch.cli.compose import run_mission_file
    from trusstouch.reports.tower_report import ClimbRecord, write_tower_report
    from trusstouch.sim.climber import SimClimber
    from trusstouch.skills.catalogue import load_catalogue

    mission = with_cli_faults(load_checked_mission(args.mission), args.fault)
    if args.load_test:
        if mission.start is None or args.driver:
            raise InputError(
                "--load-test is for tower missions on the embedded simulator (a robot over "
                "zenoh load-tests as its own node was told)"
            )
        mission = dataclasses.replace(mission, load_test=True)
    if args.report and (mission.start is None or args.driver):
        raise InputError("--report is for tower missions on the embedded simulator")
    records: list[ClimbRecord] = []

    def keep(climber: SimClimber) -> None:
        records.append(ClimbRecord.of(climber))

    over: dict[str, Any] = {
        "zenoh_connect": args.driver or (),
        "robot": args.robot,
        "tls": tls_files(args),
        "on_climber": keep,
        "pace": args.pace,
    }
    if args.groot2 is not None:
        from trusstouch.drivers.groot2_bridge import Groot2Bridge

        port = int(args.groot2)
        over["watch"] = [lambda m, root: Groot2Bridge(m, root, port)]
        print(f"Groot2: connect to port {port} (the tree is served while the mission runs)")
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
            [(t.member, t.at) for t in route_targets(mission)],
        )
        print(f"report: {page}")
    print(
        f"{args.mission}: {r.status} after {r.ticks} ticks, {r.sim_s:.1f} s: {r.reason}",
        file=sys.stdout if r.status == "SUCCESS" else sys.stderr,
    )
    return 0 if r.status == "SUCCESS" else 1
