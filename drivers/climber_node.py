"""The simulated climbing robot as a zenoh node: its two grippers speak the gripper
protocol as ``end0`` and ``end1``, and the arm answers the climber requests (move the free
gripper, reachable turns, state, the map, a route, a load test). Requests are carried out
in simulated time: a reply comes when the motion is done (after its simulated duration with
``real_time``)."""

from __future__ import annotations

import threading
import time
from typing import Any

import zenoh

from trusstouch.drivers import keys
from trusstouch.drivers.node import GripperNode, Space
from trusstouch.drivers.protocol import (
    ProtocolError,
    observation_to_json,
    parse_climber_request,
)
from trusstouch.drivers.session import Closeable
from trusstouch.sim.climber import SimClimber
from trusstouch.sim.grasp import GraspWorld
from trusstouch.sim.gripper_description import load_gripper
from trusstouch.sim.hold_planner import DEFAULT_TOLERANCE
from trusstouch.sim.sim_gripper import SimClock
from trusstouch.sim.truss import Tower
from trusstouch.skills.gripper_interface import RequestState, TimedRequest


class ClimberNode(Closeable):
    """Serve a :class:`SimClimber` on ``tower`` under ``robot``."""

    def __init__(
        self,
        session: zenoh.Session,
        tower: Tower,
        start: tuple[str, float, float],
        robot: str = "sim-robot",
        seed: int = 0,
        real_time: bool = False,
        load_test: bool = False,
    ) -> None:
        self.real_time = real_time
        self.clock = SimClock()
        self.world = GraspWorld(load_gripper())
        self.climber = SimClimber(tower, self.world, self.clock, start, seed, load_test=load_test)
        lock = threading.Lock()  # one PyBullet world behind both grippers and the arm
        arm: dict[str, Space] = {
            keys.climber_requests(robot): (parse_climber_request, self.control)
        }
        self.ends = [
            ClimberEndNode(session, self, end, robot, arm if end == 0 else None, lock)
            for end in (0, 1)
        ]

    @property
    def served(self) -> int:
        return sum(e.served for e in self.ends)

    @property
    def refused(self) -> int:
        return sum(e.refused for e in self.ends)

    def climber_state(self) -> dict[str, Any]:
        s = self.climber.state
        return {
            "root": self.climber.root,
            "holding": list(s.holding),
            "secure": list(s.secure),
            "load_tests": self.climber.load_tests,
        }

    def finish(self, req: TimedRequest) -> TimedRequest:
        """Carry a request out: its simulated time passes (and real time, if asked)."""
        if req.poll() is RequestState.PENDING:
            wait = max(0.0, req.done_at - self.clock.now)
            if self.real_time:
                time.sleep(wait)
            self.clock.advance(wait)
            req.poll()
        if req.state is not RequestState.DONE:
            raise ProtocolError("state", req.error or "the request did not complete")
        return req

    def control(self, op: str, body: dict[str, Any]) -> dict[str, Any]:
        c = self.climber
        out: dict[str, Any] = {"ok": True}
        member = str(body.get("member", ""))
        for key in ("member", "goal"):
            if key in body and str(body[key]) not in c.names:
                raise ProtocolError("bad_value", f"the tower has no member {body[key]!r}")
        if op == "move":
            tolerance = float(body.get("tolerance", DEFAULT_TOLERANCE))
            then = body.get("then")
            ahead = None if then is None else (str(then[0]), float(then[1]))
            onward = bool(body.get("onward", False))
            self.finish(c.move_free(member, float(body["t"]), tolerance, ahead, onward))
        elif op == "shift":
            self.finish(c.shift_hold(member, float(body["t"])))
        elif op == "route":
            avoid = [(str(a), str(b)) for a, b in body.get("avoid", [])]
            out["route"] = c.plan_route(str(body["goal"]), avoid)
        elif op == "load_test":
            self.finish(c.test_load())
        elif op == "reachable":
            out["shifts"] = c.reachable_shifts()
        elif op == "hold_turns":
            out["shifts"] = c.hold_turns()
        elif op == "planned_turn":
            out["shift"] = c.planned_turn()
        elif op == "map":
            out["profile"] = c.map_member(member)
        out["climber"] = self.climber_state()
        return out

    def close(self) -> None:
        for e in self.ends:
            e.close()
        self.climber.close()
        self.world.close()


class ClimberEndNode(GripperNode):
    """One gripper of the climbing robot; opening the holding one is refused (``state``)
    unless the other holds securely."""

    def __init__(
        self,
        session: zenoh.Session,
        node: ClimberNode,
        end: int,
        robot: str,
        extra: dict[str, Space] | None,
        lock: threading.Lock,
    ) -> None:
        self.node, self.end = node, end
        super().__init__(session, robot, keys.climber_end(end), extra, lock)

    def state(self) -> dict[str, Any]:
        return {
            "holding": self.node.climber.state.holding[self.end],
            "climber": self.node.climber_state(),
            "served": self.served,
            "refused": self.refused,
        }

    def execute(self, op: str, body: dict[str, Any]) -> dict[str, Any]:
        out: dict[str, Any] = {"ok": True}
        if op in ("grasp", "release", "rotate"):
            g = self.node.climber.gripper(self.end)
            req = g.rotate(float(body["shift_deg"])) if op == "rotate" else getattr(g, op)()
            self.node.finish(req)
            if req.observation is not None:
                out["observation"] = observation_to_json(req.observation)
                self.publish_frame(out["observation"])
        out["state"] = self.state()
        return out
