"""Missions as BehaviorTree.CPP v4 XML, for the tools of that world (Groot2, Nav2's habits).

    <root BTCPP_format="4" main_tree_to_execute="inspect-one">
      <Trusstouch schema="trusstouch-mission/1" description="...">
        <World><Member member="L50x50x5" aoa_deg="40"/></World>
        <!-- or <World tower="default" load_test="true"><Start member=.. at=..
             angle_deg=../></World> -->
      </Trusstouch>
      <BehaviorTree ID="inspect-one">
        <Sequence name="Inspect">
          <RecogniseBeam budget="8" out_member="{/inspection/member}"/>
        </Sequence>
      </BehaviorTree>
      <TreeNodesModel>...every registered skill and its ports...</TreeNodesModel>
    </root>

A sequence or selector with memory is BT.CPP's ``Sequence`` / ``Fallback`` (a running child
is resumed, a finished one is not ticked again until the composite starts over); without
memory it is ``ReactiveSequence`` / ``ReactiveFallback``. A skill is an action whose ID is
its name in CamelCase, its parameters input ports and its remapped results output ports
``out_<key>`` bound to ``{blackboard key}``. The world, which BT.CPP has no place for, is
the ``Trusstouch`` element (BT.CPP skips elements it does not know). On import, a
``SubTree`` (without remapping) is inlined; a node with no equivalent here is refused by
name. The document read from XML is the same as the YAML file's, with the line of every
element, so both are validated by one model with the same ``FILE:LINE: key: message``, and
bounded the same way: the file's size, the document's nesting and its node count once
SubTrees are inlined (a SubTree used ten times in a tree used ten times ... is XML's
"billion laughs"); lxml's parser resolves no entity and keeps libxml2's own limits.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import yaml
from lxml import etree

from trusstouch.bt.behaviours import RESULTS
from trusstouch.bt.params import params_model
from trusstouch.skills.schema import (
    MAX_NESTING,
    MAX_NODES,
    Document,
    Loc,
    SchemaError,
    check_size,
    dotted,
    plain_type,
    read_source,
)

SCHEMA = "trusstouch-mission/1"
CONTROLS: dict[tuple[str, bool], str] = {
    ("sequence", True): "Sequence",
    ("sequence", False): "ReactiveSequence",
    ("selector", True): "Fallback",
    ("selector", False): "ReactiveFallback",
}
"""(composite, memory) -> the BT.CPP control node that behaves the same."""
KINDS = {xml: kind for kind, xml in CONTROLS.items()}
OUT = "out_"
MAX_DEPTH = 32
"""How deep SubTrees may nest (deeper is taken for a SubTree that includes itself)."""
PORT_TYPES = {float: "double", int: "int", bool: "bool", str: "std::string"}
SCALARS = {f"tag:yaml.org,2002:{t}" for t in ("bool", "int", "float")}
"""The YAML tags an attribute's text is read as."""
_RESOLVER = yaml.resolver.Resolver()
BOUNDS = {"ge": ">=", "gt": ">", "le": "<=", "lt": "<", "min_length": "length >="}
"""How a parameter's constraints read in a port's description."""


def node_id(skill: str) -> str:
    """A skill's BT.CPP node ID: ``climb_to_member`` -> ``ClimbToMember``."""
    return "".join(part.capitalize() for part in skill.split("_"))


# -- export -------------------------------------------------------------------------------


def _text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, int | str):
        return str(value)
    raise SchemaError(f"a value BT.CPP XML cannot hold: {value!r}")


def _attrs(element: etree._Element, values: Mapping[str, Any]) -> None:
    for key, value in values.items():
        element.set(key, _text(value))


def _export_node(node: Mapping[str, Any], parent: etree._Element) -> None:
    for kind in ("sequence", "selector"):
        if kind in node:
            body = node[kind]
            element = etree.SubElement(parent, CONTROLS[kind, bool(body["memory"])])
            if "name" in body:
                element.set("name", str(body["name"]))
            for child in body["children"]:
                _export_node(child, element)
            return
    element = etree.SubElement(parent, node_id(str(node["skill"])))
    if "name" in node:
        element.set("name", str(node["name"]))
    _attrs(element, node.get("params") or {})
    for key, target in (node.get("remap") or {}).items():
        element.set(f"{OUT}{key}", f"{{{target}}}")


def export_mission(data: Mapping[str, Any], skills: Mapping[str, Callable[..., Any]]) -> str:
    """The BT.CPP v4 XML of a validated mission document (``Mission.document.data``)."""
    name = str(data["mission"])
    root = etree.Element("root", BTCPP_format="4", main_tree_to_execute=name)
    own = etree.SubElement(root, "Trusstouch", schema=SCHEMA)
    if data.get("description"):
        own.set("description", str(data["description"]))
    world = data.get("world")
    if world is not None:
        element = etree.SubElement(own, "World")
        for m in world.get("members") or []:
            _attrs(etree.SubElement(element, "Member"), m)
        if "tower" in world:
            element.set("tower", str(world["tower"]))
            if "load_test" in world:
                element.set("load_test", str(world["load_test"]).lower())
            _attrs(etree.SubElement(element, "Start"), world["start"])
            if world.get("faults"):
                _attrs(etree.SubElement(element, "Faults"), world["faults"])
    tree = etree.SubElement(root, "BehaviorTree", ID=name)
    _export_node(data["tree"], tree)
    root.append(tree_nodes_model(skills))
    etree.indent(root, space="  ")
    return etree.tostring(root, encoding="unicode") + "\n"


def _port_type(annotation: Any) -> str:
    t = plain_type(annotation)
    return PORT_TYPES.get(t, "std::string") if isinstance(t, type) else "std::string"


def tree_nodes_model(skills: Mapping[str, Callable[..., Any]]) -> etree._Element:
    """``<TreeNodesModel>``: every skill as an action with its parameters' input ports
    (type, default, bounds) and its results' output ports."""
    model = etree.Element("TreeNodesModel")
    for skill in sorted(skills):
        action = etree.SubElement(model, "Action", ID=node_id(skill))
        for name, field in params_model(skills[skill]).model_fields.items():
            port = etree.SubElement(action, "input_port", name=name)
            port.set("type", _port_type(field.annotation))
            if not field.is_required() and field.default is not None:
                port.set("default", _text(field.default))
            bounds = [
                f"{sign} {getattr(m, k)}"
                for m in field.metadata
                for k, sign in BOUNDS.items()
                if getattr(m, k, None) is not None
            ]
            if bounds:
                port.text = ", ".join(bounds)
        for key in RESULTS:
            port = etree.SubElement(action, "output_port", name=f"{OUT}{key}")
            port.text = f"the recognition's {key}, copied to this key on success"
    return model


# -- import -------------------------------------------------------------------------------


def _attrib(element: etree._Element) -> dict[str, str]:
    return {str(k): str(v) for k, v in element.attrib.items()}


def _line(element: etree._Element) -> int:
    line = element.sourceline
    return line if isinstance(line, int) else 1


def _elements(parent: etree._Element) -> list[etree._Element]:
    """The child elements (not comments or processing instructions)."""
    return [c for c in parent if isinstance(c.tag, str)]


class _Reader:
    """Builds the mission document of a BT.CPP XML file, with the line of every key."""

    def __init__(
        self,
        source: str,
        skills: Mapping[str, Callable[..., Any]],
        error: Callable[[list[str]], Exception],
    ) -> None:
        self.source = source
        self.error = error
        self.nodes = 0
        """Tree nodes built so far, SubTrees inlined."""
        self.skills = {node_id(s): s for s in skills}
        self.factories = skills
        self.lines: dict[Loc, int] = {}
        self.problems: list[str] = []
        self.trees: dict[str, etree._Element] = {}

    def refuse(self, element: etree._Element, loc: Loc, msg: str) -> None:
        self.problems.append(f"{self.source}:{_line(element)}: {dotted(loc)}: {msg}")

    def mark(self, loc: Loc, element: etree._Element) -> None:
        self.lines[loc] = _line(element)

    @staticmethod
    def value(text: str, annotation: Any) -> Any:
        """An attribute's value as the YAML file would give it: a number or a boolean where
        YAML's resolver reads one (so nothing else is parsed), otherwise, and where a name
        is meant, the text."""
        if plain_type(annotation) is str:
            return text
        tag = _RESOLVER.resolve(yaml.ScalarNode, text.strip(), (True, False))  # type: ignore[no-untyped-call]
        return yaml.safe_load(text) if tag in SCALARS else text

    def node(self, element: etree._Element, loc: Loc, depth: int) -> dict[str, Any] | None:
        self.nodes += 1
        if len(loc) > MAX_NESTING or self.nodes > MAX_NODES:
            why = (
                f"the tree is nested more than {MAX_NESTING} deep"
                if len(loc) > MAX_NESTING
                else f"more than {MAX_NODES} nodes once SubTrees are inlined"
            )
            raise self.error([f"{self.source}:{_line(element)}: {why}"])
        self.mark(loc, element)
        tag, attrib = str(element.tag), _attrib(element)
        if tag == "SubTree":
            return self.subtree(element, loc, depth)
        if tag in KINDS:
            kind, memory = KINDS[tag]
            self.mark((*loc, kind), element)
            extra = sorted(set(attrib) - {"name"})
            if extra:
                self.refuse(element, loc, f"{tag} takes only a name, got {extra}")
            body: dict[str, Any] = {} if "name" not in attrib else {"name": attrib["name"]}
            body["memory"] = memory
            built = [
                self.node(child, (*loc, kind, "children", i), depth)
                for i, child in enumerate(_elements(element))
            ]
            body["children"] = [b for b in built if b is not None]
            return {kind: body}
        skill = self.skills.get(tag)
        if skill is None:
            known = [*KINDS, "SubTree", *sorted(self.skills)]
            self.refuse(
                element, loc, f"{tag}: no equivalent in a trusstouch mission; known: {known}"
            )
            return None
        return self.skill(skill, element, attrib, loc)

    def skill(
        self, skill: str, element: etree._Element, attrib: dict[str, str], loc: Loc
    ) -> dict[str, Any]:
        node: dict[str, Any] = {"skill": skill}
        fields = params_model(self.factories[skill]).model_fields
        params: dict[str, Any] = {}
        remap: dict[str, str] = {}
        for key, text in attrib.items():
            if key == "name":
                node["name"] = text
            elif key.startswith(OUT) and text.startswith("{") and text.endswith("}"):
                remap[key.removeprefix(OUT)] = text[1:-1]
                self.mark((*loc, "remap", key.removeprefix(OUT)), element)
            else:
                field = fields.get(key)
                params[key] = self.value(text, None if field is None else field.annotation)
                self.mark((*loc, "params", key), element)
        if params:
            node["params"] = params
        if remap:
            node["remap"] = remap
        return node

    def subtree(self, element: etree._Element, loc: Loc, depth: int) -> dict[str, Any] | None:
        attrib = _attrib(element)
        ref = attrib.get("ID", "")
        extra = sorted(set(attrib) - {"ID", "name", "_autoremap"})
        target = self.trees.get(ref)
        if extra:
            self.refuse(
                element, loc, f"SubTree {ref}: remapping ports is not supported, got {extra}"
            )
        elif target is None:
            have = sorted(self.trees)
            self.refuse(
                element, loc, f"SubTree {ref!r}: no BehaviorTree of that ID; the file has {have}"
            )
        elif depth >= MAX_DEPTH:
            self.refuse(
                element, loc, f"SubTree {ref!r}: nested more than {MAX_DEPTH} deep (a loop?)"
            )
        else:
            return self.root_of(target, loc, depth + 1)
        return None

    def root_of(self, tree: etree._Element, loc: Loc, depth: int) -> dict[str, Any] | None:
        children = _elements(tree)
        if len(children) != 1:
            ref = tree.get("ID")
            self.refuse(
                tree, loc, f"BehaviorTree {ref!r} needs exactly one root node, has {len(children)}"
            )
            return None
        return self.node(children[0], loc, depth)

    def world(self, element: etree._Element) -> dict[str, Any]:
        self.mark(("world",), element)
        world: dict[str, Any] = {}
        if "tower" in element.attrib:
            world["tower"] = str(element.get("tower"))
        if "load_test" in element.attrib:
            world["load_test"] = self.value(str(element.get("load_test")), None)
        members: list[dict[str, Any]] = []
        for child in _elements(element):
            key = {"Member": "members", "Start": "start", "Faults": "faults"}.get(str(child.tag))
            if key is None:
                self.refuse(child, ("world",), f"{child.tag}: World holds Member, Start and Faults")
                continue
            at: Loc = ("world", "members", len(members)) if key == "members" else ("world", key)
            values = {
                k: self.value(v, str if k == "member" else None) for k, v in _attrib(child).items()
            }
            self.mark(at, child)
            for k in values:
                self.mark((*at, k), child)
            if key == "members":
                members.append(values)
            else:
                world[key] = values
        if members:
            world["members"] = members
        return world


def read_mission_xml(
    text: str,
    source: str,
    skills: Mapping[str, Callable[..., Any]],
    error: Callable[[list[str]], Exception] = SchemaError,
) -> Document:
    """The mission document of a BT.CPP v4 XML text, with the line of every key."""
    check_size(text, source, error)
    parser = etree.XMLParser(resolve_entities=False, no_network=True, remove_comments=True)
    try:
        root = etree.fromstring(text.encode(), parser)
    except etree.XMLSyntaxError as e:
        raise error([f"{source}:{e.lineno}: not valid XML: {e.msg}"]) from None
    where = f"{source}:{_line(root)}"
    if root.tag != "root":
        raise error([f"{where}: not BT.CPP XML: the document element is <{root.tag}>, not <root>"])
    if root.get("BTCPP_format") != "4":
        raise error([f'{where}: BTCPP_format must be "4", got {root.get("BTCPP_format")!r}'])
    reader = _Reader(source, skills, error)
    reader.lines[()] = _line(root)
    reader.trees = {str(t.get("ID", "")): t for t in root.iterchildren("BehaviorTree")}
    main = root.get("main_tree_to_execute") or (
        next(iter(reader.trees)) if len(reader.trees) == 1 else None
    )
    if main is None or main not in reader.trees:
        trees = sorted(reader.trees)
        raise error([f"{where}: main_tree_to_execute: the ID of one of the BehaviorTrees {trees}"])
    data: dict[str, Any] = {"schema": SCHEMA}
    own = root.find("Trusstouch")
    if own is not None:
        reader.mark(("schema",), own)
        data.update({k: v for k, v in _attrib(own).items() if k in ("schema", "description")})
        world = own.find("World")
        if world is not None:
            data["world"] = reader.world(world)
    data["mission"] = str(main)
    reader.mark(("mission",), reader.trees[main])
    data["tree"] = reader.root_of(reader.trees[main], ("tree",), 0)
    if reader.problems:
        raise error(reader.problems)
    return Document(source, data, reader.lines)


def load_mission_xml(
    path: str | Path,
    skills: Mapping[str, Callable[..., Any]],
    error: Callable[[list[str]], Exception] = SchemaError,
) -> Document:
    """The mission document of a BT.CPP XML file; a file that cannot be read raises
    ``error`` naming it."""
    return read_mission_xml(read_source(path, error), str(path), skills, error)
