"""The MAVLink link with two pymavlink endpoints on loopback: heartbeat, the gripper command
under the safety rule, a recognition with progress, repeats, bad targets and garbage."""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav

from trusstouch.bt.recognise_job import RecogniseJob
from trusstouch.drivers.mavlink_link import CMD_RECOGNISE, GroundLink
from trusstouch.sim.grasp import GraspWorld
from trusstouch.sim.sim_gripper import SimClock, SimGripper, SimMember
from trusstouch.skills.catalogue import Catalogue
from trusstouch.skills.dataset import load_dataset
from trusstouch.skills.model import TactileModel, train_model


def _no_job() -> RecogniseJob:
    raise AssertionError("no recognition is asked for in this test")


def _port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def model(small: Path) -> TactileModel:
    return train_model(load_dataset(small), n_trees=30, seed=0, n_jobs=1)


@pytest.fixture
def link(
    model: TactileModel, world: GraspWorld, catalogue: Catalogue
) -> Iterator[tuple[GroundLink, Any]]:

    def job() -> RecogniseJob:
        clock = SimClock()
        gripper = SimGripper(world, [SimMember(catalogue.member("T50x50x6"), 180.0)], clock)
        return RecogniseJob(gripper, model, clock, lambda: clock.advance(0.05))

    port = _port()
    robot = GroundLink(f"udpin:127.0.0.1:{port}", job)
    gcs = mavutil.mavlink_connection(  # MAVLink 2, as the robot switched pymavlink to it
        f"udpout:127.0.0.1:{port}", source_system=255, source_component=190, dialect="common"
    )
    gcs.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    yield robot, gcs
    gcs.close()
    robot.close()


def _collect(
    robot: GroundLink, gcs: Any, types: set[str], until: Any, limit_s: float = 10
) -> list[Any]:
    got: list[Any] = []
    deadline = time.monotonic() + limit_s
    while time.monotonic() < deadline:
        robot.step()
        while (m := gcs.recv_match(blocking=False)) is not None:
            if m.get_type() in types:
                got.append(m)
        if until(got):
            break
        time.sleep(0.002)
    return got


def _command(
    gcs: Any, command: int, *params: float, confirmation: int = 0, target: int = 1
) -> None:
    p = [*params, *[0.0] * (7 - len(params))]
    gcs.mav.command_long_send(target, 0, command, confirmation, *p)


def _acks(msgs: list[Any], command: int) -> list[int]:
    return [m.result for m in msgs if m.get_type() == "COMMAND_ACK" and m.command == command]


def test_heartbeat_as_an_onboard_controller(link: tuple[GroundLink, Any]) -> None:
    robot, gcs = link
    got = _collect(robot, gcs, {"HEARTBEAT"}, lambda g: g)
    assert got[0].type == mav.MAV_TYPE_ONBOARD_CONTROLLER
    assert got[0].get_srcSystem() == 1
    assert got[0].get_srcComponent() == mav.MAV_COMP_ID_ONBOARD_COMPUTER


def test_gripper_release_obeys_the_safety_rule(link: tuple[GroundLink, Any]) -> None:
    robot, gcs = link
    types = {"COMMAND_ACK", "STATUSTEXT"}
    for instance, action in [(1, mav.GRIPPER_ACTION_GRAB), (1, mav.GRIPPER_ACTION_RELEASE)]:
        _command(gcs, mav.MAV_CMD_DO_GRIPPER, instance, action)
    got = _collect(robot, gcs, types, lambda g: len(_acks(g, mav.MAV_CMD_DO_GRIPPER)) == 2)
    assert _acks(got, mav.MAV_CMD_DO_GRIPPER) == [mav.MAV_RESULT_ACCEPTED, mav.MAV_RESULT_DENIED]
    assert any(
        m.text.startswith("denied: gripper 0 holds") for m in got if m.get_type() == "STATUSTEXT"
    )
    _command(gcs, mav.MAV_CMD_DO_GRIPPER, 2, mav.GRIPPER_ACTION_GRAB)
    _command(gcs, mav.MAV_CMD_DO_GRIPPER, 1, mav.GRIPPER_ACTION_RELEASE)
    _command(gcs, mav.MAV_CMD_DO_GRIPPER, 2, mav.GRIPPER_ACTION_RELEASE)
    _command(gcs, mav.MAV_CMD_DO_GRIPPER, 7, 1)  # no such gripper
    got = _collect(robot, gcs, types, lambda g: len(_acks(g, mav.MAV_CMD_DO_GRIPPER)) == 4)
    assert _acks(got, mav.MAV_CMD_DO_GRIPPER) == [
        mav.MAV_RESULT_ACCEPTED,
        mav.MAV_RESULT_ACCEPTED,
        mav.MAV_RESULT_DENIED,
        mav.MAV_RESULT_DENIED,
    ]
    assert robot.climb.invariant()
    assert robot.counts["denied"] == 3


def test_recognise_command_reports_progress_and_result(link: tuple[GroundLink, Any]) -> None:
    robot, gcs = link
    types = {"COMMAND_ACK", "STATUSTEXT", "NAMED_VALUE_FLOAT"}
    _command(gcs, CMD_RECOGNISE, confirmation=1)
    got = _collect(
        robot,
        gcs,
        types,
        lambda g: (
            mav.MAV_RESULT_ACCEPTED in _acks(g, CMD_RECOGNISE)
            or mav.MAV_RESULT_FAILED in _acks(g, CMD_RECOGNISE)
        ),
    )
    acks = _acks(got, CMD_RECOGNISE)
    assert acks[0] == mav.MAV_RESULT_IN_PROGRESS
    assert acks[-1] == mav.MAV_RESULT_ACCEPTED
    assert any(m.text.startswith("T50x50x6 at") for m in got if m.get_type() == "STATUSTEXT")
    named = {m.name: m.value for m in got if m.get_type() == "NAMED_VALUE_FLOAT"}
    assert named["confidence"] >= 0.99
    assert named["grasps"] >= 1
    # The same command again (same confirmation): acknowledged with its result, not rerun.
    _command(gcs, CMD_RECOGNISE, confirmation=1)
    again = _collect(robot, gcs, types, lambda g: _acks(g, CMD_RECOGNISE))
    assert _acks(again, CMD_RECOGNISE) == [mav.MAV_RESULT_ACCEPTED]
    assert not [m for m in again if m.get_type() == "STATUSTEXT"]


def test_wrong_targets_and_garbage_are_ignored(link: tuple[GroundLink, Any]) -> None:
    robot, gcs = link
    _command(gcs, mav.MAV_CMD_DO_GRIPPER, 1, 1, target=42)
    _collect(robot, gcs, {"HEARTBEAT"}, lambda g: False, limit_s=0.3)
    assert robot.counts["ignored"] == 1
    gcs.write(b"\xfe\x09garbage\xfd\x00\x00" + bytes(range(40)))  # noise on the link
    _command(gcs, mav.MAV_CMD_DO_GRIPPER, 1, mav.GRIPPER_ACTION_GRAB)
    got = _collect(robot, gcs, {"COMMAND_ACK"}, lambda g: g)
    assert _acks(got, mav.MAV_CMD_DO_GRIPPER) == [mav.MAV_RESULT_ACCEPTED]


def test_signing_rejects_and_counts_unsigned_and_wrongly_signed() -> None:
    key = bytes(range(32))
    port = _port()
    robot = GroundLink(f"udpin:127.0.0.1:{port}", _no_job, signing_key=key)
    try:
        for name, gcs_key in [("unsigned", None), ("wrong", bytes(32)), ("signed", key)]:
            gcs = mavutil.mavlink_connection(
                f"udpout:127.0.0.1:{port}",
                source_system=255,
                source_component=190,
                dialect="common",
            )
            if gcs_key is not None:
                gcs.setup_signing(gcs_key, sign_outgoing=True)
            _command(gcs, mav.MAV_CMD_DO_GRIPPER, 1, mav.GRIPPER_ACTION_GRAB)
            got = _collect(robot, gcs, {"COMMAND_ACK"}, lambda g: g, limit_s=1.0)
            gcs.close()
            if name == "signed":
                assert _acks(got, mav.MAV_CMD_DO_GRIPPER) == [mav.MAV_RESULT_ACCEPTED]
            else:
                assert not _acks(got, mav.MAV_CMD_DO_GRIPPER), name
        assert robot.rejected["unsigned"] >= 1
        assert robot.rejected["bad_signature"] >= 1
        with pytest.raises(ValueError, match="32 bytes"):
            GroundLink(f"udpin:127.0.0.1:{_port()}", _no_job, signing_key=b"short")
    finally:
        robot.close()


def test_serve_mavlink_answers_a_ground_station(small_model: TactileModel, tmp_path: Path) -> None:
    model_path = small_model.save(tmp_path / "small.model")
    port = _port()
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "trusstouch.cli.main",
            "serve",
            "mavlink",
            "--device",
            f"udpin:127.0.0.1:{port}",
            "--model",
            str(model_path),
            "--system-id",
            "7",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
    )
    gcs = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{port}", source_system=255, source_component=190, dialect="common"
    )
    try:
        assert proc.stdout is not None
        assert b"serving MAVLink" in proc.stdout.readline()
        gcs.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        beat = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=10)
        assert beat is not None
        assert beat.get_srcSystem() == 7
        assert beat.type == mav.MAV_TYPE_ONBOARD_CONTROLLER
        _command(gcs, CMD_RECOGNISE, confirmation=1, target=7)
        results: list[int] = []
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not {
            mav.MAV_RESULT_ACCEPTED,
            mav.MAV_RESULT_FAILED,
        } & set(results):
            m = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=1)
            if m is not None and m.command == CMD_RECOGNISE:
                results.append(m.result)
        assert results[0] == mav.MAV_RESULT_IN_PROGRESS
        assert results[-1] == mav.MAV_RESULT_ACCEPTED  # T50 at 180 deg, the default
    finally:
        gcs.close()
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=20)
    assert b"stopped" in out
