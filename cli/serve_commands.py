"""`trusstouch serve ...`: long-running zenoh nodes."""

from __future__ import annotations

import argparse
import signal
import threading
from collections.abc import Callable

import zenoh

from trusstouch.bt.missions import load_mission
from trusstouch.drivers.climber_node import ClimberNode
from trusstouch.drivers.designer_node import DesignerNode
from trusstouch.drivers.node import GripperNode
from trusstouch.drivers.session import TlsFiles, open_session
from trusstouch.sim.sim_gripper import SimMember
from trusstouch.skills.catalogue import load_catalogue
from trusstouch.skills.errors import InputError
from trusstouch.studies.design_run import gib

Served = GripperNode | ClimberNode | DesignerNode


def tls_files(args: argparse.Namespace) -> TlsFiles | None:
    """The TLS settings of ``--tls-*`` options (None without a CA)."""
    if args.tls_ca is None:
        if args.tls_cert or args.tls_key or args.mtls:
            raise InputError("--tls-cert, --tls-key and --mtls need --tls-ca")
        return None
    return TlsFiles(args.tls_ca, args.tls_cert, args.tls_key, args.mtls)


def _serve(
    args: argparse.Namespace, make_node: Callable[[zenoh.Session], Served], what: str
) -> int:
    """Open the session, run the node until SIGINT or SIGTERM, close everything."""
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    listen = args.listen or ["tcp/127.0.0.1:7447"]
    with (
        open_session(
            args.mode, listen=listen, connect=args.connect or (), tls=tls_files(args)
        ) as session,
        make_node(session) as node,
    ):
        print(
            f"serving {what} on {', '.join(listen)}; Ctrl-C to stop",
            flush=True,
        )
        stop.wait()
        print(f"stopped: {node.served} requests served, {node.refused} refused")
    return 0


def faults(specs: list[str]) -> dict[str, float]:
    """``KIND=P`` options as fault probabilities, each kind known and P in [0, 1]."""
    from trusstouch.drivers.sim_node import FAULTS

    out: dict[str, float] = {}
    for spec in specs:
        kind, _, p = spec.partition("=")
        try:
            prob = float(p)
        except ValueError:
            prob = float("nan")
        if kind not in FAULTS or not 0.0 <= prob <= 1.0:
            raise InputError(
                f"--faults {spec!r}: expected KIND=P with KIND one of {list(FAULTS)} "
                "and P a probability in [0, 1]"
            )
        out[kind] = prob
    return out


def serve_sim(args: argparse.Namespace) -> int:
    from trusstouch.drivers.sim_node import SimNode

    injected = faults(args.faults)
    catalogue = load_catalogue()
    if args.mission is not None:
        world = [(m.member, m.aoa_deg) for m in load_mission(args.mission).world]
    else:
        world = [(args.member, args.aoa)]
    members = [SimMember(catalogue.member(m), a) for m, a in world]
    return _serve(
        args,
        lambda session: SimNode(
            session,
            members,
            args.robot,
            args.gripper_id,
            args.seed,
            args.real_time,
            args.gui,
            rig=args.rig,
            faults=injected,
        ),
        f"{args.robot}/{args.gripper_id} and rig {args.rig or args.robot} "
        f"(simulator, {len(members)} members)",
    )


def serve_climber(args: argparse.Namespace) -> int:
    from trusstouch.sim.truss import load_tower

    mission = load_mission(args.mission)
    if mission.start is None:
        raise InputError(f"{args.mission}: not a tower mission (world.tower and world.start)")
    tower = load_tower(load_catalogue(), mission.tower_path())
    s = mission.start
    return _serve(
        args,
        lambda session: ClimberNode(
            session,
            tower,
            (s.member, s.at, s.angle_deg),
            args.robot,
            args.seed,
            args.real_time,
            mission.load_test,
        ),
        f"{args.robot}/climber (climbing robot on {tower.id}, grippers end0 and end1)",
    )


def serve_gripper(args: argparse.Namespace) -> int:
    from trusstouch.drivers.serial_node import SerialBridgeNode

    return _serve(
        args,
        lambda session: SerialBridgeNode(
            session, args.serial, args.robot, args.gripper_id, args.baud
        ),
        f"{args.robot}/{args.gripper_id} (serial {args.serial})",
    )


def serve_mavlink(args: argparse.Namespace) -> int:
    """The ground-station link on ``--device`` to a climbing robot until SIGINT or SIGTERM:
    the robot's zenoh node (``--connect``), or else the embedded simulator's robot, held
    where ``--mission`` starts it, in simulated time (one tick per step of an action)."""
    import contextlib
    import time

    from trusstouch.bt.jobs import ClimberJobs
    from trusstouch.bt.runner import TICK_S
    from trusstouch.drivers.climber_client import ZenohClimber
    from trusstouch.drivers.mavlink_link import GroundLink
    from trusstouch.sim.climber import SimClimber
    from trusstouch.sim.grasp import GraspWorld
    from trusstouch.sim.gripper_description import load_gripper
    from trusstouch.sim.sim_gripper import SimClock
    from trusstouch.sim.truss import load_tower
    from trusstouch.skills.climber_interface import Climber
    from trusstouch.skills.model import TactileModel

    model = TactileModel.load(args.model)
    mission = load_mission(args.mission)
    if mission.start is None:
        raise InputError(f"{args.mission}: not a tower mission (world.tower and world.start)")
    key, stamps = None, args.signing_timestamp
    if args.signing_key is not None:
        try:
            key = args.signing_key.read_bytes()
        except OSError as e:
            raise InputError(f"cannot read the signing key {args.signing_key}: {e.strerror}") from e
        stamps = stamps or args.signing_key.with_name(args.signing_key.name + ".timestamp")
    elif stamps is not None:
        raise InputError("--signing-timestamp needs --signing-key")
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    with contextlib.ExitStack() as stack:
        climber: Climber
        if args.connect:
            climber = stack.enter_context(
                ZenohClimber(args.robot, connect=args.connect, tls=tls_files(args))
            )
            jobs = ClimberJobs(climber, model, time.monotonic, mission=mission)
            robot = f"robot {args.robot} over zenoh"
        else:
            clock = SimClock()
            tower = load_tower(load_catalogue(), mission.tower_path())
            world = stack.enter_context(GraspWorld(load_gripper()))
            s = mission.start
            climber = stack.enter_context(
                SimClimber(tower, world, clock, (s.member, s.at, s.angle_deg), args.seed)
            )
            jobs = ClimberJobs(climber, model, clock, lambda: clock.advance(TICK_S), mission)
            robot = f"simulated robot on {tower.id}"
        link = GroundLink(
            args.device,
            climber,
            jobs,
            args.system_id,
            args.component_id,
            signing_key=key,
            signing_timestamp=stamps,
        )
        stack.callback(link.close)
        signing = f"signed, timestamps in {stamps}" if key else "unsigned"
        print(
            f"serving MAVLink on {args.device} as system {args.system_id} component "
            f"{args.component_id} ({signing}) for the {robot}, "
            f"mission {mission.name}; Ctrl-C to stop",
            flush=True,
        )
        while not stop.is_set():
            link.step()
            time.sleep(0.005)
    print(f"stopped: {link.counts}, rejected by signing {link.rejected}")
    return 0


def serve_designer(args: argparse.Namespace) -> int:
    from trusstouch.cli.design_command import limits

    design_limits = limits(args)
    return _serve(
        args,
        lambda session: DesignerNode(session, args.out_dir, design_limits),
        f"the topology designer (designs in {args.out_dir}; at most "
        f"{design_limits.max_elements:,} elements and {gib(design_limits.max_memory_bytes)})",
    )
