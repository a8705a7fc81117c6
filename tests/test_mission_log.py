"""Whole missions on the two-panel test tower, checked from what a user gets: the safety
rule from the JSONL log alone, faults injected from the mission file and the command line,
and the report of a failed run."""

from __future__ import annotations

import copy
import itertools
import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import py_trees
import pytest

from trusstouch.bt.missions import route_targets
from trusstouch.bt.runner import StatusChanges, check_climber_log, jsonl_sink, read_log
from trusstouch.cli.compose import run_mission
from trusstouch.cli.main import main
from trusstouch.cli.mission_commands import load_checked_mission
from trusstouch.reports.tower_report import ClimbRecord, unclimbed_route, write_tower_report
from trusstouch.skills.catalogue import Catalogue
from trusstouch.skills.model import TactileModel

DATA = Path(__file__).parent / "data"
ROUTE = ["h1.0", "d0.0a", "d1.0b", "h2.0"]


def _mission(tmp_path: Path, faults: str, name: str = "small_tower_mission.yaml") -> Path:
    """A mission on the test tower (by default the four-member one), with ``world.faults``."""
    text = (DATA / name).read_text()
    text = text.replace("tower: small_tower.yaml", f"tower: {DATA / 'small_tower.yaml'}")
    path = tmp_path / "mission.yaml"
    path.write_text(text.replace("world:\n", f"world:\n  faults: {faults}\n"))
    return path


def _states(entries: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [e["climber"] for e in entries if "climber" in e]


def test_check_climber_log_names_each_violation() -> None:
    def entry(tick: int, holding: list[bool], secure: list[bool]) -> dict[str, Any]:
        return {"tick": tick, "climber": {"root": 0, "holding": holding, "secure": secure}}

    safe = [
        entry(0, [True, False], [True, False]),
        {"tick": 1, "changed": []},
        entry(5, [True, True], [True, True]),
        entry(6, [False, True], [False, True]),
    ]
    assert check_climber_log(safe) == []
    assert check_climber_log(
        [
            entry(0, [True, False], [True, False]),
            entry(3, [True, True], [True, False]),
            entry(4, [False, True], [False, False]),
        ]
    ) == ["tick 4: gripper 0 let go while gripper 1 was not secure"]
    assert check_climber_log(
        [entry(0, [True, False], [True, False]), entry(2, [False, False], [False, False])]
    ) == ["tick 2: both grippers open", "tick 2: gripper 0 let go while gripper 1 was not holding"]
    assert check_climber_log([{"tick": 1, "changed": []}]) == [
        "no climber state in the log (not a climbing robot's run?)"
    ]


@pytest.mark.slow
def test_a_whole_mission_is_safe_by_its_log_and_the_cli_overrides_the_files_faults(
    small_model: TactileModel, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    model = small_model.save(tmp_path / "set1.model")
    # The file's fault would stop the climb at grasp 4; the command line puts it off.
    mission = _mission(tmp_path, "{dead_fsr: 3, after_grasps: 4}", "short_tower_mission.yaml")
    log, report = tmp_path / "run.jsonl", tmp_path / "report"
    args = ["mission", "run", str(mission), "--model", str(model), "--log", str(log)]
    assert main([*args, "--fault", "after_grasps=1000", "--report", str(report)]) == 0
    entries = read_log(log)
    assert check_climber_log(entries) == []
    states = _states(entries)
    assert states[0] == {"root": 0, "holding": [True, False], "secure": [True, False]}
    assert entries[0]["tick"] == 0
    assert all(a != b for a, b in itertools.pairwise(states))  # logged on change
    assert {s["root"] for s in states} == {0, 1}  # the load changed hands
    releases = sum(
        a["holding"][g] and not b["holding"][g]
        for a, b in itertools.pairwise(states)
        for g in (0, 1)
    )
    assert releases >= 2  # every transfer is in the log
    assert "2 of 2 members" in (report / "tower.html").read_text()
    assert "class='fail'" not in (report / "tower.html").read_text()
    capsys.readouterr()
    assert main(["mission", "check-log", str(log)]) == 0
    assert f"{log}: the safety rule held over {len(states)} climber states" in (
        capsys.readouterr().out
    )

    # The same log, with the free gripper's grasp not secure before the load moved to it:
    # the check, from the log alone, finds the opening.
    k = next(
        i
        for i, (a, b) in enumerate(itertools.pairwise(states))
        if a["holding"][a["root"]] and not b["holding"][a["root"]]
    )
    tampered = copy.deepcopy(entries)
    logged = [e for e in tampered if "climber" in e]
    logged[k]["climber"]["secure"][1 - states[k]["root"]] = False
    bad = tmp_path / "tampered.jsonl"
    bad.write_text("".join(json.dumps(e) + "\n" for e in tampered))
    assert main(["mission", "check-log", str(bad)]) == 1
    err = capsys.readouterr().err
    assert re.search(rf"tick {logged[k + 1]['tick']}: gripper \d let go while gripper \d was", err)
    bad.write_text("{not json\n")
    assert main(["mission", "check-log", str(bad)]) == 2
    assert f"{bad}:1: not JSON" in capsys.readouterr().err


@pytest.mark.slow
def test_a_fault_from_the_mission_file_fails_the_step_and_the_report_shows_it(
    small_model: TactileModel, catalogue: Catalogue, tmp_path: Path
) -> None:
    mission = load_checked_mission(_mission(tmp_path, "{dead_fsr: 3, after_grasps: 4}"))
    records: list[ClimbRecord] = []
    with open(tmp_path / "run.jsonl", "w") as f:
        result = run_mission(
            mission,
            small_model,
            [jsonl_sink(f)],
            on_climber=lambda c: records.append(ClimbRecord.of(c)),
        )
    assert result.status == "FAILURE"
    assert "sensor fault" in result.reason
    entries = read_log(tmp_path / "run.jsonl")
    assert check_climber_log(entries) == []
    last = _states(entries)[-1]
    assert last["holding"][last["root"]]
    assert last["secure"][last["root"]]

    steps = result.results.get("/climb/steps") or []
    k = len(steps)
    assert k < len(ROUTE)
    route = [(t.member, t.at) for t in route_targets(mission)]
    page = write_tower_report(tmp_path / "report", catalogue, "t", result, records[0], 1.0, route)
    html = page.read_text()
    assert f"{k} of 4 members" in html
    row = re.search(r"<tr class='fail'>(.*?)</tr>", html)
    assert row is not None, html
    assert f"<td>{k + 1}</td><td>{ROUTE[k]}</td>" in row.group(1)
    assert "FAILURE: " in row.group(1)
    assert "sensor fault" in row.group(1)
    assert html.count("class='fail'") == 1
    # The route not climbed: from the last hold to each member not reached, at its `at`.
    rest = unclimbed_route(records[0], route, steps)
    by_name = {tm.name: tm for tm in records[0].tower.members}
    assert np.allclose(rest[0], records[0].holds[-1]["position"])
    expected = [by_name[m].point(t or 0.5) for m, t in route[k:]]
    assert np.allclose(rest[1:], expected)
    assert (tmp_path / "report" / "tower_path.png").read_bytes()[:4] == b"\x89PNG"


def test_the_change_log_follows_ticks_and_stops_without_walking_the_tree() -> None:
    """Visited nodes and the ones a stop resets are logged; a node never ticked is not."""
    running = py_trees.behaviours.Running(name="Hold on")
    done = py_trees.behaviours.Success(name="Done")
    never = py_trees.behaviours.Success(name="Never ticked")
    root = py_trees.composites.Sequence("Mission", memory=True, children=[done, running, never])
    tree = py_trees.trees.BehaviourTree(root)
    changes = StatusChanges()
    tree.add_visitor(changes)
    tree.tick()
    first = {(c["node"], c["status"]) for c in changes.take()}
    assert first == {("Done", "SUCCESS"), ("Hold on", "RUNNING"), ("Mission", "RUNNING")}
    tree.tick()
    assert changes.take() == []  # nothing changed
    root.stop(py_trees.common.Status.INVALID)  # an abort, between ticks
    stopped = {(c["node"], c["status"]) for c in changes.take()}
    assert stopped == {("Done", "INVALID"), ("Hold on", "INVALID"), ("Mission", "INVALID")}
