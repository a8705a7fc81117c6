"""The zenoh climber client: the :class:`Climber` interface over the climber protocol.

The robot's grippers are two :class:`ZenohGripper` clients (``end0``, ``end1``) on one
session; the arm's requests are queries on ``climber/request/<op>``. The state the safety
rule reads is asked for afresh every time: a stale copy must never let a gripper open.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

import zenoh

from trusstouch.drivers import keys
from trusstouch.drivers.gripper_client import ZenohGripper, ZenohRequest
from trusstouch.drivers.protocol import ClimberStateReply
from trusstouch.drivers.session import Closeable, TlsFiles, open_session
from trusstouch.skills.climbing_safety import ClimbState
from trusstouch.skills.gripper_interface import RequestState
from trusstouch.skills.schema import validate_data

QUERY_TIMEOUT_S = 30.0
"""Planning the turns round a member can take a while on the node."""


class ClimberUnavailable(ConnectionError):
    """The climber node did not answer a query it must answer (state, reachable, map,
    route)."""


class ZenohClimber(Closeable):
    def __init__(
        self,
        robot: str = "sim-robot",
        connect: Sequence[str] = (),
        timeout_s: float = QUERY_TIMEOUT_S,
        session: zenoh.Session | None = None,
        tls: TlsFiles | None = None,
    ) -> None:
        self.robot, self.timeout_s = robot, timeout_s
        self._own = session is None
        self.session = (
            session if session is not None else open_session("client", connect=connect, tls=tls)
        )
        self.ends = tuple(
            ZenohGripper(robot, keys.climber_end(e), timeout_s=timeout_s, session=self.session)
            for e in (0, 1)
        )

    def _request(self, op: str, body: dict[str, Any] | None = None) -> ZenohRequest:
        replies = self.session.get(
            keys.climber_request(self.robot, op),
            payload=json.dumps(body or {}),
            timeout=self.timeout_s,
        )
        return ZenohRequest(op, replies, self.ends[0].driver_alive)

    def _query(self, op: str, body: dict[str, Any] | None = None) -> dict[str, Any]:
        req = self._request(op, body)
        if req.wait(self.timeout_s + 1.0) is not RequestState.DONE:
            raise ClimberUnavailable(f"climber {self.robot}: {op}: {req.error or 'no reply'}")
        return req.body

    def _climber(self) -> ClimberStateReply:
        """The node's climbing state; a malformed one is no answer (the safety rule then
        refuses to open a gripper)."""

        def malformed(problems: list[str]) -> ClimberUnavailable:
            return ClimberUnavailable(f"climber {self.robot}: {'; '.join(problems)}")

        reply = self._query("state").get("climber")
        return validate_data(ClimberStateReply, reply, "malformed state reply", malformed)

    @property
    def root(self) -> int:
        return self._climber().root

    @property
    def state(self) -> ClimbState:
        c = self._climber()
        return ClimbState(c.holding, c.secure)

    def gripper(self, end: int) -> ZenohGripper:
        return self.ends[end]

    def move_free(
        self,
        member: str,
        t: float,
        tolerance: float = 0.25,
        then: tuple[str, float] | None = None,
        onward: bool = False,
    ) -> ZenohRequest:
        body: dict[str, Any] = {"member": member, "t": t, "tolerance": tolerance}
        if then is not None:
            body["then"] = [then[0], then[1]]
        if onward:
            body["onward"] = True
        return self._request("move", body)

    def shift_hold(self, toward: str, t: float) -> ZenohRequest:
        return self._request("shift", {"member": toward, "t": t})

    def plan_route(
        self, goal: str, avoid: Sequence[tuple[str, str]] = ()
    ) -> list[tuple[str, float]] | None:
        route = self._query("route", {"goal": goal, "avoid": [list(e) for e in avoid]})["route"]
        return None if route is None else [(str(m), float(t)) for m, t in route]

    def reachable_shifts(self) -> list[float]:
        return [float(s) for s in self._query("reachable")["shifts"]]

    def hold_turns(self) -> list[float]:
        return [float(s) for s in self._query("hold_turns")["shifts"]]

    def planned_turn(self) -> float | None:
        shift = self._query("planned_turn")["shift"]
        return None if shift is None else float(shift)

    def map_member(self, member: str) -> str:
        return str(self._query("map", {"member": member})["profile"])

    @property
    def load_tests(self) -> bool:
        return self._climber().load_tests

    def test_load(self) -> ZenohRequest:
        return self._request("load_test")

    def close(self) -> None:
        for g in self.ends:
            g.close()
        if self._own:
            self.session.close()
