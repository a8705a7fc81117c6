"""The one schema layer: pydantic models for the project's files and payloads, and errors
that name the file, the line and the key.

A description file (catalogue, gripper, tower, mission, design request) is read into a
:class:`Document`: its data and the YAML line of every key path. :func:`validate` checks
the data against a model and turns each pydantic error into ``FILE:LINE: key.path:
message``; a payload without lines gets ``WHAT: key.path: message``. Models derive from
:class:`Strict` (unknown keys and NaN refused). A union's branches are tagged ``<name>``:
the tag names a branch, not a key, so it is left out of the path.

YAML is read by PyYAML's safe loader, bounded as SnakeYAML bounds it by default: a file of
at most :data:`~trusstouch.skills.files.MAX_TEXT_BYTES`, collections nested at most
:data:`MAX_NESTING` deep, no recursive alias, and at most :data:`MAX_NODES` nodes once
aliases are expanded (the "billion laughs": a few lines of aliases of aliases that stand
for 10**9 nodes). An error shows its first :data:`MAX_PROBLEMS` problems.
"""

from __future__ import annotations

import json
import re
import reprlib
import types
import typing
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar, Union

import numpy as np
import pydantic
import yaml
from pydantic_core import InitErrorDetails

from trusstouch.skills.errors import InputError
from trusstouch.skills.files import MAX_TEXT_BYTES, TextFileError, read_text

Loc = tuple[str | int, ...]
M = TypeVar("M", bound=pydantic.BaseModel)

MAX_NESTING = 50
"""How deep a description file's collections may nest, aliases expanded (SnakeYAML's
``nestingDepthLimit``); a mission takes three levels per composite."""
MAX_NODES = 100_000
"""How many nodes a description file may hold once aliases are expanded; every node is
walked for its line and validated, so aliases of aliases must not multiply them."""
MAX_PROBLEMS = 50
"""The problems an error's message shows; the rest are counted."""
_SHORT = reprlib.Repr()
_SHORT.maxstring = _SHORT.maxother = 80
"""A value quoted in a problem, cut to 80 characters."""


class Strict(pydantic.BaseModel):
    """A file's or payload's model: unknown keys, NaN and infinities are refused."""

    model_config = pydantic.ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


class SchemaError(InputError):
    """Input that does not validate; ``problems`` holds one line per problem."""

    def __init__(self, problems: str | list[str]) -> None:
        self.problems = [problems] if isinstance(problems, str) else list(problems)
        shown = self.problems[:MAX_PROBLEMS]
        if len(self.problems) > MAX_PROBLEMS:
            shown.append(f"... and {len(self.problems) - MAX_PROBLEMS} more problems")
        super().__init__("\n".join(shown))


@dataclass(frozen=True)
class Document:
    """Parsed data and where it came from: ``lines`` maps every key path to its line."""

    source: str
    data: Any
    lines: Mapping[Loc, int] = field(default_factory=dict)

    def line(self, loc: Loc) -> int | None:
        """The line of ``loc``, or of its nearest parent that has one."""
        loc = tuple(part for part in loc if not _is_tag(part))
        for n in range(len(loc), -1, -1):
            if loc[:n] in self.lines:
                return self.lines[loc[:n]]
        return None

    def problem(self, loc: Loc, msg: str) -> str:
        """``FILE:LINE: key.path: message`` (``WHAT: key.path: message`` without lines)."""
        at = self.line(loc)
        where = self.source if at is None else f"{self.source}:{at}"
        return f"{where}: {dotted(loc)}: {msg}"


def dotted(loc: Loc) -> str:
    """``world.members[0].member``; the document itself is ``(top)``."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif not _is_tag(part):
            out += f".{part}" if out else part
    return out or "(top)"


def _is_tag(part: str | int) -> bool:
    return isinstance(part, str) and part.startswith("<") and part.endswith(">")


class _BoundedLoader(yaml.SafeLoader):
    """PyYAML's safe loader that refuses, as it composes, a document nested deeper than
    :data:`MAX_NESTING`, of more than :data:`MAX_NODES` nodes with aliases expanded, or
    with an alias inside the node it names; ``error`` is raised at the offending line."""

    def __init__(self, text: str, source: str, error: Callable[[list[str]], Exception]) -> None:
        super().__init__(text)
        self.source = source
        self.error = error
        self.depth = 0
        self.nodes = 0
        """Nodes composed so far, an alias counting for every node it stands for."""
        self.extent: dict[int, tuple[int, int]] = {}
        """``id(node)`` -> (nodes, height) of every node composed, aliases expanded."""

    def refuse(self, event: yaml.Event, msg: str) -> typing.NoReturn:
        mark = event.start_mark
        raise self.error([f"{self.source}{'' if mark is None else f':{mark.line + 1}'}: {msg}"])

    def count(self, event: yaml.Event, nodes: int, height: int) -> None:
        self.nodes += nodes
        if self.depth + height > MAX_NESTING:
            self.refuse(event, f"nested more than {MAX_NESTING} deep")
        if self.nodes > MAX_NODES:
            self.refuse(event, f"more than {MAX_NODES} nodes once aliases are expanded")

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node | None:
        event: yaml.Event = self.peek_event()  # type: ignore[no-untyped-call]
        if isinstance(event, yaml.AliasEvent):
            target = self.anchors.get(str(event.anchor))
            if target is not None:  # else PyYAML reports the undefined alias
                if id(target) not in self.extent:
                    self.refuse(
                        event,
                        f"alias *{event.anchor} is inside the node it names (a recursive alias)",
                    )
                self.count(event, *self.extent[id(target)])
            return super().compose_node(parent, index)
        self.count(event, 1, 1)
        before = self.nodes
        self.depth += 1
        node = super().compose_node(parent, index)
        self.depth -= 1
        assert node is not None
        children: list[yaml.Node] = []
        if isinstance(node, yaml.SequenceNode):
            children = node.value
        elif isinstance(node, yaml.MappingNode):
            children = [n for pair in node.value for n in pair]
        height = 1 + max((self.extent[id(c)][1] for c in children), default=0)
        self.extent[id(node)] = (self.nodes - before + 1, height)
        return node


def read_yaml(
    text: str, source: str, error: Callable[[list[str]], Exception] = SchemaError
) -> Document:
    """The document of a YAML text, read within the bounds above; invalid YAML, or YAML
    beyond them, raises ``error`` with its line."""
    check_size(text, source, error)
    loader = _BoundedLoader(text, source, error)
    try:
        root = loader.get_single_node()
        if root is None:
            raise error([f"{source}: empty file"])
        lines: dict[Loc, int] = {}
        _node_lines(root, (), lines, loader)
        data = loader.construct_document(root)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = source if mark is None else f"{source}:{mark.line + 1}"
        raise error([f"{where}: not valid YAML: {getattr(e, 'problem', None) or e}"]) from e
    finally:
        loader.dispose()
    return Document(source, data, lines)


def check_size(text: str, source: str, error: Callable[[list[str]], Exception]) -> None:
    """Refuse a description's text of more than ``MAX_TEXT_BYTES`` characters (a file's
    bytes are bounded as it is read)."""
    if len(text) > MAX_TEXT_BYTES:
        raise error([f"{source}: {len(text)} characters, more than the limit of {MAX_TEXT_BYTES}"])


def read_source(path: str | Path, error: Callable[[list[str]], Exception] = SchemaError) -> str:
    """The text of a description file (:func:`~trusstouch.skills.files.read_text`: bounded
    in size, UTF-8); a file that cannot be read raises ``error`` naming it."""
    try:
        return read_text(path)
    except TextFileError as e:
        where = str(path) if e.line is None else f"{path}:{e.line}"
        raise error([f"{where}: cannot read: {e}"]) from e


def load_yaml(path: str | Path, error: Callable[[list[str]], Exception] = SchemaError) -> Document:
    """The document of a YAML file; a file that cannot be read raises ``error`` naming it."""
    return read_yaml(read_source(path, error), str(path), error)


def _node_lines(node: yaml.Node, loc: Loc, out: dict[Loc, int], loader: yaml.SafeLoader) -> None:
    out.setdefault(loc, node.start_mark.line + 1)
    if isinstance(node, yaml.MappingNode):
        for k, v in node.value:
            key = loader.construct_object(k) if isinstance(k, yaml.ScalarNode) else k
            sub = (*loc, key if isinstance(key, int) else str(key))
            out[sub] = k.start_mark.line + 1
            _node_lines(v, sub, out, loader)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _node_lines(item, (*loc, i), out, loader)


def validate(
    model: type[M],
    doc: Document,
    error: Callable[[list[str]], Exception] = SchemaError,
    context: Mapping[str, Any] | None = None,
) -> M:
    """``doc.data`` as a ``model``; otherwise ``error`` with one line per problem."""
    try:
        return model.model_validate(doc.data, context=context)
    except pydantic.ValidationError as e:
        raise error(problems(e, doc, model)) from None


def validate_data(
    model: type[M],
    data: Any,
    what: str,
    error: Callable[[list[str]], Exception] = SchemaError,
    context: Mapping[str, Any] | None = None,
) -> M:
    """``data`` (a payload, without lines) as a ``model``; otherwise ``error``."""
    return validate(model, Document(what, data), error, context)


def problems(e: pydantic.ValidationError, doc: Document, model: Any = None) -> list[str]:
    """One ``FILE:LINE: key.path: message`` line per error, in the file's order."""
    found = [(tuple(err["loc"]), message(err, model)) for err in e.errors()]
    found.sort(key=lambda f: doc.line(f[0]) or 0)
    return [doc.problem(loc, msg) for loc, msg in found]


def message(err: Any, model: Any = None) -> str:
    """A pydantic error in the words of a file's reader."""
    kind, given = err["type"], err.get("input")
    got = _SHORT.repr(given)
    if kind == "missing":
        return "required"
    if kind == "extra_forbidden":
        keys = allowed_keys(model, tuple(err["loc"])[:-1])
        return "unknown key" + ("" if keys is None else f"; expected one of {keys}")
    if kind in ("value_error", "assertion_error"):
        return str(err["ctx"]["error"])
    if kind in ("dict_type", "model_type", "model_attributes_type"):
        return "must be a mapping" + (f", got {got}" if _scalar(given) else "")
    if kind in ("list_type", "tuple_type"):
        return "must be a list" + (f", got {got}" if _scalar(given) else "")
    if kind == "bool_type":
        return f"must be true or false, got {got}"
    if kind == "literal_error":
        return f"must be {err['ctx']['expected']}, got {got}"
    text = str(err["msg"])
    text = text.replace("Input should be", "must be").replace("Value should be", "must be")
    return f"{text}, got {got}" if _scalar(given) else text


def _scalar(value: Any) -> bool:
    return isinstance(value, str | int | float | bool) or value is None


def invalid(title: str, found: Iterable[tuple[Loc, str]]) -> pydantic.ValidationError:
    """Problems a validator finds under other keys (a box against the domain, a set's
    members against the catalogue's), to raise from it: pydantic reports each at its own
    key path, below the validator's."""
    errors: list[InitErrorDetails] = [
        {"type": "value_error", "loc": loc, "input": None, "ctx": {"error": ValueError(msg)}}
        for loc, msg in found
    ]
    return pydantic.ValidationError.from_exception_data(title, errors)


def expect_schema(
    doc: Document, schema: str, what: str, error: Callable[[list[str]], Exception] = SchemaError
) -> None:
    """A file of another kind is refused in one line at ``schema``, not one per key it
    lacks; ``what`` names the kind ("a tower description")."""
    given = doc.data.get("schema") if isinstance(doc.data, dict) else None
    if given != schema:
        why = (
            f"required: {what} declares 'schema: {schema}'"
            if given is None
            else f"must be {schema!r}, got {given!r}: not {what}"
        )
        raise error([doc.problem(("schema",), why)])


def allowed_keys(model: Any, loc: Loc) -> list[str] | None:
    """The keys a model accepts at ``loc`` (following fields, items and tagged branches)."""
    target: Any = model
    for part in loc:
        target = _step(target, part)
        if target is None:
            return None
    target = plain_type(target)
    if isinstance(target, type) and issubclass(target, pydantic.BaseModel):
        return sorted(f.alias or name for name, f in target.model_fields.items())
    return None


def plain_type(t: Any) -> Any:
    """The type an annotation says, without its constraints (``Annotated``) or ``| None``."""
    while typing.get_origin(t) is typing.Annotated:
        t = typing.get_args(t)[0]
    if typing.get_origin(t) in (Union, types.UnionType):
        options = [a for a in typing.get_args(t) if a is not type(None)]
        if len(options) == 1:
            return plain_type(options[0])
    return t


def _step(t: Any, part: str | int) -> Any:
    t = plain_type(t)
    origin = typing.get_origin(t)
    if _is_tag(part) and origin in (Union, types.UnionType):
        name = str(part)[1:-1]
        for option in typing.get_args(t):
            tags = [m for m in getattr(option, "__metadata__", ()) if isinstance(m, pydantic.Tag)]
            if tags and tags[0].tag in (part, name):
                return option
        return None
    if isinstance(part, int):
        return typing.get_args(t)[0] if origin in (list, tuple) and typing.get_args(t) else None
    if origin is dict:
        return typing.get_args(t)[1]
    if isinstance(t, type) and issubclass(t, pydantic.BaseModel):
        hints = typing.get_type_hints(t, include_extras=True)
        for name, f in t.model_fields.items():
            if part in (name, f.alias):
                return hints.get(name, f.annotation)
    return None


MAX_DEPTH = 64
"""The deepest nesting of arrays and objects a JSON payload or file may have (a request
needs 7)."""
MAX_INTEGER = 2**53 - 1
"""The largest integer JSON input may hold: the range a JSON number keeps exactly (I-JSON,
RFC 7493, section 2.2)."""
_STRING = re.compile(r'"[^"\\]*(?:\\.[^"\\]*)*"')
_NOT_BRACKET = re.compile(r"[^\[\]{}]")


def bounded_json(text: str, what: str = "payload") -> Any:
    """The JSON ``text`` (``what``: a payload, a file); one nested deeper than
    ``MAX_DEPTH`` or with an integer beyond ``MAX_INTEGER`` is refused (:class:`SchemaError`)
    before the parser recurses into it or converts the digits. JSON that does not parse
    raises :class:`json.JSONDecodeError`."""
    if (depth := _depth(text)) > MAX_DEPTH:
        raise SchemaError(f"{what} nests {depth} levels deep; at most {MAX_DEPTH} are taken")

    def integer(digits: str) -> int:
        value = int(digits) if len(digits) <= 17 else None  # 2**53 has 16 digits
        if value is None or abs(value) > MAX_INTEGER:
            shown = digits if len(digits) <= 24 else f"{digits[:20]}... ({len(digits)} digits)"
            raise SchemaError(f"{what}: integer {shown} is beyond ±{MAX_INTEGER} (2**53 - 1)")
        return value

    return json.loads(text, parse_int=integer)


def _depth(text: str) -> int:
    """How deep arrays and objects nest in JSON ``text``: its brackets outside strings, as
    a running count (exact for JSON; a text that is not JSON fails to parse anyway)."""
    brackets = np.frombuffer(_NOT_BRACKET.sub("", _STRING.sub("", text)).encode(), np.uint8)
    opens = (brackets == ord("[")) | (brackets == ord("{"))
    return int(np.cumsum(np.where(opens, 1, -1)).max(initial=0))
