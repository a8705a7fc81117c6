"""Sim-in-the-loop tests of the Climb-to-member skill on the two-panel test tower: a
mission climbs and recognises every member; injected faults end in a safe state with a
reason; and over randomised runs the robot is never without a holding gripper."""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import py_trees
import pytest
from py_trees.common import Status
from route_order import climbs_in_order

from trusstouch.bt.climb import TransferLoad
from trusstouch.bt.missions import load_mission
from trusstouch.bt.runner import RunResult, tick_mission
from trusstouch.cli.compose import run_mission
from trusstouch.reports.tower_report import ClimbRecord, write_tower_report
from trusstouch.sim.climber import ClimberFaults, SimClimber
from trusstouch.sim.grasp import GraspWorld
from trusstouch.sim.sim_gripper import SimClock
from trusstouch.sim.truss import load_tower
from trusstouch.skills.catalogue import Catalogue
from trusstouch.skills.climber_interface import FreeGripper
from trusstouch.skills.model import TactileModel

DATA = Path(__file__).parent / "data"
MISSION = DATA / "small_tower_mission.yaml"
ROUTE = ["h1.0", "d0.0a", "d1.0b", "h2.0"]


@dataclass
class Watch:
    """Checks the climbing rule after every tick of a run."""

    climber: SimClimber
    ticks: int = 0
    roots: list[int] = field(default_factory=list)

    def __call__(self, tick: int) -> None:
        state = self.climber.state
        assert state.invariant(), f"tick {tick}: both grippers open"
        root = self.climber.root
        assert state.holding[root], f"tick {tick}: the arm's root does not hold"
        self.roots.append(root)
        self.ticks += 1


def _run(
    world: GraspWorld,
    catalogue: Catalogue,
    model: TactileModel,
    faults: ClimberFaults | None = None,
    seed: int = 0,
    stop_at_tick: int | None = None,
    stop_when: Callable[[SimClimber], bool] = lambda climber: False,
    **robot: Any,
) -> tuple[RunResult, SimClimber, Watch]:
    mission = load_mission(MISSION)
    assert mission.start is not None
    tower = load_tower(catalogue, mission.tower_path())
    clock = SimClock()
    s = mission.start
    climber = SimClimber(tower, world, clock, (s.member, s.at, s.angle_deg), seed, faults, **robot)
    watch = Watch(climber)

    def abort() -> str | None:
        ticks_up = stop_at_tick is not None and watch.ticks >= stop_at_tick
        return "operator" if ticks_up or stop_when(climber) else None

    drivers = {"climber": climber, "gripper": FreeGripper(climber)}
    result = tick_mission(
        mission, model, drivers, clock, lambda: clock.advance(0.05), on_tick=watch, abort=abort
    )
    if result.status == "ABORTED":
        watch(-1)  # and after the preemption
    return result, climber, watch


@pytest.mark.slow
def test_the_mission_climbs_and_recognises_every_member(
    world: GraspWorld, catalogue: Catalogue, small_model: TactileModel, tmp_path: Path
) -> None:
    result, climber, watch = _run(world, catalogue, small_model)
    try:
        assert result.status == "SUCCESS", result.reason
        steps = result.results["/climb/steps"]
        climbed = [s["member"] for s in steps]
        assert climbs_in_order(climbed, ROUTE), climbed  # a detour may climb others between
        for step, hold in zip(steps, climber.holds[1:], strict=True):
            assert step["member"] == hold.member
            assert step["recognised"] == hold.profile
            assert step["confidence"] >= 0.99
            assert 1 <= step["grasps"] <= 8
        assert [h.member for h in climber.holds] == ["leg0", *climbed]
        assert climber.denied == 0  # the tree never asked for an unsafe opening
        assert watch.ticks == result.ticks
        assert len(set(watch.roots)) == 2  # the load changed hands
        route = [(m, 0.5) for m in ROUTE]
        page = write_tower_report(
            tmp_path, catalogue, "small-tower", result, ClimbRecord.of(climber), 1.0, route
        )
        html = page.read_text()
        assert "4 of 4" in html  # every member the mission names was reached
        assert (tmp_path / "tower_path.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    finally:
        climber.close()


def test_the_same_seed_climbs_the_same_way(
    world: GraspWorld, catalogue: Catalogue, small_model: TactileModel
) -> None:
    mission = load_mission(MISSION)
    holder: list[ClimbRecord] = []

    def keep(c: SimClimber) -> None:
        holder.append(ClimbRecord.of(c))

    runs = [run_mission(mission, small_model, seed=5, on_climber=keep) for _ in range(2)]
    assert runs[0].ticks == runs[1].ticks
    assert runs[0].results["/climb/steps"] == runs[1].results["/climb/steps"]
    assert holder[0].holds == holder[1].holds


@pytest.mark.parametrize(
    ("faults", "reason"),
    [
        (ClimberFaults(dead_fsr=3, after_grasps=4), "sensor fault"),
        # A slip while the member is still being recognised spends the grasp budget; one
        # after it is caught by the secure-grasp test.
        (ClimberFaults(slip=True, after_grasps=4), r"not secure: no stall|grasp budget spent"),
        (ClimberFaults(silent=True, after_grasps=4), "driver timeout"),
    ],
    ids=["dead-fsr", "slipping-grasp", "driver-timeout"],
)
def test_faults_end_in_a_safe_state_with_a_reason(
    world: GraspWorld,
    catalogue: Catalogue,
    small_model: TactileModel,
    faults: ClimberFaults,
    reason: str,
) -> None:
    result, climber, _ = _run(world, catalogue, small_model, faults)
    try:
        assert result.status == "FAILURE"
        assert re.search(reason, result.reason), result.reason
        state = climber.state
        root = climber.root
        # Still hanging on a gripper that holds securely, on a member already recognised.
        assert state.holding[root]
        assert state.secure[root]
        steps = result.results.get("/climb/steps", [])
        assert [h.member for h in climber.holds] == ["leg0", *(s["member"] for s in steps)]
        assert ROUTE[-1] not in [h.member for h in climber.holds]
        assert climber.denied == 0
    finally:
        climber.close()


@pytest.mark.slow
def test_the_robot_is_never_let_go_over_randomised_runs(
    world: GraspWorld, catalogue: Catalogue, small_model: TactileModel
) -> None:
    rng = np.random.default_rng(11)
    kinds = [
        ClimberFaults(),
        ClimberFaults(dead_fsr=int(rng.integers(12)), after_grasps=int(rng.integers(1, 9))),
        ClimberFaults(slip=True, after_grasps=int(rng.integers(1, 9))),
        ClimberFaults(silent=True, after_grasps=int(rng.integers(1, 9))),
    ]
    for run in range(6):
        faults = kinds[run % len(kinds)]
        stop = int(rng.integers(20, 400)) if run % 2 else None
        r, climber, watch = _run(world, catalogue, small_model, faults, int(rng.integers(99)), stop)
        try:
            assert watch.ticks > 0
            if stop is None:
                assert r.status != "ABORTED", r.reason  # nothing stops it but its own end
            if faults == ClimberFaults() and stop is None:
                assert r.status == "SUCCESS", r.reason
            if r.status != "SUCCESS":
                assert r.reason
            if r.status == "ABORTED":
                assert "operator" in r.reason
                free = 1 - climber.root
                # Preempted mid-request: a pending grasp was cancelled open, so the free
                # gripper is secure only if it holds.
                assert climber.state.holding[free] or not climber.state.secure[free]
            assert climber.state.invariant()
            assert climber.state.holding[climber.root]
            assert climber.denied == 0
        finally:
            climber.close()


def test_transfer_is_refused_before_asking_when_the_free_gripper_is_not_secure(
    world: GraspWorld, catalogue: Catalogue
) -> None:
    tower = load_tower(catalogue, DATA / "small_tower.yaml")
    clock = SimClock()
    with SimClimber(tower, world, clock, ("leg0", 0.15, 180.0)) as climber:
        py_trees.blackboard.Blackboard.clear()
        leaf = TransferLoad("Transfer the load", 5.0)
        leaf.setup(climber=climber, gripper=FreeGripper(climber), clock=clock)
        leaf.tick_once()
        assert leaf.status is Status.FAILURE
        assert "denied: gripper 0 holds the robot" in leaf.feedback_message
        assert climber.denied == 0  # refused by the tree: the robot was never asked
        assert climber.state.holding == (True, False)


def test_with_load_tests_the_robot_moves_only_onto_grasps_that_carried_it(
    world: GraspWorld, catalogue: Catalogue, small_model: TactileModel
) -> None:
    def seen_both(c: SimClimber) -> bool:
        return len({r.held for r in c.loads}) == 2

    slippery = ClimberFaults(slip=True, after_grasps=5)  # from the second member on
    result, climber, watch = _run(
        world, catalogue, small_model, slippery, stop_when=seen_both, load_test=True
    )
    try:
        assert watch.ticks >= result.ticks  # the climbing rule held on every tick
        assert climber.denied == 0
        held = [r.member for r in climber.loads if r.held]
        slipped = [r for r in climber.loads if not r.held]
        assert held  # the robot (2 kg) hung on the first holds of the test tower ...
        assert slipped  # ... and slipped on the slippery ones, each before the old grasp opened
        # Every member the robot came to hang on had carried its load first (a hold that
        # carried it may still be left for the planned approach, and tested again).
        hung = [h.member for h in climber.holds[1:]]
        assert all(hung.count(m) <= held.count(m) for m in hung)
        # A grasp that slipped is let go and another made: none is tested twice.
        failed = [r.grasp for r in slipped]
        assert len(set(failed)) == len(failed)
        assert [r.grasp for r in climber.loads] == sorted(r.grasp for r in climber.loads)
        assert climber.state.holding[climber.root]
        if result.status == "FAILURE":
            assert result.reason.startswith("not secure:"), result.reason
    finally:
        climber.close()
