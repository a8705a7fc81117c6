"""Publishes a running mission's per-tick snapshots on zenoh for live viewers, answers the
snapshots so far to a viewer that joins late, and holds a liveliness token while it runs."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Sequence
from typing import Any

import zenoh

from trusstouch.drivers.keys import skill_alive, skill_history, skill_snapshot
from trusstouch.drivers.session import Closeable, open_session


class SnapshotPublisher(Closeable):
    """A sink for the mission runner: ``publisher(entry)`` puts one JSON snapshot, stamped
    with the wall time it was sent (``sent_at``, seconds since the epoch)."""

    def __init__(
        self,
        robot: str = "sim-robot",
        connect: Sequence[str] = (),
        listen: Sequence[str] = (),
        wait_for_viewer_s: float = 0.0,
    ) -> None:
        self.key = skill_snapshot(robot)
        self.session = open_session("peer", listen=listen, connect=connect)
        self.publisher = self.session.declare_publisher(self.key)
        self.history: list[str] = []
        self._lock = threading.Lock()
        self.queryable = self.session.declare_queryable(skill_history(robot), self._answer)
        self.token = self.session.liveliness().declare_token(skill_alive(robot))
        self.sent = 0
        deadline = time.monotonic() + wait_for_viewer_s
        while not self.has_viewer and time.monotonic() < deadline:
            time.sleep(0.01)  # so that the first snapshots are not sent to nobody

    @property
    def has_viewer(self) -> bool:
        """Whether a subscriber matches the key (zenoh's stubs type this as bool; at run time
        it is a MatchingStatus)."""
        status: Any = self.publisher.matching_status
        return bool(status.matching)

    def __call__(self, entry: dict[str, Any]) -> None:
        text = json.dumps({**entry, "sent_at": round(time.time(), 4)})
        with self._lock:
            self.history.append(text)
        self.publisher.put(text)
        self.sent += 1

    def _answer(self, query: zenoh.Query) -> None:
        with self._lock:
            sent = list(self.history)
        query.reply(query.key_expr, "[" + ",".join(sent) + "]")

    def close(self) -> None:
        self.token.undeclare()
        self.queryable.undeclare()
        self.publisher.undeclare()
        self.session.close()
