"""The robot's MAVLink link to a ground station (pymavlink, the trusstouch dialect):
HEARTBEAT at 1 Hz as an onboard controller; COMMAND_LONG with COMMAND_ACK progress for the
gripper, recognise-beam and mission commands; results as STATUSTEXT, NAMED_VALUE_FLOAT and
``TRUSSTOUCH_RECOGNITION``. ``MAV_CMD_DO_GRIPPER`` obeys the climbing safety rule. A repeated
command (same confirmation) is acknowledged, not rerun. Everything is non-blocking: call
:meth:`GroundLink.step` from the robot's loop."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

from pymavlink import mavutil

from trusstouch.drivers.mavlink_dialect import DIALECT, load
from trusstouch.skills.climber_interface import Climber
from trusstouch.skills.errors import InputError
from trusstouch.skills.job import Job, JobFactory, Pausable, Recognition

mav: Any = load()

CMD_RECOGNISE = mav.MAV_CMD_USER_1
"""Recognise the member in the free gripper."""
CMD_ABORT = mav.MAV_CMD_USER_2
"""Abort the running action: its leaves cancel their requests, the grippers end known."""
CMD_MISSION_START = mav.MAV_CMD_MISSION_START
CMD_PAUSE_CONTINUE = mav.MAV_CMD_DO_PAUSE_CONTINUE
"""param1 0: hold the mission between ticks; 1: continue it."""
HEARTBEAT_S = 1.0
_LONG = (CMD_RECOGNISE, CMD_MISSION_START, mav.MAV_CMD_DO_GRIPPER)


@dataclass
class _Running:
    command: int
    key: tuple[int, int]
    job: Job
    source: tuple[int, int]
    progress: int = 0


@dataclass
class GroundLink:
    """``device`` is a pymavlink address such as ``udpin:0.0.0.0:14550``; ``climber`` is the
    robot, and ``jobs`` starts its long actions."""

    device: str
    climber: Climber
    jobs: JobFactory
    system_id: int = 1
    component_id: int = mav.MAV_COMP_ID_ONBOARD_COMPUTER
    signing_key: bytes | None = None
    """32 bytes: MAVLink 2 signing; unsigned or wrongly signed messages are then rejected."""
    counts: dict[str, int] = field(
        default_factory=lambda: {"ignored": 0, "denied": 0, "failed": 0, "busy": 0}
    )

    def __post_init__(self) -> None:
        if self.signing_key is not None and len(self.signing_key) != 32:
            raise InputError("a MAVLink 2 signing key has 32 bytes")
        self.conn: Any = mavutil.mavlink_connection(
            self.device,
            source_system=self.system_id,
            source_component=self.component_id,
            dialect=DIALECT,
        )
        if self.signing_key is not None:
            self.conn.setup_signing(
                self.signing_key,
                sign_outgoing=True,
                allow_unsigned_callback=lambda conn, msg_id: False,
            )
        self._started = time.monotonic()
        self._last_heartbeat = -math.inf
        self._running: _Running | None = None
        self._done: dict[tuple[int, int], int] = {}

    def close(self) -> None:
        if self._running is not None:
            self._running.job.abort("link closed")
            self._running.job.step()
        self.conn.close()

    @property
    def rejected(self) -> dict[str, int]:
        """Messages refused by signing: unsigned ones and ones with a bad signature."""
        sig = self.conn.mav.signing
        if sig.secret_key is None:
            return {"unsigned": 0, "bad_signature": 0}
        return {"unsigned": int(sig.reject_count), "bad_signature": int(sig.badsig_count)}

    # -- output ------------------------------------------------------------------------
    def _ack(self, command: int, result: int, source: tuple[int, int], progress: int = 0) -> None:
        self.conn.mav.command_ack_send(command, result, progress, 0, source[0], source[1])

    def status(self, text: str, severity: int = mav.MAV_SEVERITY_INFO) -> None:
        self.conn.mav.statustext_send(severity, text[:50].encode())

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
            self.conn.mav.named_value_float_send(ms, name.encode(), float(value))
        source = (
            mav.TRUSSTOUCH_RECOGNITION_SOURCE_MISSION
            if found.step
            else mav.TRUSSTOUCH_RECOGNITION_SOURCE_COMMAND
        )
        self.conn.mav.trusstouch_recognition_send(
            ms,
            found.aoa_deg,
            found.confidence,
            min(found.grasps, 0xFFFF),
            min(found.step, 0xFFFF),
            source,
            found.member.encode()[:16],
            found.at.encode()[:16],
        )

    # -- input -------------------------------------------------------------------------
    def step(self) -> None:
        """Send the heartbeat when due, handle what has arrived, advance a running job."""
        now = time.monotonic()
        if now - self._last_heartbeat >= HEARTBEAT_S:
            self._last_heartbeat = now
            self.conn.mav.heartbeat_send(
                mav.MAV_TYPE_ONBOARD_CONTROLLER,
                mav.MAV_AUTOPILOT_INVALID,
                0,
                0,
                mav.MAV_STATE_ACTIVE,
            )
        while (msg := self.conn.recv_match(blocking=False)) is not None:
            if msg.get_type() == "COMMAND_LONG":
                self._command(msg)
        self._advance()

    def _command(self, msg: Any) -> None:
        if msg.target_system not in (0, self.system_id) or msg.target_component not in (
            0,
            self.component_id,
        ):
            self.counts["ignored"] += 1
            return
        source = (msg.get_srcSystem(), msg.get_srcComponent())
        key = (msg.command, msg.confirmation)
        if key in self._done and msg.confirmation > 0:  # a repeat: answer, do not rerun
            self._ack(msg.command, self._done[key], source)
            return
        r = self._running
        if r is not None and r.command == msg.command and msg.command in _LONG:
            self._ack(msg.command, mav.MAV_RESULT_IN_PROGRESS, source, r.job.progress)
            return
        params = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6]
        if not all(math.isfinite(p) for p in params):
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
        self._done[key] = result
        self._ack(msg.command, result, source)

    def _run(
        self, command: int, p: list[float], key: tuple[int, int], source: tuple[int, int]
    ) -> tuple[int, str]:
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
        self._running = _Running(command, key, job, source)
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
        self._done[r.key] = result
        self._ack(r.command, result, r.source, 100)
        self._running = None
