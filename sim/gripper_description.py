"""Gripper description files: the geometry, stiffness and pad layout the simulator builds.

The default file describes the thesis's gripper #6; the topology designer writes new ones.
:class:`GripperFile` is the file's schema, one model per section; a valid file becomes a
:class:`GripperDescription` of plain dataclasses.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Literal

from pydantic import ConfigDict, Field, StrictFloat, StrictInt, field_validator, model_validator

from trusstouch.skills.files import read_description
from trusstouch.skills.schema import (
    Loc,
    SchemaError,
    Strict,
    expect_schema,
    invalid,
    read_yaml,
    validate,
)

SCHEMA = "trusstouch-gripper/1"


class GripperDescriptionError(SchemaError):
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
class Holding:
    """When a grasp holds the robot in the load test: the palm slips less than
    ``max_slip_mm`` along the member and turns less than ``max_rotation_deg`` about it
    under the full load, having turned at most ``max_settle_deg`` when the wrist let go."""

    max_slip_mm: float = 3.0
    max_rotation_deg: float = 8.0
    max_settle_deg: float = 10.0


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
    holding: Holding = field(default_factory=Holding)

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


Number = StrictFloat
"""A finite number (an integer will do; true/false and text will not)."""
Positive = Annotated[StrictFloat, Field(gt=0)]
NonNegative = Annotated[StrictFloat, Field(ge=0)]


class PalmSpec(Strict):
    """The palm block (mm): its face's x extent, its thickness and z depth."""

    width: Positive
    thickness: Positive
    depth: Positive


class FingersSpec(Strict):
    """Each finger: a chain of ``links`` links (mm, kg, N m, degrees)."""

    hinge_x: Number
    links: Annotated[StrictInt, Field(ge=1)]
    link_length: Positive
    thickness: Positive
    width: Positive
    link_mass_kg: Positive
    flexure_torque: Positive
    rest_curl: Number


class ActuatorSpec(Strict):
    """The linear actuator: stroke (mm), finger angles (degrees), speed, torque."""

    stroke: Positive
    open_angle: Number
    closed_angle: Number
    curl_per_joint: Number
    speed: Positive
    stall_torque: Positive


class PadsSpec(Strict):
    """The FSR pads: button size and height (mm), palm positions, finger links."""

    size: Positive
    proud: Number
    palm_x: tuple[Number, ...]
    finger_links: tuple[Annotated[StrictInt, Field(ge=0)], ...]


class ContactSpec(Strict):
    """Pad-to-steel contact: stiffness, damping and Coulomb friction."""

    stiffness: Positive
    damping: NonNegative
    friction: NonNegative


class HoldingSpec(Strict):
    """The load test's limits (mm, degrees): beyond them the grasp slid or turned."""

    max_slip_mm: Positive = Holding.max_slip_mm
    max_rotation_deg: Positive = Holding.max_rotation_deg
    max_settle_deg: Positive = Holding.max_settle_deg


class GripperFile(Strict):
    """A gripper description file; pads must sit on the palm and on links that exist."""

    model_config = ConfigDict(**Strict.model_config, coerce_numbers_to_str=True)

    schema_: Literal["trusstouch-gripper/1"] = Field(alias="schema")
    id: str
    title: str = ""
    palm: PalmSpec
    fingers: FingersSpec
    actuator: ActuatorSpec
    pads: PadsSpec
    contact: ContactSpec
    holding: HoldingSpec = Field(default_factory=HoldingSpec)

    @field_validator("id")
    @classmethod
    def _named(cls, name: str) -> str:
        if not name:
            raise ValueError("must not be empty")
        return name

    @model_validator(mode="after")
    def _pads_fit(self) -> GripperFile:
        half, size, links = self.palm.width / 2, self.pads.size, self.fingers.links
        found: list[tuple[Loc, str]] = [
            (
                ("pads", "palm_x", i),
                f"places a {size:g} mm pad off the palm: |x| + size/2 = {abs(x) + size / 2:g} mm "
                f"> palm.width/2 = {half:g} mm",
            )
            for i, x in enumerate(self.pads.palm_x)
            if abs(x) + size / 2 > half
        ]
        found += [
            (
                ("pads", "finger_links", i),
                f"no link {k}: the fingers have links 0..{links - 1}",
            )
            for i, k in enumerate(self.pads.finger_links)
            if k >= links
        ]
        if found:
            raise invalid(type(self).__name__, found)
        return self

    def description(self, sha256: str) -> GripperDescription:
        """The description this file gives; ``sha256`` identifies the file's text."""
        return GripperDescription(
            id=self.id,
            title=self.title,
            palm=Palm(**self.palm.model_dump()),
            fingers=Fingers(**self.fingers.model_dump()),
            actuator=Actuator(**self.actuator.model_dump()),
            pads=Pads(**self.pads.model_dump()),
            contact=Contact(**self.contact.model_dump()),
            sha256=sha256,
            holding=Holding(**self.holding.model_dump()),
        )


def parse_gripper(text: str, source: str) -> GripperDescription:
    """Parse and validate the YAML text of a gripper description."""
    doc = read_yaml(text, source, GripperDescriptionError)
    expect_schema(doc, SCHEMA, "a gripper description", GripperDescriptionError)
    spec = validate(GripperFile, doc, GripperDescriptionError)
    return spec.description(hashlib.sha256(text.encode()).hexdigest())


def load_gripper(path: str | Path | None = None) -> GripperDescription:
    """Load a gripper description file; without a path, gripper #6."""
    text, source = read_description(
        path, "trusstouch.sim.data", "gripper6.yaml", "gripper description", GripperDescriptionError
    )
    return parse_gripper(text, source)
