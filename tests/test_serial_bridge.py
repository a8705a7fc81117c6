"""The hardware bridge against the firmware emulator on a real pseudo-terminal, through
pyserial and a real zenoh session: frames, checksums, refusals, a dead microcontroller."""

from __future__ import annotations

import socket
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from trusstouch.drivers.firmware_emulator import FirmwareEmulator
from trusstouch.drivers.gripper_client import ZenohGripper, ZenohRequest
from trusstouch.drivers.serial_node import SerialBridgeNode
from trusstouch.drivers.serial_protocol import (
    MAX_LINE,
    SerialFrameError,
    checksum,
    decode,
    encode,
)
from trusstouch.drivers.session import open_session
from trusstouch.skills.catalogue import Catalogue
from trusstouch.skills.gripper_interface import RequestState


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def rig(catalogue: Catalogue) -> Iterator[tuple[FirmwareEmulator, ZenohGripper]]:
    emulator = FirmwareEmulator(catalogue.member("L50x50x5"), 40.0)
    endpoint = f"tcp/127.0.0.1:{_port()}"
    with (
        open_session("router", listen=[endpoint]) as session,
        SerialBridgeNode(session, emulator.port_name, robot="sim-robot"),
        ZenohGripper(connect=[endpoint]) as gripper,
    ):
        yield emulator, gripper
    emulator.close()


def _wait(req: ZenohRequest) -> ZenohRequest:
    deadline = time.monotonic() + 10
    while req.poll() is RequestState.PENDING and time.monotonic() < deadline:
        time.sleep(0.005)
    return req


def test_line_codec() -> None:
    assert checksum("S") == "53"
    assert encode("K,S,0") == b"K,S,0*" + checksum("K,S,0").encode() + b"\n"
    assert decode(encode("F,2,1,2,3,4,5")) == ["F", "2", "1", "2", "3", "4", "5"]
    with pytest.raises(SerialFrameError, match="checksum mismatch"):
        decode(b"K,S,0*00\n")
    with pytest.raises(SerialFrameError, match="without checksum"):
        decode(b"K,S,0\n")


def test_grasp_release_and_refusals(rig: tuple[FirmwareEmulator, ZenohGripper]) -> None:
    _, gripper = rig
    grasp = _wait(gripper.grasp())
    assert grasp.state is RequestState.DONE, grasp.error
    assert grasp.observation is not None
    assert grasp.observation.fsr.shape == (12,)
    assert 0 <= grasp.observation.fsr.min() <= grasp.observation.fsr.max() <= 1023
    assert gripper.holding
    again = _wait(gripper.grasp())
    assert again.state is RequestState.FAILED
    assert again.error == "state: already closed"
    assert _wait(gripper.release()).state is RequestState.DONE
    assert not gripper.holding
    rotate = _wait(gripper.rotate(30.0))
    assert rotate.error is not None
    assert rotate.error.startswith("unsupported")


def test_corrupt_frame_then_recovery(rig: tuple[FirmwareEmulator, ZenohGripper]) -> None:
    emulator, gripper = rig
    emulator.corrupt_next = True
    bad = _wait(gripper.grasp())
    assert bad.state is RequestState.FAILED
    assert bad.error is not None
    assert bad.error.startswith("bad_frame")
    assert _wait(gripper.release()).state is RequestState.DONE
    assert _wait(gripper.grasp()).state is RequestState.DONE  # the bridge kept serving


def test_dead_microcontroller_times_out(rig: tuple[FirmwareEmulator, ZenohGripper]) -> None:
    emulator, gripper = rig
    emulator.silent = True
    t0 = time.monotonic()
    status = _wait(gripper.status())
    assert status.state is RequestState.FAILED
    assert status.error is not None
    assert status.error.startswith("timeout: no answer to 'S'")
    assert 0.9 < time.monotonic() - t0 < 3.0
    emulator.silent = False
    assert _wait(gripper.status()).state is RequestState.DONE


def test_missing_serial_port_is_a_clear_error() -> None:
    with (
        open_session("peer") as session,
        pytest.raises(ConnectionError, match="cannot open serial port"),
    ):
        SerialBridgeNode(session, "/dev/does-not-exist")


def _frame(counts: list[int] | None = None, strokes: tuple[int, ...] = (1000, 2000, 3000)) -> str:
    """A frame body of gripper #6 (12 pads) with these counts and strokes (0.01 mm)."""
    counts = [100] * 12 if counts is None else counts
    return ",".join(["F", str(len(counts)), *map(str, counts), *map(str, strokes)])


@pytest.mark.parametrize(
    ("kind", "line", "expected"),
    [
        ("F", _frame([5000] + [100] * 11), "FSR palm0 reads 5000, outside 0..1023"),
        ("F", _frame([100] * 5 + [-7] + [100] * 6), "FSR left3 reads -7, outside 0..1023"),
        ("F", _frame([40000] + [100] * 11), "FSR palm0 reads 40000, outside 0..1023"),
        ("F", _frame([100] * 11), "frame has 11 FSR readings, the gripper has 12"),
        ("F", _frame(strokes=(1000, -100_000_000, 3000)), "stroke_stall_mm is -1000000.0 mm"),
        ("F", _frame(strokes=(10**14, 2000, 3000)), "stroke_contact_mm is 1000000000000.0 mm"),
        ("F", _frame()[:-5], "frame has 12 FSR readings and 2 strokes, expected 12 and 3"),
        ("F", "F," + "1" * 2**20, "line longer than 256 bytes"),
        ("F", "K,G,1", "grasp answered without a frame"),
        ("K", "K,G,7", "holding must be 0 or 1, got '7'"),
    ],
    ids=[
        *("5000", "-7", "40000", "11-pads", "stroke-1e6", "stroke-1e12", "2-strokes"),
        *("1MB", "no-frame", "holding-7"),
    ],
)
def test_a_bad_grasp_answer_is_a_bad_frame(
    rig: tuple[FirmwareEmulator, ZenohGripper], kind: str, line: str, expected: str
) -> None:
    emulator, gripper = rig
    emulator.override[kind] = line
    t0 = time.monotonic()
    bad = _wait(gripper.grasp())
    assert time.monotonic() - t0 < 1.0
    assert bad.state is RequestState.FAILED
    assert bad.error is not None
    assert bad.error.startswith("bad_frame: "), bad.error
    assert expected in bad.error
    assert _wait(gripper.release()).state is RequestState.DONE  # the bridge kept serving
    assert _wait(gripper.grasp()).state is RequestState.DONE


def test_a_release_answered_holding_is_refused(rig: tuple[FirmwareEmulator, ZenohGripper]) -> None:
    emulator, gripper = rig
    assert _wait(gripper.grasp()).state is RequestState.DONE
    emulator.override["K"] = "K,R,1"
    release = _wait(gripper.release())
    assert release.state is RequestState.FAILED
    assert release.error == "bad_frame: a release answered K,R,1: the gripper still holds"
    assert gripper.holding
    status = _wait(gripper.status())
    assert status.state is RequestState.DONE
    assert _wait(gripper.release()).state is RequestState.DONE
    assert not gripper.holding


def test_the_protocol_page_states_the_bounds() -> None:
    doc = (Path(__file__).resolve().parents[1] / "docs" / "serial_protocol.md").read_text()
    assert f"longer than {MAX_LINE} bytes" in doc
