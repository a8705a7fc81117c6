"""The gripper, simulator, rig, climber and designer protocols' payloads (JSON) and their
models.

Requests are queries on ``.../gripper/<id>/request/<op>`` (``sim/world/<op>``,
``<rig>/rig/request/<op>``, ``<robot>/climber/request/<op>``, ``designer/request/<op>``);
a reply carries
``{"ok": true, "state": {...}, ...}``, an error reply ``{"code": ..., "message": ...}``.
Each operation's payload is a model validated by the schema layer (a design request is
the designer's own), so that a refusal names the request, the key and the problem
(``rotate request: shift_deg: must be less than or equal to 360, got 1000.0``), all of
them on one line. A malformed request gets an error reply and never stops the node.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from functools import partial
from typing import Annotated, Any, Literal

import numpy as np
import pydantic
from pydantic import (
    BeforeValidator,
    Field,
    StrictBool,
    StrictFloat,
    StrictInt,
    StrictStr,
    field_validator,
    model_validator,
)

from trusstouch.skills.schema import (
    Document,
    SchemaError,
    Strict,
    bounded_json,
    problems,
    validate_data,
)
from trusstouch.skills.tactile import Observation

MAX_PAYLOAD_BYTES = 64 * 1024
MAX_SHIFT_DEG = 360.0


class ProtocolError(SchemaError):
    """A request (or reply) refused: ``code`` is machine-readable, the message says why, on
    one line (several problems are joined by ``; ``)."""

    def __init__(self, code: str, problems: str | list[str]) -> None:
        super().__init__(problems)
        self.code = code

    def __str__(self) -> str:
        return "; ".join(self.problems)

    def payload(self) -> str:
        return json.dumps({"code": self.code, "message": str(self)})


def _name(v: Any) -> Any:
    """A catalogue name may be a number (target set 1): it is taken as its text."""
    return str(v) if isinstance(v, int) and not isinstance(v, bool) else v


Angle = Annotated[StrictFloat, Field(ge=-MAX_SHIFT_DEG, le=MAX_SHIFT_DEG)]
Fraction = Annotated[StrictFloat, Field(ge=0.0, le=1.0)]
"""Where along a member, from one end (0) to the other (1)."""
CatalogueName = Annotated[StrictStr, BeforeValidator(_name)]
Count = Annotated[StrictInt, Field(ge=-(2**15), le=2**15 - 1)]
"""An FSR count (the skill checks it against the sensor layout's range)."""


class Payload(Strict):
    """A request's payload: a key that is given has a value (null is not taken for absent)."""

    @field_validator("*", mode="before")
    @classmethod
    def _not_null(cls, v: Any) -> Any:
        if v is None:
            raise ValueError("must not be null")
        return v


class NoArguments(Payload):
    """``{}`` (or an empty payload)."""


class Rotate(Payload):
    shift_deg: Angle


class Load(Payload):
    """Load one catalogue member or a target set (checked by the node's catalogue)."""

    member: CatalogueName | None = None
    set: CatalogueName | None = None
    aoa_deg: Angle | None = None

    @model_validator(mode="after")
    def _member_or_set(self) -> Load:
        if (self.member is None) == (self.set is None):
            raise ValueError("takes either a member or a set")
        return self


class SetAoa(Payload):
    aoa_deg: Angle


class Mount(Payload):
    """Mount a catalogue member on the rig, turned to ``aoa_deg``."""

    member: CatalogueName
    aoa_deg: Angle


class Move(Payload):
    """Move the free gripper to ``member`` at ``t`` (members are checked by the node's tower)."""

    member: StrictStr
    t: Fraction
    tolerance: Annotated[StrictFloat, Field(ge=0.0, le=0.5)] | None = None
    then: tuple[StrictStr, Fraction] | None = None
    onward: StrictBool = False


class Shift(Payload):
    member: StrictStr
    t: Fraction


class MapMember(Payload):
    member: StrictStr


class Route(Payload):
    goal: StrictStr
    avoid: list[tuple[StrictStr, StrictStr]] = Field(default_factory=list)


class Cancel(Payload):
    job: StrictStr


GRIPPER_REQUESTS: Mapping[str, type[Payload]] = {
    "grasp": NoArguments,
    "release": NoArguments,
    "rotate": Rotate,
    "status": NoArguments,
    "calibrate": NoArguments,
}
WORLD_REQUESTS: Mapping[str, type[Payload]] = {
    "load": Load,
    "set_aoa": SetAoa,
    "reset": NoArguments,
}
RIG_REQUESTS: Mapping[str, type[Payload]] = {
    "mount": Mount,
    "turn": SetAoa,
    "status": NoArguments,
}
CLIMBER_REQUESTS: Mapping[str, type[Payload]] = {
    "move": Move,
    "shift": Shift,
    "reachable": NoArguments,
    "hold_turns": NoArguments,
    "planned_turn": NoArguments,
    "state": NoArguments,
    "map": MapMember,
    "route": Route,
    "load_test": NoArguments,
}
DESIGNER_REQUESTS: Mapping[str, type[Payload] | None] = {
    "design": None,  # a design request: DesignRequest.from_dict validates it
    "cancel": Cancel,
    "status": NoArguments,
}
OPS = tuple(GRIPPER_REQUESTS)
WORLD_OPS = tuple(WORLD_REQUESTS)
RIG_OPS = tuple(RIG_REQUESTS)
CLIMBER_OPS = tuple(CLIMBER_REQUESTS)
DESIGNER_OPS = tuple(DESIGNER_REQUESTS)


def _validated(model: type[Payload], body: dict[str, Any], what: str) -> Payload:
    """``body`` as a ``model``; refused as ``bad_payload`` when its shape is wrong (a key
    missing or unknown, or a rule on the whole payload), else as ``bad_value``."""
    try:
        return model.model_validate(body)
    except pydantic.ValidationError as e:
        shape = any(
            err["type"] in ("missing", "extra_forbidden") or not err["loc"] for err in e.errors()
        )
        found = problems(e, Document(what, body), model)
        raise ProtocolError("bad_payload" if shape else "bad_value", found) from None


def _parse(
    requests: Mapping[str, type[Payload] | None], kind: str, op: str, payload: bytes | None
) -> dict[str, Any]:
    """The validated body of an ``op`` request: the keys given, as the model reads them."""
    if op not in requests:
        raise ProtocolError(
            "unknown_op", f"unknown {kind}operation {op!r}; known: {list(requests)}"
        )
    body = json_object(payload)
    model = requests[op]
    if model is None:
        return body
    request = _validated(model, body, f"{op} request")
    return request.model_dump(mode="json", exclude_unset=True)


def parse_request(op: str, payload: bytes | None) -> dict[str, Any]:
    """Validate one gripper request's payload (may be empty for ops without arguments)."""
    return _parse(GRIPPER_REQUESTS, "", op, payload)


def parse_world_request(op: str, payload: bytes | None) -> dict[str, Any]:
    """Validate a world-control request: load ``{"member", "aoa_deg"}`` or ``{"set"}``,
    set_aoa ``{"aoa_deg"}``, reset ``{}`` (members are checked by the node's catalogue)."""
    return _parse(WORLD_REQUESTS, "world ", op, payload)


def parse_rig_request(op: str, payload: bytes | None) -> dict[str, Any]:
    """Validate a rig request: mount ``{"member", "aoa_deg"}``, turn ``{"aoa_deg"}``, status
    ``{}`` (members are checked by the rig's catalogue)."""
    return _parse(RIG_REQUESTS, "rig ", op, payload)


def parse_climber_request(op: str, payload: bytes | None) -> dict[str, Any]:
    """Validate a climbing-robot request: move ``{"member", "t", "tolerance"?, "then"?,
    "onward"?}``, shift ``{"member", "t"}``, map ``{"member"}``, route ``{"goal",
    "avoid"?}``, reachable, hold_turns, planned_turn, state and load_test ``{}`` (members
    are checked against the node's tower)."""
    return _parse(CLIMBER_REQUESTS, "climber ", op, payload)


def parse_designer_request(op: str, payload: bytes | None) -> dict[str, Any]:
    """Validate a designer request: cancel ``{"job"}``, status ``{}``; a design request is
    only read here (the node validates it as a :class:`DesignRequest`)."""
    return _parse(DESIGNER_REQUESTS, "designer ", op, payload)


def json_object(payload: bytes | None) -> dict[str, Any]:
    """The JSON object of a payload (an empty payload is ``{}``), bounded in size, depth
    and integers (:func:`bounded_json`)."""
    raw = payload or b""
    if len(raw) > MAX_PAYLOAD_BYTES:
        raise ProtocolError("too_large", f"payload of {len(raw)} bytes exceeds {MAX_PAYLOAD_BYTES}")
    if not raw.strip():
        return {}
    try:
        body = bounded_json(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ProtocolError("bad_payload", f"payload is not JSON: {e}") from None
    except SchemaError as e:  # nested too deep, an integer too large
        raise ProtocolError("bad_payload", e.problems) from None
    if not isinstance(body, dict):
        raise ProtocolError("bad_payload", "payload must be a JSON object")
    return body


class ClimberStateReply(Strict):
    """The ``climber`` of a state reply: the safety rule decides on it, so a value that is
    not exactly a boolean (``"no"``, ``1``) is refused, never taken as true."""

    root: Literal[0, 1]
    holding: tuple[StrictBool, StrictBool]
    secure: tuple[StrictBool, StrictBool]
    load_tests: StrictBool = False
    """Whether a grasp is secure only once it has carried the robot's load."""


class RigStateReply(Strict):
    """The ``state`` of a rig's reply: the member mounted (None before the first) and the
    AoA it is turned to."""

    member: StrictStr | None
    aoa_deg: StrictFloat


class ObservationPayload(Strict):
    """A grasp's observation in a reply: FSR counts and encoder strokes (mm), finite."""

    fsr: list[Count]
    encoder_mm: list[StrictFloat]


def observation_to_json(obs: Observation) -> dict[str, Any]:
    return {
        "fsr": np.asarray(obs.fsr).tolist(),
        "encoder_mm": [float(v) for v in np.asarray(obs.encoder_mm)],
    }


def observation_from_json(d: Any) -> Observation:
    """An observation from a reply; a malformed one raises :class:`ProtocolError`."""
    obs = validate_data(ObservationPayload, d, "observation", partial(ProtocolError, "bad_payload"))
    return Observation(
        fsr=np.asarray(obs.fsr, dtype=np.int16), encoder_mm=np.asarray(obs.encoder_mm, np.float32)
    )
