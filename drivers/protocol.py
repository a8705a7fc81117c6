"""The gripper protocol's payloads (JSON) and their validation.

Requests are queries on ``.../gripper/<id>/request/<op>``; a reply carries
``{"ok": true, "state": {...}, ...}``, an error reply ``{"code": ..., "message": ...}``.
A malformed request gets an error reply and never stops the node.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from trusstouch.skills.errors import InputError
from trusstouch.skills.tactile import Observation

OPS = ("grasp", "release", "rotate", "status", "calibrate")
WORLD_OPS = ("load", "set_aoa", "reset")
CLIMBER_OPS = ("move", "shift", "reachable", "state", "map", "route")
MAX_PAYLOAD_BYTES = 64 * 1024
MAX_SHIFT_DEG = 360.0


class ProtocolError(InputError):
    """A request the node refuses: ``code`` is machine-readable, the message says why."""

    def __init__(self, code: str, message: str) -> None:
        super().__init__(message)
        self.code = code

    def payload(self) -> str:
        return json.dumps({"code": self.code, "message": str(self)})


def _number(body: dict[str, Any], key: str, limit: float) -> float:
    v = body.get(key)
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ProtocolError("bad_value", f"{key} must be a number")
    if not math.isfinite(v) or abs(v) > limit:
        raise ProtocolError("bad_value", f"{key} must be finite, within ±{limit}")
    return float(v)


def parse_request(op: str, payload: bytes | None) -> dict[str, Any]:
    """Validate one gripper request's payload (may be empty for ops without arguments)."""
    if op not in OPS:
        raise ProtocolError("unknown_op", f"unknown operation {op!r}; known: {list(OPS)}")
    body = json_object(payload)
    allowed = {"rotate": {"shift_deg"}}.get(op, set())
    unknown = set(body) - allowed
    if unknown:
        raise ProtocolError("bad_payload", f"{op} takes {sorted(allowed)}, got {sorted(unknown)}")
    if op == "rotate":
        _number(body, "shift_deg", MAX_SHIFT_DEG)
    return body


def parse_world_request(op: str, payload: bytes | None) -> dict[str, Any]:
    """Validate a world-control request: load ``{"member", "aoa_deg"}`` or ``{"set"}``,
    set_aoa ``{"aoa_deg"}``, reset ``{}`` (members are checked by the node's catalogue)."""
    if op not in WORLD_OPS:
        raise ProtocolError(
            "unknown_op", f"unknown world operation {op!r}; known: {list(WORLD_OPS)}"
        )
    body = json_object(payload)
    allowed = {"load": {"member", "aoa_deg", "set"}, "set_aoa": {"aoa_deg"}}.get(op, set())
    unknown = set(body) - allowed
    if unknown:
        raise ProtocolError("bad_payload", f"{op} takes {sorted(allowed)}, got {sorted(unknown)}")
    if op == "load":
        if ("set" in body) == ("member" in body):
            raise ProtocolError("bad_payload", "load takes either a member or a set")
        for key in ("set", "member"):
            if key in body and not isinstance(body[key], str | int):
                raise ProtocolError("bad_value", f"{key} must be a name")
        if "aoa_deg" in body:
            _number(body, "aoa_deg", 360.0)
    if op == "set_aoa":
        _number(body, "aoa_deg", 360.0)
    return body


def parse_climber_request(op: str, payload: bytes | None) -> dict[str, Any]:
    """Validate a climbing-robot request: move ``{"member", "t", "tolerance"?, "then"?}``, shift
    ``{"member", "t"}``,
    map
    ``{"member"}``, route ``{"goal", "avoid"?}``, reachable and state ``{}`` (members are
    checked against the node's tower)."""
    if op not in CLIMBER_OPS:
        raise ProtocolError(
            "unknown_op", f"unknown climber operation {op!r}; known: {list(CLIMBER_OPS)}"
        )
    body = json_object(payload)
    required = {
        "move": {"member", "t"},
        "shift": {"member", "t"},
        "map": {"member"},
        "route": {"goal"},
    }.get(op, set())
    optional = {"move": {"tolerance", "then"}, "route": {"avoid"}}.get(op, set())
    if not required <= set(body) <= required | optional:
        takes = sorted(required) + [f"{k} (optional)" for k in sorted(optional)]
        raise ProtocolError("bad_payload", f"{op} takes {takes}, got {sorted(body)}")
    for key in ("member", "goal"):
        if key in body and not isinstance(body[key], str):
            raise ProtocolError("bad_value", f"{key} must be a name")
    if op in ("move", "shift"):
        t = _number(body, "t", 1.0)
        if t < 0.0:
            raise ProtocolError("bad_value", "t must lie in 0..1 along the member")
        if "tolerance" in body and not 0.0 <= _number(body, "tolerance", 0.5) <= 0.5:
            raise ProtocolError("bad_value", "tolerance must lie in 0..0.5 of the member")
        then = body.get("then")
        if then is not None and not (
            isinstance(then, list)
            and len(then) == 2
            and isinstance(then[0], str)
            and isinstance(then[1], int | float)
            and 0.0 <= float(then[1]) <= 1.0
        ):
            raise ProtocolError("bad_value", "then must be [member, t] with t in 0..1")
    if op == "route":
        avoid = body.get("avoid", [])
        if not isinstance(avoid, list) or not all(
            isinstance(e, list) and len(e) == 2 and all(isinstance(n, str) for n in e)
            for e in avoid
        ):
            raise ProtocolError("bad_value", "avoid must be a list of [member, member] steps")
    return body


def json_object(payload: bytes | None) -> dict[str, Any]:
    raw = payload or b""
    if len(raw) > MAX_PAYLOAD_BYTES:
        raise ProtocolError("too_large", f"payload of {len(raw)} bytes exceeds {MAX_PAYLOAD_BYTES}")
    if not raw.strip():
        return {}
    try:
        body = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ProtocolError("bad_payload", f"payload is not JSON: {e}") from None
    if not isinstance(body, dict):
        raise ProtocolError("bad_payload", "payload must be a JSON object")
    return body


def observation_to_json(obs: Observation) -> dict[str, Any]:
    return {
        "fsr": np.asarray(obs.fsr).tolist(),
        "encoder_mm": [float(v) for v in np.asarray(obs.encoder_mm)],
    }


def observation_from_json(d: Any) -> Observation:
    """An observation from a reply; a malformed one raises :class:`ProtocolError`."""
    try:
        fsr = np.asarray(d["fsr"], dtype=np.float64)
        enc = np.asarray(d["encoder_mm"], dtype=np.float32)
    except (KeyError, TypeError, ValueError) as e:
        raise ProtocolError("bad_payload", f"malformed observation: {e!r}") from None
    if fsr.ndim != 1 or enc.ndim != 1:
        raise ProtocolError("bad_payload", "observation vectors must be flat")
    ints = fsr.astype(np.int16) if np.isfinite(fsr).all() else fsr
    return Observation(fsr=ints, encoder_mm=enc)  # type: ignore[arg-type]
