"""The PyBullet simulator as a zenoh node that speaks the gripper protocol, plus world
control (load a member or a set, set the AoA, reset) and the rig protocol (a stand-in
turntable: mount a member at an AoA, turn it), so that a rig collection can run against it.
Headless unless asked for the GUI; grasp faults can be injected, as a flaky rig has them."""

from __future__ import annotations

import json
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import zenoh

from trusstouch.drivers import keys
from trusstouch.drivers.node import GripperNode, Space
from trusstouch.drivers.protocol import (
    ProtocolError,
    observation_to_json,
    parse_rig_request,
    parse_world_request,
)
from trusstouch.sim.grasp import GraspWorld
from trusstouch.sim.gripper_description import load_gripper
from trusstouch.sim.sim_gripper import SimGripper, SimMember
from trusstouch.skills.catalogue import CatalogueError, load_catalogue
from trusstouch.skills.gripper_interface import RequestState
from trusstouch.skills.tactile import SensorLayout


def _at_once() -> float:
    return float("inf")  # a node reply is the end of the motion: requests complete at once


FAULTS = ("error", "out_of_range", "nan")
"""Grasp faults: the node reports a fault, an FSR reads beyond the ADC, an FSR reads NaN."""


class SimNode(GripperNode):
    """Serve ``members`` of the simulated world under ``robot``/``gripper_id``."""

    def __init__(
        self,
        session: zenoh.Session,
        members: Sequence[SimMember],
        robot: str = "sim-robot",
        gripper_id: str = "g0",
        seed: int = 0,
        real_time: bool = False,
        gui: bool = False,
        rig: str | None = None,
        faults: Mapping[str, float] | None = None,
    ) -> None:
        """Serve the rig protocol as ``rig`` (default: the robot's name); each grasp fails
        with probability ``faults[kind]`` (drawn from ``seed``)."""
        self.real_time = real_time
        self.world = GraspWorld(load_gripper(), gui=gui)
        self.gripper = SimGripper(self.world, members, _at_once, seed=seed)
        self.initial = list(members)
        self.catalogue = load_catalogue()
        self.rig = rig or robot
        self.faults = dict(faults or {})
        self.fault_rng = np.random.default_rng([seed, 0xFA17])
        spaces: dict[str, Space] = {
            keys.world_requests(): (parse_world_request, self.control),
            keys.rig_requests(self.rig): (parse_rig_request, self.turntable),
        }
        super().__init__(session, robot, gripper_id, spaces)
        self.rig_stream = session.declare_publisher(keys.rig_state(self.rig))
        self.rig_token = session.liveliness().declare_token(keys.rig_alive(self.rig))

    def state(self) -> dict[str, Any]:
        return {
            "holding": self.gripper.holding,
            "member_index": self.gripper.index,
            "served": self.served,
            "refused": self.refused,
        }

    def execute(self, op: str, body: dict[str, Any]) -> dict[str, Any]:
        out: dict[str, Any] = {"ok": True}
        if op in ("status", "calibrate"):
            out["state"] = self.state()
            return out
        g = self.gripper
        request = {"grasp": g.grasp, "release": g.release}.get(op)
        req = request() if request is not None else g.rotate(float(body["shift_deg"]))
        if req.poll() is not RequestState.DONE:
            raise ProtocolError("state", req.error or f"{op} did not complete")
        if req.observation is not None:
            if self.real_time:  # take as long as the closing took in simulated time
                time.sleep(req.observation.sim_time_s or 0.0)
            out["observation"] = self._faulty(observation_to_json(req.observation))
            self.publish_frame(out["observation"])
        out["state"] = self.state()
        return out

    def _faulty(self, observation: dict[str, Any]) -> dict[str, Any]:
        """The observation, or a fault drawn for this grasp: a fault reply (the gripper
        backs off open) or a reading that no client may trust."""
        for kind in FAULTS:
            if self.fault_rng.random() >= self.faults.get(kind, 0.0):
                continue
            if kind == "error":
                self.gripper.release().poll()
                raise ProtocolError("fault", "injected grasp fault: the gripper backed off open")
            fsr = list(observation["fsr"])
            fsr[0] = (
                SensorLayout(self.world.gripper.pad_names).adc_max + 1
                if kind == "out_of_range"
                else float("nan")
            )
            return {**observation, "fsr": fsr}
        return observation

    def control(self, op: str, body: dict[str, Any]) -> dict[str, Any]:
        """World control; refused while the gripper holds a member."""
        g = self.gripper
        if g.holding:
            raise ProtocolError("state", f"cannot {op} the world while the gripper holds a member")
        try:
            if op == "reset":
                g.set_world(self.initial)
            elif op == "set_aoa":
                g.set_aoa(float(body["aoa_deg"]))
            elif "set" in body:
                target = self.catalogue.target_set(body["set"])
                aoa = float(body.get("aoa_deg", 0.0))
                g.set_world([SimMember(m, aoa) for m in target.members])
            else:
                member = self.catalogue.member(str(body["member"]))
                g.set_world([SimMember(member, float(body.get("aoa_deg", 0.0)))])
        except CatalogueError as e:
            raise ProtocolError("bad_value", str(e)) from None
        return {"ok": True, "state": self.state()}

    def rig_state(self) -> dict[str, Any]:
        return {"member": self.gripper.member.id, "aoa_deg": self.gripper.aoa_deg}

    def turntable(self, op: str, body: dict[str, Any]) -> dict[str, Any]:
        """The rig protocol on the simulated world: a member mounted alone on the turntable;
        refused while the gripper holds it."""
        g = self.gripper
        if op != "status":
            if g.holding:
                raise ProtocolError(
                    "state", f"cannot {op} the rig while the gripper holds a member"
                )
            if op == "mount":
                try:
                    member = self.catalogue.member(str(body["member"]))
                except CatalogueError as e:
                    raise ProtocolError("bad_value", str(e)) from None
                g.set_world([SimMember(member, float(body["aoa_deg"]))])
            else:
                g.set_aoa(float(body["aoa_deg"]))
        state = self.rig_state()
        self.rig_stream.put(json.dumps(state))
        return {"ok": True, "state": state}

    def close(self) -> None:
        self.rig_token.undeclare()
        self.rig_stream.undeclare()
        super().close()
        self.world.close()
