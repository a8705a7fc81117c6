"""`trusstouch serve gripper --serial PORT`: the bridge from a real gripper's
microcontroller (serial, docs/serial_protocol.md) to the zenoh gripper protocol."""

from __future__ import annotations

from typing import Any

import serial
import zenoh

from trusstouch.drivers.node import GripperNode
from trusstouch.drivers.protocol import ProtocolError, observation_to_json
from trusstouch.drivers.serial_protocol import (
    COMMAND_LETTERS,
    McuError,
    SerialFrameError,
    SerialLink,
    SerialTimeout,
)
from trusstouch.sim.gripper_description import GripperDescription, load_gripper
from trusstouch.skills.tactile import SensorLayout

COMMANDS = dict(zip(("grasp", "release", "status", "calibrate"), COMMAND_LETTERS, strict=True))


class SerialBridgeNode(GripperNode):
    def __init__(
        self,
        session: zenoh.Session,
        port: str,
        robot: str = "robot",
        gripper_id: str = "g0",
        baud: int = 115200,
        gripper: GripperDescription | None = None,
    ) -> None:
        """Bridge ``port`` to the gripper ``gripper`` (default: gripper #6), whose pads and
        stroke every frame is checked against."""
        gripper = load_gripper() if gripper is None else gripper
        try:
            self.serial = serial.Serial(port, baud, timeout=0.05)
        except serial.SerialException as e:
            raise ConnectionError(f"cannot open serial port {port}: {e}") from e
        layout = SensorLayout(fsr_names=gripper.pad_names)
        self.link = SerialLink(self.serial, layout, gripper.actuator.stroke)
        self.holding = False
        super().__init__(session, robot, gripper_id)

    def state(self) -> dict[str, Any]:
        return {"holding": self.holding, "served": self.served, "refused": self.refused}

    def execute(self, op: str, body: dict[str, Any]) -> dict[str, Any]:
        if op == "rotate":
            raise ProtocolError("unsupported", "rotation is the arm's: this driver only grips")
        try:
            frame, self.holding = self.link.command(COMMANDS[op])
        except SerialFrameError as e:
            raise ProtocolError("bad_frame", str(e)) from None
        except SerialTimeout as e:
            raise ProtocolError("timeout", str(e)) from None
        except McuError as e:
            raise ProtocolError(e.code, str(e)) from None
        out: dict[str, Any] = {"ok": True}
        if frame is not None:
            out["observation"] = observation_to_json(frame)
            self.publish_frame(out["observation"])
        out["state"] = self.state()
        return out

    def close(self) -> None:
        super().close()
        self.serial.close()
