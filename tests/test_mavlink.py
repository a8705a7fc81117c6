"""The MAVLink link with two pymavlink endpoints on loopback, over a simulated climbing robot:
heartbeat, the gripper command under the safety rule, a recognition with progress, a mission
started, paused, continued and aborted, repeats, bad targets, bad parameters and garbage."""

from __future__ import annotations

import itertools
import json
import random
import re
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil
from route_order import climbs_in_order
from test_climber_zenoh import ClimberProcess
from test_zenoh_drivers import _free_port

from trusstouch.bt.jobs import ClimberJobs
from trusstouch.bt.missions import Mission, load_mission
from trusstouch.bt.runner import TICK_S
from trusstouch.drivers.mavlink_link import (
    CMD_ABORT,
    CMD_MISSION_START,
    CMD_PAUSE_CONTINUE,
    CMD_RECOGNISE,
    HEARTBEAT_S,
    GroundLink,
    mav,
    signing_clock,
)
from trusstouch.sim.climber import SimClimber
from trusstouch.sim.grasp import GraspWorld
from trusstouch.sim.sim_gripper import SimClock
from trusstouch.sim.truss import load_tower
from trusstouch.skills.catalogue import Catalogue
from trusstouch.skills.errors import InputError
from trusstouch.skills.gripper_interface import RequestState
from trusstouch.skills.model import TactileModel

MISSION = Path(__file__).parent / "data" / "small_tower_mission.yaml"
SHORT_MISSION = MISSION.parent / "short_tower_mission.yaml"
"""Two members: what a link in a subprocess runs (the climbing itself is tested elsewhere)."""
GRIP, GRAB, RELEASE = mav.MAV_CMD_DO_GRIPPER, mav.GRIPPER_ACTION_GRAB, mav.GRIPPER_ACTION_RELEASE
ACCEPTED, DENIED, FAILED = mav.MAV_RESULT_ACCEPTED, mav.MAV_RESULT_DENIED, mav.MAV_RESULT_FAILED
IN_PROGRESS, BUSY = mav.MAV_RESULT_IN_PROGRESS, mav.MAV_RESULT_TEMPORARILY_REJECTED


def _port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _gcs(port: int) -> Any:
    """A ground station on the trusstouch dialect (MAVLink 2, as the link switched to)."""
    return mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{port}", source_system=255, source_component=190, dialect="trusstouch"
    )


@pytest.fixture(scope="module")
def mission() -> Mission:
    return load_mission(MISSION)


class Robot:
    """A simulated climbing robot held where the small tower mission starts."""

    def __init__(self, catalogue: Catalogue, world: GraspWorld, mission: Mission) -> None:
        assert mission.start is not None
        s = mission.start
        self.clock = SimClock()
        tower = load_tower(catalogue, mission.tower_path())
        self.climber = SimClimber(tower, world, self.clock, (s.member, s.at, s.angle_deg), 3)

    def advance(self) -> None:
        self.clock.advance(TICK_S)

    def move_free(self, member: str, t: float) -> None:
        req = self.climber.move_free(member, t)
        while req.poll() is RequestState.PENDING:
            self.advance()
        assert req.poll() is RequestState.DONE, req.error


MakeLink = Callable[..., tuple[GroundLink, Robot, int]]


@pytest.fixture
def make_link(
    small_model: TactileModel, world: GraspWorld, catalogue: Catalogue, mission: Mission
) -> Iterator[MakeLink]:
    """Makes links over their own simulated robots: (link, robot, port). ``tick`` runs after
    each tick of the robot's actions; the keywords are GroundLink's."""
    made: list[tuple[GroundLink, Robot]] = []

    def make(
        device: str | None = None, tick: Callable[[], None] = lambda: None, **kw: Any
    ) -> tuple[GroundLink, Robot, int]:
        robot = Robot(catalogue, world, mission)

        def after_tick() -> None:
            robot.advance()
            tick()

        jobs = ClimberJobs(robot.climber, small_model, robot.clock, after_tick, mission)
        port = _port()
        try:
            ground_link = GroundLink(device or f"udpin:127.0.0.1:{port}", robot.climber, jobs, **kw)
        except Exception:
            robot.climber.close()
            raise
        made.append((ground_link, robot))
        return ground_link, robot, port

    yield make
    for ground_link, robot in made:
        ground_link.close()
        robot.climber.close()


@pytest.fixture
def link(make_link: MakeLink) -> Iterator[tuple[GroundLink, Any, Robot]]:
    ground_link, robot, port = make_link()
    gcs = _gcs(port)
    _heartbeat(gcs)
    yield ground_link, gcs, robot
    gcs.close()


def _heartbeat(gcs: Any) -> None:
    gcs.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)


Until = Callable[[list[Any]], bool]


def _collect(link: GroundLink, gcs: Any, until: Until, limit_s: float = 30) -> list[Any]:
    got: list[Any] = []
    deadline = time.monotonic() + limit_s
    while time.monotonic() < deadline:
        link.step()
        while (m := gcs.recv_match(blocking=False)) is not None:
            got.append(m)
        if until(got):
            break
        time.sleep(0.001)
    return got


def _command(
    gcs: Any, command: int, *params: float, confirmation: int = 0, target: int = 1
) -> None:
    p = [*params, *[0.0] * (7 - len(params))]
    gcs.mav.command_long_send(target, 0, command, confirmation, *p)


def _acks(msgs: list[Any], command: int) -> list[int]:
    return [m.result for m in msgs if m.get_type() == "COMMAND_ACK" and m.command == command]


def _texts(msgs: list[Any]) -> list[str]:
    return [m.text for m in msgs if m.get_type() == "STATUSTEXT"]


def _finished(command: int) -> Until:
    return lambda got: bool({ACCEPTED, FAILED, DENIED, BUSY} & set(_acks(got, command)))


def _answers(n: int, command: int) -> Until:
    return lambda got: len([a for a in _acks(got, command) if a != IN_PROGRESS]) >= n


def test_heartbeat_as_an_onboard_controller(link: tuple[GroundLink, Any, Robot]) -> None:
    ground_link, gcs, _ = link
    got = _collect(ground_link, gcs, lambda g: any(m.get_type() == "HEARTBEAT" for m in g))
    (beat,) = [m for m in got if m.get_type() == "HEARTBEAT"]
    assert beat.type == mav.MAV_TYPE_ONBOARD_CONTROLLER
    assert beat.get_srcSystem() == 1
    assert beat.get_srcComponent() == mav.MAV_COMP_ID_ONBOARD_COMPUTER


def test_gripper_commands_obey_the_safety_rule(link: tuple[GroundLink, Any, Robot]) -> None:
    ground_link, gcs, robot = link
    climber = robot.climber
    _command(gcs, GRIP, 1, RELEASE)  # the root, with the other gripper parked and open
    _command(gcs, GRIP, 2, RELEASE)  # already open
    _command(gcs, GRIP, 2, GRAB)  # parked: not at a member
    got = _collect(ground_link, gcs, _answers(3, GRIP))
    assert [a for a in _acks(got, GRIP) if a != IN_PROGRESS] == [DENIED, ACCEPTED, FAILED]
    assert any(t.startswith("denied: gripper 0 holds") for t in _texts(got))
    assert any("not at a member" in t for t in _texts(got))

    robot.move_free("h1.0", 0.2)
    _command(gcs, GRIP, 2, GRAB)
    got = _collect(ground_link, gcs, _finished(GRIP))
    assert _acks(got, GRIP) == [IN_PROGRESS, ACCEPTED]
    assert climber.state.holding == (True, True)
    assert climber.state.secure[1], "this grasp holds securely in the simulation"
    _command(gcs, GRIP, 1, RELEASE)  # now allowed: gripper 2 holds securely
    got = _collect(ground_link, gcs, _finished(GRIP))
    assert _acks(got, GRIP) == [IN_PROGRESS, ACCEPTED]
    assert climber.root == 1
    _command(gcs, GRIP, 2, RELEASE)  # the new root, with gripper 1 open: denied
    got = _collect(ground_link, gcs, _finished(GRIP))
    assert _acks(got, GRIP) == [DENIED]
    assert climber.state.holding == (False, True)
    assert ground_link.counts["denied"] == 2
    assert climber.denied == 0, "the link refused before the robot had to"


def test_out_of_range_parameters_are_denied(link: tuple[GroundLink, Any, Robot]) -> None:
    ground_link, gcs, robot = link
    for params in [(7, GRAB), (1, 5), (float("nan"), GRAB), (1.5, GRAB)]:
        _command(gcs, GRIP, *params)
    _command(gcs, CMD_PAUSE_CONTINUE, 0)  # no mission running
    _command(gcs, CMD_ABORT)  # nothing running
    _command(gcs, 31014)  # MAV_CMD_USER_5: not ours
    nan7 = (0.0,) * 6 + (float("nan"),)  # param7, which these commands do not use
    _command(gcs, CMD_RECOGNISE, *nan7)
    _command(gcs, CMD_MISSION_START, *nan7)
    got = _collect(
        ground_link, gcs, lambda g: len([m for m in g if m.get_type() == "COMMAND_ACK"]) >= 9
    )
    assert _acks(got, GRIP) == [DENIED] * 4
    assert _acks(got, CMD_PAUSE_CONTINUE) == [DENIED]
    assert _acks(got, CMD_ABORT) == [DENIED]
    assert _acks(got, 31014) == [mav.MAV_RESULT_UNSUPPORTED]
    assert _acks(got, CMD_RECOGNISE) == [DENIED]
    assert _acks(got, CMD_MISSION_START) == [DENIED]
    assert "no mission running" in _texts(got)
    assert robot.climber.state.holding == (True, False)
    assert robot.clock.now == 0.0, "nothing ran"


def test_recognise_reports_progress_and_result(link: tuple[GroundLink, Any, Robot]) -> None:
    ground_link, gcs, robot = link
    robot.move_free("h1.0", 0.2)
    truth = robot.climber.map_member("h1.0")
    _command(gcs, CMD_RECOGNISE, confirmation=1)
    got = _collect(ground_link, gcs, _finished(CMD_RECOGNISE))
    acks = _acks(got, CMD_RECOGNISE)
    assert acks[0] == IN_PROGRESS
    assert acks[-1] == ACCEPTED
    assert any(t.startswith(f"{truth} at") for t in _texts(got))
    named = {m.name: m.value for m in got if m.get_type() == "NAMED_VALUE_FLOAT"}
    assert named["confidence"] >= 0.99
    assert named["grasps"] >= 1
    (rec,) = [m for m in got if m.get_type() == "TRUSSTOUCH_RECOGNITION"]
    assert rec.member == truth
    assert rec.source == mav.TRUSSTOUCH_RECOGNITION_SOURCE_COMMAND
    assert rec.confidence == pytest.approx(named["confidence"], rel=1e-6)
    assert rec.grasps == named["grasps"]
    # The same command again (same confirmation): acknowledged with its result, not rerun.
    grasps = robot.climber.grasps
    _command(gcs, CMD_RECOGNISE, confirmation=1)
    again = _collect(ground_link, gcs, _finished(CMD_RECOGNISE))
    assert _acks(again, CMD_RECOGNISE) == [ACCEPTED]
    assert not _texts(again)
    assert robot.climber.grasps == grasps


def test_mission_start_pause_continue_abort(link: tuple[GroundLink, Any, Robot]) -> None:
    ground_link, gcs, robot = link
    _command(gcs, CMD_MISSION_START, confirmation=1)
    got = _collect(
        ground_link, gcs, lambda g: any(m.get_type() == "TRUSSTOUCH_RECOGNITION" for m in g)
    )
    (first,) = [m for m in got if m.get_type() == "TRUSSTOUCH_RECOGNITION"]
    assert (first.step, first.truss_member) == (1, "h1.0")
    assert first.source == mav.TRUSSTOUCH_RECOGNITION_SOURCE_MISSION
    assert first.member == robot.climber.map_member("h1.0")

    _command(gcs, CMD_PAUSE_CONTINUE, 0)
    got = _collect(ground_link, gcs, _finished(CMD_PAUSE_CONTINUE))
    assert _acks(got, CMD_PAUSE_CONTINUE) == [ACCEPTED]
    held = robot.clock.now
    _command(gcs, CMD_RECOGNISE)  # busy with the mission
    _command(gcs, GRIP, 1, RELEASE)  # busy too: no manual gripper while a mission runs
    _command(gcs, CMD_MISSION_START, confirmation=1)  # still running: its progress
    got = _collect(ground_link, gcs, lambda g: len(_acks(g, CMD_MISSION_START)) >= 1)
    assert robot.clock.now == held, "a paused mission does not tick"
    assert _acks(got, CMD_RECOGNISE) == [BUSY]
    assert _acks(got, GRIP) == [BUSY]
    (progress,) = [m for m in got if m.get_type() == "COMMAND_ACK" and m.command == 300]
    assert progress.result == IN_PROGRESS
    assert 25 <= progress.progress < 100

    _command(gcs, CMD_PAUSE_CONTINUE, 1)
    _collect(ground_link, gcs, lambda g: robot.clock.now > held + 1.0)
    _command(gcs, CMD_ABORT)
    got = _collect(ground_link, gcs, _finished(CMD_MISSION_START))
    assert _acks(got, CMD_ABORT) == [ACCEPTED]
    assert _acks(got, CMD_MISSION_START)[-1] == FAILED
    assert "aborted: by the ground station" in _texts(got)
    state = robot.climber.state
    assert state.holding[robot.climber.root]
    assert state.secure[robot.climber.root]
    assert ground_link.counts["failed"] == 1


def test_a_whole_mission_reports_every_member(link: tuple[GroundLink, Any, Robot]) -> None:
    ground_link, gcs, robot = link
    _command(gcs, CMD_MISSION_START, confirmation=2)
    got = _collect(ground_link, gcs, _finished(CMD_MISSION_START), limit_s=120)
    assert _acks(got, CMD_MISSION_START)[-1] == ACCEPTED
    recs = [m for m in got if m.get_type() == "TRUSSTOUCH_RECOGNITION"]
    assert climbs_in_order([r.truss_member for r in recs], ["h1.0", "d0.0a", "d1.0b", "h2.0"])
    assert [r.step for r in recs] == list(range(1, len(recs) + 1))
    assert all(r.member == robot.climber.map_member(r.truss_member) for r in recs)
    assert "mission complete" in _texts(got)


def test_wrong_targets_truncated_frames_and_garbage_are_ignored(
    link: tuple[GroundLink, Any, Robot],
) -> None:
    ground_link, gcs, _ = link
    _command(gcs, GRIP, 1, RELEASE, target=42)
    _collect(ground_link, gcs, lambda g: False, limit_s=0.3)
    assert ground_link.counts["ignored"] == 1
    frame = gcs.mav.command_long_encode(1, 0, GRIP, 0, 1, RELEASE, 0, 0, 0, 0, 0).pack(gcs.mav)
    gcs.write(frame[: len(frame) // 2])  # a truncated frame
    gcs.write(b"\xfe\x09garbage\xfd\x00\x00" + bytes(range(40)))  # noise on the link
    _command(gcs, GRIP, 2, RELEASE)
    got = _collect(ground_link, gcs, _finished(GRIP))
    assert _acks(got, GRIP) == [ACCEPTED]


def _stranger() -> socket.socket:
    """A raw UDP socket on a port of its own: a broken or hostile peer."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.setblocking(False)
    return s


def _received(s: socket.socket) -> list[bytes]:
    got: list[bytes] = []
    while True:
        try:
            got.append(s.recv(65535))
        except BlockingIOError:
            return got


def _beats(msgs: list[Any]) -> int:
    return len([m for m in msgs if m.get_type() == "HEARTBEAT"])


def test_stray_bytes_from_any_port_cost_nothing_but_themselves(
    link: tuple[GroundLink, Any, Robot],
) -> None:
    """0xFD, or FD FF and 8 zero bytes, from another port before every command; stray bytes
    around a frame in the ground station's own datagram; random noise full of start bytes:
    every command is still answered."""
    ground_link, gcs, _ = link
    to = gcs.destination_addr
    frame = gcs.mav.command_long_encode(1, 0, GRIP, 0, 2, RELEASE, 0, 0, 0, 0, 0).pack(gcs.mav)
    rng = random.Random(18)
    with _stranger() as other:
        for noise in [b"\xfd", b"\xfd\xff" + bytes(8)] * 3:
            other.sendto(noise, to)
            _command(gcs, GRIP, 2, RELEASE)
        gcs.write(b"\xfd" + frame + b"\xfe")
        for _ in range(200):
            n = rng.randrange(1, 300)
            other.sendto(bytes(rng.choice(b"\xfd\xfe\x00\x09\x4c\xff") for _ in range(n)), to)
        _command(gcs, GRIP, 2, RELEASE)
        got = _collect(ground_link, gcs, _answers(8, GRIP), limit_s=3)
    assert _acks(got, GRIP) == [ACCEPTED] * 8
    assert ground_link.counts["garbage"] == 207


def test_replies_go_to_the_accepted_ground_station(link: tuple[GroundLink, Any, Robot]) -> None:
    """Another port writing last (noise, a heartbeat, a release of the holding gripper, with
    the ground station's own ids) neither redirects the replies nor gets its command run."""
    ground_link, gcs, robot = link
    _collect(ground_link, gcs, lambda g: False, limit_s=0.05)  # the heartbeat: accepted
    packer = mav.MAVLink(None, 255, 190)
    heartbeat = packer.heartbeat_encode(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    release = packer.command_long_encode(1, 0, GRIP, 0, 1, RELEASE, 0, 0, 0, 0, 0)
    with _stranger() as other:
        for datagram in (b"\xfd", heartbeat.pack(packer), release.pack(packer)):
            other.sendto(datagram, gcs.destination_addr)
        _command(gcs, GRIP, 2, RELEASE)
        got = _collect(ground_link, gcs, lambda g: bool(_acks(g, GRIP)) and _beats(g) > 0)
        assert _received(other) == []
    assert _acks(got, GRIP) == [ACCEPTED]
    assert ground_link.counts["strangers"] == 2
    assert robot.climber.state.holding == (True, False)


def test_a_silent_ground_station_gives_way(make_link: MakeLink) -> None:
    ground_link, _, port = make_link(peer_timeout_s=0.3)
    first, second = _gcs(port), _gcs(port)
    try:
        _heartbeat(first)
        _collect(ground_link, first, lambda g: False, limit_s=0.05)
        for wait_s, answered in [(0.0, []), (0.35, [ACCEPTED])]:
            time.sleep(wait_s)
            _heartbeat(second)
            _command(second, GRIP, 2, RELEASE)
            got = _collect(ground_link, second, _answers(1, GRIP), limit_s=0.2)
            assert _acks(got, GRIP) == answered, wait_s
    finally:
        first.close()
        second.close()


def test_udpout_serves_the_ground_station_it_sends_to(make_link: MakeLink) -> None:
    port = _port()
    gcs = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{port}", source_system=255, source_component=190, dialect="trusstouch"
    )
    try:
        ground_link, _, _ = make_link(device=f"udpout:127.0.0.1:{port}")
        assert _beats(_collect(ground_link, gcs, lambda g: _beats(g) > 0, limit_s=2)) == 1
        _command(gcs, GRIP, 2, RELEASE)
        assert _acks(_collect(ground_link, gcs, _answers(1, GRIP)), GRIP) == [ACCEPTED]
    finally:
        gcs.close()
    for device in ["/dev/ttyUSB0", "tcp:127.0.0.1:5760", "udpin:127.0.0.1:x"]:
        with pytest.raises(InputError, match="udpin:HOST:PORT or udpout:HOST:PORT"):
            make_link(device=device)


HEARTBEAT_LISTENER = """
import socket, sys, time
from pymavlink.dialects.v20 import common
sock = socket.socket(fileno=int(sys.argv[1]))
sock.setblocking(False)
try:
    while sock.recv(65535):  # what came before the listener: read late, not timed
        pass
except BlockingIOError:
    pass
sock.settimeout(0.05)
parser = common.MAVLink(None)
parser.robust_parsing = True
print("ready", flush=True)
while True:
    try:
        data = sock.recv(65535)
    except TimeoutError:
        continue
    now = time.monotonic()
    for msg in parser.parse_buffer(data) or []:
        if msg.get_type() == "HEARTBEAT":
            print(now, flush=True)
"""
"""A ground station's ear in a process of its own (as a ground station is): it reads the
station's socket and prints when each HEARTBEAT arrives, on the machine's monotonic clock.
In the test's own process the reader would share the interpreter with the busy step and
read beats late (up to 0.58 s seen in CI)."""


def test_heartbeats_stay_at_1_hz_during_a_mission(make_link: MakeLink) -> None:
    """One step of the mission computes for 2.5 s, holding the interpreter as planning a
    move does (the tower mission's took up to 6.7 s): a ground station still sees the
    heartbeat at 1 Hz, no beat missed."""
    ticks = itertools.count()

    def think() -> None:
        if next(ticks) == 0:
            end = time.monotonic() + 2.5
            while time.monotonic() < end:
                pass

    ground_link, _, port = make_link(tick=think)
    gcs = _gcs(port)
    _heartbeat(gcs)
    ground_link.step()  # the heartbeat: accepted
    fd = gcs.port.fileno()
    ear = subprocess.Popen(
        [sys.executable, "-c", HEARTBEAT_LISTENER, str(fd)],
        pass_fds=[fd],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert ear.stdout is not None
        assert ear.stdout.readline().strip() == "ready"
        _command(gcs, CMD_MISSION_START, confirmation=1)
        longest, begun = 0.0, time.monotonic()
        while time.monotonic() < begun + 20 and (longest < 2.5 or time.monotonic() < begun + 6):
            started = time.monotonic()
            ground_link.step()
            longest = max(longest, time.monotonic() - started)
    finally:
        ear.terminate()
        out, _ = ear.communicate(timeout=10)
        gcs.close()
    assert longest >= 2.5
    beats = [float(line) for line in out.split()]
    assert len(beats) >= 4, beats
    # The link keeps a 1 Hz schedule: a beat sent late (its thread shares the interpreter
    # with the busy step) is followed by one on time. So each beat is held to the schedule
    # the earliest one sets: a missed beat would put every later one a whole period off it,
    # a doubled one every earlier one.
    offsets = [b - k * HEARTBEAT_S for k, b in enumerate(beats)]
    late = [round(o - min(offsets), 3) for o in offsets]
    assert max(late) < 0.75 * HEARTBEAT_S, (late, beats)


def test_a_link_not_stepped_sends_no_heartbeat(make_link: MakeLink) -> None:
    """A hung link must not look alive: no heartbeat once it has not been stepped for
    ``stall_s``; they come back with the steps."""
    ground_link, _, port = make_link(stall_s=0.5)
    gcs = _gcs(port)
    try:
        _heartbeat(gcs)
        ground_link.step()
        time.sleep(1.2)  # the beat due at 1 s: skipped
        assert _beats(_collect(ground_link, gcs, lambda g: False, limit_s=0)) == 0
        assert _beats(_collect(ground_link, gcs, lambda g: _beats(g) > 0, limit_s=2)) == 1
    finally:
        gcs.close()


def test_a_repeat_is_the_whole_command(link: tuple[GroundLink, Any, Robot]) -> None:
    """Same confirmation, another gripper: not a repeat. Nor is another gripper's command
    while a gripper acts."""
    ground_link, gcs, robot = link
    _command(gcs, GRIP, 2, RELEASE, confirmation=7)  # open already: accepted
    _command(gcs, GRIP, 1, RELEASE, confirmation=7)  # the holding gripper: denied
    _command(gcs, GRIP, 1, RELEASE, confirmation=7)  # a repeat: its answer, not rerun
    got = _collect(ground_link, gcs, _answers(3, GRIP))
    assert _acks(got, GRIP) == [ACCEPTED, DENIED, DENIED]
    assert ground_link.counts["denied"] == 1
    robot.move_free("h1.0", 0.2)
    _command(gcs, GRIP, 2, GRAB)
    _command(gcs, GRIP, 1, RELEASE)
    got = _collect(ground_link, gcs, lambda g: ACCEPTED in _acks(g, GRIP))
    assert _acks(got, GRIP) == [IN_PROGRESS, BUSY, ACCEPTED]
    assert robot.climber.state.holding == (True, True)


KEY = bytes(range(32))


def _signed_gcs(port: int, key: bytes, **kw: Any) -> Any:
    gcs = _gcs(port)
    gcs.setup_signing(key, sign_outgoing=True, **kw)
    return gcs


def test_a_restarted_link_refuses_a_replayed_packet(make_link: MakeLink, tmp_path: Path) -> None:
    stamps = tmp_path / "key.timestamp"
    first, _, port = make_link(signing_key=KEY, signing_timestamp=stamps)
    gcs = _signed_gcs(port, KEY, link_id=3)
    captured = gcs.mav.command_long_encode(1, 0, GRIP, 0, 2, RELEASE, 0, 0, 0, 0, 0).pack(gcs.mav)
    gcs.write(captured)
    assert _acks(_collect(first, gcs, _answers(1, GRIP)), GRIP) == [ACCEPTED]
    first.close()
    gcs.close()
    second, _, port = make_link(signing_key=KEY, signing_timestamp=stamps)
    with _stranger() as replayer:
        replayer.sendto(captured, ("127.0.0.1", port))
        _collect(second, _gcs(port), lambda g: False, limit_s=0.1)
        assert _received(replayer) == []
    assert second.rejected["replayed"] == 1
    # The ground station itself goes on: its next packets are newer.
    again = _signed_gcs(port, KEY, link_id=3, initial_timestamp=gcs.mav.signing.timestamp)
    _command(again, GRIP, 2, RELEASE)
    assert _acks(_collect(second, again, _answers(1, GRIP)), GRIP) == [ACCEPTED]
    again.close()


def test_signed_timestamps_far_ahead_are_refused(make_link: MakeLink, tmp_path: Path) -> None:
    """One signed packet 100 days ahead, or a forged one on a ground station's stream, does
    not shut out the well-behaved ground stations."""
    ground_link, _, port = make_link(signing_key=KEY, signing_timestamp=tmp_path / "t")
    ahead = signing_clock() + 100 * 86400 * 100_000
    for name, key in [("ahead", KEY), ("forged", bytes(32))]:
        bad = _signed_gcs(port, key, link_id=5, initial_timestamp=ahead)
        _command(bad, GRIP, 2, RELEASE)
        assert not _acks(_collect(ground_link, bad, lambda g: False, limit_s=0.1), GRIP), name
        bad.close()
    assert ground_link.rejected["ahead"] == 1
    assert ground_link.rejected["bad_signature"] == 1
    for link_id in (5, 6):  # the stream of the forged packet, and a new one
        good = _signed_gcs(port, KEY, link_id=link_id)
        _command(good, GRIP, 2, RELEASE)
        assert _acks(_collect(ground_link, good, _answers(1, GRIP)), GRIP) == [ACCEPTED]
        good.close()


def test_signing_rejects_and_counts_unsigned_and_wrongly_signed(
    make_link: MakeLink, tmp_path: Path
) -> None:
    stamps = tmp_path / "key.timestamp"
    ground_link, robot, port = make_link(signing_key=KEY, signing_timestamp=stamps)
    for name, gcs_key in [("unsigned", None), ("wrong", bytes(32)), ("signed", KEY)]:
        gcs = _gcs(port)
        if gcs_key is not None:
            gcs.setup_signing(gcs_key, sign_outgoing=True)
        _command(gcs, GRIP, 2, RELEASE)
        got = _collect(ground_link, gcs, _finished(GRIP), limit_s=0.3)
        gcs.close()
        assert _acks(got, GRIP) == ([ACCEPTED] if name == "signed" else []), name
    assert ground_link.rejected["unsigned"] == 1
    assert ground_link.rejected["bad_signature"] == 1
    ground_link.close()
    saved = json.loads(stamps.read_text())
    assert saved["timestamp"] >= signing_clock() - 100_000
    assert len(saved["streams"]) == 1

    def link(**kw: Any) -> GroundLink:
        return GroundLink(f"udpin:127.0.0.1:{_port()}", robot.climber, ground_link.jobs, **kw)

    with pytest.raises(InputError, match="32 bytes"):
        link(signing_key=b"short", signing_timestamp=stamps)
    with pytest.raises(InputError, match="needs a file"):
        link(signing_key=KEY)
    for text in ["{not json", '{"schema": "trusstouch-signing/1", "timestamp": -1}']:
        stamps.write_text(text)
        with pytest.raises(InputError, match=re.escape(str(stamps))):
            link(signing_key=KEY, signing_timestamp=stamps)


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["simulated", "zenoh"])
def test_serve_mavlink_runs_a_mission_for_a_ground_station(
    small_model: TactileModel, tmp_path: Path, robot: str
) -> None:
    """`serve mavlink` in a subprocess, over its own simulated robot (signed, with the
    default timestamp file beside the key) or over the robot's zenoh node (`serve climber`
    in another subprocess)."""
    model_path = small_model.save(tmp_path / "small.model")
    port = _port()
    node = ClimberProcess(_free_port()).start() if robot == "zenoh" else None
    key_file = tmp_path / "gcs.key"
    key_file.write_bytes(KEY)
    signing = ("--signing-key", str(key_file)) if robot == "simulated" else ()
    proc = subprocess.Popen(
        [
            *(sys.executable, "-m", "trusstouch.cli.main", "serve", "mavlink"),
            *("--device", f"udpin:127.0.0.1:{port}", "--model", str(model_path)),
            *("--mission", str(SHORT_MISSION), "--system-id", "7"),
            *(("--connect", node.endpoint) if node is not None else ()),
            *signing,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
    )
    gcs = _signed_gcs(port, KEY) if signing else _gcs(port)
    try:
        assert proc.stdout is not None
        said = {"simulated": b"simulated robot", "zenoh": b"robot sim-robot over zenoh"}
        assert said[robot] in proc.stdout.readline()
        _heartbeat(gcs)
        beat = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=10)
        assert beat is not None
        assert beat.get_srcSystem() == 7
        _command(gcs, GRIP, 1, RELEASE, target=7)
        _command(gcs, CMD_MISSION_START, confirmation=1, target=7)
        results: dict[int, list[int]] = {GRIP: [], CMD_MISSION_START: []}
        members: list[str] = []
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline and not {ACCEPTED, FAILED} & set(
            results[CMD_MISSION_START]
        ):
            m = gcs.recv_match(type=["COMMAND_ACK", "TRUSSTOUCH_RECOGNITION"], timeout=1)
            if m is not None and m.get_type() == "TRUSSTOUCH_RECOGNITION":
                members.append(m.truss_member)
            elif m is not None and m.command in results:
                results[m.command].append(m.result)
        assert results[GRIP] == [DENIED]  # the robot's own state, asked afresh
        assert results[CMD_MISSION_START][0] == IN_PROGRESS
        assert results[CMD_MISSION_START][-1] == ACCEPTED
        assert climbs_in_order(members, ["h1.0", "d0.0a"])
    finally:
        gcs.close()
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=20)
        if node is not None:
            node.stop()
    assert b"stopped" in out
    if signing:
        assert b"'unsigned': 0" in out
        saved = json.loads((tmp_path / "gcs.key.timestamp").read_text())
        assert [s[1:3] for s in saved["streams"]] == [[255, 190]]
