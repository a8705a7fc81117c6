"""Lines of the gripper microcontroller's serial protocol (docs/serial_protocol.md)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from trusstouch.skills.errors import InputError
from trusstouch.skills.tactile import Observation, SensorLayout

COMMAND_LETTERS = ("G", "R", "S", "C")
"""Grasp, release, status, calibrate (docs/serial_protocol.md)."""
GRASP_TIMEOUT_S = 3.0
COMMAND_TIMEOUT_S = 1.0
MAX_LINE = 256
"""The longest line taken, newline included: a frame of 12 pads is under 100 bytes."""
READ_CHUNK = 4096


class SerialFrameError(InputError):
    """A line with a wrong checksum, shape or value, or an answer at odds with its command."""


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


def _integers(fields: list[str]) -> list[int]:
    try:
        return [int(v) for v in fields]
    except ValueError:
        raise SerialFrameError(f"malformed frame {','.join(fields)!r}") from None


def frame_to_observation(
    fields: list[str], layout: SensorLayout, max_stroke_mm: float
) -> Observation:
    """``F,<n>,<counts...>,<e1>,<e2>,<e3>`` to an observation of a gripper with ``layout``
    and an actuator stroke of ``max_stroke_mm``: a frame with another number of pads or
    strokes, a count outside the ADC's range or an implausible stroke is refused.

    The encoder reads the stroke from the finger bases' angle, which a member pushing the
    fingers, or the press past stall, takes beyond 0..stroke (the simulator sees -17..118 mm
    for 85 mm); a stroke more than one whole stroke outside 0..stroke is a broken frame."""
    values = _integers(fields[1:])
    if not values:
        raise SerialFrameError("frame without readings")
    n, readings = values[0], values[1:]
    encoders = layout.encoder_names
    if n != layout.n_fsr:
        raise SerialFrameError(f"frame has {n} FSR readings, the gripper has {layout.n_fsr}")
    if len(readings) != n + len(encoders):
        raise SerialFrameError(
            f"frame has {min(n, len(readings))} FSR readings and {max(0, len(readings) - n)} "
            f"strokes, expected {n} and {len(encoders)}"
        )
    counts, strokes = readings[:n], [v / 100.0 for v in readings[n:]]
    for name, count in zip(layout.fsr_names, counts, strict=True):
        if not 0 <= count <= layout.adc_max:
            raise SerialFrameError(f"FSR {name} reads {count}, outside 0..{layout.adc_max}")
    low, high = -max_stroke_mm, 2 * max_stroke_mm
    for name, mm in zip(encoders, strokes, strict=True):
        if not low <= mm <= high:
            why = f"outside {low:g}..{high:g} mm (a stroke of {max_stroke_mm:g} mm)"
            raise SerialFrameError(f"{name} is {mm} mm, {why}")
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

    def read(self, size: int = 1) -> bytes: ...

    @property
    def in_waiting(self) -> int: ...

    def reset_input_buffer(self) -> None: ...


@dataclass
class SerialLink:
    """Send one command, collect the answer lines until ``K`` or ``E``; each answer is
    checked against the gripper (``layout``, ``max_stroke_mm``) and the command."""

    port: Port
    layout: SensorLayout
    max_stroke_mm: float
    _buffer: bytearray = field(default_factory=bytearray)
    _skipping: bool = False
    """Inside a line longer than :data:`MAX_LINE`, dropped up to its end."""

    def _readline(self, deadline: float) -> bytes | None:
        """The next line, read in chunks (not byte by byte) before ``deadline``, or None.

        Raises:
            SerialFrameError: a line longer than :data:`MAX_LINE`, once its end is read
                (or at ``deadline``), so that it costs the read of it and nothing else.
        """
        while True:
            end = self._buffer.find(b"\n")
            if end >= 0 and self._skipping:
                del self._buffer[: end + 1]
                self._skipping = False
                raise SerialFrameError(f"line longer than {MAX_LINE} bytes")
            if end >= 0:
                line = bytes(self._buffer[: end + 1])
                del self._buffer[: end + 1]
                if len(line) > MAX_LINE:
                    raise SerialFrameError(f"line longer than {MAX_LINE} bytes")
                return line
            if len(self._buffer) > MAX_LINE:
                self._buffer.clear()
                self._skipping = True
            if time.monotonic() >= deadline:
                if self._skipping:
                    raise SerialFrameError(f"line longer than {MAX_LINE} bytes")
                return None
            # the port's own read timeout keeps a wait for one byte short
            self._buffer += self.port.read(min(max(1, self.port.in_waiting), READ_CHUNK))

    def command(self, cmd: str) -> tuple[Observation | None, bool]:
        """The frame (for ``G``) and whether the gripper holds afterwards."""
        self.port.reset_input_buffer()
        self._buffer.clear()
        self._skipping = False
        self.port.write(encode(cmd))
        limit = GRASP_TIMEOUT_S if cmd == "G" else COMMAND_TIMEOUT_S
        deadline = time.monotonic() + limit
        frame: Observation | None = None
        while (line := self._readline(deadline)) is not None:
            fields = decode(line)
            if fields[0] == "F":
                frame = frame_to_observation(fields, self.layout, self.max_stroke_mm)
            elif fields[0] == "E":
                raise McuError(
                    fields[1] if len(fields) > 1 else "fault", ",".join(fields[2:]) or "refused"
                )
            elif fields[0] == "K" and len(fields) == 3 and fields[1] == cmd:
                return frame, _holding(cmd, fields[2], frame)
            elif fields[0] == "K" and len(fields) == 3 and fields[1] in COMMAND_LETTERS:
                continue  # a late answer to the command before (one refused mid-answer)
            else:
                raise SerialFrameError(f"unexpected line {','.join(fields)!r}")
        raise SerialTimeout(f"no answer to {cmd!r} from the gripper's microcontroller in {limit} s")


def _holding(cmd: str, flag: str, frame: Observation | None) -> bool:
    """The holding flag of ``K,<cmd>,<flag>``, which must agree with the command: a grasp
    sends its frame first, and a release leaves the gripper open."""
    if flag not in ("0", "1"):
        raise SerialFrameError(f"K,{cmd},{flag}: holding must be 0 or 1, got {flag!r}")
    if cmd == "G" and frame is None:
        raise SerialFrameError(f"grasp answered without a frame: K,G,{flag}")
    if cmd == "R" and flag == "1":
        raise SerialFrameError("a release answered K,R,1: the gripper still holds")
    return flag == "1"
