"""What every gripper driver node shares: the request queryables with validation and error
replies, one request at a time, the tactile stream and the liveliness token.

A node declares one queryable per key space (``<prefix>/**``) rather than one per
operation, so that a query on any key below the prefix gets exactly one answer: the
operation's, or ``unknown_op`` for a key that names none (zenoh itself answers nothing
where no queryable matches, and the client would wait out its timeout)."""

from __future__ import annotations

import abc
import json
import logging
import threading
from collections.abc import Callable
from typing import Any

import zenoh

from trusstouch.drivers import keys
from trusstouch.drivers.protocol import ProtocolError, parse_request
from trusstouch.drivers.session import Closeable

log = logging.getLogger(__name__)

Parser = Callable[[str, bytes | None], dict[str, Any]]
Executor = Callable[[str, dict[str, Any]], dict[str, Any]]
Space = tuple[Parser, Executor]
"""A request key space: its parser (which knows the space's operations) and executor."""


def operation(query: zenoh.Query, prefix: str) -> str:
    """The operation a query on ``prefix/**`` names: the rest of its key below the prefix,
    or the whole key for one that is not below it (the prefix itself, a wildcard selector),
    which the parser refuses as ``unknown_op``."""
    return str(query.key_expr).removeprefix(f"{prefix}/")


def answer(query: zenoh.Query, carry_out: Callable[[bytes | None], dict[str, Any] | None]) -> bool:
    """Reply to ``query`` with what ``carry_out(payload)`` gives (None: it will be answered
    later), or with an error reply: the ProtocolError it raised, or ``internal`` for
    anything else, so that the node keeps serving. Whether the request was accepted."""
    payload = query.payload.to_bytes() if query.payload is not None else None
    try:
        reply = carry_out(payload)
    except ProtocolError as e:
        log.info("%s: refused: %s", query.key_expr, e)
        query.reply_err(e.payload())
        return False
    except Exception as e:  # the node keeps serving whatever happens
        log.exception("%s: internal error (answered as such)", query.key_expr)
        query.reply_err(ProtocolError("internal", f"{type(e).__name__}: {e}").payload())
        return False
    if reply is not None:
        query.reply(query.key_expr, json.dumps(reply))
    return True


class GripperNode(Closeable):
    """Serve the gripper protocol for ``robot``/``gripper_id`` on ``session``; subclasses
    say how a request is carried out. ``extra`` adds key spaces (prefix -> parser, executor);
    nodes sharing one simulator share its ``lock``."""

    def __init__(
        self,
        session: zenoh.Session,
        robot: str,
        gripper_id: str,
        extra: dict[str, Space] | None = None,
        lock: threading.Lock | None = None,
    ) -> None:
        self.session = session
        self.robot, self.gripper_id = robot, gripper_id
        self.lock = lock or threading.Lock()
        self.served = 0
        self.refused = 0
        self.tactile = session.declare_publisher(keys.gripper_tactile(robot, gripper_id))
        self.state_stream = session.declare_publisher(keys.gripper_state(robot, gripper_id))
        spaces = {keys.gripper_requests(robot, gripper_id): (parse_request, self.execute)}
        spaces.update(extra or {})
        self.queryables = [
            session.declare_queryable(keys.requests(prefix), self._handler(prefix, *space))
            for prefix, space in spaces.items()
        ]
        self.token = session.liveliness().declare_token(keys.gripper_alive(robot, gripper_id))

    @abc.abstractmethod
    def execute(self, op: str, body: dict[str, Any]) -> dict[str, Any]:
        """Carry out a validated gripper request; raise ProtocolError to refuse it."""

    @abc.abstractmethod
    def state(self) -> dict[str, Any]:
        """The driver's state, sent with every reply."""

    def publish_frame(self, frame: dict[str, Any]) -> None:
        self.tactile.put(json.dumps(frame))

    def _handler(
        self, prefix: str, parse: Parser, execute: Executor
    ) -> Callable[[zenoh.Query], None]:
        def handle(query: zenoh.Query) -> None:
            op = operation(query, prefix)

            def carry_out(payload: bytes | None) -> dict[str, Any]:
                body = parse(op, payload)
                with self.lock:
                    return execute(op, body)

            if answer(query, carry_out):
                self.served += 1
                self.state_stream.put(json.dumps(self.state()))
            else:
                self.refused += 1

        return handle

    def close(self) -> None:
        self.token.undeclare()
        for q in self.queryables:
            q.undeclare()
        self.tactile.undeclare()
        self.state_stream.undeclare()
