"""Mission files: validation that names file, line and key; rendering; running on the sim."""

from __future__ import annotations

import dataclasses
import json
import re
import socket
import time
import typing
from pathlib import Path

import py_trees
import pytest
from PIL import Image

from trusstouch.bt.missions import (
    Faults,
    MissionError,
    build_tree,
    load_mission,
    parse_fault,
    registered_skills,
    route_targets,
    unknown_members,
)
from trusstouch.cli.main import main
from trusstouch.cli.mission_commands import load_checked_mission, with_cli_faults
from trusstouch.reports.tree_figure import outline
from trusstouch.sim.climber import ClimberFaults
from trusstouch.sim.truss import load_tower
from trusstouch.skills.catalogue import Catalogue
from trusstouch.skills.dataset import load_dataset
from trusstouch.skills.model import train_model

MISSIONS = Path(__file__).resolve().parents[1] / "missions"

GOOD = """\
schema: trusstouch-mission/1
mission: t
world:
  members:
    - {member: T50x50x6, aoa_deg: 180}
tree:
  sequence:
    name: Inspect
    memory: true
    children:
      - skill: recognise_beam
        params: {budget: 8}
        remap: {member: /inspection/member}
"""


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "m.yaml"
    p.write_text(text)
    return p


def test_example_missions_validate_and_build() -> None:
    assert {"recognise_beam", "move_to_member", "release"} <= set(registered_skills())
    for f in sorted(MISSIONS.glob("*.yaml")):
        tree = build_tree(load_checked_mission(f))
        assert sum(1 for _ in tree.iterate()) > 5


@pytest.mark.parametrize(
    ("edit", "expected"),
    [
        (
            ("recognise_beam", "recognise_bean"),
            ":11: tree.sequence.children[0].skill: unknown skill 'recognise_bean'",
        ),
        (
            ("{budget: 8}", "{budjet: 8}"),
            ":12: tree.sequence.children[0].params.budjet: not a parameter of this skill; it takes",
        ),
        (("    memory: true\n", ""), ":7: tree.sequence.memory: required"),
        (
            ("/inspection/member", "inspection/member"),
            ":13: tree.sequence.children[0].remap.member: the target must be an absolute key",
        ),
        (("trusstouch-mission/1", "mission/0"), ":1: schema: must be 'trusstouch-mission/1'"),
        (("aoa_deg: 180}", "aoa: 180}"), ":5: world.members[0].aoa"),
    ],
)
def test_validation_names_file_line_and_key(
    tmp_path: Path, edit: tuple[str, str], expected: str
) -> None:
    path = _write(tmp_path, GOOD.replace(*edit))
    with pytest.raises(MissionError) as e:
        load_mission(path)
    assert any(p.startswith(str(path)) and expected in p for p in e.value.problems), (
        e.value.problems
    )


def test_validate_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["mission", "validate", str(_write(tmp_path, GOOD))]) == 0
    assert "valid mission 't'" in capsys.readouterr().out
    bad = _write(tmp_path, GOOD.replace("memory: true", "memory: maybe"))
    assert main(["mission", "validate", str(bad)]) == 2
    assert "tree.sequence.memory: must be true or false" in capsys.readouterr().err
    assert main(["mission", "validate", str(tmp_path / "none.yaml")]) == 2


def test_render_dot_png_svg(tmp_path: Path) -> None:
    src = str(MISSIONS / "inspect_row.yaml")
    for suffix in (".dot", ".png", ".svg"):
        out = tmp_path / f"row{suffix}"
        assert main(["mission", "render", src, "--out", str(out)]) == 0
        data = out.read_bytes()
        assert {".dot": b"digraph", ".png": b"\x89PNG", ".svg": b"<?xml"}[suffix] in data[:200]
    assert b"Choose next AoA" in (tmp_path / "row.dot").read_bytes()
    assert main(["mission", "render", src, "--out", str(tmp_path / "row.gif")]) == 2


def test_the_tower_missions_drawing_is_legible(tmp_path: Path) -> None:
    """An outline under 4000 px wide; a subtree repeated from above is one row naming it."""
    tree = build_tree(load_mission(MISSIONS / "tower_inspection.yaml"))
    rows = outline(tree)
    nodes = sum(1 for _ in tree.iterate())
    assert len(rows) < nodes / 2  # the repeated subtrees are folded
    first = next(r for r in rows if r.label.startswith("? Recognise the mapped member"))
    again = [r for r in rows if r.label.startswith("? Recognise the mapped member  (as row ")]
    assert len(again) == 7  # drawn once, referenced by the seven later steps
    assert f"(as row {rows.index(first) + 1})" in again[0].label
    out = tmp_path / "tower.png"
    assert (
        main(["mission", "render", str(MISSIONS / "tower_inspection.yaml"), "--out", str(out)]) == 0
    )
    with Image.open(out) as im:
        assert im.size[0] < 4000


def test_run_on_the_embedded_simulator_with_a_log(small: Path, tmp_path: Path) -> None:
    model = train_model(load_dataset(small), n_trees=60, seed=0, n_jobs=1)
    model_path = model.save(tmp_path / "set1.model")
    log = tmp_path / "run.jsonl"
    assert (
        main(
            [
                "mission",
                "run",
                str(_write(tmp_path, GOOD)),
                "--model",
                str(model_path),
                "--log",
                str(log),
            ]
        )
        == 0
    )
    entries = [json.loads(line) for line in log.read_text().splitlines()]
    assert entries[0]["tick"] == 0  # the tree's shape and the world, before the first tick
    assert {"tree", "world"} <= set(entries[0])
    news = {"tree", "grid", "grasp", "recognition", "steps", "pose", "climber"}
    assert all(e["changed"] or news & set(e) for e in entries[1:])  # each says what changed
    beliefs = [e["belief"] for e in entries if e["belief"]]
    assert beliefs[-1]["best"] == "T50x50x6"
    assert beliefs[-1]["confidence"] >= 0.99
    names = {c["node"] for e in entries for c in e["changed"]}
    assert {"Grasp", "Classify and update belief", "Publish result"} <= names
    fail = _write(tmp_path, GOOD.replace("{budget: 8}", "{budget: 1, confidence: 0.9999999}"))
    assert main(["mission", "run", str(fail), "--model", str(model_path)]) == 1


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_run_publishes_the_snapshots_on_zenoh(small: Path, tmp_path: Path) -> None:
    from trusstouch.drivers.keys import skill_snapshot
    from trusstouch.drivers.session import open_session

    model_path = train_model(load_dataset(small), n_trees=30, seed=0, n_jobs=1).save(
        tmp_path / "m.model"
    )
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    received: list[dict[str, object]] = []
    log = tmp_path / "run.jsonl"
    with open_session("peer", listen=[endpoint]) as viewer:
        sub = viewer.declare_subscriber(
            skill_snapshot("rig-7"), lambda s: received.append(json.loads(s.payload.to_string()))
        )
        code = main(
            [
                "mission",
                "run",
                str(_write(tmp_path, GOOD)),
                "--model",
                str(model_path),
                "--log",
                str(log),
                "--publish",
                "--robot",
                "rig-7",
                "--connect",
                endpoint,
            ]
        )
        deadline = time.monotonic() + 5
        lines = log.read_text().splitlines()
        while len(received) < len(lines) and time.monotonic() < deadline:
            time.sleep(0.05)
        sub.undeclare()
    assert code == 0
    assert all(isinstance(r.pop("sent_at"), float) for r in received)  # stamped when sent
    assert received == [json.loads(line) for line in lines]


DATA = Path(__file__).resolve().parent / "data"
TOWER_MISSION = """\
schema: trusstouch-mission/1
mission: t
world:
  tower: {tower}
  start: {{member: leg0, at: 0.15, angle_deg: 180}}
tree:
  sequence:
    name: Climb
    memory: true
    children:
      - {{skill: climb_to_member, params: {{member: h1.0, at: 0.2}}}}
      - {{skill: climb_to_member, params: {{member: d0.0a, at: 0.8}}}}
"""
SMALL_TOWER = str(DATA / "small_tower.yaml")


@pytest.mark.parametrize(
    ("edit", "expected"),
    [
        (("member: leg0", "member: leg9"), ":5: world.start.member: tower 'small-tower' has no"),
        (("member: h1.0", "member: h1.9"), ":11: tree.sequence.children[0].params.member: tower"),
        (("member: d0.0a", "member: dd"), ":12: tree.sequence.children[1].params.member: tower"),
        ((SMALL_TOWER, "none.yaml"), ":4: world.tower: cannot read tower"),
        ((SMALL_TOWER, str(DATA / "small_tower_mission.yaml")), ":4: world.tower: "),
        (("at: 0.15", "at: 1.5"), ":5: world.start.at: must be less than or equal to 1, got 1.5"),
        (
            ("at: 0.8", "at: -0.1"),
            ":12: tree.sequence.children[1].params.at: must be greater than or equal to 0",
        ),
        (
            ("at: 0.8", "at: far"),
            ":12: tree.sequence.children[1].params.at: must be a valid number",
        ),
        (
            ("at: 0.8", "at: 0.8, confidence: .nan"),
            ":12: tree.sequence.children[1].params.confidence: must be a finite number",
        ),
        (
            ("at: 0.8", "at: 0.8, budget: -1"),
            ":12: tree.sequence.children[1].params.budget: must be greater than or equal to 1",
        ),
        (
            ("at: 0.8", "at: 0.8, detour: maybe"),
            ":12: tree.sequence.children[1].params.detour: must be a valid boolean",
        ),
        (
            ("{member: d0.0a, at: 0.8}", "{at: 0.8}"),
            ":12: tree.sequence.children[1].params.member: required",
        ),
        (
            ("  start:", "  faults: {dead_fsr: 3, after_grasp: 4}\n  start:"),
            ":5: world.faults.after_grasp: unknown key; expected one of ['after_grasps'",
        ),
        (
            ("  start:", "  faults: {slip: 3}\n  start:"),
            ":5: world.faults.slip: must be true or false",
        ),
        (
            ("  start:", "  faults: {after_grasps: 1.5}\n  start:"),
            ":5: world.faults.after_grasps: must be a valid integer, got 1.5",
        ),
        (
            ("  start:", "  faults:\n    dead_fsr: 12\n  start:"),
            ":6: world.faults.dead_fsr: the gripper's pads are 0..11",
        ),
    ],
)
def test_validate_checks_the_world(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], edit: tuple[str, str], expected: str
) -> None:
    good = _write(tmp_path, TOWER_MISSION.format(tower=SMALL_TOWER))
    assert main(["mission", "validate", str(good)]) == 0
    assert "tower " in capsys.readouterr().out
    text = TOWER_MISSION.format(tower=SMALL_TOWER)
    assert edit[0] in text
    bad = _write(tmp_path, text.replace(*edit))
    assert main(["mission", "validate", str(bad)]) == 2
    err = capsys.readouterr().err
    assert f"{bad}{expected}" in err, err
    assert len(err.strip().splitlines()) == 1  # one problem, one line


def test_faults_in_the_mission_file_and_on_the_command_line(tmp_path: Path) -> None:
    text = TOWER_MISSION.format(tower=SMALL_TOWER)
    path = _write(
        tmp_path, text.replace("  start:", "  faults: {dead_fsr: 3, after_grasps: 4}\n  start:")
    )
    mission = load_checked_mission(path)
    assert mission.faults == {"dead_fsr": 3, "after_grasps": 4}
    over = with_cli_faults(mission, ["after_grasps=9", "slip"])
    assert over.faults == {"dead_fsr": 3, "after_grasps": 9, "slip": True}
    assert parse_fault("silent=false") == ("silent", False)
    for bad, why in [
        ("dead_fsr=x", "dead_fsr: must be a valid integer, got 'x'"),
        ("after_grasps=-1", "after_grasps: must be greater than or equal to 0, got -1"),
        ("slip=3", "slip: must be true or false, got 3"),
        ("stuck=1", "stuck: unknown fault"),
    ]:
        with pytest.raises(ValueError, match=f"--fault {bad}: {why}"):
            parse_fault(bad)
    with pytest.raises(ValueError, match=re.escape("dead_fsr=40: the gripper's pads are 0..11")):
        with_cli_faults(mission, ["dead_fsr=40"])
    with pytest.raises(ValueError, match="no climbing robot"):
        with_cli_faults(load_mission(_write(tmp_path, GOOD)), ["slip"])
    row = _write(tmp_path, GOOD.replace("world:\n", "world:\n  faults: {slip: true}\n"))
    with pytest.raises(
        MissionError, match=re.escape(":4: world.faults: faults are for a tower's robot")
    ):
        load_mission(row)
    # The table the file is checked against is the simulator's fault model.
    hints = typing.get_type_hints(ClimberFaults)
    assert set(Faults.model_fields) == set(hints)
    assert Faults() == Faults(**dataclasses.asdict(ClimberFaults()))


def test_climb_route_goals_and_tolerances_are_checked(tmp_path: Path, catalogue: Catalogue) -> None:
    skills = {**registered_skills(), "look_at": _look_at}
    text = TOWER_MISSION.format(tower=SMALL_TOWER) + (
        "      - {skill: climb_route, params: {goal: h2.1, at: 0.4, tolerance: 0.5}}\n"
        "      - {skill: look_at, params: {goal: anywhere}}\n"
    )
    mission = load_mission(_write(tmp_path, text), skills)
    names = [m.name for m in load_tower(catalogue, SMALL_TOWER).members]
    assert unknown_members(mission, names, "small-tower") == []
    assert [(t.member, t.at) for t in route_targets(mission)] == [
        ("h1.0", 0.2),
        ("d0.0a", 0.8),
        ("h2.1", 0.4),
    ]
    lost = load_mission(_write(tmp_path, text.replace("goal: h2.1", "goal: h3.1")), skills)
    assert unknown_members(lost, names, "small-tower") == [
        f"{lost.source}:13: tree.sequence.children[2].params.goal: tower 'small-tower' has no "
        "member 'h3.1'; did you mean h2.1, h1.1?"
    ]
    for bad, expected in [
        ("tolerance: 0.5", "tolerance: 0.7"),
        ("tolerance: 0.5", "tolerance: 0"),
        ("at: 0.4", "at: 1.01"),
        ("goal: h2.1, ", ""),
    ]:
        with pytest.raises(MissionError) as e:
            load_mission(_write(tmp_path, text.replace(bad, expected)), skills)
        key = expected.split(":")[0] or "goal"
        assert e.value.problems[0].startswith(
            f"{tmp_path / 'm.yaml'}:13: tree.sequence.children[2].params.{key}: "
        ), e.value.problems


def _look_at(name: str, goal: str = "") -> py_trees.behaviour.Behaviour:
    """A skill with a ``goal`` that is not a member: not checked against the tower."""
    return py_trees.behaviours.Success(name)


def test_a_skill_built_in_code_refuses_what_its_parameters_exclude() -> None:
    from trusstouch.bt.route import create_climb_route
    from trusstouch.skills.errors import InputError

    assert create_climb_route(goal="h1.0", tolerance=0.5).name == "Climb route"
    with pytest.raises(InputError, match=r"tolerance: must be less than or equal to 0.5"):
        create_climb_route(goal="h1.0", tolerance=0.9)
    with pytest.raises(InputError, match=r"goal: String should have at least 1 character"):
        create_climb_route()
    with pytest.raises(InputError, match=r"confidence: must be a finite number"):
        create_climb_route(goal="h1.0", confidence=float("nan"))


# -- hostile files: bounded size, nesting and alias expansion, capped problem lists ---------

HEAD = "schema: trusstouch-mission/1\nmission: t\n"


def _laughs(levels: int, leaf: str = "{skill: recognise_bean}") -> str:
    """A tree of 10**levels leaves written in a few lines: each level is a sequence of ten
    aliases of the level below (YAML's "billion laughs")."""
    lines = [f"l0: &l0 {leaf}"]
    for n in range(1, levels + 1):
        kids = ", ".join([f"*l{n - 1}"] * 10)
        lines.append(f"l{n}: &l{n} {{sequence: {{memory: true, children: [{kids}]}}}}")
    return HEAD + "x: {" + ", ".join(lines) + "}\n" + f"tree: *l{levels}\n"


HUGE = HEAD + "#" * 2**20 + "\n"


def _trees(*trees: str) -> str:
    """A BT.CPP XML mission of BehaviorTrees ``L0``, ``L1``, ... whose main tree is L0."""
    body = "".join(
        f'<BehaviorTree ID="L{n}">{tree}</BehaviorTree>\n' for n, tree in enumerate(trees)
    )
    return f'<root BTCPP_format="4" main_tree_to_execute="L0">\n{body}</root>\n'


SUBTREES = '<SubTree ID="L{0}"/>' * 10
XML_LAUGHS = _trees(
    *[f"<Sequence>{SUBTREES.format(n + 1)}</Sequence>" for n in range(6)], "<Release/>"
)
"""Six levels of ten SubTrees of the level below: 10**6 releases in eight lines."""
XML_CHAIN = _trees(
    *["<Sequence>" * 10 + f'<SubTree ID="L{n + 1}"/>' + "</Sequence>" * 10 for n in range(30)],
    "<Release/>",
)
"""Thirty SubTrees, each ten sequences deep: 300 nested sequences."""
XML_HUGE = _trees("<Release/>") + "<!--" + "x" * 2**20 + "-->\n"


@pytest.mark.parametrize(
    ("suffix", "text", "expected"),
    [
        (
            ".yaml",
            HEAD + "tree: &t {sequence: {memory: true, children: [*t]}}\n",
            ":3: alias *t is inside the node it names (a recursive alias)",
        ),
        (".yaml", HEAD + "tree: " + "[" * 5000 + "]" * 5000 + "\n", ":3: nested more than 50 deep"),
        (".yaml", _laughs(9), ":3: more than 100000 nodes once aliases are expanded"),
        (
            ".yaml",
            HEAD + "a: &a [[1]]\nb: &b [*a, *a]\n" + "tree: " + "[" * 48 + "*b" + "]" * 48 + "\n",
            ":5: nested more than 50 deep",
        ),
        (".yaml", HUGE, f": cannot read: {len(HUGE)} bytes, more than the limit of 1048576"),
        (".yaml", HEAD + "description: café\n", ":3: cannot read: not UTF-8 text (byte 0xe9"),
        (".xml", XML_LAUGHS, ":8: more than 100000 nodes once SubTrees are inlined"),
        (".xml", XML_CHAIN, ":3: the tree is nested more than 50 deep"),
        (".xml", XML_HUGE, f": cannot read: {len(XML_HUGE)} bytes, more than"),
        (".xml", _trees('<Release name="café"/>'), ":2: cannot read: not UTF-8 text (byte 0xe9"),
        (
            ".xml",
            _trees(f'<RecogniseBeam budget="{"[" * 5000}{"]" * 5000}"/>'),
            ":2: tree.params.budget: must be a valid integer, unable to parse string as an "
            f"integer, got '{'[' * 37}...{']' * 38}'",
        ),
    ],
    ids=[
        *("recursive", "deep", "laughs", "deep-alias", "huge", "latin-1"),
        *("xml-laughs", "xml-chain", "xml-huge", "xml-latin-1", "xml-deep-value"),
    ],
)
def test_a_hostile_mission_file_is_one_clear_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], suffix: str, text: str, expected: str
) -> None:
    path = tmp_path / f"m{suffix}"
    path.write_bytes(text.encode("latin-1"))
    start = time.perf_counter()
    assert main(["mission", "validate", str(path)]) == 2
    # Not a speed target: an unbounded parse of these files takes minutes or never ends;
    # bounded, they are refused in well under a second (10 s leaves room for a busy machine).
    assert time.perf_counter() - start < 10.0
    [err] = capsys.readouterr().err.splitlines()
    assert err.startswith(f"trusstouch: error: {path}{expected}"), err


def test_ten_thousand_problems_are_cut_to_the_first_fifty(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _write(tmp_path, _laughs(4))
    with pytest.raises(MissionError) as e:
        load_mission(path)
    assert len(e.value.problems) == 10**4 + 1  # every leaf's skill, and the unknown key x
    assert main(["mission", "validate", str(path)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 51, err[-3:]
    assert "unknown skill 'recognise_bean'" in err[0]
    assert err[-1] == f"... and {10**4 + 1 - 50} more problems"
