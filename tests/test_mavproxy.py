"""The robot's MAVLink link against MAVProxy, a real ground station: both run as their own
processes (`trusstouch serve mavlink` and `trusstouch gcs`), MAVProxy driven at its prompt."""

from __future__ import annotations

import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import IO, Any

import pytest
from pymavlink import mavutil
from route_order import climbs_in_order
from test_mavlink import SHORT_MISSION, _port

from trusstouch.drivers.mavlink_dialect import load
from trusstouch.skills.model import TactileModel

pytest.importorskip("MAVProxy", reason="MAVProxy is a dev dependency")
CLI = (sys.executable, "-u", "-m", "trusstouch.cli.main")


class Lines:
    """A process's output lines, read in the background."""

    def __init__(self, stream: IO[str]) -> None:
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(target=self._read, args=(stream,), daemon=True).start()

    def _read(self, stream: IO[str]) -> None:
        for line in stream:
            self.lines.put(line.rstrip("\n"))

    def wait_for(self, text: str, timeout_s: float) -> str:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=0.2)
            except queue.Empty:
                continue
            self.seen.append(line)
            if text in line:
                return line
        raise AssertionError(f"no {text!r} within {timeout_s} s; saw:\n" + "\n".join(self.seen))


MEMBERS = ["h1.0", "d0.0a"]  # the mission's members, in the order it grasps them


def _recognitions(tlog: Path) -> list[Any]:
    """The ``TRUSSTOUCH_RECOGNITION`` messages in a telemetry log, so far."""
    if not tlog.exists():
        return []
    load()
    log = mavutil.mavlink_connection(str(tlog), dialect="trusstouch")
    found = []
    while (m := log.recv_match(type="TRUSSTOUCH_RECOGNITION")) is not None:
        found.append(m)
    log.close()
    return found


@pytest.mark.slow
def test_mavproxy_watches_and_commands_the_robot(small_model: TactileModel, tmp_path: Path) -> None:
    tlog = tmp_path / "mav.tlog"
    model = small_model.save(tmp_path / "small.model")
    port = _port()
    robot = subprocess.Popen(
        [
            *(*CLI, "serve", "mavlink", "--device", f"udpin:127.0.0.1:{port}"),
            *("--model", str(model), "--mission", str(SHORT_MISSION)),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    gcs = subprocess.Popen(
        [
            *(*CLI, "gcs", f"--master=udpout:127.0.0.1:{port}"),
            *("--default-modules=cmdlong", f"--state-basedir={tmp_path}"),
        ],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    assert robot.stdout is not None
    assert gcs.stdin is not None
    assert gcs.stdout is not None
    try:
        Lines(robot.stdout).wait_for("serving MAVLink", 30)
        out = Lines(gcs.stdout)
        out.wait_for("Detected vehicle 1:191", 30)  # the robot's heartbeat
        gcs.stdin.write("set flushlogs 1\n")  # its telemetry log is read below
        gcs.stdin.write("long DO_GRIPPER 1 0\n")  # open the gripper that holds the robot
        gcs.stdin.flush()
        out.wait_for("DO_GRIPPER: DENIED", 10)
        gcs.stdin.write("long MISSION_START\n")
        gcs.stdin.flush()
        out.wait_for("MISSION_START: IN_PROGRESS", 10)
        out.wait_for("mission complete", 120)
        out.wait_for("MISSION_START: ACCEPTED", 10)
        # MAVProxy's log writer drops what it has not written when it stops: let it catch up.
        announced = sum(" grasps" in line and line.startswith("AP: ") for line in out.seen)
        deadline = time.monotonic() + 10
        while len(_recognitions(tlog)) < announced and time.monotonic() < deadline:
            time.sleep(0.1)
        gcs.stdin.write("exit\n")
        gcs.stdin.close()  # MAVProxy's prompt thread ends at the end of its input
        gcs.wait(timeout=30)
    finally:
        for p in (gcs, robot):
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
    assert any("denied: gripper 0 holds the robot" in line for line in out.seen)
    # MAVProxy's telemetry log holds the dialect's recognitions, decoded.
    recs = _recognitions(tlog)
    assert announced == len(recs)
    assert climbs_in_order([r.truss_member for r in recs], MEMBERS)
    assert all(r.confidence >= 0.99 for r in recs)
