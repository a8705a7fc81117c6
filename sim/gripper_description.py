"""Gripper description files: the geometry, stiffness and pad layout the simulator builds.

The default file describes the thesis's gripper #6; the topology designer writes new ones.
"""

from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from trusstouch.skills.errors import InputError
from trusstouch.skills.files import read_description

SCHEMA = "trusstouch-gripper/1"


class GripperDescriptionError(InputError):
    """A gripper description is missing, malformed or physically impossible."""


@dataclass(frozen=True)
class Palm:
    width: float
    thickness: float
    depth: float


@dataclass(frozen=True)
class Fingers:
    hinge_x: float
    links: int
    link_length: float
    thickness: float
    width: float
    link_mass_kg: float
    flexure_torque: float
    rest_curl: float


@dataclass(frozen=True)
class Actuator:
    stroke: float
    open_angle: float
    closed_angle: float
    curl_per_joint: float
    speed: float
    stall_torque: float


@dataclass(frozen=True)
class Pads:
    size: float
    proud: float
    palm_x: tuple[float, ...]
    finger_links: tuple[int, ...]


@dataclass(frozen=True)
class Contact:
    stiffness: float
    damping: float
    friction: float


@dataclass(frozen=True)
class GripperDescription:
    """A validated gripper description (millimetres, degrees, newtons)."""

    id: str
    title: str
    palm: Palm
    fingers: Fingers
    actuator: Actuator
    pads: Pads
    contact: Contact
    sha256: str

    @property
    def pad_names(self) -> tuple[str, ...]:
        """Sensor layout: palm pads left to right, then each finger's pads base to tip."""
        palm = tuple(f"palm{i}" for i in range(len(self.pads.palm_x)))
        left = tuple(f"left{k}" for k in self.pads.finger_links)
        right = tuple(f"right{k}" for k in self.pads.finger_links)
        return palm + left + right

    @property
    def n_fsr(self) -> int:
        return len(self.pad_names)


def _section(doc: dict[str, Any], key: str, cls: type[Any], source: str) -> Any:
    spec = doc.get(key)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    if not isinstance(spec, dict):
        raise GripperDescriptionError(f"{source}: '{key}' must be a mapping of {list(fields)}")
    missing, unknown = set(fields) - set(spec), set(spec) - set(fields)
    if missing or unknown:
        raise GripperDescriptionError(
            f"{source}: '{key}' missing {sorted(missing)}, unknown {sorted(unknown)}"
        )
    values: dict[str, Any] = {}
    for name, f in fields.items():
        v = spec[name]
        if f.type in ("tuple[float, ...]", "tuple[int, ...]"):
            if not isinstance(v, list) or not all(isinstance(x, int | float) for x in v):
                raise GripperDescriptionError(f"{source}: '{key}.{name}' must be a list of numbers")
            v = tuple(int(x) if "int" in f.type else float(x) for x in v)
        elif f.type == "int":
            if not isinstance(v, int) or v < 1:
                raise GripperDescriptionError(
                    f"{source}: '{key}.{name}' must be a positive integer"
                )
        elif not isinstance(v, int | float) or isinstance(v, bool):
            raise GripperDescriptionError(f"{source}: '{key}.{name}' must be a number, got {v!r}")
        else:
            v = float(v)
        values[name] = v
    return cls(**values)


def parse_gripper(text: str, source: str) -> GripperDescription:
    """Parse and validate the YAML text of a gripper description."""
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise GripperDescriptionError(f"{source}: not valid YAML ({e})") from e
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
        raise GripperDescriptionError(f"{source}: expected 'schema: {SCHEMA}'")
    g = GripperDescription(
        id=str(doc.get("id", "")),
        title=str(doc.get("title", "")),
        palm=_section(doc, "palm", Palm, source),
        fingers=_section(doc, "fingers", Fingers, source),
        actuator=_section(doc, "actuator", Actuator, source),
        pads=_section(doc, "pads", Pads, source),
        contact=_section(doc, "contact", Contact, source),
        sha256=hashlib.sha256(text.encode()).hexdigest(),
    )
    if not g.id:
        raise GripperDescriptionError(f"{source}: 'id' is required")
    positive = {
        "palm.width": g.palm.width,
        "fingers.link_length": g.fingers.link_length,
        "fingers.thickness": g.fingers.thickness,
        "fingers.link_mass_kg": g.fingers.link_mass_kg,
        "fingers.flexure_torque": g.fingers.flexure_torque,
        "actuator.stroke": g.actuator.stroke,
        "actuator.speed": g.actuator.speed,
        "actuator.stall_torque": g.actuator.stall_torque,
        "pads.size": g.pads.size,
        "contact.stiffness": g.contact.stiffness,
    }
    bad = [k for k, v in positive.items() if v <= 0]
    if bad:
        raise GripperDescriptionError(f"{source}: {bad} must be positive")
    if any(k < 0 or k >= g.fingers.links for k in g.pads.finger_links):
        raise GripperDescriptionError(
            f"{source}: pads.finger_links must index links 0..{g.fingers.links - 1}"
        )
    if any(abs(x) + g.pads.size / 2 > g.palm.width / 2 for x in g.pads.palm_x):
        raise GripperDescriptionError(f"{source}: pads.palm_x places a pad off the palm")
    return g


def load_gripper(path: str | Path | None = None) -> GripperDescription:
    """Load a gripper description file; without a path, gripper #6."""
    text, source = read_description(
        path, "trusstouch.sim.data", "gripper6.yaml", "gripper description", GripperDescriptionError
    )
    return parse_gripper(text, source)
