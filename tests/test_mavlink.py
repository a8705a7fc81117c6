"""The MAVLink link with two pymavlink endpoints on loopback, over a simulated climbing robot:
heartbeat, the gripper command under the safety rule, a recognition with progress, a mission
started, paused, continued and aborted, repeats, bad targets, bad parameters and garbage."""

from __future__ import annotations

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
    GroundLink,
    mav,
)
from trusstouch.sim.climber import SimClimber
from trusstouch.sim.grasp import GraspWorld
from trusstouch.sim.sim_gripper import SimClock
from trusstouch.sim.truss import load_tower
from trusstouch.skills.catalogue import Catalogue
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


@pytest.fixture
def link(
    small_model: TactileModel, world: GraspWorld, catalogue: Catalogue, mission: Mission
) -> Iterator[tuple[GroundLink, Any, Robot]]:
    robot = Robot(catalogue, world, mission)
    jobs = ClimberJobs(robot.climber, small_model, robot.clock, robot.advance, mission)
    port = _port()
    ground_link = GroundLink(f"udpin:127.0.0.1:{port}", robot.climber, jobs)
    gcs = _gcs(port)
    gcs.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    yield ground_link, gcs, robot
    gcs.close()
    ground_link.close()
    robot.climber.close()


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
    got = _collect(
        ground_link, gcs, lambda g: len([m for m in g if m.get_type() == "COMMAND_ACK"]) >= 7
    )
    assert _acks(got, GRIP) == [DENIED] * 4
    assert _acks(got, CMD_PAUSE_CONTINUE) == [DENIED]
    assert _acks(got, CMD_ABORT) == [DENIED]
    assert _acks(got, 31014) == [mav.MAV_RESULT_UNSUPPORTED]
    assert "no mission running" in _texts(got)
    assert robot.climber.state.holding == (True, False)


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


def test_signing_rejects_and_counts_unsigned_and_wrongly_signed(
    small_model: TactileModel, world: GraspWorld, catalogue: Catalogue, mission: Mission
) -> None:
    key = bytes(range(32))
    robot = Robot(catalogue, world, mission)
    jobs = ClimberJobs(robot.climber, small_model, robot.clock, robot.advance, mission)
    port = _port()
    ground_link = GroundLink(f"udpin:127.0.0.1:{port}", robot.climber, jobs, signing_key=key)
    try:
        for name, gcs_key in [("unsigned", None), ("wrong", bytes(32)), ("signed", key)]:
            gcs = _gcs(port)
            if gcs_key is not None:
                gcs.setup_signing(gcs_key, sign_outgoing=True)
            _command(gcs, GRIP, 2, RELEASE)
            got = _collect(ground_link, gcs, _finished(GRIP), limit_s=1.0)
            gcs.close()
            assert _acks(got, GRIP) == ([ACCEPTED] if name == "signed" else []), name
        assert ground_link.rejected["unsigned"] >= 1
        assert ground_link.rejected["bad_signature"] >= 1
        with pytest.raises(ValueError, match="32 bytes"):
            GroundLink(f"udpin:127.0.0.1:{_port()}", robot.climber, jobs, signing_key=b"short")
    finally:
        ground_link.close()
        robot.climber.close()


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["simulated", "zenoh"])
def test_serve_mavlink_runs_a_mission_for_a_ground_station(
    small_model: TactileModel, tmp_path: Path, robot: str
) -> None:
    """`serve mavlink` in a subprocess, over its own simulated robot or over the robot's
    zenoh node (`serve climber` in another subprocess)."""
    model_path = small_model.save(tmp_path / "small.model")
    port = _port()
    node = ClimberProcess(_free_port()).start() if robot == "zenoh" else None
    proc = subprocess.Popen(
        [
            *(sys.executable, "-m", "trusstouch.cli.main", "serve", "mavlink"),
            *("--device", f"udpin:127.0.0.1:{port}", "--model", str(model_path)),
            *("--mission", str(SHORT_MISSION), "--system-id", "7"),
            *(("--connect", node.endpoint) if node is not None else ()),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
    )
    gcs = _gcs(port)
    try:
        assert proc.stdout is not None
        said = {"simulated": b"simulated robot", "zenoh": b"robot sim-robot over zenoh"}
        assert said[robot] in proc.stdout.readline()
        gcs.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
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
