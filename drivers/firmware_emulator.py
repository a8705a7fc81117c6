"""An emulator of the gripper's microcontroller firmware on a pseudo-terminal, answering the
serial protocol (docs/serial_protocol.md) with simulated grasps. For the bridge's tests and
for developing without the hardware."""

from __future__ import annotations

import os
import pty
import threading
import tty
from collections.abc import Callable

import numpy as np

from trusstouch.drivers.serial_protocol import (
    SerialFrameError,
    decode,
    encode,
    observation_to_frame,
)
from trusstouch.sim.grasp import GraspWorld
from trusstouch.sim.gripper_description import load_gripper
from trusstouch.skills.catalogue import Member


class FirmwareEmulator:
    """Owns a pty; the bridge opens ``port_name``. It grasps ``member`` at ``aoa_deg``, or,
    given ``mounted``, whatever that says is in the gripper (a rig's member and AoA).
    Faults: ``corrupt_next`` garbles the next frame's checksum (``corrupt_every``: every
    n-th grasp's), ``silent`` stops answering (a dead microcontroller), and
    ``override["F"]`` (or ``"K"``, ``"E"``) is a body sent, with its checksum, instead of the
    next line of that kind (a broken firmware's frame or answer)."""

    def __init__(
        self,
        member: Member,
        aoa_deg: float,
        seed: int = 0,
        mounted: Callable[[], tuple[Member, float]] | None = None,
        corrupt_every: int = 0,
    ) -> None:
        self.member, self.aoa_deg, self.seed = member, aoa_deg, seed
        self.mounted, self.corrupt_every = mounted, corrupt_every
        self.master, slave = pty.openpty()
        tty.setraw(slave)
        self.port_name = os.ttyname(slave)
        self._slave = slave
        self.world = GraspWorld(load_gripper())
        self.holding = False
        self.grasps = 0
        self.corrupt_next = False
        self.silent = False
        self.override: dict[str, str] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _send(self, body: str) -> None:
        line = encode(self.override.pop(body[0], body))
        if self.corrupt_next and body.startswith("F"):
            self.corrupt_next = False
            line = line.replace(b"*", b"*Z", 1)[:-3] + b"\n"
        os.write(self.master, line)

    def _answer(self, cmd: str) -> None:
        if cmd == "G":
            if self.holding:
                self._send("E,state,already closed")
                return
            member, aoa = self.mounted() if self.mounted else (self.member, self.aoa_deg)
            obs = self.world.grasp(member, aoa, np.random.SeedSequence([self.seed, self.grasps]))
            self.grasps += 1
            self.corrupt_next |= self.corrupt_every > 0 and self.grasps % self.corrupt_every == 0
            self.holding = True
            self._send(observation_to_frame(obs))
        elif cmd == "R":
            self.holding = False
        elif cmd not in ("S", "C"):
            self._send(f"E,unknown,no command {cmd!r}")
            return
        self._send(f"K,{cmd},{int(self.holding)}")

    def _serve(self) -> None:
        buf = b""
        while not self._stop.is_set():
            try:
                chunk = os.read(self.master, 256)
            except OSError:
                return
            buf += chunk
            while b"\n" in buf:
                line, buf = buf.split(b"\n", 1)
                if self.silent:
                    continue
                try:
                    fields = decode(line)
                except SerialFrameError:
                    self._send("E,bad_frame,checksum")
                    continue
                self._answer(fields[0])

    def close(self) -> None:
        self._stop.set()
        os.close(self._slave)
        os.close(self.master)
        self.world.close()
