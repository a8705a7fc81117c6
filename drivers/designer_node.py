"""The gripper topology designer as a zenoh service: a design request is validated and
queued, one design runs at a time on the node's worker thread, its progress is published
every iteration, it can be cancelled, and the request's query is answered with the design
record when it ends (or an error reply: bad request, cancelled, failed)."""

from __future__ import annotations

import json
import logging
import queue
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zenoh

from trusstouch.designer.problem import ProblemError
from trusstouch.designer.state import IterationRecord
from trusstouch.drivers import keys
from trusstouch.drivers.node import answer
from trusstouch.drivers.protocol import DESIGNER_OPS, ProtocolError, parse_designer_request
from trusstouch.drivers.session import Closeable
from trusstouch.studies.design_run import DesignRequest, run_design

log = logging.getLogger(__name__)

Handler = Callable[[dict[str, Any], zenoh.Query], dict[str, Any] | None]


@dataclass
class _Job:
    request: DesignRequest
    query: zenoh.Query
    cancel: threading.Event = field(default_factory=threading.Event)


class DesignerNode(Closeable):
    """Serve design requests on ``session``, writing each design to ``out_dir/<id>/``."""

    def __init__(self, session: zenoh.Session, out_dir: Path) -> None:
        self.session, self.out_dir = session, out_dir
        self.served = self.refused = 0
        self._lock = threading.Lock()
        self._queue: queue.Queue[_Job | None] = queue.Queue()
        self._waiting: dict[str, _Job] = {}
        self._running: _Job | None = None
        self._done: list[str] = []
        handlers = {"design": self._design, "cancel": self._cancel, "status": self._status}
        self.queryables = [
            session.declare_queryable(keys.designer_request(op), self._handler(op, handlers[op]))
            for op in DESIGNER_OPS
        ]
        self.token = session.liveliness().declare_token(keys.designer_alive())
        self._worker = threading.Thread(target=self._work, name="designer", daemon=True)
        self._worker.start()

    # -- requests ----------------------------------------------------------------------
    def _handler(self, op: str, handle: Handler) -> Callable[[zenoh.Query], None]:
        def on_query(query: zenoh.Query) -> None:
            if answer(query, lambda payload: handle(parse_designer_request(op, payload), query)):
                self.served += 1
            else:
                self.refused += 1

        return on_query

    def _design(self, body: dict[str, Any], query: zenoh.Query) -> None:
        try:
            request = DesignRequest.from_dict(body)
        except ProblemError as e:
            raise ProtocolError("bad_value", str(e)) from e
        with self._lock:
            running = self._running.request.id if self._running else None
            if request.id in self._waiting or request.id == running:
                raise ProtocolError("state", f"design {request.id!r} is already queued or running")
            job = _Job(request, query)
            self._waiting[request.id] = job
            position = len(self._waiting) + (running is not None) - 1
        self._publish(request.id, {"state": "queued", "ahead": position})
        self._queue.put(job)
        return None  # answered when the design ends

    def _cancel(self, body: dict[str, Any], query: zenoh.Query) -> dict[str, Any]:
        job_id = body["job"]
        with self._lock:
            job = self._waiting.get(job_id)
            if job is None and self._running is not None and self._running.request.id == job_id:
                job = self._running
        if job is None:
            raise ProtocolError("bad_value", f"no queued or running design {job_id!r}")
        job.cancel.set()
        return {"ok": True, "job": job_id}

    def _status(self, body: dict[str, Any], query: zenoh.Query) -> dict[str, Any]:
        with self._lock:
            return {
                "ok": True,
                "running": self._running.request.id if self._running else None,
                "queued": list(self._waiting),
                "done": list(self._done),
            }

    # -- the worker --------------------------------------------------------------------
    def _publish(self, job: str, message: dict[str, Any]) -> None:
        self.session.put(keys.designer_progress(job), json.dumps({"job": job, **message}))

    def _work(self) -> None:
        while (job := self._queue.get()) is not None:
            with self._lock:
                self._waiting.pop(job.request.id, None)
                self._running = job
            self._run(job)
            with self._lock:
                self._running = None
                self._done.append(job.request.id)

    def _run(self, job: _Job) -> None:
        job_id = job.request.id

        def progress(label: str, r: IterationRecord) -> None:
            self._publish(
                job_id,
                {
                    "state": "running",
                    "run": label,
                    "iteration": r.iteration,
                    "of": job.request.problem.max_iter,
                    "objective": r.objective,
                    "volume": r.volume,
                    "change": r.change,
                    "grayness": r.grayness,
                },
            )

        try:
            if job.cancel.is_set():
                raise _Cancelled
            record = run_design(job.request, self.out_dir, progress, job.cancel.is_set)
            if record["run"]["cancelled"]:
                raise _Cancelled
        except _Cancelled:
            log.info("design %r cancelled", job_id)
            self._publish(job_id, {"state": "cancelled"})
            job.query.reply_err(
                ProtocolError("cancelled", f"design {job_id!r} cancelled").payload()
            )
        except Exception as e:  # a failed design is answered; the node keeps serving
            log.exception("design %r failed (answered as an internal error)", job_id)
            self._publish(job_id, {"state": "failed", "message": str(e)})
            job.query.reply_err(ProtocolError("internal", f"{type(e).__name__}: {e}").payload())
        else:
            log.info("design %r done: %d iterations", job_id, record["run"]["iterations"])
            self._publish(job_id, {"state": "done"})
            job.query.reply(job.query.key_expr, json.dumps({"ok": True, "record": record}))
        finally:
            job.query.drop()

    def close(self) -> None:
        with self._lock:
            for job in [*self._waiting.values(), *([self._running] if self._running else [])]:
                job.cancel.set()
        self._queue.put(None)
        self._worker.join(timeout=60)
        self.token.undeclare()
        for q in self.queryables:
            q.undeclare()


class _Cancelled(Exception):
    pass
