"""The climbing robot over real zenoh sessions on loopback: `trusstouch serve climber` in
its own process, the tower mission run against it, and its refusals."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from route_order import climbs_in_order
from test_zenoh_drivers import Node, _free_port, _wait

from trusstouch.bt.missions import load_mission
from trusstouch.cli.compose import run_mission_over_zenoh
from trusstouch.drivers import keys
from trusstouch.drivers.climber_client import ClimberUnavailable, ZenohClimber
from trusstouch.drivers.session import open_session
from trusstouch.sim.truss import load_tower
from trusstouch.skills.catalogue import load_catalogue
from trusstouch.skills.gripper_interface import RequestState
from trusstouch.skills.model import TactileModel

MISSION = Path(__file__).parent / "data" / "small_tower_mission.yaml"
TOWER = MISSION.parent / "small_tower.yaml"


class ClimberProcess(Node):
    """`trusstouch serve climber` in a subprocess, as a router on a loopback port."""

    def __init__(self, port: int, mission: Path = MISSION) -> None:
        super().__init__(port)
        self.cmd = [
            sys.executable,
            "-m",
            "trusstouch.cli.main",
            "serve",
            "climber",
            "--listen",
            self.endpoint,
            "--mission",
            str(mission),
        ]


@pytest.fixture
def node() -> Iterator[ClimberProcess]:
    n = ClimberProcess(_free_port()).start()
    yield n
    assert "requests served" in n.stop()


@pytest.mark.slow
def test_the_tower_mission_runs_against_the_climber_node(
    node: ClimberProcess, small_model: TactileModel
) -> None:
    result = run_mission_over_zenoh(
        load_mission(MISSION), small_model, [node.endpoint], max_s=240.0
    )
    assert result.status == "SUCCESS", result.reason
    steps = result.results["/climb/steps"]
    assert climbs_in_order([s["member"] for s in steps], ["h1.0", "d0.0a", "d1.0b", "h2.0"])
    profiles = {m.name: m.member.id for m in load_tower(load_catalogue(), TOWER).members}
    assert [s["recognised"] for s in steps] == [profiles[s["member"]] for s in steps]


def test_the_climber_node_refuses_what_it_must(node: ClimberProcess) -> None:
    with ZenohClimber(connect=[node.endpoint], timeout_s=10.0) as climber:
        assert climber.root == 0
        assert climber.state.holding == (True, False)
        assert climber.map_member("d0.0a") == "L50x50x5"
        # The holding gripper stays shut: the other holds nothing.
        refused = climber.gripper(0).release()
        assert _wait(refused) is RequestState.FAILED
        assert "state: denied: gripper 0 holds the robot" in str(refused.error)
        unknown = climber.move_free("h9.9", 0.5)
        assert _wait(unknown) is RequestState.FAILED
        assert "bad_value" in str(unknown.error)
        assert "h9.9" in str(unknown.error)
        # No hold on h1.0 leaves the top horizontal across the tower in reach.
        onward = climber.move_free("h1.0", 0.2, then=("h2.2", 0.5), onward=True)
        assert _wait(onward, 60.0) is RequestState.FAILED
        assert "no hold there leaves the next member within reach" in str(onward.error)
        moved = climber.move_free("h1.0", 0.2)
        assert _wait(moved, 60.0) is RequestState.DONE
        assert climber.reachable_shifts()
        assert sorted(climber.hold_turns()) == sorted(climber.reachable_shifts())
        assert climber.planned_turn() is None  # at the hold its move planned
    with open_session("client", connect=[node.endpoint]) as session:
        for op, payload in [("move", "{}"), ("move", '{"member": "h1.0", "t": 2}'), ("fly", "")]:
            replies = list(
                session.get(keys.climber_request("sim-robot", op), payload=payload, timeout=5)
            )
            assert replies[0].err is not None
            err = json.loads(replies[0].err.payload.to_string())
            assert err["code"] in ("bad_payload", "bad_value", "unknown_op")
            assert (err["code"] == "unknown_op") == (op == "fly")


def test_a_load_test_over_zenoh(tmp_path: Path) -> None:
    """A robot told to load-test (the mission's ``world.load_test``) reports a new grasp
    secure only after it carried the load, and says why when it slipped."""
    text = MISSION.read_text().replace("tower: small_tower.yaml", f"tower: {TOWER}")
    mission = tmp_path / "mission.yaml"
    mission.write_text(text.replace("world:\n", "world:\n  load_test: true\n", 1))
    assert load_mission(mission).load_test
    node = ClimberProcess(_free_port(), mission).start()
    try:
        with ZenohClimber(connect=[node.endpoint], timeout_s=30.0) as climber:
            assert climber.load_tests
            early = climber.test_load()
            assert _wait(early) is RequestState.FAILED
            assert "the free gripper holds no member" in str(early.error)
            assert _wait(climber.move_free("h1.0", 0.2), 60.0) is RequestState.DONE
            assert _wait(climber.gripper(1).grasp(), 30.0) is RequestState.DONE
            assert climber.state.holding == (True, True)
            assert climber.state.secure == (True, False)  # not before the load test
            test = climber.test_load()
            if _wait(test, 30.0) is RequestState.DONE:
                assert climber.state.secure == (True, True)
            else:
                assert "slipped under load at" in str(test.error)
                assert climber.state.secure == (True, False)
                refused = climber.gripper(0).release()
                assert _wait(refused) is RequestState.FAILED
                assert "denied" in str(refused.error)
    finally:
        assert "requests served" in node.stop()


def test_serve_climber_needs_a_tower_mission(tmp_path: Path) -> None:
    row = Path(__file__).parents[1] / "missions" / "inspect_row.yaml"
    out = subprocess.run(
        [sys.executable, "-m", "trusstouch.cli.main", "serve", "climber", "--mission", str(row)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 2
    assert "not a tower mission" in out.stderr


@pytest.mark.parametrize(
    ("climber", "why"),
    [
        ({"root": 0, "holding": ["no", False], "secure": [True, False]}, "holding[0]"),
        ({"root": 0, "holding": [1, 0], "secure": [True, False]}, "holding[0]"),
        ({"root": 2, "holding": [True, False], "secure": [True, False]}, "root"),
        ({"root": 0, "holding": [True], "secure": [True, False]}, "holding"),
        (None, "(top)"),
    ],
)
def test_a_malformed_climbing_state_is_no_answer(climber: Any, why: str) -> None:
    """The safety rule decides on this state: ``"no"`` or ``1`` is refused, not taken as
    holding, and the client says the climber did not answer."""
    port = _free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    with open_session("peer", listen=[endpoint]) as node:
        alive = node.liveliness().declare_token(keys.gripper_alive("r", keys.climber_end(0)))

        def reply(query: Any) -> None:
            query.reply(query.key_expr, json.dumps({"ok": True, "climber": climber}))

        queryable = node.declare_queryable(keys.climber_request("r", "state"), reply)
        with (
            ZenohClimber("r", connect=[endpoint], timeout_s=2.0) as robot,
            pytest.raises(ClimberUnavailable, match=rf"malformed state reply: {re.escape(why)}"),
        ):
            _ = robot.state
        queryable.undeclare()
        alive.undeclare()
