"""The zenoh gripper client: the :class:`Gripper` interface over the gripper protocol.

Each request is a zenoh query whose reply channel is polled without blocking. No reply
before the timeout, or the driver's liveliness token gone, fails the request with "driver
lost"; a driver that comes back is used again by the next request.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from typing import Any

import zenoh

from trusstouch.drivers import keys
from trusstouch.drivers.protocol import ProtocolError, observation_from_json
from trusstouch.drivers.session import Closeable, TlsFiles, open_session, token_alive
from trusstouch.skills.gripper_interface import RequestState
from trusstouch.skills.tactile import Observation

LOST = "driver_lost"
MALFORMED = "malformed_reply"


class ZenohRequest:
    """One query in flight: ``alive()`` says whether its driver is still there,
    ``on_reply`` takes the reply's body, ``on_cancel`` puts the driver in a known state."""

    def __init__(
        self,
        op: str,
        replies: Any,
        alive: Callable[[], bool],
        on_reply: Callable[[dict[str, Any]], None] = lambda body: None,
        on_cancel: Callable[[], None] = lambda: None,
    ) -> None:
        self.op, self.replies = op, replies
        self.alive, self.on_reply, self.on_cancel = alive, on_reply, on_cancel
        self.state = RequestState.PENDING
        self.observation: Observation | None = None
        self.body: dict[str, Any] = {}
        self.error: str | None = None
        self.code: str | None = None
        """Why it failed, for a program: the node's error code, ``driver_lost`` or
        ``malformed_reply``."""

    def _finish(
        self, state: RequestState, error: str | None = None, code: str | None = None
    ) -> RequestState:
        self.state, self.error, self.code = state, error, code
        return state

    def poll(self) -> RequestState:
        if self.state is not RequestState.PENDING:
            return self.state
        try:
            reply = self.replies.try_recv()
        except zenoh.ZError:  # the channel closed without a reply: timeout or no queryable
            return self._finish(RequestState.FAILED, f"driver lost: no reply to {self.op}", LOST)
        if reply is None:
            if not self.alive():
                return self._finish(RequestState.FAILED, f"driver lost during {self.op}", LOST)
            return RequestState.PENDING
        if reply.err is not None:
            try:
                err = json.loads(reply.err.payload.to_string())
                msg, code = f"{err['code']}: {err['message']}", str(err["code"])
            except (ValueError, KeyError, TypeError):
                msg, code = "malformed error reply", MALFORMED
            return self._finish(RequestState.FAILED, msg, code)
        try:
            body = json.loads(reply.ok.payload.to_string())
            if "observation" in body:
                self.observation = observation_from_json(body["observation"])
            self.on_reply(body)
            self.body = body
        except (ValueError, KeyError, TypeError, ProtocolError) as e:
            return self._finish(
                RequestState.FAILED, f"malformed reply to {self.op}: {e}", MALFORMED
            )
        return self._finish(RequestState.DONE)

    def wait(self, limit_s: float) -> RequestState:
        """Block until the request finishes (for synchronous queries)."""
        deadline = time.monotonic() + limit_s
        while self.poll() is RequestState.PENDING and time.monotonic() < deadline:
            time.sleep(0.001)
        return self.state

    def cancel(self) -> None:
        if self.state is RequestState.PENDING:
            self.state = RequestState.CANCELLED
            self.on_cancel()


class ZenohGripper(Closeable):
    """A client of one gripper driver (a simulator node or the hardware bridge)."""

    def __init__(
        self,
        robot: str = "sim-robot",
        gripper_id: str = "g0",
        connect: Sequence[str] = (),
        timeout_s: float = 5.0,
        session: zenoh.Session | None = None,
        tls: TlsFiles | None = None,
    ) -> None:
        self.robot, self.gripper_id, self.timeout_s = robot, gripper_id, timeout_s
        self._own = session is None
        self.session = (
            session if session is not None else open_session("client", connect=connect, tls=tls)
        )
        self.holding_state = False
        self._alive_checked = 0.0
        self._alive = True

    @property
    def holding(self) -> bool:
        return self.holding_state

    def driver_alive(self, every_s: float = 0.25) -> bool:
        """Whether the driver's liveliness token is there (checked at most every 0.25 s)."""
        now = time.monotonic()
        if now - self._alive_checked >= every_s:
            self._alive_checked = now
            self._alive = token_alive(self.session, keys.gripper_alive(self.robot, self.gripper_id))
        return self._alive

    def _request(self, op: str, body: dict[str, Any] | None = None) -> ZenohRequest:
        key = keys.gripper_request(self.robot, self.gripper_id, op)
        replies = self.session.get(key, payload=json.dumps(body or {}), timeout=self.timeout_s)

        def took(reply: dict[str, Any]) -> None:
            self.holding_state = bool(reply["state"]["holding"])

        def cancelled() -> None:
            if op == "grasp":
                self.release()  # leave the gripper open: a known state

        return ZenohRequest(op, replies, self.driver_alive, took, cancelled)

    def grasp(self) -> ZenohRequest:
        return self._request("grasp")

    def release(self) -> ZenohRequest:
        return self._request("release")

    def rotate(self, shift_deg: float) -> ZenohRequest:
        return self._request("rotate", {"shift_deg": shift_deg})

    def status(self) -> ZenohRequest:
        return self._request("status")

    def close(self) -> None:
        if self._own:
            self.session.close()
