"""Mission files: YAML inspection trees composed from registered skills.

    schema: trusstouch-mission/1
    mission: inspect-one
    world:                      # the embedded simulator: members in order, starting AoAs
      members: [{member: L50x50x5, aoa_deg: 40}]
      # or a tower to climb: tower: default (or a file), start: {member, at, angle_deg},
      # faults to inject into the robot's grasps: faults: {dead_fsr: 3, after_grasps: 4},
      # and load_test: true to load-test each new grasp before the other gripper opens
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
from typing import Annotated, Any, Literal

import py_trees
import pydantic
import yaml
from py_trees.common import Access, Status
from pydantic import (
    AfterValidator,
    Discriminator,
    Field,
    StrictBool,
    StrictInt,
    Tag,
    ValidationInfo,
    field_validator,
)

from trusstouch.bt.behaviours import NAMESPACE
from trusstouch.bt.blackboard import scoped
from trusstouch.bt.btcpp import SCHEMA, load_mission_xml
from trusstouch.bt.params import param_problems
from trusstouch.skills.errors import InputError
from trusstouch.skills.schema import (
    Document,
    Loc,
    SchemaError,
    Strict,
    expect_schema,
    load_yaml,
    message,
    validate,
)

GROUP = "trusstouch.skills"
COMPOSITES = ("sequence", "selector")
ROUTE_SKILLS = {"climb_to_member": "member", "climb_route": "goal"}
"""The skills that take the robot to a member, and the parameter naming it."""


class MissionError(SchemaError):
    """A mission file that does not validate; ``problems`` holds one line per problem."""


def registered_skills() -> dict[str, Callable[..., py_trees.behaviour.Behaviour]]:
    """Skill name -> factory, from the installed packages' entry points."""
    return {ep.name: ep.load() for ep in entry_points(group=GROUP)}


NonNegative = Annotated[StrictInt, Field(ge=0)]
Number = Annotated[float, Field(strict=True)]


class Faults(Strict):
    """``world.faults``: faults injected into the simulated robot's grasps (the fields of
    ``sim.climber.ClimberFaults``)."""

    dead_fsr: NonNegative | None = None
    slip: StrictBool = False
    silent: StrictBool = False
    after_grasps: NonNegative = 0


class WorldMember(Strict):
    member: Annotated[str, Field(strict=True, min_length=1)]
    aoa_deg: Number


class ClimbStart(Strict):
    """Where the climbing robot starts: held at ``at`` along ``member``, approached at frame
    angle ``angle_deg``."""

    member: Annotated[str, Field(strict=True, min_length=1)]
    at: Annotated[float, Field(strict=True, ge=0.0, le=1.0)]
    angle_deg: Number


class RowWorld(Strict):
    """The embedded simulator's members in order, each at its starting AoA."""

    members: list[WorldMember]
    faults: Any = None

    @field_validator("faults")
    @classmethod
    def _no_faults(cls, value: Any) -> None:
        raise ValueError("faults are for a tower's robot")


class TowerWorld(Strict):
    """A tower to climb (a description file relative to the mission, or "default")."""

    tower: Annotated[str, Field(strict=True, min_length=1)]
    start: ClimbStart
    faults: Faults = Faults()
    load_test: StrictBool = False
    """The robot load-tests each new grasp before the other gripper may open."""


def _world_kind(value: Any) -> str | None:
    if not isinstance(value, dict) or ("members" in value) == ("tower" in value):
        return None
    return "<row>" if "members" in value else "<tower>"


World = Annotated[
    Annotated[RowWorld, Tag("<row>")] | Annotated[TowerWorld, Tag("<tower>")],
    Discriminator(
        _world_kind,
        custom_error_type="world_kind",
        custom_error_message="give either members (a row) or a tower and a start",
    ),
]


def _single_value(value: Any) -> Any:
    if isinstance(value, dict | list):
        raise ValueError("must be a single value")
    return value


def _absolute(key: str) -> str:
    if not key.startswith("/"):
        raise ValueError("the target must be an absolute key (/...)")
    return key


class Composite(Strict):
    name: str | None = None
    memory: StrictBool
    """Required, as in py_trees 2."""
    children: list[TreeNode] = Field(min_length=1)


class SequenceNode(Strict):
    sequence: Composite


class SelectorNode(Strict):
    selector: Composite


class SkillNode(Strict):
    """A registered skill; ``remap`` copies its results to the mission's own keys."""

    skill: str
    name: str | None = None
    params: dict[str, Annotated[Any, AfterValidator(_single_value)]] = Field(default_factory=dict)
    remap: dict[str, Annotated[str, AfterValidator(_absolute)]] = Field(default_factory=dict)

    @field_validator("skill")
    @classmethod
    def _registered(cls, skill: str, info: ValidationInfo) -> str:
        skills = (info.context or {}).get("skills")
        if skills is not None and skill not in skills:
            raise ValueError(f"unknown skill {skill!r}; registered: {sorted(skills)}")
        return skill


def _node_kind(value: Any) -> str | None:
    kinds = [k for k in (*COMPOSITES, "skill") if isinstance(value, dict) and k in value]
    return f"<{kinds[0]}>" if len(kinds) == 1 else None


TreeNode = Annotated[
    Annotated[SequenceNode, Tag("<sequence>")]
    | Annotated[SelectorNode, Tag("<selector>")]
    | Annotated[SkillNode, Tag("<skill>")],
    Discriminator(
        _node_kind,
        custom_error_type="tree_node",
        custom_error_message=f"a node is exactly one of {[*COMPOSITES, 'skill']}",
    ),
]
Composite.model_rebuild()


class MissionFile(Strict):
    """A mission file as written."""

    schema_: Literal["trusstouch-mission/1"] = Field(alias="schema")
    mission: Annotated[str, Field(strict=True, min_length=1)]
    description: str = ""
    world: World | None = None
    tree: TreeNode


@dataclass(frozen=True)
class Mission:
    name: str
    description: str
    world: tuple[WorldMember, ...]
    tree: dict[str, Any]
    document: Document
    """The file: its source, and the line of every key path."""
    tower: str | None = None
    """A tower description file (relative to the mission file), or "default"."""
    start: ClimbStart | None = None
    faults: dict[str, int | bool] = field(default_factory=dict)
    """Faults to inject into the simulated robot's grasps (:class:`Faults`)."""
    load_test: bool = False
    """Whether the simulated robot load-tests each new grasp (``world.load_test``)."""

    @property
    def source(self) -> str:
        return self.document.source

    def problem(self, loc: Loc, msg: str) -> str:
        """A ``FILE:LINE: key: message`` line, at ``loc``'s line (or its nearest parent's)."""
        return self.document.problem(loc, msg)

    def tower_path(self) -> Path | None:
        """The tower description file; None for the packaged one."""
        if self.tower is None or self.tower == "default":
            return None
        return Path(self.source).parent / self.tower


@dataclass(frozen=True)
class RouteTarget:
    """A member the mission names for the robot to reach; ``key`` is its path in the file."""

    key: Loc
    skill: str
    member: str
    at: float | None


def parse_fault(text: str) -> tuple[str, int | bool]:
    """A ``--fault`` option: ``name=value`` (``slip`` alone means ``slip=true``).

    Raises:
        InputError: naming the option and the problem.
    """
    name, sep, raw = text.partition("=")
    fields = Faults.model_fields
    if name not in fields:
        raise InputError(f"--fault {text}: {name}: unknown fault; expected one of {sorted(fields)}")
    value: Any = yaml.safe_load(raw) if sep else (True if fields[name].annotation is bool else None)
    try:
        Faults.model_validate({name: value})
    except pydantic.ValidationError as e:
        raise InputError(f"--fault {text}: {name}: {message(e.errors()[0], Faults)}") from None
    return name, value


def _skill_problems(
    node: Any, loc: Loc, skills: dict[str, Callable[..., Any]]
) -> list[tuple[Loc, str]]:
    """What the skills' own parameter models refuse, and route skills without a target,
    each at its line (the file's structure has been validated)."""
    if isinstance(node, SequenceNode | SelectorNode):
        kind = "sequence" if isinstance(node, SequenceNode) else "selector"
        body = node.sequence if isinstance(node, SequenceNode) else node.selector
        return [
            p
            for i, child in enumerate(body.children)
            for p in _skill_problems(child, (*loc, kind, "children", i), skills)
        ]
    assert isinstance(node, SkillNode)
    factory = inspect.unwrap(skills[node.skill])
    out = [((*loc, "params", name), msg) for name, msg in param_problems(factory, node.params)]
    target = ROUTE_SKILLS.get(node.skill)
    if target is not None and target not in node.params:
        out.append(((*loc, "params", target), "required: the member to reach"))
    return out


def load_mission(path: str | Path, skills: dict[str, Callable[..., Any]] | None = None) -> Mission:
    """Read and validate a mission file, YAML or BT.CPP XML (``.xml``: ``bt.btcpp``);
    :class:`MissionError` lists every problem."""
    skills = registered_skills() if skills is None else skills
    if Path(path).suffix.lower() == ".xml":
        doc = load_mission_xml(path, skills, MissionError)
    else:
        doc = load_yaml(path, MissionError)
    expect_schema(doc, SCHEMA, "a mission file", MissionError)
    spec = validate(MissionFile, doc, MissionError, context={"skills": skills})
    problems = sorted(
        _skill_problems(spec.tree, ("tree",), skills), key=lambda p: doc.line(p[0]) or 0
    )
    if problems:
        raise MissionError([doc.problem(loc, msg) for loc, msg in problems])
    world = spec.world
    data = doc.data
    return Mission(
        spec.mission,
        spec.description,
        tuple(world.members) if isinstance(world, RowWorld) else (),
        data["tree"],
        doc,
        world.tower if isinstance(world, TowerWorld) else None,
        world.start if isinstance(world, TowerWorld) else None,
        dict(data["world"].get("faults") or {}) if isinstance(world, TowerWorld) else {},
        isinstance(world, TowerWorld) and world.load_test,
    )


def route_targets(mission: Mission) -> list[RouteTarget]:
    """The members the mission names for the robot to reach, in tree order (the ``member``
    of every climb_to_member, the ``goal`` of every climb_route)."""
    out: list[RouteTarget] = []

    def walk(node: dict[str, Any], key: Loc) -> None:
        for kind in COMPOSITES:
            if kind in node:
                for i, child in enumerate(node[kind]["children"]):
                    walk(child, (*key, kind, "children", i))
                return
        skill = str(node["skill"])
        param = ROUTE_SKILLS.get(skill)
        params = node.get("params") or {}
        if param is not None:
            at = params.get("at")
            out.append(
                RouteTarget(
                    (*key, "params", param),
                    skill,
                    str(params[param]),
                    None if at is None else float(at),
                )
            )

    walk(mission.tree, ("tree",))
    return out


def unknown_members(mission: Mission, members: Collection[str], tower: str) -> list[str]:
    """One ``FILE:LINE: key: message`` line for each member the mission names (the start,
    every route target) that ``members`` (the names of the tower ``tower``) lacks."""
    named = [(t.key, t.member) for t in route_targets(mission)]
    if mission.start is not None:
        named.insert(0, (("world", "start", "member"), mission.start.member))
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
        self.keys = {scoped(f"{NAMESPACE}/{src}"): scoped(dst) for src, dst in remap.items()}
        """Source key -> target key, both in the tree's scope."""
        self.bb = self.attach_blackboard_client(name=name)
        for src, dst in self.keys.items():
            self.bb.register_key(src, access=Access.READ)
            self.bb.register_key(dst, access=Access.WRITE)

    def update(self) -> Status:
        for src, dst in self.keys.items():
            self.bb.set(dst, self.bb.get(src))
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
