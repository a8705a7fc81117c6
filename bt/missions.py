"""Mission files: YAML inspection trees composed from registered skills.

    schema: trusstouch-mission/1
    mission: inspect-one
    world:                      # the embedded simulator: members in order, starting AoAs
      members: [{member: L50x50x5, aoa_deg: 40}]
      # or a tower to climb: tower: default (or a file), start: {member, at, angle_deg},
      # and faults to inject into the robot's grasps: faults: {dead_fsr: 3, after_grasps: 4}
    tree:
      sequence:                 # or selector; memory is required, as in py_trees 2
        name: Inspect
        memory: true
        children:
          - skill: recognise_beam
            params: {budget: 8}
            remap: {member: /inspection/member}

Skills are the entry points of the group ``trusstouch.skills``: a factory taking ``name``
and keyword parameters and returning a behaviour. ``remap`` copies a skill's results
(``/recognise_beam/<key>``) to the mission's own keys after it succeeds.
Validation errors name the file, the line and the key. What needs the world itself (the
tower's member names) is checked by the caller that loads it, with :func:`unknown_members`.
"""

from __future__ import annotations

import difflib
import inspect
from collections.abc import Callable, Collection
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

import py_trees
import yaml
from py_trees.common import Access, Status

from trusstouch.bt.behaviours import NAMESPACE
from trusstouch.bt.params import param_problems
from trusstouch.skills.errors import InputError

SCHEMA = "trusstouch-mission/1"
GROUP = "trusstouch.skills"
COMPOSITES = ("sequence", "selector")
ROUTE_SKILLS = {"climb_to_member": "member", "climb_route": "goal"}
"""The skills that take the robot to a member, and the parameter naming it."""
FAULTS: dict[str, type] = {"dead_fsr": int, "slip": bool, "silent": bool, "after_grasps": int}
"""``world.faults``: the fields of ``sim.climber.ClimberFaults`` and their types."""


class MissionError(InputError):
    """A mission file that does not validate; ``problems`` holds one line per problem."""

    def __init__(self, problems: list[str]) -> None:
        super().__init__("\n".join(problems))
        self.problems = problems


def registered_skills() -> dict[str, Callable[..., py_trees.behaviour.Behaviour]]:
    """Skill name -> factory, from the installed packages' entry points."""
    return {ep.name: ep.load() for ep in entry_points(group=GROUP)}


@dataclass(frozen=True)
class WorldMember:
    member: str
    aoa_deg: float


@dataclass(frozen=True)
class ClimbStart:
    """Where the climbing robot starts: held at ``at`` along ``member``, approached at frame
    angle ``angle_deg``."""

    member: str
    at: float
    angle_deg: float


@dataclass(frozen=True)
class Mission:
    name: str
    description: str
    world: tuple[WorldMember, ...]
    tree: dict[str, Any]
    source: str
    tower: str | None = None
    """A tower description file (relative to the mission file), or "default"."""
    start: ClimbStart | None = None
    faults: dict[str, int | bool] = field(default_factory=dict)
    """Faults to inject into the simulated robot's grasps (:data:`FAULTS`)."""
    lines: dict[str, int] = field(default_factory=dict)
    """The file's line of every key path (``world.start.member``, ``tree.sequence...``)."""

    def problem(self, key: str, msg: str) -> str:
        """A ``FILE:LINE: key: message`` line, at ``key``'s line (or its nearest parent's)."""
        path = key
        while path not in self.lines and "." in path:
            path = path.rsplit(".", 1)[0]
        return f"{self.source}:{self.lines.get(path, 1)}: {key}: {msg}"

    def tower_path(self) -> Path | None:
        """The tower description file; None for the packaged one."""
        if self.tower is None or self.tower == "default":
            return None
        return Path(self.source).parent / self.tower


@dataclass(frozen=True)
class RouteTarget:
    """A member the mission names for the robot to reach; ``key`` is its path in the file."""

    key: str
    skill: str
    member: str
    at: float | None


def fault_problem(name: str, value: object) -> str | None:
    """Why ``value`` is not a valid ``name`` fault, or None."""
    kind = FAULTS.get(name)
    if kind is None:
        return f"unknown fault; expected one of {sorted(FAULTS)}"
    if kind is bool and not isinstance(value, bool):
        return "must be true or false"
    if kind is int and (isinstance(value, bool) or not isinstance(value, int) or value < 0):
        return "must be an integer >= 0"
    return None


def parse_fault(text: str) -> tuple[str, int | bool]:
    """A ``--fault`` option: ``name=value`` (``slip`` alone means ``slip=true``).

    Raises:
        ValueError: naming the option and the problem.
    """
    name, sep, raw = text.partition("=")
    value: Any = yaml.safe_load(raw) if sep else (True if FAULTS.get(name) is bool else None)
    problem = fault_problem(name, value)
    if problem is not None:
        raise InputError(f"--fault {text}: {name}: {problem}")
    return name, value


def _scalar(node: yaml.Node) -> Any:
    """The value ``yaml.safe_load`` gives a scalar node."""
    return yaml.safe_load(yaml.serialize(node))


def _lines(node: yaml.Node, key: str, out: dict[str, int]) -> dict[str, int]:
    """Every key path under ``node`` -> its line (1-based)."""
    if isinstance(node, yaml.MappingNode):
        for k, v in node.value:
            path = f"{key}.{k.value}" if key else str(k.value)
            out[path] = k.start_mark.line + 1
            _lines(v, path, out)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            out[f"{key}[{i}]"] = item.start_mark.line + 1
            _lines(item, f"{key}[{i}]", out)
    return out


class _Validator:
    def __init__(self, source: str, skills: dict[str, Callable[..., Any]]) -> None:
        self.source = source
        self.skills = skills
        self.problems: list[str] = []

    def err(self, node: yaml.Node, key: str, msg: str) -> None:
        self.problems.append(f"{self.source}:{node.start_mark.line + 1}: {key}: {msg}")

    @staticmethod
    def items(node: yaml.MappingNode) -> dict[str, tuple[yaml.Node, yaml.Node]]:
        return {str(k.value): (k, v) for k, v in node.value}

    def mapping(self, node: yaml.Node, key: str) -> dict[str, tuple[yaml.Node, yaml.Node]] | None:
        if not isinstance(node, yaml.MappingNode):
            self.err(node, key, "expected a mapping")
            return None
        return self.items(node)

    def number(
        self,
        node: yaml.Node,
        key: str,
        bounds: tuple[float, float] | None = None,
        open_low: bool = False,
    ) -> None:
        """A number, within ``bounds`` ([low, high], or (low, high] when ``open_low``)."""
        v = _scalar(node) if isinstance(node, yaml.ScalarNode) else None
        if isinstance(v, bool) or not isinstance(v, int | float):
            ok = False
        elif bounds is None:
            ok = True
        else:
            low, high = bounds
            ok = (low < v if open_low else low <= v) and v <= high
        if not ok:
            within = (
                ""
                if bounds is None
                else f" in {'(' if open_low else '['}{bounds[0]:g}, {bounds[1]:g}]"
            )
            self.err(node, key, f"must be a number{within}")

    def unknown(
        self, fields: dict[str, tuple[yaml.Node, yaml.Node]], allowed: set[str], key: str
    ) -> None:
        for name, (k, _) in fields.items():
            if name not in allowed:
                self.err(k, f"{key}.{name}", f"unknown key; expected one of {sorted(allowed)}")

    def tree(self, node: yaml.Node, key: str) -> None:
        fields = self.mapping(node, key)
        if fields is None:
            return
        kinds = [k for k in (*COMPOSITES, "skill") if k in fields]
        if len(kinds) != 1:
            self.err(node, key, f"a node is exactly one of {[*COMPOSITES, 'skill']}")
            return
        kind = kinds[0]
        if kind == "skill":
            self.skill(node, fields, key)
            return
        self.unknown(fields, {kind}, key)
        body = self.mapping(fields[kind][1], f"{key}.{kind}")
        if body is None:
            return
        self.unknown(body, {"name", "memory", "children"}, f"{key}.{kind}")
        if "memory" not in body:
            self.err(fields[kind][0], f"{key}.{kind}.memory", "required (true or false)")
        elif body["memory"][1].tag != "tag:yaml.org,2002:bool":
            self.err(body["memory"][1], f"{key}.{kind}.memory", "must be true or false")
        children = body.get("children")
        if (
            children is None
            or not isinstance(children[1], yaml.SequenceNode)
            or not children[1].value
        ):
            self.err(fields[kind][0], f"{key}.{kind}.children", "a non-empty list is required")
            return
        for i, child in enumerate(children[1].value):
            self.tree(child, f"{key}.{kind}.children[{i}]")

    def skill(
        self, node: yaml.Node, fields: dict[str, tuple[yaml.Node, yaml.Node]], key: str
    ) -> None:
        self.unknown(fields, {"skill", "name", "params", "remap"}, key)
        v = fields["skill"][1]
        factory = self.skills.get(str(v.value))
        if factory is None:
            self.err(
                v, f"{key}.skill", f"unknown skill {v.value!r}; registered: {sorted(self.skills)}"
            )
            return
        accepted = set(inspect.signature(factory).parameters) - {"name"}
        if "params" in fields:
            params = self.mapping(fields["params"][1], f"{key}.params")
            values: dict[str, Any] = {}
            for name, (pk, pv) in (params or {}).items():
                if name not in accepted:
                    self.err(
                        pk, f"{key}.params.{name}", f"skill {v.value!r} takes {sorted(accepted)}"
                    )
                elif not isinstance(pv, yaml.ScalarNode):
                    self.err(pv, f"{key}.params.{name}", "must be a single value")
                else:
                    values[name] = _scalar(pv)
            # The values the skill's own parameter model refuses, each at its line.
            named = params or {}
            found = [
                (named[name][1] if name in named else fields["params"][1], name, msg)
                for name, msg in param_problems(inspect.unwrap(factory), values)
            ]
            for at, name, msg in sorted(found, key=lambda f: f[0].start_mark.line):
                self.err(at, f"{key}.params.{name}", msg)
        target = ROUTE_SKILLS.get(str(v.value))
        given = fields.get("params", (None, None))[1]
        if target is not None and not (
            isinstance(given, yaml.MappingNode) and target in self.items(given)
        ):
            self.err(node, f"{key}.params.{target}", "required: the member to reach")
        if "remap" in fields:
            remap = self.mapping(fields["remap"][1], f"{key}.remap")
            for name, (_, rv) in (remap or {}).items():
                if not str(rv.value).startswith("/"):
                    self.err(rv, f"{key}.remap.{name}", "the target must be an absolute key (/...)")

    def world(self, node: yaml.Node) -> None:
        fields = self.mapping(node, "world")
        if fields is None:
            return
        self.unknown(fields, {"members", "tower", "start", "faults"}, "world")
        if ("members" in fields) == ("tower" in fields):
            self.err(node, "world", "give either members (a row) or a tower and a start")
            return
        if "tower" in fields:
            self.tower(node, fields)
            return
        if "faults" in fields:
            self.err(fields["faults"][0], "world.faults", "faults are for a tower's robot")
        members = fields["members"]
        if not isinstance(members[1], yaml.SequenceNode):
            self.err(node, "world.members", "a list of {member, aoa_deg} is required")
            return
        for i, m in enumerate(members[1].value):
            entry = self.mapping(m, f"world.members[{i}]")
            if entry is None:
                continue
            self.unknown(entry, {"member", "aoa_deg"}, f"world.members[{i}]")
            for req in ("member", "aoa_deg"):
                if req not in entry:
                    self.err(m, f"world.members[{i}].{req}", "required")

    def tower(self, node: yaml.Node, fields: dict[str, tuple[yaml.Node, yaml.Node]]) -> None:
        if not isinstance(fields["tower"][1], yaml.ScalarNode):
            self.err(fields["tower"][1], "world.tower", "a tower description file or 'default'")
        if "start" not in fields:
            self.err(node, "world.start", "required with a tower: {member, at, angle_deg}")
            return
        start = self.mapping(fields["start"][1], "world.start")
        if start is None:
            return
        self.unknown(start, {"member", "at", "angle_deg"}, "world.start")
        for req in ("member", "at", "angle_deg"):
            if req not in start:
                self.err(fields["start"][1], f"world.start.{req}", "required")
        if "at" in start:
            self.number(start["at"][1], "world.start.at", (0.0, 1.0))
        if "angle_deg" in start:
            self.number(start["angle_deg"][1], "world.start.angle_deg")
        if "faults" in fields:
            self.faults(fields["faults"][1])

    def faults(self, node: yaml.Node) -> None:
        for name, (k, v) in (self.mapping(node, "world.faults") or {}).items():
            problem = (
                fault_problem(name, _scalar(v))
                if isinstance(v, yaml.ScalarNode)
                else "must be a single value"
            )
            if problem is not None:
                self.err(k, f"world.faults.{name}", problem)


def load_mission(path: str | Path, skills: dict[str, Callable[..., Any]] | None = None) -> Mission:
    """Read and validate a mission file; :class:`MissionError` lists every problem."""
    source = str(path)
    try:
        text = Path(path).read_text()
    except OSError as e:
        raise MissionError([f"{source}: cannot read: {e.strerror}"]) from e
    try:
        root = yaml.compose(text)
    except yaml.YAMLError as e:
        raise MissionError([f"{source}: not valid YAML: {e}"]) from e
    v = _Validator(source, registered_skills() if skills is None else skills)
    if root is None:
        raise MissionError([f"{source}: empty file"])
    fields = v.mapping(root, "(top)")
    if fields is not None:
        v.unknown(fields, {"schema", "mission", "description", "world", "tree"}, "(top)")
        schema = fields.get("schema")
        if schema is None or schema[1].value != SCHEMA:
            v.err(root if schema is None else schema[1], "schema", f"must be {SCHEMA!r}")
        if "mission" not in fields:
            v.err(root, "mission", "a mission name is required")
        if "tree" not in fields:
            v.err(root, "tree", "required")
        else:
            v.tree(fields["tree"][1], "tree")
        if "world" in fields:
            v.world(fields["world"][1])
    if v.problems:
        raise MissionError(v.problems)
    doc = yaml.safe_load(text)
    spec = doc.get("world") or {}
    world = tuple(
        WorldMember(str(m["member"]), float(m["aoa_deg"])) for m in spec.get("members", [])
    )
    start = spec.get("start")
    climb = (
        None
        if start is None
        else ClimbStart(str(start["member"]), float(start["at"]), float(start["angle_deg"]))
    )
    tower = None if "tower" not in spec else str(spec["tower"])
    return Mission(
        str(doc["mission"]),
        str(doc.get("description", "")),
        world,
        doc["tree"],
        source,
        tower,
        climb,
        dict(spec.get("faults") or {}),
        _lines(root, "", {}),
    )


def route_targets(mission: Mission) -> list[RouteTarget]:
    """The members the mission names for the robot to reach, in tree order (the ``member``
    of every climb_to_member, the ``goal`` of every climb_route)."""
    out: list[RouteTarget] = []

    def walk(node: dict[str, Any], key: str) -> None:
        for kind in COMPOSITES:
            if kind in node:
                for i, child in enumerate(node[kind]["children"]):
                    walk(child, f"{key}.{kind}.children[{i}]")
                return
        skill = str(node["skill"])
        param = ROUTE_SKILLS.get(skill)
        params = node.get("params") or {}
        if param is not None:
            at = params.get("at")
            out.append(
                RouteTarget(
                    f"{key}.params.{param}",
                    skill,
                    str(params[param]),
                    None if at is None else float(at),
                )
            )

    walk(mission.tree, "tree")
    return out


def unknown_members(mission: Mission, members: Collection[str], tower: str) -> list[str]:
    """One ``FILE:LINE: key: message`` line for each member the mission names (the start,
    every route target) that ``members`` (the names of the tower ``tower``) lacks."""
    named = [(t.key, t.member) for t in route_targets(mission)]
    if mission.start is not None:
        named.insert(0, ("world.start.member", mission.start.member))
    problems = []
    for key, name in named:
        if name in members:
            continue
        close = difflib.get_close_matches(name, members, n=3, cutoff=0.6)
        hint = f"did you mean {', '.join(close)}?" if close else f"it has {', '.join(members)}"
        problems.append(mission.problem(key, f"tower {tower!r} has no member {name!r}; {hint}"))
    return problems


class RemapResults(py_trees.behaviour.Behaviour):
    """Copy a skill's results to the mission's keys."""

    def __init__(self, name: str, remap: dict[str, str]) -> None:
        super().__init__(name)
        self.remap = remap
        self.bb = self.attach_blackboard_client(name=name)
        for src, dst in remap.items():
            self.bb.register_key(f"{NAMESPACE}/{src}", access=Access.READ)
            self.bb.register_key(dst, access=Access.WRITE)

    def update(self) -> Status:
        for src, dst in self.remap.items():
            self.bb.set(dst, self.bb.get(f"{NAMESPACE}/{src}"))
        self.feedback_message = ", ".join(f"{s} -> {d}" for s, d in self.remap.items())
        return Status.SUCCESS


def _looking_ahead(node: dict[str, Any], after: dict[str, Any]) -> dict[str, Any]:
    """A ``climb_to_member`` followed in its sequence by another looks ahead to it: it is
    given ``then`` (and ``then_at``) unless the mission gives them."""
    params = node.get("params") or {}
    following = after.get("params") or {}
    if (
        node.get("skill") != "climb_to_member"
        or after.get("skill") != "climb_to_member"
        or "then" in params
        or "member" not in following
    ):
        return node
    ahead = {"then": following["member"], "then_at": following.get("at", 0.5)}
    return {**node, "params": {**params, **ahead}}


def build_tree(
    mission: Mission, skills: dict[str, Callable[..., Any]] | None = None
) -> py_trees.behaviour.Behaviour:
    """The mission's behaviour tree (the file must have been validated)."""
    skills = registered_skills() if skills is None else skills
    counter = iter(range(1, 10**6))

    def build(node: dict[str, Any]) -> py_trees.behaviour.Behaviour:
        for kind, cls in (
            ("sequence", py_trees.composites.Sequence),
            ("selector", py_trees.composites.Selector),
        ):
            if kind in node:
                body = node[kind]
                name = str(body.get("name", f"{kind} {next(counter)}"))
                children = body["children"]
                if kind == "sequence":
                    nexts = [*children[1:], {}]
                    children = [_looking_ahead(c, n) for c, n in zip(children, nexts, strict=True)]
                return cls(name, memory=bool(body["memory"]), children=[build(c) for c in children])
        skill = str(node["skill"])
        name = str(node.get("name", skill))
        behaviour: py_trees.behaviour.Behaviour = skills[skill](
            name=name, **(node.get("params") or {})
        )
        remap = {str(k): str(v) for k, v in (node.get("remap") or {}).items()}
        if not remap:
            return behaviour
        return py_trees.composites.Sequence(
            f"{name} + results",
            memory=True,
            children=[behaviour, RemapResults(f"{name}: remap", remap)],
        )

    return build(mission.tree)
