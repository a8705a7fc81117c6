"""Missions as BehaviorTree.CPP v4 XML: export, import with FILE:LINE errors, the round trip
to YAML, BT.CPP's own parser (behaviortreepy) on every exported mission, and a tree written
by hand in BT.CPP's style run by our runner."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import behaviortreepy as btcpp
import pytest
import yaml
from lxml import etree

from trusstouch.bt.btcpp import OUT, export_mission, node_id
from trusstouch.bt.missions import MissionError, load_mission, registered_skills
from trusstouch.cli.compose import run_mission
from trusstouch.cli.main import main
from trusstouch.skills.model import TactileModel

MISSIONS = Path(__file__).resolve().parents[1] / "missions"
DATA = Path(__file__).parent / "data"
EXAMPLES = sorted(MISSIONS.glob("*.yaml"))
HANDWRITTEN = MISSIONS / "inspect_pair.xml"
SKILL_IDS = {node_id(s) for s in registered_skills()}


def _export(path: Path) -> str:
    return export_mission(load_mission(path).document.data, registered_skills())


def btcpp_tree(xml: str) -> Any:
    """The tree BT.CPP builds from ``xml``, with every skill standing in as a SubTree.

    behaviortreepy 0.1.4 registers a Python node without ports (see the test below), and
    BT.CPP refuses any attribute its registered node does not declare. A SubTree takes any
    attribute, so each skill becomes ``<SubTree ID="RecogniseBeam" .../>`` of a tree that
    succeeds: BT.CPP then parses the whole document, every attribute and every control
    node as written; the skills' ports are checked against the TreeNodesModel instead.
    """
    root = etree.fromstring(xml.encode())
    for element in root.iter():
        if element.tag in SKILL_IDS and element.getparent().tag != "TreeNodesModel":
            element.set("ID", str(element.tag))
            element.tag = "SubTree"
    for skill in sorted(SKILL_IDS):
        stand_in = etree.SubElement(root, "BehaviorTree", ID=skill)
        etree.SubElement(stand_in, "AlwaysSuccess")
    factory = btcpp.BehaviorTreeFactory()
    return factory.create_tree_from_text(etree.tostring(root).decode())


def test_behaviortreepy_cannot_declare_ports_of_python_nodes() -> None:
    """Why the skills stand in as SubTrees: the call that fails. When a release of
    behaviortreepy lets a Python node declare ports, this fails and the stand-in can go."""
    factory = btcpp.BehaviorTreeFactory()
    factory.register_simple_action("RecogniseBeam", lambda node: btcpp.NodeStatus.SUCCESS)
    xml = (
        '<root BTCPP_format="4"><BehaviorTree ID="M"><RecogniseBeam budget="8"/>'
        "</BehaviorTree></root>"
    )
    with pytest.raises(RuntimeError, match=r"port with name \[budget\].*providedPorts"):
        factory.create_tree_from_text(xml)


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_every_mission_survives_yaml_xml_yaml(path: Path, tmp_path: Path) -> None:
    xml = tmp_path / "m.xml"
    xml.write_text(_export(path))
    back = load_mission(xml)
    before = load_mission(path)
    assert back.document.data == before.document.data
    assert (back.name, back.world, back.start, back.faults) == (
        before.name,
        before.world,
        before.start,
        before.faults,
    )
    assert _export(xml) == xml.read_text()  # a fixed point


@pytest.mark.parametrize("path", [*EXAMPLES, HANDWRITTEN], ids=lambda p: p.name)
def test_bt_cpp_parses_and_ticks_every_mission(path: Path) -> None:
    xml = _export(path) if path.suffix == ".yaml" else path.read_text()
    tree = btcpp_tree(xml)
    assert tree.tick_while_running() == btcpp.NodeStatus.SUCCESS
    # What BT.CPP would check with real ports: each skill's attributes are its ports.
    exported = etree.fromstring(_export(path).encode())
    model = {a.get("ID"): a for a in exported.find("TreeNodesModel")}
    for element in exported.find("BehaviorTree").iter():
        if element.tag in SKILL_IDS:
            ports = {p.get("name") for p in model[element.tag]}
            assert set(element.attrib) - {"name"} <= ports, element.tag


def test_the_tree_nodes_model_describes_every_skill() -> None:
    root = etree.fromstring(_export(MISSIONS / "tower_inspection.yaml").encode())
    model = {a.get("ID"): a for a in root.find("TreeNodesModel")}
    assert set(model) == SKILL_IDS
    climb = {p.get("name"): p for p in model["ClimbToMember"]}
    assert climb["at"].attrib == {"name": "at", "type": "double", "default": "0.5"}
    assert climb["at"].text == ">= 0.0, <= 1.0"
    assert climb["budget"].get("type") == "int"
    assert climb[f"{OUT}member"].tag == "output_port"
    tree = root.find("BehaviorTree")
    assert root.get("main_tree_to_execute") == tree.get("ID") == "tower-inspection"
    assert tree[0].tag == "Sequence"  # memory: true


def test_export_command_and_a_tower_file_beside_the_mission(tmp_path: Path) -> None:
    out = tmp_path / "exported" / "short.xml"
    assert (
        main(["mission", "export", str(DATA / "short_tower_mission.yaml"), "--out", str(out)]) == 0
    )
    assert main(["mission", "validate", str(out)]) == 0  # its tower path still leads there
    back = tmp_path / "back.yaml"
    assert main(["mission", "export", str(out), "--format", "yaml", "--out", str(back)]) == 0
    original = yaml.safe_load((DATA / "short_tower_mission.yaml").read_text())
    again = yaml.safe_load(back.read_text())
    assert again["tree"] == original["tree"]
    assert (tmp_path / again["world"]["tower"]).resolve() == (DATA / "small_tower.yaml").resolve()


GOOD = """\
<root BTCPP_format="4" main_tree_to_execute="Main">
  <Trusstouch schema="trusstouch-mission/1">
    <World><Member member="T50x50x6" aoa_deg="180"/></World>
  </Trusstouch>
  <BehaviorTree ID="Main">
    <Sequence name="Inspect">
      <RecogniseBeam budget="8" out_member="{/inspection/member}"/>
      <SubTree ID="Tidy"/>
    </Sequence>
  </BehaviorTree>
  <BehaviorTree ID="Tidy">
    <ReactiveFallback><Release name="open"/></ReactiveFallback>
  </BehaviorTree>
</root>
"""


def test_a_subtree_is_inlined_and_reactive_means_without_memory(tmp_path: Path) -> None:
    path = tmp_path / "m.xml"
    path.write_text(GOOD)
    tree = load_mission(path).tree
    inspect = tree["sequence"]
    assert inspect["memory"] is True
    assert inspect["children"][0] == {
        "skill": "recognise_beam",
        "params": {"budget": 8},
        "remap": {"member": "/inspection/member"},
    }
    assert inspect["children"][1] == {
        "selector": {"memory": False, "children": [{"skill": "release", "name": "open"}]}
    }


@pytest.mark.parametrize(
    ("edit", "expected"),
    [
        (('budget="8"', 'budget="0"'), ":7: tree.sequence.children[0].params.budget: must be"),
        (('budget="8"', 'budjet="8"'), ":7: tree.sequence.children[0].params.budjet: not a"),
        (
            ('budget="8"', 'confidence=".nan"'),
            ":7: tree.sequence.children[0].params.confidence: must be a finite number",
        ),
        (
            ('<SubTree ID="Tidy"/>', '<Parallel success_count="1"><Release/></Parallel>'),
            ":8: tree.sequence.children[1]: Parallel: no equivalent in a trusstouch mission",
        ),
        (('ID="Tidy"/>', 'ID="Tidy" speed="{fast}"/>'), ":8: tree.sequence.children[1]: SubTree"),
        (('ID="Tidy"/>', 'ID="Tiddy"/>'), "no BehaviorTree of that ID; the file has ['Main', "),
        (('<Sequence name="Inspect">', '<Sequence name="Inspect" x="1">'), ":6: tree: Sequence"),
        (('aoa_deg="180"', 'aoa="180"'), ":3: world.members[0].aoa: unknown key"),
        (("trusstouch-mission/1", "mission/0"), ":2: schema: must be 'trusstouch-mission/1'"),
        (('main_tree_to_execute="Main"', 'main_tree_to_execute="Mian"'), ":1: main_tree"),
        (('BTCPP_format="4"', 'BTCPP_format="3"'), ":1: BTCPP_format must be \"4\", got '3'"),
        (("</Sequence>", "</Sequnce>"), ":9: not valid XML: Opening and ending tag mismatch"),
    ],
)
def test_xml_errors_name_file_line_and_key(
    tmp_path: Path, edit: tuple[str, str], expected: str
) -> None:
    path = tmp_path / "m.xml"
    path.write_text(GOOD.replace(*edit))
    with pytest.raises(MissionError) as e:
        load_mission(path)
    assert any(p.startswith(f"{path}:") and expected in p for p in e.value.problems), (
        e.value.problems
    )


def test_render_reads_xml(tmp_path: Path) -> None:
    out = tmp_path / "pair.dot"
    assert main(["mission", "render", str(HANDWRITTEN), "--out", str(out)]) == 0
    assert '"Recognise or let go"' in out.read_text()


def test_a_tree_written_in_bt_cpp_style_runs_in_our_runner(small_model: TactileModel) -> None:
    mission = load_mission(HANDWRITTEN)
    result = run_mission(mission, small_model, seed=0)
    assert result.status == "SUCCESS", result.reason
    assert result.results["/inspection/member_1"] == "L50x50x5"
    assert result.results["/inspection/member_2"] == "SHS50x50x4"


def test_a_load_testing_world_survives_yaml_xml_yaml(tmp_path: Path) -> None:
    source = Path(__file__).parents[1] / "missions" / "tower_inspection.yaml"
    yaml_file = tmp_path / "m.yaml"
    yaml_file.write_text(source.read_text().replace("world:\n", "world:\n  load_test: true\n", 1))
    xml = tmp_path / "m.xml"
    xml.write_text(_export(yaml_file))
    assert 'load_test="true"' in xml.read_text()
    assert load_mission(xml).load_test
    assert load_mission(xml).document.data == load_mission(yaml_file).document.data
