"""A skill's parameters, declared once in its factory's signature and checked by pydantic.

A factory annotates each parameter with its type and constraints (``Confidence``,
``Budget``, ... below); :func:`params_model` builds the pydantic model from the signature,
so ``mission validate`` checks a mission's ``params`` at their lines
(:func:`param_problems`) and :func:`checked` refuses bad values when a tree is built in
code. A skill registered by another package without annotations is checked for the names
it takes only.
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable
from typing import Annotated, Any, TypeVar, get_type_hints

import pydantic
from pydantic import Field

from trusstouch.skills.errors import InputError
from trusstouch.skills.schema import Strict, dotted, message

Fraction = Annotated[float, Field(ge=0.0, le=1.0)]
"""Where along a member, from one end (0) to the other (1)."""
Tolerance = Annotated[float, Field(gt=0.0, le=0.5)]
"""How far from the preferred hold the robot may hold, as a fraction of the member."""
Confidence = Annotated[float, Field(gt=0.0, lt=1.0)]
Budget = Annotated[int, Field(ge=1)]
"""Grasps a recognition may spend."""
Seconds = Annotated[float, Field(gt=0.0)]
Count = Annotated[int, Field(ge=0)]
Seed = Annotated[int, Field(ge=0)]
MemberName = Annotated[str, Field(min_length=1)]
CONFIG = Strict.model_config

F = TypeVar("F", bound=Callable[..., Any])


@functools.cache
def params_model(factory: Callable[..., Any]) -> type[pydantic.BaseModel]:
    """The model of a factory's parameters (all but ``name``), from its signature."""
    hints = get_type_hints(factory, include_extras=True)
    fields: dict[str, Any] = {}
    for p in inspect.signature(factory).parameters.values():
        if p.name == "name" or p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
            continue
        default = ... if p.default is p.empty else p.default
        fields[p.name] = (hints.get(p.name, Any), default)
    model_name = f"{getattr(factory, '__name__', 'skill')}_params"
    return pydantic.create_model(model_name, __config__=CONFIG, **fields)


def param_problems(factory: Callable[..., Any], params: dict[str, Any]) -> list[tuple[str, str]]:
    """``(parameter, message)`` for each value the factory's model refuses."""
    model = params_model(factory)
    try:
        model.model_validate(params)
    except pydantic.ValidationError as e:
        return [(dotted(tuple(err["loc"])), _message(err, model)) for err in e.errors()]
    return []


def _message(err: Any, model: type[pydantic.BaseModel]) -> str:
    if err["type"] == "extra_forbidden":
        return f"not a parameter of this skill; it takes {sorted(model.model_fields)}"
    return message(err, model)


def checked(factory: F) -> F:
    """The factory, refusing (with :class:`InputError`) values its annotations exclude."""

    @functools.wraps(factory)
    def build(*args: Any, **kwargs: Any) -> Any:
        bound = inspect.signature(factory).bind(*args, **kwargs)
        bound.apply_defaults()
        given = {k: v for k, v in bound.arguments.items() if k != "name"}
        problems = param_problems(factory, given)
        if problems:
            name = getattr(factory, "__name__", "skill")
            raise InputError("; ".join(f"{name}: {k}: {msg}" for k, msg in problems))
        return factory(*args, **kwargs)

    return build  # type: ignore[return-value]
