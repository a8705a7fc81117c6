"""The one schema layer: pydantic models for the project's files and payloads, and errors
that name the file, the line and the key.

A description file (catalogue, gripper, tower, mission, design request) is read into a
:class:`Document`: its data and the YAML line of every key path. :func:`validate` checks
the data against a model and turns each pydantic error into ``FILE:LINE: key.path:
message``; a payload without lines gets ``WHAT: key.path: message``. Models derive from
:class:`Strict` (unknown keys and NaN refused). A union's branches are tagged ``<name>``:
the tag names a branch, not a key, so it is left out of the path.
"""

from __future__ import annotations

import types
import typing
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar, Union

import pydantic
import yaml
from pydantic_core import InitErrorDetails

from trusstouch.skills.errors import InputError

Loc = tuple[str | int, ...]
M = TypeVar("M", bound=pydantic.BaseModel)


class Strict(pydantic.BaseModel):
    """A file's or payload's model: unknown keys, NaN and infinities are refused."""

    model_config = pydantic.ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


class SchemaError(InputError):
    """Input that does not validate; ``problems`` holds one line per problem."""

    def __init__(self, problems: str | list[str]) -> None:
        self.problems = [problems] if isinstance(problems, str) else list(problems)
        super().__init__("\n".join(self.problems))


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


def read_yaml(
    text: str, source: str, error: Callable[[list[str]], Exception] = SchemaError
) -> Document:
    """The document of a YAML text; invalid YAML raises ``error`` with its line."""
    try:
        root = yaml.compose(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = source if mark is None else f"{source}:{mark.line + 1}"
        raise error([f"{where}: not valid YAML: {getattr(e, 'problem', None) or e}"]) from e
    if root is None:
        raise error([f"{source}: empty file"])
    lines: dict[Loc, int] = {}
    _node_lines(root, (), lines)
    return Document(source, yaml.safe_load(text), lines)


def load_yaml(path: str | Path, error: Callable[[list[str]], Exception] = SchemaError) -> Document:
    """The document of a YAML file; an unreadable file raises ``error`` naming it."""
    try:
        text = Path(path).read_text()
    except OSError as e:
        raise error([f"{path}: cannot read: {e.strerror}"]) from e
    return read_yaml(text, str(path), error)


def _node_lines(node: yaml.Node, loc: Loc, out: dict[Loc, int]) -> None:
    out.setdefault(loc, node.start_mark.line + 1)
    if isinstance(node, yaml.MappingNode):
        for k, v in node.value:
            key = yaml.safe_load(yaml.serialize(k)) if isinstance(k, yaml.ScalarNode) else k
            sub = (*loc, key if isinstance(key, int) else str(key))
            out[sub] = k.start_mark.line + 1
            _node_lines(v, sub, out)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _node_lines(item, (*loc, i), out)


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
    if kind == "missing":
        return "required"
    if kind == "extra_forbidden":
        keys = allowed_keys(model, tuple(err["loc"])[:-1])
        return "unknown key" + ("" if keys is None else f"; expected one of {keys}")
    if kind in ("value_error", "assertion_error"):
        return str(err["ctx"]["error"])
    if kind in ("dict_type", "model_type", "model_attributes_type"):
        return "must be a mapping" + (f", got {given!r}" if _scalar(given) else "")
    if kind in ("list_type", "tuple_type"):
        return "must be a list" + (f", got {given!r}" if _scalar(given) else "")
    if kind == "bool_type":
        return f"must be true or false, got {given!r}"
    if kind == "literal_error":
        return f"must be {err['ctx']['expected']}, got {given!r}"
    text = str(err["msg"])
    text = text.replace("Input should be", "must be").replace("Value should be", "must be")
    return f"{text}, got {given!r}" if _scalar(given) else text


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
    target = _unwrap(target)
    if isinstance(target, type) and issubclass(target, pydantic.BaseModel):
        return sorted(f.alias or name for name, f in target.model_fields.items())
    return None


def _unwrap(t: Any) -> Any:
    while typing.get_origin(t) is typing.Annotated:
        t = typing.get_args(t)[0]
    if typing.get_origin(t) in (Union, types.UnionType):
        options = [a for a in typing.get_args(t) if a is not type(None)]
        if len(options) == 1:
            return _unwrap(options[0])
    return t


def _step(t: Any, part: str | int) -> Any:
    t = _unwrap(t)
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
