"""The robot's MAVLink link to a ground station (pymavlink, the trusstouch dialect):
HEARTBEAT at 1 Hz as an onboard controller; COMMAND_LONG with COMMAND_ACK progress for the
gripper, recognise-beam and mission commands; results as STATUSTEXT, NAMED_VALUE_FLOAT and
``TRUSSTOUCH_RECOGNITION``. ``MAV_CMD_DO_GRIPPER`` obeys the climbing safety rule. A repeated
command (the same command, parameters and confirmation) is acknowledged, not rerun.

Hardened against a hostile or broken peer on the network: each UDP datagram is parsed on its
own, and bytes that are not a valid frame are skipped one at a time, so they cost only
themselves; replies go only to the ground stations the link has accepted; the heartbeat has
its own thread, so a long step of a mission does not stall it; with signing, the timestamps
are kept in a file (a restarted link refuses a replayed packet) and a timestamp too far
ahead of the link's clock is refused. :meth:`GroundLink.step` is non-blocking: call it from
the robot's loop."""

from __future__ import annotations

import hashlib
import json
import logging
import math
import re
import socket
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import pydantic

from trusstouch.drivers.mavlink_dialect import load
from trusstouch.skills.climber_interface import Climber
from trusstouch.skills.errors import InputError
from trusstouch.skills.files import write_text_atomic
from trusstouch.skills.job import Job, JobFactory, Pausable, Recognition
from trusstouch.skills.schema import Document, Strict, expect_schema, validate

log = logging.getLogger(__name__)
mav: Any = load()

CMD_RECOGNISE = mav.MAV_CMD_USER_1
"""Recognise the member in the free gripper."""
CMD_ABORT = mav.MAV_CMD_USER_2
"""Abort the running action: its leaves cancel their requests, the grippers end known."""
CMD_MISSION_START = mav.MAV_CMD_MISSION_START
CMD_PAUSE_CONTINUE = mav.MAV_CMD_DO_PAUSE_CONTINUE
"""param1 0: hold the mission between ticks; 1: continue it."""
HEARTBEAT_S = 1.0
"""The heartbeat's period, kept by a thread of its own."""
PEER_TIMEOUT_S = 5.0
"""A ground station silent this long gives way: unsigned, another one's heartbeat then takes
the link; signed, it is forgotten when another is accepted (MAVLink's heartbeat protocol:
lost after four or five missed 1 Hz heartbeats)."""
STALL_S = 30.0
"""No heartbeat while :meth:`GroundLink.step` has not been called for this long: a hung link
must not look alive (MAVLink's heartbeat protocol)."""
SIGNING_AHEAD_S = 60.0
"""A signed timestamp further ahead of the link's clock is refused."""
_LONG = (CMD_RECOGNISE, CMD_MISSION_START, mav.MAV_CMD_DO_GRIPPER)
_DATAGRAMS_PER_STEP = 64
_BYTES_PER_STEP = 65536
"""What one step reads at most: under a flood a step still returns (within about 0.1 s:
a crafted 64 KB datagram takes up to 50 ms to scan) and the running job advances."""
_DONE_MAX = 64
"""Results remembered for repeated commands, oldest forgotten first."""
_START = re.compile(rb"\xfd(?=.[\x00\x01])|\xfe", re.DOTALL)
"""Where a frame may start: MAVLink 2 with no incompatibility flag but signing (a receiver
must drop the others), or MAVLink 1."""
_TICKS_S = 100_000
"""Signing timestamps count 10 µs since 1 January 2015."""
_EPOCH_2015 = 1_420_070_400
_NEW_STREAM_BEHIND = 60 * _TICKS_S
"""MAVLink's rule: a new stream's first timestamp is at most one minute behind the link's."""
_MAX_STREAMS = 16
"""Signing streams at once, as the MAVLink C library's ``MAVLINK_MAX_SIGNING_STREAMS``."""

REFUSALS = ("unsigned", "bad_signature", "replayed", "ahead", "streams")
"""Why signing refuses a message: it has no signature; a wrong one; a timestamp not newer
than its stream's (or, for a new stream, over a minute behind the link's); a timestamp more
than ``signing_ahead_s`` ahead of the link's clock; a new stream while 16 are live."""
Address = tuple[str, int]
Source = tuple[int, int]
Params = tuple[float, ...]
CommandKey = tuple[Source, int, int, Params]
"""A whole command: sender (system, component), command, confirmation, its 7 parameters."""


def signing_clock() -> int:
    """The link's clock in signing ticks (the wall clock: keep it set, by NTP or GPS)."""
    return int((time.time() - _EPOCH_2015) * _TICKS_S)


Byte = Annotated[int, pydantic.Field(ge=0, le=255)]
Tick = Annotated[int, pydantic.Field(ge=0, lt=2**48)]


SIGNING_SCHEMA = "trusstouch-signing/1"


class SigningFile(Strict):
    """The signing state a restarted link resumes: its own timestamp and, per stream (link
    id, system, component), the last timestamp accepted."""

    schema_: Literal["trusstouch-signing/1"] = pydantic.Field(alias="schema")
    timestamp: Tick
    streams: list[tuple[Byte, Byte, Byte, Tick]]


class _Signing:
    """MAVLink 2 signing of what arrives, after the signing spec, with two departures from
    pymavlink's check: the signature is verified before any timestamp is taken in (a forged
    packet cannot move a stream), and a timestamp more than ``ahead_s`` ahead of the link's
    clock is refused. The timestamps live in ``path``, written before a message is acted on."""

    def __init__(self, key: bytes, outgoing: Any, path: Path, ahead_s: float) -> None:
        self.key, self.out, self.path = key, outgoing, path
        self.ahead = int(ahead_s * _TICKS_S)
        self.refused = dict.fromkeys(REFUSALS, 0)
        self.streams: dict[tuple[int, int, int], int] = {}
        saved = 0
        if path.exists():
            try:
                doc = Document(str(path), json.loads(path.read_bytes()))
            except (OSError, ValueError) as e:
                raise InputError(f"{path}: not a signing timestamp file: {e}") from e
            expect_schema(doc, SIGNING_SCHEMA, "a signing timestamp file")
            state = validate(SigningFile, doc)
            saved = state.timestamp
            self.streams = {(s[0], s[1], s[2]): s[3] for s in state.streams}
        else:
            log.info("%s: no signing timestamps yet, starting anew", path)
        outgoing.secret_key, outgoing.sign_outgoing, outgoing.link_id = key, True, 0
        outgoing.timestamp = max(saved, signing_clock())
        self.dirty = True
        self.save()

    def refuse(self, frame: bytes, source: Source) -> str | None:
        """Why the decoded ``frame`` from ``source`` is refused, or None to accept it."""
        why: str | None
        if frame[0] != 0xFD or not frame[2] & mav.MAVLINK_IFLAG_SIGNED:
            why = "unsigned"
        elif hashlib.sha256(self.key + frame[:-6]).digest()[:6] != frame[-6:]:
            why = "bad_signature"
        else:
            why = self._timestamp((frame[-13], *source), int.from_bytes(frame[-12:-6], "little"))
        if why is not None:
            self.refused[why] += 1
        return why

    def _timestamp(self, stream: tuple[int, int, int], stamp: int) -> str | None:
        now = signing_clock()
        self.out.timestamp = max(self.out.timestamp, now)
        if stamp > now + self.ahead:
            return "ahead"
        last = self.streams.get(stream)
        if last is None:
            if stamp + _NEW_STREAM_BEHIND < self.out.timestamp:
                return "replayed"
            self._prune()
            if len(self.streams) >= _MAX_STREAMS:
                return "streams"
        elif stamp <= last:
            return "replayed"
        self.streams[stream] = stamp
        self.out.timestamp = max(self.out.timestamp, stamp)
        self.dirty = True
        return None

    def _prune(self) -> None:
        """Forget streams the new-stream rule refuses anyway (over a minute behind)."""
        floor = self.out.timestamp - _NEW_STREAM_BEHIND
        self.streams = {s: t for s, t in self.streams.items() if t >= floor}

    def save(self) -> None:
        """Write the timestamps (atomically) if they moved."""
        if not self.dirty:
            return
        self._prune()
        state = {
            "schema": SIGNING_SCHEMA,
            "timestamp": self.out.timestamp,
            "streams": [[*s, t] for s, t in self.streams.items()],
        }
        try:
            write_text_atomic(self.path, json.dumps(state))
        except OSError as e:
            raise InputError(
                f"cannot write the signing timestamps {self.path}: {e.strerror}"
            ) from e
        self.dirty = False


class _Udp:
    """The link's UDP socket. ``udpin:HOST:PORT`` listens: ground stations are accepted by
    the link (``peers``). ``udpout:HOST:PORT`` sends to that one ground station (``fixed``)."""

    def __init__(self, device: str) -> None:
        kind, _, where = device.partition(":")
        host, _, port = where.rpartition(":")
        if kind not in ("udpin", "udp", "udpout") or not host or not port.isdigit():
            raise InputError(
                f"device {device!r}: the link takes udpin:HOST:PORT or udpout:HOST:PORT"
            )
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.peers: dict[Address, float] = {}
        self.fixed: Address | None = None
        try:
            if kind == "udpout":
                self.fixed = (socket.gethostbyname(host), int(port))
            else:
                self.sock.bind((host, int(port)))
        except OSError as e:
            self.sock.close()
            raise InputError(f"device {device}: {e.strerror or e}") from e

    def receive(self) -> Iterator[tuple[bytes, Address]]:
        """The datagrams waiting, up to one step's worth."""
        read = 0
        for _ in range(_DATAGRAMS_PER_STEP):
            try:
                data, addr = self.sock.recvfrom(65535)
            except BlockingIOError:
                return
            except ConnectionRefusedError:  # an ICMP answer to an earlier send
                continue
            yield data, (addr[0], addr[1])
            read += len(data)
            if read >= _BYTES_PER_STEP:
                return

    def to(self) -> list[Address]:
        """Where replies go: the accepted peers, or the fixed one."""
        return [*self.peers, *([self.fixed] if self.fixed else [])]

    def admit(self, addr: Address, timeout_s: float, joins: bool, alone: bool) -> bool:
        """Whether a message from ``addr`` is taken: from the fixed address or a peer (then
        refreshed); from another sender if it ``joins``, which makes it a peer and forgets
        the peers silent for ``timeout_s`` (with ``alone``, only if all of them are)."""
        now = time.monotonic()
        if addr == self.fixed:
            return True
        if addr not in self.peers:
            heard = {a: t for a, t in self.peers.items() if now - t < timeout_s}
            if not joins or (alone and (heard or self.fixed)):
                return False
            log.info("ground station at %s:%d accepted", *addr)
            self.peers = heard
        self.peers[addr] = now
        return True

    def write(self, buf: bytes, to: list[Address]) -> None:
        for addr in to:
            try:
                self.sock.sendto(buf, addr)
            except OSError as e:
                log.debug("send to %s: %s", addr, e)


@dataclass
class _Running:
    command: int
    params: Params
    key: CommandKey
    job: Job
    source: Source
    progress: int = 0


@dataclass
class GroundLink:
    """``device`` is ``udpin:HOST:PORT`` (e.g. ``udpin:0.0.0.0:14550``) or
    ``udpout:HOST:PORT``; ``climber`` is the robot, and ``jobs`` starts its long actions.

    Replies and telemetry go to the accepted ground stations, and only their messages are
    taken (the others' are dropped and counted as ``strangers``): unsigned, the sender of
    the first HEARTBEAT, until it has been silent for ``peer_timeout_s`` and another one's
    heartbeat arrives; signed, every sender of a correctly signed message; with
    ``udpout``, the address it sends to (and, signed, the signed senders)."""

    device: str
    climber: Climber
    jobs: JobFactory
    system_id: int = 1
    component_id: int = mav.MAV_COMP_ID_ONBOARD_COMPUTER
    signing_key: bytes | None = None
    """32 bytes: MAVLink 2 signing; unsigned or wrongly signed messages are then refused."""
    signing_timestamp: Path | None = None
    """Where signing keeps its timestamps (needed with ``signing_key``)."""
    signing_ahead_s: float = SIGNING_AHEAD_S
    """See ``SIGNING_AHEAD_S``."""
    peer_timeout_s: float = PEER_TIMEOUT_S
    """See ``PEER_TIMEOUT_S``."""
    stall_s: float = STALL_S
    """See ``STALL_S``."""
    counts: dict[str, int] = field(
        default_factory=lambda: dict.fromkeys(
            ("ignored", "denied", "failed", "busy", "garbage", "strangers"), 0
        )
    )

    def __post_init__(self) -> None:
        if self.signing_key is not None and len(self.signing_key) != 32:
            raise InputError("a MAVLink 2 signing key has 32 bytes")
        if self.signing_key is not None and self.signing_timestamp is None:
            raise InputError("MAVLink 2 signing needs a file for its timestamps")
        for name in ("signing_ahead_s", "peer_timeout_s", "stall_s"):
            if not getattr(self, name) > 0:
                raise InputError(f"{name} must be a positive number of seconds")
        self._udp = _Udp(self.device)
        self._tx: Any = mav.MAVLink(None, self.system_id, self.component_id)
        self._rx: Any = mav.MAVLink(None)  # decodes; signatures are checked by _Signing
        self._signing: _Signing | None = None
        if self.signing_key is not None and self.signing_timestamp is not None:
            try:
                self._signing = _Signing(
                    self.signing_key, self._tx.signing, self.signing_timestamp, self.signing_ahead_s
                )
            except InputError:
                self._udp.sock.close()
                raise
        self._lock = threading.Lock()
        """Held while sending and while taking in a datagram's frames: the sequence number,
        the outgoing signing timestamp and the peers are shared with the heartbeat's thread."""
        self._started = self._stepped = time.monotonic()
        self._running: _Running | None = None
        self._done: dict[CommandKey, int] = {}
        self._closed = threading.Event()
        self._heart = threading.Thread(target=self._beat, name="mavlink-heartbeat", daemon=True)
        self._heart.start()

    def close(self) -> None:
        if self._running is not None:
            self._running.job.abort("link closed")
            self._running.job.step()
        self._closed.set()
        self._heart.join()
        if self._signing is not None:
            self._signing.save()
        self._udp.sock.close()

    @property
    def rejected(self) -> dict[str, int]:
        """Messages refused by signing, by reason (``REFUSALS``)."""
        if self._signing is None:
            return dict.fromkeys(REFUSALS, 0)
        return dict(self._signing.refused)

    # -- output ------------------------------------------------------------------------
    def _send(self, msg: Any) -> None:
        """Pack ``msg`` (signed, with signing) and send it to the accepted ground stations."""
        with self._lock:
            to = self._udp.to()
            if to:
                if self._signing is not None:
                    self._tx.signing.timestamp = max(self._tx.signing.timestamp, signing_clock())
                self._udp.write(msg.pack(self._tx), to)
                self._tx.seq = (self._tx.seq + 1) % 256

    def _beat(self) -> None:
        """The heartbeat's thread: 1 Hz while the link is stepped, whatever a step does."""
        due, stalled = time.monotonic(), False
        while not self._closed.wait(max(0.0, due - time.monotonic())):
            due = max(due + HEARTBEAT_S, time.monotonic())
            if time.monotonic() - self._stepped > self.stall_s:
                if not stalled:
                    log.warning(
                        "the link has not been stepped for %.0f s: no heartbeat", self.stall_s
                    )
                stalled = True
                continue
            stalled = False
            self._send(
                self._tx.heartbeat_encode(
                    mav.MAV_TYPE_ONBOARD_CONTROLLER,
                    mav.MAV_AUTOPILOT_INVALID,
                    0,
                    0,
                    mav.MAV_STATE_ACTIVE,
                )
            )

    def _ack(self, command: int, result: int, source: Source, progress: int = 0) -> None:
        self._send(self._tx.command_ack_encode(command, result, progress, 0, source[0], source[1]))

    def status(self, text: str, severity: int = mav.MAV_SEVERITY_INFO) -> None:
        self._send(self._tx.statustext_encode(severity, text[:50].encode()))

    def _ms(self) -> int:
        return int((time.monotonic() - self._started) * 1000) & 0xFFFFFFFF

    def _report(self, found: Recognition) -> None:
        self.status(found.text())
        ms = self._ms()
        for name, value in (
            ("confidence", found.confidence),
            ("aoa_deg", found.aoa_deg),
            ("grasps", found.grasps),
        ):
            self._send(self._tx.named_value_float_encode(ms, name.encode(), float(value)))
        source = (
            mav.TRUSSTOUCH_RECOGNITION_SOURCE_MISSION
            if found.step
            else mav.TRUSSTOUCH_RECOGNITION_SOURCE_COMMAND
        )
        self._send(
            self._tx.trusstouch_recognition_encode(
                ms,
                found.aoa_deg,
                found.confidence,
                min(found.grasps, 0xFFFF),
                min(found.step, 0xFFFF),
                source,
                found.member.encode()[:16],
                found.at.encode()[:16],
            )
        )

    # -- input -------------------------------------------------------------------------
    def step(self) -> None:
        """Handle what has arrived, then advance a running job."""
        self._stepped = time.monotonic()
        arrived: list[Any] = []
        for data, addr in self._udp.receive():
            frames = list(self._frames(data))
            with self._lock:
                arrived += self._accept(frames, addr)
        if self._signing is not None:
            self._signing.save()  # before acting: a restarted link refuses these again
        for msg in arrived:
            if msg.get_type() == "COMMAND_LONG":
                self._command(msg)
        self._advance()

    def _frames(self, data: bytes) -> Iterator[tuple[bytes, Any]]:
        """The valid frames of one datagram, decoded. A byte that does not start one is
        skipped alone: the scan resumes at the next start byte, in this datagram only."""
        at, junk = 0, False
        while (start := _START.search(data, at)) is not None:
            junk |= start.start() > at
            at = start.start()
            n, msg = self._frame(data, at)
            if msg is None:
                at, junk = at + 1, True
                continue
            yield data[at : at + n], msg
            at += n
        if junk or at < len(data):
            self.counts["garbage"] += 1

    def _frame(self, data: bytes, at: int) -> tuple[int, Any]:
        """The length and message of a valid frame at ``at`` (message None if there is none:
        too short, a bad checksum or an unknown message)."""
        if at + 3 > len(data):
            return 0, None
        # header and checksum: MAVLink 2 10 + 2 (and a 13-byte signature), MAVLink 1 6 + 2
        n = data[at + 1] + ((12 + (13 if data[at + 2] else 0)) if data[at] == 0xFD else 8)
        if at + n > len(data):
            return 0, None
        try:
            msg = self._rx.decode(bytearray(data[at : at + n]))
        except mav.MAVError:
            return 0, None
        return n, None if msg.get_type().startswith("UNKNOWN") else msg

    def _accept(self, frames: list[tuple[bytes, Any]], addr: Address) -> Iterator[Any]:
        """The messages of one datagram that the link takes: signed if signing is on, from
        an accepted ground station (a first heartbeat or a signature accepts one)."""
        for frame, msg in frames:
            source = (msg.get_srcSystem(), msg.get_srcComponent())
            if self._signing is not None and self._signing.refuse(frame, source) is not None:
                continue
            signed = self._signing is not None  # else one ground station at a time
            joins = signed or msg.get_type() == "HEARTBEAT"
            if self._udp.admit(addr, self.peer_timeout_s, joins, alone=not signed):
                yield msg
            else:
                self.counts["strangers"] += 1

    def _command(self, msg: Any) -> None:
        if msg.target_system not in (0, self.system_id) or msg.target_component not in (
            0,
            self.component_id,
        ):
            self.counts["ignored"] += 1
            return
        source = (msg.get_srcSystem(), msg.get_srcComponent())
        params = tuple(float(getattr(msg, f"param{i}")) for i in range(1, 8))
        key = (source, msg.command, msg.confirmation, params)
        if key in self._done and msg.confirmation > 0:  # a repeat: answer, do not rerun
            self._ack(msg.command, self._done[key], source)
            return
        r = self._running
        if r is not None and (r.command, r.params) == (msg.command, params):
            self._ack(msg.command, mav.MAV_RESULT_IN_PROGRESS, source, r.job.progress)
            return
        if not all(math.isfinite(p) for p in params):  # used or not: NaN is a broken sender
            result, why = mav.MAV_RESULT_DENIED, "a parameter is not a finite number"
        else:
            result, why = self._run(msg.command, params, key, source)
        if result == mav.MAV_RESULT_IN_PROGRESS:
            return
        if why:
            ok = result == mav.MAV_RESULT_ACCEPTED
            self.status(why, mav.MAV_SEVERITY_INFO if ok else mav.MAV_SEVERITY_WARNING)
        if result == mav.MAV_RESULT_DENIED:
            self.counts["denied"] += 1
        self._remember(key, result)
        self._ack(msg.command, result, source)

    def _remember(self, key: CommandKey, result: int) -> None:
        self._done[key] = result
        if len(self._done) > _DONE_MAX:
            del self._done[next(iter(self._done))]

    def _run(self, command: int, p: Params, key: CommandKey, source: Source) -> tuple[int, str]:
        """Start or answer ``command``: (IN_PROGRESS when a job started, or the result, and
        why)."""
        if command == CMD_ABORT:
            return self._abort()
        if command == CMD_PAUSE_CONTINUE:
            return self._pause(p[0])
        if command not in _LONG:
            return mav.MAV_RESULT_UNSUPPORTED, ""
        if self._running is not None:
            self.counts["busy"] += 1
            return mav.MAV_RESULT_TEMPORARILY_REJECTED, "busy: abort the running action first"
        try:
            if command == mav.MAV_CMD_DO_GRIPPER:
                answer = self._gripper(p[0], p[1])
                if isinstance(answer, tuple):
                    return answer
                job = answer
            elif command == CMD_RECOGNISE:
                job = self.jobs.recognise()
            else:
                job = self.jobs.mission()
        except ValueError as e:
            return mav.MAV_RESULT_DENIED, str(e)
        self._running = _Running(command, p, key, job, source)
        self._ack(command, mav.MAV_RESULT_IN_PROGRESS, source, 0)
        return mav.MAV_RESULT_IN_PROGRESS, ""

    def _gripper(self, instance: float, action: float) -> Job | tuple[int, str]:
        if instance not in (1, 2) or action not in (
            mav.GRIPPER_ACTION_RELEASE,
            mav.GRIPPER_ACTION_GRAB,
        ):
            return mav.MAV_RESULT_DENIED, f"gripper {instance:g} action {action:g}: out of range"
        end = int(instance) - 1
        state = self.climber.state
        grab = action == mav.GRIPPER_ACTION_GRAB
        if grab and state.holding[end]:
            return mav.MAV_RESULT_ACCEPTED, f"gripper {end + 1} already holds"
        if not grab:
            ok, why = state.may_open(end)
            if not ok:
                return mav.MAV_RESULT_DENIED, why
            if not state.holding[end]:
                return mav.MAV_RESULT_ACCEPTED, f"gripper {end + 1} is open"
        return self.jobs.gripper(end, grab)

    def _abort(self) -> tuple[int, str]:
        if self._running is None:
            return mav.MAV_RESULT_DENIED, "nothing to abort"
        self._running.job.abort("by the ground station")
        return mav.MAV_RESULT_ACCEPTED, ""

    def _pause(self, param: float) -> tuple[int, str]:
        job = self._running.job if self._running is not None else None
        if not isinstance(job, Pausable):
            return mav.MAV_RESULT_DENIED, "no mission running"
        if param not in (0, 1):
            return mav.MAV_RESULT_DENIED, f"pause/continue {param:g}: 0 pauses, 1 continues"
        job.paused = param == 0
        return mav.MAV_RESULT_ACCEPTED, "mission paused" if job.paused else "mission continues"

    def _advance(self) -> None:
        r = self._running
        if r is None:
            return
        try:
            out = r.job.step()
            found = r.job.recognitions()
        except Exception as e:  # a fault in the robot's action ends it, not the link
            r.job.abort(f"fault: {e}")
            self.status(f"fault: {e}", mav.MAV_SEVERITY_ERROR)
            self._finish(r, mav.MAV_RESULT_FAILED)
            return
        for f in found:
            self._report(f)
        if out is None:
            if r.job.progress != r.progress:
                r.progress = r.job.progress
                self._ack(r.command, mav.MAV_RESULT_IN_PROGRESS, r.source, r.progress)
            return
        self.status(out.text, mav.MAV_SEVERITY_INFO if out.ok else mav.MAV_SEVERITY_ERROR)
        self._finish(r, mav.MAV_RESULT_ACCEPTED if out.ok else mav.MAV_RESULT_FAILED)

    def _finish(self, r: _Running, result: int) -> None:
        if result == mav.MAV_RESULT_FAILED:
            self.counts["failed"] += 1
        self._remember(r.key, result)
        self._ack(r.command, result, r.source, 100)
        self._running = None
