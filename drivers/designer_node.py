"""The gripper topology designer as a zenoh service: a design request is validated,
checked against the service's limits and queued; one design runs at a time, its progress
is published every iteration, it can be cancelled, and the request's query is answered
with the design record when it ends (or an error reply: bad request, too large,
cancelled, failed).

Each design runs in a process of its own, forked from a server that has the designer
imported, so that a cancellation stops it whatever it is doing: it ends at its next
iteration (keeping its checkpoint) when that comes within ``CANCEL_GRACE_S``, and is
ended otherwise (a long setup, or a long iteration of a large grid), its memory with it.
Its resident memory is watched as a cgroup's ``memory.max`` would be: a design that the
estimate misjudged is ended when it passes the memory limit (``too_large``), before it
takes the machine's memory. (An address-space limit would not do: SuperLU and the solver
threads reserve three times what they use.) As with any multiprocessing start method but
fork, a program that makes a node keeps its work under ``if __name__ == "__main__":``
(the CLI does), since a design's process imports the program's main module.
"""

from __future__ import annotations

import json
import logging
import multiprocessing
import os
import queue
import signal
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from multiprocessing.process import BaseProcess
from multiprocessing.synchronize import Event
from pathlib import Path
from typing import Any

import zenoh

from trusstouch.designer.problem import ProblemError
from trusstouch.designer.state import IterationRecord
from trusstouch.drivers import keys
from trusstouch.drivers.node import answer, operation
from trusstouch.drivers.protocol import ProtocolError, parse_designer_request
from trusstouch.drivers.session import Closeable
from trusstouch.studies.design_run import (
    DesignLimits,
    DesignRequest,
    DesignTooLarge,
    gib,
    run_design,
)

log = logging.getLogger(__name__)

Handler = Callable[[dict[str, Any], zenoh.Query], dict[str, Any] | None]
CANCEL_GRACE_S = 2.0
"""How long a cancelled design has to stop at an iteration before its process is ended."""
WATCH_S = 0.05
"""How often a design's progress, cancellation and resident memory are looked at."""
_PAGE = os.sysconf("SC_PAGE_SIZE")
_PROCESSES = multiprocessing.get_context("forkserver")
_PROCESSES.set_forkserver_preload([__name__])  # a design's process starts in milliseconds


@dataclass
class _Job:
    request: DesignRequest
    query: zenoh.Query
    cancel: threading.Event = field(default_factory=threading.Event)


class DesignerNode(Closeable):
    """Serve design requests on ``session``, writing each design to ``out_dir/<id>/``;
    a request over ``limits`` is refused (``too_large``)."""

    def __init__(
        self, session: zenoh.Session, out_dir: Path, limits: DesignLimits | None = None
    ) -> None:
        self.session, self.out_dir = session, out_dir
        self.limits = limits or DesignLimits()
        self.served = self.refused = 0
        self._lock = threading.Lock()
        self._queue: queue.Queue[_Job | None] = queue.Queue()
        self._waiting: dict[str, _Job] = {}
        self._running: _Job | None = None
        self._done: list[str] = []
        self._handlers: dict[str, Handler] = {
            "design": self._design,
            "cancel": self._cancel,
            "status": self._status,
        }
        self.queryable = session.declare_queryable(
            keys.requests(keys.designer_requests()), self._on_query
        )
        self.token = session.liveliness().declare_token(keys.designer_alive())
        self._worker = threading.Thread(target=self._work, name="designer", daemon=True)
        self._worker.start()

    # -- requests ----------------------------------------------------------------------
    def _on_query(self, query: zenoh.Query) -> None:
        op = operation(query, keys.designer_requests())

        def carry_out(payload: bytes | None) -> dict[str, Any] | None:
            body = parse_designer_request(op, payload)  # refuses an unknown op
            return self._handlers[op](body, query)

        if answer(query, carry_out):
            self.served += 1
        else:
            self.refused += 1

    def _design(self, body: dict[str, Any], query: zenoh.Query) -> None:
        try:
            request = DesignRequest.from_dict(body)
            self.limits.check(request)
        except DesignTooLarge as e:
            raise ProtocolError("too_large", e.problems) from e
        except ProblemError as e:
            raise ProtocolError("bad_value", e.problems) from e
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
        try:
            end = _End("cancelled") if job.cancel.is_set() else self._follow(job)
        except Exception as e:  # the process could not be run: answered, the node serves on
            end = _End.failure(e)
        if end.state == "done":
            assert end.record is not None
            log.info("design %r done: %d iterations", job_id, end.record["run"]["iterations"])
            self._publish(job_id, {"state": "done"})
            job.query.reply(job.query.key_expr, json.dumps({"ok": True, "record": end.record}))
        elif end.state == "cancelled":
            log.info("design %r cancelled", job_id)
            self._publish(job_id, {"state": "cancelled"})
            job.query.reply_err(
                ProtocolError("cancelled", f"design {job_id!r} cancelled").payload()
            )
        else:  # a failed design is answered; the node keeps serving
            log.error("design %r failed (answered as %s): %s", job_id, end.code, end.details)
            self._publish(job_id, {"state": "failed", "message": end.message})
            job.query.reply_err(ProtocolError(end.code, end.message).payload())
        job.query.drop()

    def _follow(self, job: _Job) -> _End:
        """Run ``job`` in a process of its own until it ends."""
        receive, send = _PROCESSES.Pipe(duplex=False)
        stop = _PROCESSES.Event()
        child = _PROCESSES.Process(
            target=_design_process,
            args=(job.request, self.out_dir, send, stop),
            name=f"design {job.request.id}",
            daemon=True,
        )
        child.start()
        send.close()
        try:
            return self._watch(job, child, receive, stop)
        finally:
            receive.close()
            _end(child, CANCEL_GRACE_S)  # it has sent its end: it exits by itself

    def _watch(self, job: _Job, child: BaseProcess, receive: Connection, stop: Event) -> _End:
        """Publish ``child``'s iterations until it ends; end it when it has not stopped
        ``CANCEL_GRACE_S`` after a cancellation, or when it passes the memory limit."""
        cancelled_at: float | None = None
        while True:
            if cancelled_at is None and job.cancel.is_set():
                stop.set()
                cancelled_at = time.monotonic()
            if cancelled_at is not None and time.monotonic() - cancelled_at > CANCEL_GRACE_S:
                log.info("design %r did not stop at an iteration: ending it", job.request.id)
                _end(child, 0.0)
                return _End("cancelled")
            if (resident := _resident(child)) > self.limits.max_memory_bytes:
                _end(child, 0.0)
                limit = gib(self.limits.max_memory_bytes)
                why = f"its memory reached {gib(resident)}, over the limit of {limit}"
                message = f"design {job.request.id!r} was ended: {why}"
                return _End("failed", code="too_large", message=message, details=message)
            if not receive.poll(WATCH_S):
                continue
            try:
                said = receive.recv()
            except EOFError:  # it died without a word (the OOM killer, a signal)
                child.join()
                why = f"the design's process ended without a result ({_exit_status(child)})"
                return _End("failed", code="internal", message=why, details=why)
            if isinstance(said, _End):
                return said
            self._progress(job, *said)

    def _progress(self, job: _Job, label: str, r: IterationRecord) -> None:
        self._publish(
            job.request.id,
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

    def close(self) -> None:
        with self._lock:
            for job in [*self._waiting.values(), *([self._running] if self._running else [])]:
                job.cancel.set()
        self._queue.put(None)
        self._worker.join(timeout=60)
        self.token.undeclare()
        self.queryable.undeclare()


@dataclass(frozen=True)
class _End:
    """How a design ended: ``done`` (with its record), ``cancelled`` or ``failed`` (with the
    reply's code and message, and what the log gets: the traceback)."""

    state: str
    record: dict[str, Any] | None = None
    code: str = ""
    message: str = ""
    details: str = ""

    @classmethod
    def failure(cls, e: Exception) -> _End:
        """An error being handled: one line for the reply, its traceback for the log."""
        message = f"{type(e).__name__}: {e}"
        return cls("failed", code="internal", message=message, details=traceback.format_exc())


def _design_process(request: DesignRequest, out_dir: Path, conn: Connection, stop: Event) -> None:
    """A design's process: run ``request``, sending each iteration (its run's label and
    record) and then its :class:`_End` through ``conn``."""
    try:
        record = run_design(request, out_dir, lambda *iteration: conn.send(iteration), stop.is_set)
    except Exception as e:
        conn.send(_End.failure(e))
    else:
        conn.send(_End("cancelled" if record["run"]["cancelled"] else "done", record))
    conn.close()


def _end(child: BaseProcess, wait: float) -> None:
    """End ``child`` if it still runs after ``wait`` seconds: SIGTERM, then SIGKILL after
    ``CANCEL_GRACE_S``."""
    child.join(wait)
    if child.is_alive():
        child.terminate()
        child.join(CANCEL_GRACE_S)
    if child.is_alive():
        child.kill()
        child.join()


def _resident(child: BaseProcess) -> int:
    """The resident memory of ``child`` (bytes; 0 once it has gone)."""
    try:
        with open(f"/proc/{child.pid}/statm") as f:
            return int(f.read().split()[1]) * _PAGE
    except FileNotFoundError:
        return 0


def _exit_status(child: BaseProcess) -> str:
    code = child.exitcode
    if code is not None and code < 0:
        return f"killed by {signal.Signals(-code).name}"
    return f"exit status {code}"
