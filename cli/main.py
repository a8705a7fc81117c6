"""`trusstouch`: one command, a subcommand per area (each sets its handler with
``set_defaults(func=...)``).

The project's own input errors (:class:`~trusstouch.skills.errors.InputError`, and a file
that is not there) end with exit status 2 and one line saying what is wrong, a zenoh router
or driver that is not there with status 1 and one line; any other exception is a bug and
keeps its traceback. An interrupted long job says how to resume it.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from trusstouch.skills.errors import InputError


def _add_common(p: argparse.ArgumentParser, gripper: bool = False) -> None:
    p.add_argument("--catalogue", type=Path, help="catalogue YAML (default: the packaged one)")
    if gripper:
        p.add_argument("--gripper", type=Path, help="gripper description (default: gripper #6)")


def _add_cluster(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--workers",
        type=int,
        default=os.cpu_count() or 1,
        help="local dask workers (0: run in this process)",
    )
    p.add_argument("--scheduler", help="address of an existing dask scheduler")


def _add_sim_conditions(p: argparse.ArgumentParser, prefix: str = "") -> None:
    """The simulator's pose jitter and FSR noise (``--gripper-serial`` is the part)."""
    p.add_argument(
        f"--{prefix}jitter",
        nargs=3,
        type=float,
        metavar=("LATERAL_MM", "AOA_DEG", "AXIAL_MM"),
        help="uniform pose errors of each grasp, +- (default 3 2 10: the arm's accuracy)",
    )
    p.add_argument(
        f"--{prefix}jitter-scale", type=float, default=1.0, help="multiply the pose jitter"
    )
    p.add_argument(
        f"--{prefix}fsr-noise-scale",
        type=float,
        default=1.0,
        help="multiply the FSRs' repeatability and ADC noise",
    )


def _add_tls(p: argparse.ArgumentParser) -> None:
    p.add_argument("--tls-ca", type=Path, help="CA certificate (PEM) for tls/... endpoints")
    p.add_argument("--tls-cert", type=Path, help="this side's certificate (PEM)")
    p.add_argument("--tls-key", type=Path, help="this side's private key (PEM)")
    p.add_argument("--mtls", action="store_true", help="demand client certificates")


def _add_node(p: argparse.ArgumentParser, robot: str) -> None:
    """The options of a zenoh driver node."""
    p.add_argument("--mode", default="router", choices=["router", "peer"])
    p.add_argument("--listen", action="append", help="endpoint (default tcp/127.0.0.1:7447)")
    p.add_argument("--connect", action="append", help="endpoint of a router to join")
    p.add_argument("--robot", default=robot)
    p.add_argument("--gripper-id", default="g0")
    _add_tls(p)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="trusstouch", description="Tactile recognition of truss beam members."
    )
    parser.add_argument(
        "--log-level",
        default="warning",
        choices=["debug", "info", "warning", "error"],
        help="what the libraries log to stderr (default: warning)",
    )
    sub = parser.add_subparsers(dest="area", required=True)

    cat = sub.add_parser("catalogue", help="beam members and target sets").add_subparsers(
        dest="command", required=True
    )
    p = cat.add_parser("list", help="members with their section figures, and the target sets")
    p.set_defaults(func=_lazy("catalogue_commands", "list_members"))
    _add_common(p)
    p = cat.add_parser("figure", help="draw the AoA convention of every shape family (PNG)")
    p.set_defaults(func=_lazy("catalogue_commands", "figure"))
    _add_common(p)
    p.add_argument("--out", type=Path, default=Path("aoa_convention.png"))

    sim = sub.add_parser("sim", help="the PyBullet gripper").add_subparsers(
        dest="command", required=True
    )
    p = sim.add_parser("show", help="grasp once; PNGs of the grasp and of its FSR pattern")
    p.set_defaults(func=_lazy("sim_commands", "show_command"))
    _add_common(p, gripper=True)
    p.add_argument("--member", required=True)
    p.add_argument("--aoa", type=float, required=True, help="angle-of-approach, degrees")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out-dir", type=Path, default=Path("."))
    p = sim.add_parser("collect", help="collect a tactile dataset (resumable)")
    p.set_defaults(func=_lazy("sim_commands", "collect_command"))
    _add_common(p, gripper=True)
    p.add_argument("--set", required=True, dest="target_set", help="target set name, e.g. 3")
    p.add_argument("--grasps-per-aoa", type=int, default=20)
    p.add_argument("--out", type=Path, required=True, help="Parquet file to write")
    p.add_argument("--seed", type=int, default=0)
    _add_cluster(p)
    p.add_argument("--series", action="store_true", help="also store each closing series")
    p.add_argument(
        "--gripper-serial",
        type=int,
        default=1,
        help="which simulated part (fixes the FSR part-to-part gains)",
    )
    _add_sim_conditions(p)
    p.add_argument(
        "--load-test",
        action="store_true",
        help="load-test every grasp with the robot hanging on it (columns load_margin, "
        "load_slip_mm, load_rotation_deg)",
    )
    p.add_argument(
        "--payload-kg", type=float, help="the robot's payload in the load test (default 0.3)"
    )

    rig = sub.add_parser("rig", help="datasets from a real gripper on a rig").add_subparsers(
        dest="command", required=True
    )
    p = rig.add_parser(
        "collect",
        help="grasp every (member, AoA) pair through the gripper protocol (resumable)",
        description="The gripper is a zenoh driver (`serve gripper --serial`, or `serve sim`); "
        "the AoA is set by a turntable over the rig protocol (--rig) or by hand (--prompt).",
    )
    p.set_defaults(func=_lazy("rig_commands", "collect_command"))
    p.add_argument(
        "--driver",
        action="append",
        required=True,
        metavar="ENDPOINT",
        help="the zenoh router the drivers are on, e.g. tcp/127.0.0.1:7447",
    )
    p.add_argument("--robot", default="robot", help="the gripper driver's robot name")
    p.add_argument("--gripper-id", default="g0")
    p.add_argument(
        "--rig",
        help="the turntable's name on zenoh (default: the robot's); "
        "with --prompt, the rig's name recorded (default: hand-turned)",
    )
    p.add_argument(
        "--prompt",
        action="store_true",
        help="a hand-turned rig: ask the operator to mount and turn each member",
    )
    p.add_argument("--set", required=True, dest="target_set", help="target set name, e.g. 3")
    p.add_argument("--members", help="only these members of the set, comma-separated")
    p.add_argument("--grasps-per-aoa", type=int, default=10)
    p.add_argument("--out", type=Path, required=True, help="Parquet file to write")
    _add_common(p, gripper=True)
    p.add_argument("--gripper-serial", default="", help="the gripper part's serial number")
    p.add_argument("--notes", default="", help="the operator's notes, kept in the metadata")
    p.add_argument(
        "--retries",
        type=int,
        default=3,
        help="tries again of a faulty grasp before it is skipped (default: 3)",
    )
    p.add_argument("--grasp-timeout", type=float, default=30.0, help="seconds (default: 30)")
    _add_tls(p)

    ds = sub.add_parser("dataset", help="tactile datasets").add_subparsers(
        dest="command", required=True
    )
    p = ds.add_parser("check", help="validate a dataset and summarise it")
    p.set_defaults(func=_lazy("dataset_commands", "check"))
    p.add_argument("dataset", type=Path)
    p.add_argument(
        "--against",
        type=Path,
        metavar="DATASET",
        help="compare with another dataset of the set (a real one with a simulated one): "
        "per-pad readings and summed reading against AoA, as a figure",
    )
    p.add_argument("--out-dir", type=Path, default=Path("."), help="where the figure goes")
    p = ds.add_parser("plots", help="summed FSR against AoA; averaged patterns side by side")
    p.set_defaults(func=_lazy("dataset_commands", "plots"))
    p.add_argument("dataset", type=Path)
    p.add_argument("--out-dir", type=Path, default=Path("."))
    p.add_argument(
        "--pair",
        nargs=2,
        metavar=("MEMBER_A", "MEMBER_B"),
        help="members whose patterns to compare (default: the first two)",
    )
    p = ds.add_parser("realism", help="report how separable single grasps are")
    p.set_defaults(func=_lazy("dataset_commands", "realism"))
    _add_common(p)
    p.add_argument("dataset", type=Path)
    p.add_argument("--out-dir", type=Path, default=Path("realism"))
    study = sub.add_parser("study", help="studies over datasets").add_subparsers(
        dest="command", required=True
    )
    p = study.add_parser("classifiers", help="compare the thesis's classifiers (chapter 4)")
    p.set_defaults(func=_lazy("study_commands", "classifiers"))
    p.add_argument(
        "--dataset",
        type=Path,
        action="append",
        required=True,
        help="a dataset (repeat for several, e.g. sets 2 and 3)",
    )
    p.add_argument("--rounds", type=int, default=10, help="stratified 90/10 splits per setting")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out-dir", type=Path, default=Path("study"))
    _add_cluster(p)

    p = study.add_parser("recognition", help="recognise from every starting pair (chapter 5)")
    p.set_defaults(func=_lazy("study_commands", "recognition"))
    p.add_argument("--dataset", type=Path, required=True)
    p.add_argument("--out-dir", type=Path, default=Path("recognition"))
    p.add_argument(
        "--taus",
        type=lambda v: [float(t) for t in v.split(",")],
        default=[0.10, 0.15, 0.18, 0.20, 0.25],
        help="thesis policy thresholds",
    )
    p.add_argument(
        "--no-closed-loop",
        action="store_true",
        help="offline replay only (a dataset recorded on a rig has no closed loop: the "
        "simulator cannot stand in for its gripper)",
    )
    p.add_argument("--confidence", type=float, default=0.99)
    p.add_argument("--budget", type=int, default=8)
    _add_sim_conditions(p, "closed-loop-")
    p.add_argument(
        "--closed-loop-gripper-serial",
        type=int,
        help="the simulated part the closed loop grasps with (default: the dataset's)",
    )
    p.add_argument(
        "--train-also",
        type=Path,
        action="append",
        default=[],
        metavar="DATASET",
        help="train on every grasp of this dataset too (the same gripper at other conditions: "
        "domain randomisation); repeat for several",
    )
    p.add_argument(
        "--robustness",
        action="store_true",
        help="also recognise (info_gain, closed loop) at shifted conditions: jitter x1.5 "
        "and x2, FSR noise x3, another part, each member left out of the model",
    )
    p.add_argument("--seed", type=int, default=0)
    _add_cluster(p)

    serve = sub.add_parser("serve", help="zenoh nodes").add_subparsers(
        dest="command", required=True
    )
    p = serve.add_parser("sim", help="the simulator as a zenoh node (gripper protocol)")
    p.set_defaults(func=_lazy("serve_commands", "serve_sim"))
    _add_node(p, robot="sim-robot")
    p.add_argument("--mission", type=Path, help="take the world's members from a mission file")
    p.add_argument("--member", default="L50x50x5")
    p.add_argument("--aoa", type=float, default=0.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--rig", help="serve the rig protocol as this rig (default: the robot's name)")
    p.add_argument(
        "--faults",
        action="append",
        default=[],
        metavar="KIND=P",
        help="inject grasp faults with probability P: error (a fault reply), out_of_range, "
        "nan (readings no client may trust); repeat for several",
    )
    p.add_argument("--gui", action="store_true", help="open PyBullet's window (needs a display)")
    p.add_argument(
        "--real-time",
        action="store_true",
        help="answer a grasp after its simulated duration, as a real gripper would",
    )

    p = serve.add_parser(
        "climber", help="the simulated climbing robot as a zenoh node (grippers end0, end1)"
    )
    p.set_defaults(func=_lazy("serve_commands", "serve_climber"))
    _add_node(p, robot="sim-robot")
    p.add_argument("--mission", type=Path, required=True, help="a tower mission: its world")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--real-time", action="store_true", help="answer after each motion's simulated duration"
    )

    p = serve.add_parser(
        "mavlink", help="the ground-station link (MAVLink 2) to the simulated climbing robot"
    )
    p.set_defaults(func=_lazy("serve_commands", "serve_mavlink"))
    p.add_argument("--device", default="udpin:0.0.0.0:14550", help="a pymavlink address")
    p.add_argument("--model", type=Path, required=True, help="model file (trusstouch train)")
    p.add_argument(
        "--mission", type=Path, required=True, help="a tower mission: the robot and its route"
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--system-id", type=int, default=1)
    p.add_argument("--component-id", type=int, default=191, help="191: onboard computer")
    p.add_argument("--signing-key", type=Path, help="a file of 32 bytes: MAVLink 2 signing")
    p.add_argument(
        "--signing-timestamp",
        type=Path,
        metavar="FILE",
        help="where signing keeps its timestamps, so that a restarted link refuses replayed "
        "packets (default: the key's file name + .timestamp, beside it)",
    )
    p.add_argument(
        "--connect", action="append", help="the robot's zenoh router (default: simulate it)"
    )
    p.add_argument("--robot", default="sim-robot", help="the robot's name on zenoh")
    _add_tls(p)

    from trusstouch.cli.design_command import add_design_parser, add_limit_options

    p = serve.add_parser(
        "designer", help="the gripper topology designer as a zenoh service (queued requests)"
    )
    p.set_defaults(func=_lazy("serve_commands", "serve_designer"))
    p.add_argument("--out-dir", type=Path, required=True, help="designs go in OUT_DIR/<id>/")
    add_limit_options(p)
    _add_node(p, robot="designer")

    p = serve.add_parser("gripper", help="bridge a real gripper's serial link to zenoh")
    p.set_defaults(func=_lazy("serve_commands", "serve_gripper"))
    p.add_argument("--serial", required=True, help="serial port, e.g. /dev/ttyACM0")
    p.add_argument("--baud", type=int, default=115200)
    _add_node(p, robot="robot")

    add_design_parser(sub)
    from trusstouch.cli.tower_commands import add_tower_parser

    add_tower_parser(sub)

    p = sub.add_parser(
        "gcs",
        help="MAVProxy as the ground station, decoding the trusstouch dialect",
        description="Options after `gcs` go to MAVProxy, e.g. "
        "`trusstouch gcs --master=udpout:ROBOT:14550`.",
    )
    p.set_defaults(func=_gcs)

    mission = sub.add_parser("mission", help="mission files").add_subparsers(
        dest="command", required=True
    )
    p = mission.add_parser("validate", help="check a mission file and its world (file, line, key)")
    p.set_defaults(func=_lazy("mission_commands", "validate"))
    p.add_argument("mission", type=Path)
    p = mission.add_parser(
        "check-log", help="check the safety rule from a run log's climber states"
    )
    p.set_defaults(func=_lazy("mission_commands", "check_log"))
    p.add_argument("log", type=Path, help="a JSONL run log (mission run --log)")
    p = mission.add_parser("render", help="draw the mission's tree (.dot, .png or .svg)")
    p.set_defaults(func=_lazy("mission_commands", "render"))
    p.add_argument("mission", type=Path)
    p.add_argument("--out", type=Path, required=True)
    p = mission.add_parser(
        "export", help="write a mission as BehaviorTree.CPP v4 XML (for Groot2) or as YAML"
    )
    p.set_defaults(func=_lazy("mission_commands", "export"))
    p.add_argument("mission", type=Path, help="a mission file, YAML or BT.CPP XML (.xml)")
    p.add_argument("--format", choices=["btcpp", "yaml"], default="btcpp")
    p.add_argument("--out", type=Path, help="the file to write (default: standard output)")
    p = mission.add_parser("run", help="run a mission on the embedded simulator")
    p.set_defaults(func=_lazy("mission_commands", "run"))
    p.add_argument("mission", type=Path)
    p.add_argument("--model", type=Path, required=True, help="model file (trusstouch train)")
    p.add_argument("--log", type=Path, help="JSONL run log: changed nodes and belief per tick")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--fault",
        action="append",
        metavar="NAME=VALUE",
        help="inject a fault into the simulated robot's grasps, over the mission's "
        "world.faults: dead_fsr=PAD, slip, silent, after_grasps=N",
    )
    p.add_argument(
        "--load-test",
        action="store_true",
        help="a tower mission: the robot load-tests each new grasp before the other gripper "
        "opens (as world.load_test: true)",
    )
    p.add_argument(
        "--report",
        type=Path,
        metavar="DIR",
        help="a tower mission: write the inspection report (HTML, path on the tower) here",
    )
    _add_tls(p)
    p.add_argument(
        "--driver",
        action="append",
        metavar="ENDPOINT",
        help="run over zenoh against the gripper driver there (default: embedded simulator)",
    )
    p.add_argument(
        "--publish",
        action="store_true",
        help="also publish each tick's snapshot on zenoh for live viewers",
    )
    p.add_argument(
        "--groot2",
        type=int,
        nargs="?",
        const=1667,
        metavar="PORT",
        help="serve the running tree to Groot2 (BT.CPP's Groot2Publisher; default port 1667)",
    )
    p.add_argument(
        "--pace",
        type=float,
        default=0.0,
        metavar="FACTOR",
        help="embedded simulator: wall seconds per simulated second (1: real time, to watch)",
    )
    p.add_argument("--robot", default="sim-robot", help="robot name in the zenoh keys")
    p.add_argument("--connect", action="append", help="zenoh endpoint to connect to")
    p.add_argument("--listen", action="append", help="zenoh endpoint to listen on")
    p.add_argument(
        "--wait-viewer",
        type=float,
        default=0.0,
        metavar="SECONDS",
        help="wait up to this long for a subscriber before starting",
    )

    p = sub.add_parser(
        "monitor", help="a live web page of a running mission (or a replay of its run log)"
    )
    p.set_defaults(func=_lazy("monitor_command", "monitor"))
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--robot", help="watch this robot's mission (mission run --publish)")
    source.add_argument("--replay", type=Path, metavar="RUN.jsonl", help="replay a run log")
    p.add_argument("--connect", action="append", metavar="ENDPOINT", help="zenoh router")
    p.add_argument("--host", default="127.0.0.1", help="address the page is served on")
    p.add_argument("--port", type=int, default=8765)
    p.add_argument(
        "--static", type=Path, metavar="OUT.html", help="with --replay: write a page, no server"
    )
    _add_tls(p)

    p = sub.add_parser("train", help="train the recogniser's model (forest + Gaussian stats)")
    p.set_defaults(func=_lazy("dataset_commands", "train"))
    p.add_argument(
        "--dataset",
        type=Path,
        action="append",
        required=True,
        help="a dataset; repeat to train on several of one gripper (real and simulated)",
    )
    p.add_argument("--out", type=Path, required=True, help="model file to write")
    p.add_argument("--trees", type=int, default=100)
    p.add_argument("--fsr-only", action="store_true", help="leave the encoder out of the inputs")
    p.add_argument("--seed", type=int, default=0)
    return parser


def _lazy(module: str, name: str) -> Callable[[argparse.Namespace], int]:
    """A subcommand's handler, imported when it runs (so that ``--help`` and a quick
    command do not load PyBullet, zenoh and dask)."""

    def run(args: argparse.Namespace) -> int:
        handler = getattr(importlib.import_module(f"trusstouch.cli.{module}"), name)
        return int(handler(args))

    return run


def _gcs(args: argparse.Namespace) -> int:
    from trusstouch.drivers.mavlink_dialect import run_mavproxy

    return run_mavproxy(args.mavproxy)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args, rest = parser.parse_known_args(argv)
    if args.area == "gcs":
        args.mavproxy = rest  # MAVProxy's own options
    elif rest:
        parser.error(f"unrecognized arguments: {' '.join(rest)}")
    logging.basicConfig(format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    logging.getLogger().setLevel(args.log_level.upper())
    if args.log_level == "debug":  # the behaviours' own logger: their failures, each tick
        import py_trees

        py_trees.logging.level = py_trees.logging.Level.DEBUG
    try:
        return int(args.func(args))
    except (InputError, FileNotFoundError, IsADirectoryError, NotADirectoryError) as e:
        print(f"trusstouch: error: {e}", file=sys.stderr)
        return 2
    except ConnectionError as e:  # a router or driver that is not there
        print(f"trusstouch: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("trusstouch: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
