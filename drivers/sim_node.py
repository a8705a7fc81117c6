"""The PyBullet simulator as a zenoh node that speaks the gripper protocol, plus world
control (load a member or a set, set the AoA, reset). Headless unless asked for the GUI."""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import zenoh

from trusstouch.drivers import keys
from trusstouch.drivers.node import GripperNode, Space
from trusstouch.drivers.protocol import (
    ProtocolError,
    observation_to_json,
    parse_world_request,
)
from trusstouch.sim.grasp import GraspWorld
from trusstouch.sim.gripper_description import load_gripper
from trusstouch.sim.sim_gripper import SimGripper, SimMember
from trusstouch.skills.catalogue import CatalogueError, load_catalogue
from trusstouch.skills.gripper_interface import RequestState


def _at_once() -> float:
    return float("inf")  # a node reply is the end of the motion: requests complete at once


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
    ) -> None:
        self.real_time = real_time
        self.world = GraspWorld(load_gripper(), gui=gui)
        self.gripper = SimGripper(self.world, members, _at_once, seed=seed)
        self.initial = list(members)
        self.catalogue = load_catalogue()
        world: dict[str, Space] = {keys.world_requests(): (parse_world_request, self.control)}
        super().__init__(session, robot, gripper_id, world)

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
            out["observation"] = observation_to_json(req.observation)
            self.publish_frame(out["observation"])
        out["state"] = self.state()
        return out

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

    def close(self) -> None:
        super().close()
        self.world.close()
