"""The beam catalogue: members, their symmetry, the angle-of-approach grid and target sets.

Loaded from a YAML file (the packaged default is ``data/catalogue.yaml``) so that users can
add their own members and sets; :class:`CatalogueFile` is its schema.
"""

from __future__ import annotations

import hashlib
import inspect
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    ConfigDict,
    Field,
    StrictFloat,
    ValidationInfo,
    field_validator,
    model_validator,
)

from trusstouch.skills import sections
from trusstouch.skills.files import read_description
from trusstouch.skills.schema import (
    SchemaError,
    Strict,
    expect_schema,
    invalid,
    read_yaml,
    validate,
)
from trusstouch.skills.sections import Section

SCHEMA = "trusstouch-catalogue/1"


@dataclass(frozen=True)
class Family:
    """A shape family: how to build its section and its rotational symmetry order."""

    name: str
    builder: Callable[..., Section]
    symmetry_order: int | None
    """Rotations by multiples of 360/order map the section onto itself; None: any rotation."""

    @property
    def parameters(self) -> tuple[str, ...]:
        return tuple(inspect.signature(self.builder).parameters)


FAMILIES: dict[str, Family] = {
    f.name: f
    for f in (
        Family("angle", sections.angle, 1),
        Family("tee", sections.tee, 1),
        Family("i_beam", sections.i_beam, 2),
        Family("channel", sections.channel, 1),
        Family("square_hollow", sections.square_hollow, 4),
        Family("circular_hollow", sections.circular_hollow, None),
    )
}


class CatalogueError(SchemaError):
    """A catalogue file or a lookup in it is invalid; the message names the problem."""


def wrap_aoa(aoa_deg: float | np.ndarray) -> Any:
    """Wrap angles into (-180, 180] degrees."""
    wrapped = -((-np.asarray(aoa_deg, dtype=np.float64) + 180.0) % 360.0) + 180.0
    return float(wrapped) if np.ndim(wrapped) == 0 else wrapped


def aoa_difference(a_deg: float | np.ndarray, b_deg: float | np.ndarray) -> Any:
    """The signed turn from ``b_deg`` to ``a_deg``, in [-180, 180) degrees."""
    d = (np.asarray(a_deg, dtype=np.float64) - b_deg + 180.0) % 360.0 - 180.0
    return float(d) if np.ndim(d) == 0 else d


def aoa_grid(step_deg: float) -> np.ndarray:
    """The AoA grid in (-180, 180]: e.g. -170, -160, ..., 180 for 10 degrees."""
    n = round(360.0 / step_deg)
    if n < 1 or not np.isclose(n * step_deg, 360.0):
        raise CatalogueError(f"AoA step {step_deg} deg does not divide 360 deg")
    return np.asarray(wrap_aoa(step_deg * np.arange(1, n + 1) - 180.0))


@dataclass(frozen=True)
class Member:
    """A structural member: a cross-section extruded along its axis."""

    id: str
    family: Family
    standard: str
    dims_mm: Mapping[str, float]

    @cached_property
    def section(self) -> Section:
        return self.family.builder(**self.dims_mm)

    @property
    def symmetry_deg(self) -> tuple[float, ...]:
        """Rotations (degrees) mapping the section onto itself; () for a circle (all)."""
        n = self.family.symmetry_order
        return () if n is None else tuple(360.0 * k / n for k in range(n))

    def aoa_error_deg(self, aoa_deg: float, truth_deg: float) -> float:
        """How far ``aoa_deg`` is from ``truth_deg``, up to the section's symmetry (degrees)."""
        n = self.family.symmetry_order
        if n is None:
            return 0.0
        period = 360.0 / n
        d = (aoa_deg - truth_deg) % period
        return float(min(d, period - d))

    def canonical_aoa(self, aoa_deg: float | np.ndarray) -> Any:
        """The representative of ``aoa_deg``'s symmetry orbit, in [0, 360/order) wrapped.

        Two AoAs with the same canonical AoA give the same contact geometry.
        """
        n = self.family.symmetry_order
        a = np.asarray(aoa_deg, dtype=np.float64)
        if n is None:
            out = np.zeros_like(a)
        else:
            period = 360.0 / n
            out = wrap_aoa(np.round(a % period, 9) % period)
        return float(out) if np.ndim(out) == 0 else np.asarray(out)

    def same_pose(self, aoa_a_deg: float | np.ndarray, aoa_b_deg: float | np.ndarray) -> Any:
        """Whether two AoAs give the member the same contact geometry (equal up to its
        symmetry): the one place that decides it."""
        same = np.isclose(self.canonical_aoa(aoa_a_deg), self.canonical_aoa(aoa_b_deg))
        return bool(same) if np.ndim(same) == 0 else same


@dataclass(frozen=True)
class TargetSet:
    """A named collection of members, the unit of datasets and studies."""

    name: str
    title: str
    members: tuple[Member, ...]
    aoa_step_deg: float

    @property
    def aoas_deg(self) -> np.ndarray:
        return aoa_grid(self.aoa_step_deg)

    def pairs(self, include_symmetric: bool = True) -> Iterator[tuple[Member, float]]:
        """Every (member, AoA) class; without symmetric AoAs only one AoA per orbit."""
        for m in self.members:
            seen: set[float] = set()
            for a in self.aoas_deg:
                if not include_symmetric:
                    c = m.canonical_aoa(a)
                    if c in seen:
                        continue
                    seen.add(c)
                yield m, float(a)


@dataclass(frozen=True)
class Catalogue:
    """Members and target sets, with the identity of the file they came from."""

    id: str
    members: Mapping[str, Member]
    sets: Mapping[str, TargetSet]
    sha256: str = field(repr=False)

    def member(self, member_id: str) -> Member:
        try:
            return self.members[member_id]
        except KeyError:
            raise CatalogueError(
                f"unknown member {member_id!r}; known: {', '.join(self.members)}"
            ) from None

    def target_set(self, name: str | int) -> TargetSet:
        try:
            return self.sets[str(name)]
        except KeyError:
            raise CatalogueError(
                f"unknown target set {name!r}; known: {', '.join(self.sets)}"
            ) from None


Dimension = Annotated[StrictFloat, Field(ge=0)]
"""A length in millimetres (or a slope): a finite number, not negative."""


class MemberSpec(Strict):
    """A member as the file gives it: its dimensions must make a section of positive area."""

    model_config = ConfigDict(**Strict.model_config, coerce_numbers_to_str=True)

    family: str
    standard: str = ""
    dims: dict[str, Dimension]

    @field_validator("family")
    @classmethod
    def _known_family(cls, name: str) -> str:
        if name not in FAMILIES:
            raise ValueError(f"must be one of {list(FAMILIES)}, got {name!r}")
        return name

    @field_validator("dims")
    @classmethod
    def _valid_section(cls, dims: dict[str, float], info: ValidationInfo) -> dict[str, float]:
        fam = FAMILIES.get(info.data.get("family", ""))
        if fam is None:
            return dims  # the family is reported; its parameters are unknown
        required = {p for p in fam.parameters if p != "taper"}
        missing, unknown = required - set(dims), set(dims) - set(fam.parameters)
        if missing or unknown:
            found = [
                f"{what} {sorted(keys)}"
                for what, keys in (("missing", missing), ("unknown", unknown))
                if keys
            ]
            raise ValueError(f"{', '.join(found)}; {fam.name} takes {list(fam.parameters)}")
        try:
            area = fam.builder(**dims).area_mm2
        except (ValueError, ZeroDivisionError, FloatingPointError) as e:
            raise ValueError(f"the dimensions give no valid section ({e})") from e
        if not np.isfinite(area) or area <= 0:
            raise ValueError(f"the dimensions give no valid section (area {area} mm2)")
        return dims


class SetSpec(Strict):
    """A target set as the file gives it: a title and the ids of at least one member."""

    model_config = ConfigDict(**Strict.model_config, coerce_numbers_to_str=True)

    title: str = ""
    members: list[str]

    @field_validator("members")
    @classmethod
    def _not_empty(cls, ids: list[str]) -> list[str]:
        if not ids:
            raise ValueError("must name at least one member")
        return ids


class CatalogueFile(Strict):
    """A catalogue file: members by id, target sets naming them, the AoA grid's step."""

    model_config = ConfigDict(**Strict.model_config, coerce_numbers_to_str=True)

    schema_: Literal["trusstouch-catalogue/1"] = Field(alias="schema")
    id: str = "unnamed"
    aoa_step_deg: Annotated[StrictFloat, Field(gt=0)] = 10.0
    members: dict[str, MemberSpec] = Field(default_factory=dict)
    sets: dict[str, SetSpec] = Field(default_factory=dict)

    @field_validator("aoa_step_deg")
    @classmethod
    def _divides_a_turn(cls, step: float) -> float:
        aoa_grid(step)
        return step

    @model_validator(mode="after")
    def _sets_name_members(self) -> CatalogueFile:
        unknown = [
            (
                ("sets", name, "members", i),
                f"unknown member {mid!r}; known: {', '.join(self.members)}",
            )
            for name, s in self.sets.items()
            for i, mid in enumerate(s.members)
            if mid not in self.members
        ]
        if unknown:
            raise invalid(type(self).__name__, unknown)
        return self

    def catalogue(self, sha256: str) -> Catalogue:
        """The catalogue this file describes; ``sha256`` identifies the file's text."""
        members = {
            mid: Member(mid, FAMILIES[m.family], m.standard, dict(m.dims))
            for mid, m in self.members.items()
        }
        sets = {
            name: TargetSet(name, s.title, tuple(members[i] for i in s.members), self.aoa_step_deg)
            for name, s in self.sets.items()
        }
        return Catalogue(self.id, members, sets, sha256)


def load_catalogue(path: str | Path | None = None) -> Catalogue:
    """Load a catalogue file; without a path, the packaged default."""
    text, source = read_description(
        path, "trusstouch.skills.data", "catalogue.yaml", "catalogue", CatalogueError
    )
    doc = read_yaml(text, source, CatalogueError)
    expect_schema(doc, SCHEMA, "a catalogue file", CatalogueError)
    spec = validate(CatalogueFile, doc, CatalogueError)
    return spec.catalogue(hashlib.sha256(text.encode()).hexdigest())
