"""Lines of the gripper microcontroller's serial protocol (docs/serial_protocol.md)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from trusstouch.skills.errors import InputError
from trusstouch.skills.tactile import Observation

GRASP_TIMEOUT_S = 3.0
COMMAND_TIMEOUT_S = 1.0


class SerialFrameError(InputError):
    """A line with a wrong checksum or shape."""


class McuError(RuntimeError):
    def __init__(self, code: str, text: str) -> None:
        super().__init__(text)
        self.code = code


class SerialTimeout(TimeoutError):
    """The microcontroller did not answer in time."""


def checksum(body: str) -> str:
    x = 0
    for b in body.encode("ascii"):
        x ^= b
    return f"{x:02X}"


def encode(body: str) -> bytes:
    return f"{body}*{checksum(body)}\n".encode("ascii")


def decode(line: bytes) -> list[str]:
    """The comma-separated fields of one line, after checking its checksum."""
    try:
        text = line.decode("ascii").strip()
    except UnicodeDecodeError:
        raise SerialFrameError("line is not ASCII") from None
    body, star, crc = text.rpartition("*")
    if not star or len(crc) != 2:
        raise SerialFrameError(f"line without checksum: {text!r}")
    if checksum(body) != crc.upper():
        raise SerialFrameError(f"checksum mismatch in {text!r}")
    return body.split(",")


def frame_to_observation(fields: list[str]) -> Observation:
    """``F,<n>,<counts...>,<e1>,<e2>,<e3>`` to an observation."""
    try:
        n = int(fields[1])
        counts = [int(v) for v in fields[2 : 2 + n]]
        strokes = [int(v) / 100.0 for v in fields[2 + n :]]
    except (IndexError, ValueError):
        raise SerialFrameError(f"malformed frame {','.join(fields)!r}") from None
    if len(counts) != n or len(strokes) != 3:
        raise SerialFrameError(f"frame has {len(counts)} of {n} readings, {len(strokes)} strokes")
    return Observation(
        fsr=np.asarray(counts, dtype=np.int16), encoder_mm=np.asarray(strokes, dtype=np.float32)
    )


def observation_to_frame(obs: Observation) -> str:
    counts = [str(int(v)) for v in np.asarray(obs.fsr)]
    strokes = [str(round(float(v) * 100)) for v in np.asarray(obs.encoder_mm)]
    return ",".join(["F", str(len(counts)), *counts, *strokes])


class Port(Protocol):
    """What the link needs of a serial port (pyserial's Serial has it)."""

    def write(self, data: bytes) -> int | None: ...

    def readline(self) -> bytes: ...

    def reset_input_buffer(self) -> None: ...


@dataclass
class SerialLink:
    """Send one command, collect the answer lines until ``K`` or ``E``."""

    port: Port

    def command(self, cmd: str) -> tuple[Observation | None, bool]:
        """The frame (for ``G``) and whether the gripper holds afterwards."""
        self.port.reset_input_buffer()
        self.port.write(encode(cmd))
        limit = GRASP_TIMEOUT_S if cmd == "G" else COMMAND_TIMEOUT_S
        deadline = time.monotonic() + limit
        frame: Observation | None = None
        while time.monotonic() < deadline:
            line = self.port.readline()  # the port's own read timeout keeps this short
            if not line:
                continue
            fields = decode(line)
            if fields[0] == "F":
                frame = frame_to_observation(fields)
            elif fields[0] == "E":
                raise McuError(
                    fields[1] if len(fields) > 1 else "fault", ",".join(fields[2:]) or "refused"
                )
            elif fields[0] == "K" and len(fields) == 3 and fields[1] == cmd:
                return frame, fields[2] == "1"
            else:
                raise SerialFrameError(f"unexpected line {','.join(fields)!r}")
        raise SerialTimeout(f"no answer to {cmd!r} from the gripper's microcontroller in {limit} s")
