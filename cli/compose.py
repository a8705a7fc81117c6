"""The composition root of a mission run: which drivers the tree ticks against (the
embedded PyBullet simulator in simulated time, or drivers reached over zenoh in wall time),
the robot built for a tower mission, and the run log written to a file.

``bt`` knows the robot only through the protocols in ``skills``; this module is where the
simulator and the zenoh clients are chosen and built.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from trusstouch.bt.missions import Mission
from trusstouch.bt.runner import TICK_S, RunResult, Sink, Watch, jsonl_sink, tick_mission
from trusstouch.drivers.climber_client import ZenohClimber
from trusstouch.drivers.gripper_client import ZenohGripper
from trusstouch.drivers.session import TlsFiles
from trusstouch.sim.climber import ClimberFaults, SimClimber
from trusstouch.sim.grasp import GraspWorld
from trusstouch.sim.gripper_description import load_gripper
from trusstouch.sim.holding import RobotMass
from trusstouch.sim.sim_gripper import SimClock, SimGripper, SimMember
from trusstouch.sim.truss import Tower, load_tower
from trusstouch.skills.catalogue import load_catalogue
from trusstouch.skills.climber_interface import FreeGripper
from trusstouch.skills.errors import InputError
from trusstouch.skills.model import TactileModel


def run_mission(
    mission: Mission,
    model: TactileModel,
    sinks: Sequence[Sink] = (),
    seed: int = 0,
    max_sim_s: float = 1800.0,
    faults: ClimberFaults | None = None,
    on_climber: Callable[[SimClimber], None] | None = None,
    watch: Sequence[Watch] = (),
    pace: float = 0.0,
    robot: RobotMass | None = None,
) -> RunResult:
    """Run the mission against the in-process simulator, in simulated time: a row of
    members for the gripper, or a tower for the climbing robot (``on_climber`` sees the
    robot before it closes, e.g. to draw its path). ``faults`` replace the mission's
    ``world.faults``; ``watch`` builds monitors of the tree (a Groot2 bridge); ``pace``
    is wall seconds per simulated second (1: real time, for a viewer; 0: at once);
    ``robot`` is the climbing robot's mass for its load tests (default ``RobotMass()``)."""
    if faults is None:
        given: dict[str, Any] = dict(mission.faults)
        faults = ClimberFaults(**given)
    catalogue = load_catalogue()
    clock = SimClock()

    def advance() -> None:
        clock.advance(TICK_S)
        if pace > 0:
            time.sleep(TICK_S * pace)

    with GraspWorld(load_gripper()) as world:
        if mission.start is not None:
            tower = load_tower(catalogue, mission.tower_path())
            s = mission.start
            with SimClimber(
                tower,
                world,
                clock,
                (s.member, s.at, s.angle_deg),
                seed,
                faults,
                load_test=mission.load_test,
                robot=robot,
            ) as climber:
                drivers = {"climber": climber, "gripper": FreeGripper(climber)}
                shown = _with_world(sinks, {"tower": tower_json(tower)}, climber.pose)
                result = tick_mission(
                    mission, model, drivers, clock, advance, shown, max_sim_s, watch=watch
                )
                if on_climber is not None:
                    on_climber(climber)
                return result
        if not mission.world:
            raise InputError(f"{mission.source}: the world needs members or a tower to run")
        members = [SimMember(catalogue.member(m.member), m.aoa_deg) for m in mission.world]
        gripper = SimGripper(world, members, clock, seed=seed)
        drivers = {"gripper": gripper}
        row = {"row": [{"member": m.member, "aoa_deg": m.aoa_deg} for m in mission.world]}
        shown = _with_world(sinks, row, lambda: {"index": gripper.index})
        return tick_mission(mission, model, drivers, clock, advance, shown, max_sim_s, watch=watch)


def tower_json(tower: Tower) -> dict[str, Any]:
    """A tower for viewers: each member's name, profile and ends (metres)."""
    return {
        "id": tower.id,
        "members": [
            {
                "name": m.name,
                "profile": m.member.id,
                "start": [round(float(v), 4) for v in m.start],
                "end": [round(float(v), 4) for v in m.end],
            }
            for m in tower.members
        ],
    }


def _with_world(
    sinks: Sequence[Sink], world: dict[str, Any], pose: Callable[[], Any]
) -> list[Sink]:
    """The sinks, given what only the simulator knows: the world with the first entry (the
    truth a viewer shows beside what was recognised) and the robot's pose when it moved."""
    if not sinks:
        return []
    told: dict[str, Any] = {"world": world}
    """What the next entry is to carry: the world once, the pose whenever it moved."""
    last_pose: list[Any] = [None]

    def tell(entry: dict[str, Any]) -> None:
        now = pose()
        if now != last_pose[0]:
            told["pose"] = last_pose[0] = now
        shown = {**entry, **told}
        told.clear()
        for sink in sinks:
            sink(shown)

    return [tell]


def run_mission_over_zenoh(
    mission: Mission,
    model: TactileModel,
    connect: Sequence[str],
    robot: str = "sim-robot",
    gripper_id: str = "g0",
    sinks: Sequence[Sink] = (),
    max_s: float = 600.0,
    tls: TlsFiles | None = None,
    watch: Sequence[Watch] = (),
) -> RunResult:
    """Run the mission in wall time against drivers reached over zenoh: a gripper driver,
    or for a tower mission the climbing robot's node."""

    def wait() -> None:
        time.sleep(TICK_S / 10)

    if mission.faults:
        raise InputError(
            f"{mission.source}: world.faults are injected by the embedded simulator, not over zenoh"
        )
    if mission.start is not None:
        with ZenohClimber(robot, connect=connect, tls=tls) as climber:
            drivers = {"climber": climber, "gripper": FreeGripper(climber)}
            return tick_mission(
                mission, model, drivers, time.monotonic, wait, sinks, max_s, watch=watch
            )
    with ZenohGripper(robot, gripper_id, connect=connect, tls=tls) as gripper:
        return tick_mission(
            mission, model, {"gripper": gripper}, time.monotonic, wait, sinks, max_s, watch=watch
        )


def run_mission_file(
    mission: Mission,
    model_path: Path,
    log_path: Path | None,
    seed: int = 0,
    extra_sinks: Sequence[Sink] = (),
    zenoh_connect: Sequence[str] = (),
    robot: str = "sim-robot",
    tls: TlsFiles | None = None,
    on_climber: Callable[[SimClimber], None] | None = None,
    watch: Sequence[Watch] = (),
    pace: float = 0.0,
) -> RunResult:
    """Run on the embedded simulator (at ``pace``: ``run_mission``), or over zenoh when
    ``zenoh_connect`` is given."""
    model = TactileModel.load(model_path)
    with contextlib.ExitStack() as stack:
        sinks = list(extra_sinks)
        if log_path is not None:
            log_path.parent.mkdir(parents=True, exist_ok=True)
            sinks.append(jsonl_sink(stack.enter_context(open(log_path, "w"))))
        if zenoh_connect:
            return run_mission_over_zenoh(
                mission, model, zenoh_connect, robot, sinks=sinks, tls=tls, watch=watch
            )
        return run_mission(
            mission, model, sinks, seed, on_climber=on_climber, watch=watch, pace=pace
        )
