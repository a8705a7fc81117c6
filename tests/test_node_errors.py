"""A node's error replies: a refusal is one line; an internal error is one line too, and
the node logs its traceback (a real zenoh session on loopback)."""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import pytest
import zenoh
from test_zenoh_drivers import _free_port

from trusstouch.drivers.node import answer
from trusstouch.drivers.protocol import ProtocolError, parse_request
from trusstouch.drivers.session import open_session


def _broken(payload: bytes | None) -> dict[str, Any]:
    if payload == b"refuse":
        raise ProtocolError("bad_value", "refused as asked")
    return {"ratio": 1 / 0}


def _first_error(s: Any, payload: bytes) -> dict[str, Any]:
    for reply in s.get("test/broken", payload=payload, timeout=5):
        assert reply.err is not None, "an error reply"
        return json.loads(reply.err.payload.to_string())  # type: ignore[no-any-return]
    raise AssertionError("no reply")


def test_an_internal_error_is_one_line_and_its_traceback_is_logged(
    caplog: pytest.LogCaptureFixture,
) -> None:
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    with open_session("peer", listen=[endpoint]) as s:
        q = s.declare_queryable("test/broken", lambda query: answer(query, _broken))
        with caplog.at_level(logging.INFO, logger="trusstouch.drivers.node"):
            err = _first_error(s, b"go")
            refused = _first_error(s, b"refuse")
        q.undeclare()
    assert err["code"] == "internal"
    assert err["message"] == "ZeroDivisionError: division by zero"  # one line, no traceback
    failed = [r for r in caplog.records if r.levelno == logging.ERROR]
    assert len(failed) == 1
    assert failed[0].exc_info is not None
    assert failed[0].exc_info[0] is ZeroDivisionError
    assert refused["code"] == "bad_value"
    assert any("refused as asked" in r.getMessage() for r in caplog.records)


def test_a_request_with_several_problems_is_refused_on_one_line() -> None:
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    with open_session("peer", listen=[endpoint]) as s:
        q = s.declare_queryable(
            "test/broken", lambda query: answer(query, lambda p: parse_request("rotate", p))
        )
        err = _first_error(s, b'{"shift_deg": NaN, "speed": 2}')
        q.undeclare()
    assert err == {
        "code": "bad_payload",
        "message": "rotate request: shift_deg: must be a finite number, got nan; "
        "rotate request: speed: unknown key; expected one of ['shift_deg']",
    }


def test_the_climbing_robot_answers_every_request_key_once() -> None:
    from trusstouch.bt.missions import load_mission
    from trusstouch.drivers import keys
    from trusstouch.drivers.climber_node import ClimberNode
    from trusstouch.sim.truss import load_tower
    from trusstouch.skills.catalogue import load_catalogue

    mission = load_mission(Path(__file__).parent / "data" / "small_tower_mission.yaml")
    assert mission.start is not None
    tower = load_tower(load_catalogue(), mission.tower_path())
    start = (mission.start.member, mission.start.at, mission.start.angle_deg)
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    with open_session("peer", listen=[endpoint]) as s, ClimberNode(s, tower, start):

        def replies(key: str) -> list[Any]:
            return list(s.get(key, timeout=5, consolidation=zenoh.ConsolidationMode.NONE))

        arm = keys.climber_request("sim-robot", "state")
        for key in (
            keys.climber_request("sim-robot", "fly"),
            arm.rsplit("/", 1)[0],  # the prefix itself
            keys.gripper_request("sim-robot", "end1", "fly"),
        ):
            (reply,) = replies(key)
            assert reply.err is not None, key
            err = json.loads(reply.err.payload.to_string())
            assert err["code"] == "unknown_op", key
            assert "unknown" in err["message"]
        for key in (arm, keys.gripper_request("sim-robot", "end0", "status")):
            (reply,) = replies(key)
            assert reply.ok is not None, key
