"""The planner's routes and the recoveries around a step: routes over holds on the tower's
map, the Climb-route skill on the two-panel test tower (every member on the way recognised
and checked, a failing step retried and avoided), shifting the hold along a member, and the
look-ahead a mission's sequence of Climb-to-member steps is given."""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest
from py_trees.common import Status

from trusstouch.bt.climb import MoveFreeGripper
from trusstouch.bt.missions import build_tree, load_mission
from trusstouch.bt.route import ClimbRoute
from trusstouch.bt.runner import check_climber_log
from trusstouch.cli.compose import run_mission
from trusstouch.drivers.protocol import ProtocolError, parse_climber_request
from trusstouch.sim.climber import SimClimber
from trusstouch.sim.grasp import GraspWorld
from trusstouch.sim.sim_gripper import SimClock
from trusstouch.sim.tower_graph import MIN_STEP_M, REACH_M, hold_route
from trusstouch.sim.truss import Tower, load_tower
from trusstouch.skills.catalogue import Catalogue
from trusstouch.skills.gripper_interface import RequestState
from trusstouch.skills.model import TactileModel

DATA = Path(__file__).parent / "data"
MISSIONS = Path(__file__).resolve().parents[1] / "missions"


@pytest.fixture(scope="module")
def tower(catalogue: Catalogue) -> Tower:
    return load_tower(catalogue, DATA / "small_tower.yaml")


def _route_mission(tmp_path: Path, goal: str, extra: str = "") -> Path:
    path = tmp_path / "route.yaml"
    path.write_text(
        f"""schema: trusstouch-mission/1
mission: route
world:
  tower: {DATA / "small_tower.yaml"}
  start: {{member: leg0, at: 0.15, angle_deg: 180}}
{extra}tree:
  sequence:
    name: Go
    memory: true
    children:
      - {{skill: climb_route, params: {{goal: {goal}, replans: 2}}}}
"""
    )
    return path


def test_hold_routes_keep_every_step_within_reach(tower: Tower) -> None:
    route = hold_route(tower, ("leg0", 0.15), "h2.0")
    assert route is not None
    assert route[0] == ("leg0", 0.15)
    assert route[-1][0] == "h2.0"
    points = {m.name: m for m in tower.members}
    for (a, ta), (b, tb) in itertools.pairwise(route):
        d = float(np.linalg.norm(points[a].point(ta) - points[b].point(tb)))
        assert MIN_STEP_M <= d <= REACH_M
        assert a != b
    # Avoiding the first step gives another way (or none), never that step.
    other = hold_route(tower, ("leg0", 0.15), "h2.0", avoid=[(route[0][0], route[1][0])])
    assert other is None or other[1][0] != route[1][0]
    with pytest.raises(KeyError, match="no member"):
        hold_route(tower, ("leg0", 0.15), "h9.9")


def test_climb_route_recognises_every_member_on_the_way(
    small_model: TactileModel, tmp_path: Path
) -> None:
    mission = load_mission(_route_mission(tmp_path, "h2.0"))
    seen: list[SimClimber] = []
    log: list[dict[str, object]] = []
    result = run_mission(mission, small_model, [log.append], seed=1, on_climber=seen.append)
    assert result.status == "SUCCESS", result.reason
    climber = seen[0]
    steps = result.results["/climb/steps"]
    route = result.results["/climb/route"]
    assert route["goal"] == "h2.0"
    planned = route["planned"][-1]
    assert planned[0] == "leg0"
    assert planned[-1] == "h2.0"
    assert len(steps) >= 2  # the route goes through at least one other member
    assert steps[-1]["member"] == "h2.0"
    for step, hold in zip(steps, climber.holds[1:], strict=True):
        assert step["member"] == hold.member
        assert step["recognised"] == hold.profile  # each checked against the map
    assert climber.denied == 0
    assert check_climber_log(log) == []


def test_a_failing_step_is_retried_then_avoided_and_the_robot_stays_held(
    small_model: TactileModel, tmp_path: Path
) -> None:
    faults = "  faults: {dead_fsr: 2, after_grasps: 0}\n"
    mission = load_mission(_route_mission(tmp_path, "h2.0", faults))
    seen: list[SimClimber] = []
    result = run_mission(mission, small_model, seed=2, on_climber=seen.append)
    assert result.status == "FAILURE"
    assert "sensor fault" in result.reason
    assert "failed steps" in result.reason
    route = result.results["/climb/route"]
    failed = route["failed"]
    assert len(failed) == 3  # the first try, one retry, one more after replanning
    assert failed[0]["member"] == failed[1]["member"]  # tried again at another hold
    assert len(route["planned"]) >= 2  # the route was planned again
    climber = seen[0]
    assert climber.state.holding[climber.root]
    assert climber.state.secure[climber.root]
    assert climber.holds[-1].member == "leg0"
    assert climber.denied == 0


class _MapOnly:
    """A climber of which only the route planning is used: the robot is at ``here``; a
    direct step to the goal unless avoided, else round by the first member not avoided."""

    def __init__(self, here: str) -> None:
        self.here = here

    def plan_route(
        self, goal: str, avoid: Sequence[tuple[str, str]] = ()
    ) -> list[tuple[str, float]] | None:
        for via in ("", "X", "Y", "Z"):
            if via == self.here:
                continue
            hops = [self.here, via, goal] if via else [self.here, goal]
            if not any((a, b) in avoid for a, b in itertools.pairwise(hops)):
                return [(m, 0.5) for m in hops]
        return None


def test_a_detour_run_again_goes_round_every_member_it_set_out_from() -> None:
    detour = ClimbRoute("Detour", "G", None, 0.25, 2, {}, stop_short=True)
    climber = _MapOnly("S")
    detour.climber = climber  # type: ignore[assignment]
    detour._next = lambda: Status.RUNNING  # type: ignore[method-assign]  # routes only
    detour.initialise()
    detour._plan()
    assert detour.planned == [["S", "X", "G"]]  # not the direct step, which failed
    climber.here = "X"  # the detour stopped at X, and the move from X to G failed: again
    detour.initialise()
    detour._plan()
    assert detour.planned == [["X", "Y", "G"]]  # neither from X nor back by S
    assert detour.stopped == ["S", "X"]


def test_shifting_the_hold_moves_the_load_along_the_member(tower: Tower, world: GraspWorld) -> None:
    clock = SimClock()
    with SimClimber(tower, world, clock, ("leg0", 0.15, 180.0), seed=3) as c:
        start = c.at[c.root]
        assert start is not None
        req = c.shift_hold("h1.0", 0.2)
        while req.poll() is RequestState.PENDING:
            clock.advance(0.05)
        assert req.state is RequestState.DONE, req.error
        new = c.at[1 - c.root]
        assert new is not None
        assert new.member == start.member
        assert (new.t, new.angle_deg) != (start.t, start.angle_deg)  # another hold on it
        assert c.plans[-1].kind == "shift"
        assert c.plans[-1].member == "h1.0"
        grasp = c.gripper(1 - c.root).grasp()
        while grasp.poll() is RequestState.PENDING:
            clock.advance(0.05)
        assert c.state.secure[1 - c.root]
        opened = c.gripper(c.root).release()
        while opened.poll() is RequestState.PENDING:
            clock.advance(0.05)
        assert c.root == 1
        assert [h.member for h in c.holds] == ["leg0"]  # the same member: no new hold
        req = c.move_free("h1.0", 0.2)
        while req.poll() is RequestState.PENDING:
            clock.advance(0.05)
        assert req.state is RequestState.DONE, req.error
    with SimClimber(tower, world, clock, ("leg0", 0.15, 180.0), seed=3) as c:
        assert "no member" in str(c.shift_hold("h9.9", 0.2).error)


def test_a_sequence_of_climbs_looks_ahead_to_the_next_member() -> None:
    mission = load_mission(MISSIONS / "tower_inspection.yaml")
    moves = [n for n in build_tree(mission).iterate() if isinstance(n, MoveFreeGripper)]
    firsts = [m for m in moves if m.name == "Move the free gripper"]
    members = [m.member for m in firsts]
    assert members[0] == "h1.0"
    expected = [(members[k + 1], firsts[k + 1].at) for k in range(len(firsts) - 1)]
    assert [m.then for m in firsts] == [*expected, None]
    # Each to a hold that leaves the next member in reach, before the hold is shifted; to
    # any hold only after that.
    assert [m.onward for m in firsts] == [True] * len(expected) + [False]
    anyhold = [m for m in moves if m.name == "Move the free gripper, the next member out of reach"]
    assert len(anyhold) == len(expected)
    assert not any(m.onward for m in anyhold)


def test_the_climber_protocol_checks_shift_route_and_look_ahead() -> None:
    body = parse_climber_request("move", b'{"member": "h1.0", "t": 0.2, "then": ["d0.0a", 0.8]}')
    assert body["then"] == ["d0.0a", 0.8]
    assert "onward" not in body
    onward = b'{"member": "h1.0", "t": 0.2, "then": ["d0.0a", 0.8], "onward": true}'
    assert parse_climber_request("move", onward)["onward"] is True
    assert parse_climber_request("shift", b'{"member": "h1.0", "t": 0.2}')["member"] == "h1.0"
    assert parse_climber_request("route", b'{"goal": "h2.0", "avoid": [["leg0", "h1.0"]]}')
    for op, payload in [
        ("move", b'{"member": "h1.0", "t": 0.2, "then": ["d0.0a", 2]}'),
        ("move", b'{"member": "h1.0", "t": 0.2, "tolerance": 0.9}'),
        ("move", b'{"member": "h1.0", "t": 0.2, "onward": "yes"}'),
        ("route", b'{"goal": "h2.0", "avoid": ["leg0"]}'),
        ("route", b"{}"),
        ("shift", b'{"member": 3, "t": 0.2}'),
    ]:
        with pytest.raises(ProtocolError):
            parse_climber_request(op, payload)
