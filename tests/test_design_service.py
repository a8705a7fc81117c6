"""The topology designer as a zenoh service (`trusstouch serve designer` in a subprocess,
a client session on loopback): validated requests, progress every iteration, a queue,
cancellation, error replies, and the record as the answer."""

from __future__ import annotations

import json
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

from trusstouch.drivers import keys
from trusstouch.drivers.session import open_session


class Designer(Node):
    """`trusstouch serve designer` in a subprocess, as a router on a loopback port."""

    def __init__(self, port: int, out_dir: Path) -> None:
        super().__init__(port)
        self.cmd = [
            *(sys.executable, "-m", "trusstouch.cli.main", "serve", "designer"),
            *("--listen", self.endpoint, "--out-dir", str(out_dir)),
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


def test_serve_designer_needs_its_out_dir() -> None:
    cmd = [sys.executable, "-m", "trusstouch.cli.main", "serve", "designer"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert "--out-dir" in out.stderr
