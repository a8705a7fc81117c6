"""The topology designer as a zenoh service (`trusstouch serve designer` in a subprocess,
a client session on loopback): validated requests, size limits, progress every iteration,
a queue, cancellation that stops the work, error replies, and the record as the answer;
and the limits of `trusstouch design`."""

from __future__ import annotations

import json
import multiprocessing
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import zenoh
from test_zenoh_drivers import Node, _free_port

from trusstouch.designer.linsolve import cholespy
from trusstouch.drivers import keys
from trusstouch.drivers.designer_node import CANCEL_GRACE_S, DesignerNode
from trusstouch.drivers.session import open_session
from trusstouch.studies.design_run import DesignLimits

LIMITS = ("--max-elements", "400000", "--max-memory-gib", "6")


class Designer(Node):
    """`trusstouch serve designer` in a subprocess, as a router on a loopback port."""

    def __init__(self, port: int, out_dir: Path) -> None:
        super().__init__(port)
        self.cmd = [
            *(sys.executable, "-m", "trusstouch.cli.main", "serve", "designer"),
            *("--listen", self.endpoint, "--out-dir", str(out_dir), *LIMITS),
        ]


@pytest.fixture(scope="module")
def out_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("designs")


@pytest.fixture(scope="module")
def session(out_dir: Path) -> Iterator[tuple[zenoh.Session, list[dict[str, Any]]]]:
    node = Designer(_free_port(), out_dir).start()
    progress: list[dict[str, Any]] = []
    with open_session("client", connect=[node.endpoint]) as s:
        sub = s.declare_subscriber(
            keys.designer_progress("*"),
            lambda sample: progress.append(json.loads(sample.payload.to_string())),
        )
        yield s, progress
        sub.undeclare()
    assert "requests served" in node.stop()


def _ask(s: zenoh.Session, op: str, body: Any, timeout: float = 120) -> tuple[bool, Any]:
    payload = body if isinstance(body, str) else json.dumps(body)
    for reply in s.get(keys.designer_request(op), payload=payload, timeout=timeout):
        if reply.ok is not None:
            return True, json.loads(reply.ok.payload.to_string())
        assert reply.err is not None
        return False, json.loads(reply.err.payload.to_string())
    raise AssertionError(f"no reply to {op}")


def _await(condition: Callable[[], bool], timeout: float = 10) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "timed out waiting for a progress sample"
        time.sleep(0.02)


def _inverter(job: str, **options: Any) -> dict[str, Any]:
    return {"id": job, "case": "inverter", "case_options": {"nelx": 24, "nely": 12, **options}}


def test_a_design_is_answered_with_its_record(
    session: tuple[zenoh.Session, list[dict[str, Any]]], out_dir: Path
) -> None:
    s, progress = session
    ok, answer = _ask(s, "design", _inverter("inv-a", max_iter=30, tol=0.0))
    assert ok, answer
    record = answer["record"]
    assert record["run"]["iterations"] == 30
    # The output port points along -x, the input force along +x: an inverter's output
    # moves along its port.
    assert record["performance"]["geometric_advantage"] > 0
    for name in record["files"].values():
        assert (out_dir / "inv-a" / name).stat().st_size > 0
    # The last progress sample is published before the reply but travels apart from it.
    _await(lambda: any(p["job"] == "inv-a" and p["state"] == "done" for p in progress))
    mine = [p for p in progress if p["job"] == "inv-a"]
    assert mine[0]["state"] == "queued"
    assert [p["iteration"] for p in mine if p["state"] == "running"] == list(range(1, 31))
    assert mine[-1]["state"] == "done"


def test_requests_queue_and_a_running_design_can_be_cancelled(
    session: tuple[zenoh.Session, list[dict[str, Any]]],
) -> None:
    s, progress = session
    answers: dict[str, tuple[bool, Any]] = {}
    long = {"id": "long", "case": "gripper", "case_options": {"max_iter": 400, "tol": 0.0}}

    def submit(name: str, body: dict[str, Any]) -> None:
        answers[name] = _ask(s, "design", body)

    first = threading.Thread(target=submit, args=("long", long))
    first.start()
    while not any(p["job"] == "long" and p["state"] == "running" for p in progress):
        first.join(0.05)
    second = threading.Thread(target=submit, args=("next", _inverter("next", max_iter=5)))
    second.start()
    while not any(p["job"] == "next" for p in progress):
        second.join(0.05)
    ok, status = _ask(s, "status", {})
    assert ok
    assert (status["running"], status["queued"]) == ("long", ["next"])
    assert _ask(s, "design", long)[1]["code"] == "state"  # the same id again: refused
    assert _ask(s, "cancel", {"job": "long"}) == (True, {"ok": True, "job": "long"})
    first.join(120)
    second.join(120)
    assert answers["long"][0] is False
    assert answers["long"][1]["code"] == "cancelled"
    assert answers["next"][0] is True
    queued = [p for p in progress if p["job"] == "next" and p["state"] == "queued"]
    assert queued[0]["ahead"] == 1
    ran = max(p["iteration"] for p in progress if p["job"] == "long" and "iteration" in p)
    assert ran < 400


@pytest.mark.parametrize(
    ("op", "body", "code", "says"),
    [
        ("design", "{not json", "bad_payload", "not JSON"),
        ("design", [1, 2], "bad_payload", "JSON object"),
        (
            "design",
            {"id": "x", "case": "inverter", "case_options": {"volfrac": 2}},
            "bad_value",
            "volfrac",
        ),
        ("design", {"id": "../up", "case": "inverter"}, "bad_value", "id"),
        ("design", {"id": "x", "case": "bridge"}, "bad_value", "case"),
        ("design", {"id": "x", "case": "inverter", "colour": "red"}, "bad_value", "colour"),
        (
            "design",
            {"id": "x", "case": "gripper", "fabrication": {"thickness_mm": -1}},
            "bad_value",
            "thickness_mm",
        ),
        ("cancel", {"job": "nobody"}, "bad_value", "nobody"),
        ("cancel", {}, "bad_payload", "job"),
        ("status", {"x": 1}, "bad_payload", "status"),
        (
            "design",
            {"id": "x", "case": "gripper", "case_options": {"nelx": 0}},
            "bad_value",
            "case_options.nelx: must be greater than 0, got 0",
        ),
        (
            "design",
            {"id": "x", "case": "inverter", "case_options": {"nely": -3}},
            "bad_value",
            "case_options.nely: must be greater than 0, got -3",
        ),
        ("design", "[" * 30000 + "]" * 30000, "bad_payload", "nests 30000 levels deep"),
        (
            "design",
            '{"id": "x", "case": "gripper", "case_options": {"nelx": 1' + "0" * 400 + "}}",
            "bad_payload",
            "(401 digits) is beyond",
        ),
        ("fly", {}, "unknown_op", "unknown designer operation 'fly'"),
    ],
)
def test_bad_requests_get_error_replies(
    session: tuple[zenoh.Session, list[dict[str, Any]]], op: str, body: Any, code: str, says: str
) -> None:
    s, _ = session
    ok, answer = _ask(s, op, body, timeout=10)
    assert not ok
    assert answer["code"] == code
    assert says in answer["message"]
    assert _ask(s, "status", {})[0], "the node keeps serving"


@pytest.mark.parametrize(
    ("options", "says"),
    [
        (
            {"nelx": 100000},
            [
                "request: 100000 x 60 = 6,000,000 elements, over the limit of 400,000",
                "request: the design needs an estimated 206.9 GiB (assembly 20.1 GiB, filter "
                "3.6 GiB, factorisation 182.9 GiB), over the limit of 6.0 GiB",
            ],
        ),
        ({"nelx": 3000, "nely": 1500}, ["4,500,000 elements", "estimated 1,479.0 GiB"]),
        ({"dim": 3, "nelx": 2000, "nely": 2000, "nelz": 2000}, ["8,000,000,000 elements"]),
        ({"dim": 3, "nelx": 60, "nely": 30, "nelz": 15}, ["estimated 14.3 GiB"]),
    ],
)
def test_a_design_over_the_limits_is_refused_at_once(
    session: tuple[zenoh.Session, list[dict[str, Any]]],
    options: dict[str, Any],
    says: list[str],
) -> None:
    s, _ = session
    started = time.monotonic()
    ok, answer = _ask(s, "design", {"id": "huge", "case": "gripper", "case_options": options}, 10)
    assert time.monotonic() - started < 5
    assert not ok
    assert answer["code"] == "too_large"
    for line in says:
        assert line in answer["message"]
    ok, status = _ask(s, "status", {})
    assert ok
    assert status["running"] is None
    assert "huge" not in status["queued"]


def test_each_request_is_answered_once(
    session: tuple[zenoh.Session, list[dict[str, Any]]],
) -> None:
    s, _ = session
    for op, body in (("status", "{}"), ("cancel", '{"job": "nobody"}'), ("fly", "{}")):
        replies = list(
            s.get(
                keys.designer_request(op),
                payload=body,
                timeout=10,
                consolidation=zenoh.ConsolidationMode.NONE,
            )
        )
        assert len(replies) == 1, op


@pytest.mark.skipif(cholespy is None, reason="needs CHOLMOD (cholespy)")
def test_cancel_stops_a_design_in_the_middle_of_its_work(
    session: tuple[zenoh.Session, list[dict[str, Any]]],
) -> None:
    s, progress = session
    # The 3D gripper on CHOLMOD, whose reference BLAS takes 15 s over one factorisation
    # here: a design looks for a cancellation only between iterations.
    slow = {"id": "slow", "case": "gripper", "case_options": {"dim": 3}, "solver": "cholmod"}
    answers: dict[str, tuple[bool, Any]] = {}
    submit = threading.Thread(target=lambda: answers.update(slow=_ask(s, "design", slow)))
    submit.start()
    _await(lambda: any(p["job"] == "slow" for p in progress))
    time.sleep(2.0)  # into its setup and first factorisation
    cancelled_at = time.monotonic()
    assert _ask(s, "cancel", {"job": "slow"}) == (True, {"ok": True, "job": "slow"})
    submit.join(60)
    assert time.monotonic() - cancelled_at < CANCEL_GRACE_S + 3
    assert answers["slow"] == (
        False,
        {"code": "cancelled", "message": "design 'slow' cancelled"},
    )
    assert not [p for p in progress if p["job"] == "slow" and p["state"] == "running"]
    _await(lambda: _ask(s, "status", {})[1]["running"] is None, timeout=5)  # process ended
    ok, answer = _ask(s, "design", _inverter("after-slow", max_iter=3), timeout=60)
    assert ok, answer  # the worker is free again


def _queue_here(tmp_path: Path, then: Callable[[DesignerNode], None]) -> tuple[bool, Any]:
    """Submit a long design to a node in this process and, once it runs, ``then``; the
    design's answer."""
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    with open_session("peer", listen=[endpoint]) as s, DesignerNode(s, tmp_path) as node:
        running = threading.Event()

        def on_progress(sample: zenoh.Sample) -> None:
            if json.loads(sample.payload.to_string())["state"] == "running":
                running.set()

        sub = s.declare_subscriber(keys.designer_progress("long"), on_progress)
        answers: dict[str, tuple[bool, Any]] = {}
        long = {"id": "long", "case": "gripper", "case_options": {"max_iter": 400, "tol": 0.0}}
        submit = threading.Thread(target=lambda: answers.update(long=_ask(s, "design", long)))
        submit.start()
        assert running.wait(30)
        then(node)
        submit.join(60)
        sub.undeclare()
    return answers["long"]


def test_a_design_that_passes_the_memory_limit_is_ended(tmp_path: Path) -> None:
    def lower_the_limit(node: DesignerNode) -> None:
        # Taken under the default limits; now the service allows less than any design takes.
        node.limits = DesignLimits(max_memory_bytes=64 * 1024**2)

    ok, answer = _queue_here(tmp_path, lower_the_limit)
    assert not ok
    assert answer["code"] == "too_large"
    assert answer["message"].startswith("design 'long' was ended: its memory reached ")
    assert answer["message"].endswith(" GiB, over the limit of 0.1 GiB")


def test_a_design_whose_process_dies_is_answered(tmp_path: Path) -> None:
    def kill_it(node: DesignerNode) -> None:  # as the OOM killer would
        (design,) = [p for p in multiprocessing.active_children() if p.name == "design long"]
        os.kill(design.pid, signal.SIGKILL)  # type: ignore[arg-type]

    ok, answer = _queue_here(tmp_path, kill_it)
    assert (ok, answer["code"]) == (False, "internal")
    assert answer["message"] == "the design's process ended without a result (killed by SIGKILL)"


def test_trusstouch_design_refuses_a_size_over_its_limits(tmp_path: Path) -> None:
    cmd = [sys.executable, "-m", "trusstouch.cli.main", "design", "--out", str(tmp_path)]
    limits = ["--max-elements", "1000", "--max-memory-gib", "0.3"]
    out = subprocess.run([*cmd, *limits], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert "request: 120 x 60 = 7,200 elements, over the limit of 1,000" in out.stderr
    assert "over the limit of 0.3 GiB" in out.stderr
    assert not (tmp_path / "gripper-2d").exists()


def test_the_protocol_page_states_the_default_limits() -> None:
    doc = " ".join((Path(__file__).parents[1] / "docs" / "protocol.md").read_text().split())
    d = DesignLimits()
    assert f"more than `--max-elements` elements (default {d.max_elements:,})" in doc
    assert f"over `--max-memory-gib` (default {d.max_memory_bytes / 1024**3:g} GiB)" in doc
    assert f"ended {CANCEL_GRACE_S:g} s after the cancel" in doc


def test_serve_designer_needs_its_out_dir() -> None:
    cmd = [sys.executable, "-m", "trusstouch.cli.main", "serve", "designer"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert "--out-dir" in out.stderr
