"""The beam catalogue: members, their symmetry, the angle-of-approach grid and target sets.

Loaded from a YAML file (the packaged default is ``data/catalogue.yaml``) so that users can
add their own members and sets.
"""

from __future__ import annotations

import hashlib
import inspect
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from trusstouch.skills import sections
from trusstouch.skills.errors import InputError
from trusstouch.skills.files import read_description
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


class CatalogueError(InputError):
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


def _parse(doc: Any, source: str, sha256: str) -> Catalogue:
    def fail(msg: str) -> CatalogueError:
        return CatalogueError(f"{source}: {msg}")

    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
        raise fail(f"not a catalogue: expected 'schema: {SCHEMA}'")
    step = doc.get("aoa_step_deg", 10)
    if not isinstance(step, int | float) or step <= 0:
        raise fail(f"aoa_step_deg must be a positive number, got {step!r}")
    members: dict[str, Member] = {}
    for mid, spec in (doc.get("members") or {}).items():
        if not isinstance(spec, dict):
            raise fail(f"members.{mid}: expected a mapping")
        fam = FAMILIES.get(spec.get("family", ""))
        if fam is None:
            raise fail(
                f"members.{mid}.family: {spec.get('family')!r} is not one of {list(FAMILIES)}"
            )
        dims = spec.get("dims") or {}
        required = {p for p in fam.parameters if p != "taper"}
        missing, unknown = required - set(dims), set(dims) - set(fam.parameters)
        if missing or unknown:
            raise fail(f"members.{mid}.dims: missing {sorted(missing)}, unknown {sorted(unknown)}")
        bad = [k for k, v in dims.items() if not isinstance(v, int | float) or v < 0]
        if bad:
            raise fail(f"members.{mid}.dims: {bad} must be non-negative numbers")
        m = Member(
            str(mid), fam, str(spec.get("standard", "")), {k: float(v) for k, v in dims.items()}
        )
        try:
            area = m.section.area_mm2
        except (ValueError, ZeroDivisionError, FloatingPointError) as e:
            raise fail(f"members.{mid}: dimensions give no valid section ({e})") from e
        if not np.isfinite(area) or area <= 0:
            raise fail(f"members.{mid}: dimensions give no valid section")
        members[str(mid)] = m
    sets: dict[str, TargetSet] = {}
    for name, spec in (doc.get("sets") or {}).items():
        ids = spec.get("members") if isinstance(spec, dict) else None
        if not isinstance(ids, list) or not ids:
            raise fail(f"sets.{name}.members: expected a non-empty list")
        unknown_ids = [i for i in ids if i not in members]
        if unknown_ids:
            raise fail(f"sets.{name}.members: unknown members {unknown_ids}")
        sets[str(name)] = TargetSet(
            str(name), str(spec.get("title", "")), tuple(members[i] for i in ids), float(step)
        )
    return Catalogue(str(doc.get("id", "unnamed")), members, sets, sha256)


def load_catalogue(path: str | Path | None = None) -> Catalogue:
    """Load a catalogue file; without a path, the packaged default."""
    text, source = read_description(
        path, "trusstouch.skills.data", "catalogue.yaml", "catalogue", CatalogueError
    )
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise CatalogueError(f"{source}: not valid YAML ({e})") from e
    return _parse(doc, source, hashlib.sha256(text.encode()).hexdigest())
