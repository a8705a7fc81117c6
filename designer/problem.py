"""The design request: a validated, JSON-friendly description of a mechanism problem.

Regions are :class:`Box` es in mesh coordinates: element units, origin at the domain's
lower corner, so the domain is ``[0, nelx] x [0, nely] (x [0, nelz])``. Each axis given is a
closed interval ``[lo, hi]``; an omitted axis spans the whole domain. A box selects the
nodes lying in it (supports, ports) or the elements whose centres lie in it (passive and
stiff regions): ``{"x": [0, 0]}`` is the left edge's nodes, ``{"x": [0, 10], "y": [0, 5]}``
the 10 x 5 elements in that corner.

A problem's rules are one model, :class:`ProblemSpec` (the schema layer): a problem read
from a file or a payload is checked by it, and so is one built in code, so every error
names the key at fault (``problem: supports[0].box.x: ...``).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Annotated, Any, Literal, Self

import numpy as np
from numpy.typing import NDArray
from pydantic import (
    AfterValidator,
    BeforeValidator,
    Field,
    StrictFloat,
    StrictInt,
    field_validator,
    model_validator,
)

from trusstouch.skills.schema import Loc, SchemaError, Strict, invalid, validate_data

Axis = Literal["x", "y", "z"]
AXES: tuple[Axis, ...] = ("x", "y", "z")
_TOL = 1e-9
_SCALARS = ("volfrac", "rmin", "penal", "nu", "e0", "e_min", "move", "tol")
Found = list[tuple[Loc, str]]
"""Problems found by a check: each key path (relative to what was checked) and its text."""


class ProblemError(SchemaError):
    """A design request that cannot be solved; each line names the offending key."""


@dataclass(frozen=True)
class Box:
    """Axis-aligned box in mesh coordinates; ``None`` for an axis means the whole extent."""

    x: tuple[float, float] | None = None
    y: tuple[float, float] | None = None
    z: tuple[float, float] | None = None

    def interval(self, axis: int, extent: int) -> tuple[float, float]:
        """The box's interval along ``axis`` (0, 1, 2), the whole ``[0, extent]`` if omitted."""
        span = (self.x, self.y, self.z)[axis]
        return (0.0, float(extent)) if span is None else span

    def node_ranges(self, shape: tuple[int, ...]) -> tuple[range, ...]:
        """Per axis, the grid indices of the nodes inside the box."""
        spans = (self.interval(k, n) for k, n in enumerate(shape))
        return tuple(range(math.ceil(lo - _TOL), math.floor(hi + _TOL) + 1) for lo, hi in spans)

    def element_ranges(self, shape: tuple[int, ...]) -> tuple[range, ...]:
        """Per axis, the grid indices of the elements whose centres are inside the box."""
        spans = (self.interval(k, n) for k, n in enumerate(shape))
        return tuple(
            range(math.ceil(lo - 0.5 - _TOL), math.floor(hi - 0.5 + _TOL) + 1) for lo, hi in spans
        )

    def problems(self, shape: tuple[int, ...], *, elements: bool) -> Found:
        """Why the box does not lie in the domain or selects no node (element), if so."""
        found: Found = []
        for k, span in enumerate((self.x, self.y, self.z)):
            if span is None:
                continue
            if k >= len(shape):
                found.append(((AXES[k],), f"axis not in a {len(shape)}D domain"))
            elif span[0] < -_TOL or span[1] > shape[k] + _TOL:
                where = f"[{span[0]}, {span[1]}] lies outside the domain [0, {shape[k]}]"
                found.append(((AXES[k],), where))
        ranges = self.element_ranges(shape) if elements else self.node_ranges(shape)
        if not found and any(len(r) == 0 for r in ranges):
            found.append(((), f"selects no {'elements' if elements else 'nodes'}"))
        return found

    def to_dict(self) -> dict[str, list[float]]:
        spans = zip(AXES, (self.x, self.y, self.z), strict=True)
        return {a: list(s) for a, s in spans if s is not None}


@dataclass(frozen=True)
class Support:
    """Nodes in ``box`` have the displacement components ``fix`` (e.g. ``("x", "y")``) held."""

    box: Box
    fix: tuple[str, ...]

    def to_dict(self) -> dict[str, Any]:
        return {"box": self.box.to_dict(), "fix": list(self.fix)}


@dataclass(frozen=True)
class Port:
    """Output port: nodes in ``box``, a ``direction`` and the spring ``spring`` on it.

    With several nodes the port's displacement is their mean along the direction and the
    spring is shared equally between them.
    """

    box: Box
    direction: tuple[float, ...]
    spring: float

    def problems(self, shape: tuple[int, ...]) -> Found:
        """Why the port does not fit the domain, if it does not."""
        found: Found = [(("box", *at), m) for at, m in self.box.problems(shape, elements=False)]
        if len(self.direction) != len(shape):
            n = len(self.direction)
            found.append((("direction",), f"expected {len(shape)} components, got {n}"))
        return found

    def to_dict(self) -> dict[str, Any]:
        return {"box": self.box.to_dict(), "direction": list(self.direction), "spring": self.spring}


@dataclass(frozen=True)
class InputPort(Port):
    """Input (actuator) port: a port loaded by ``force``, shared equally by its nodes."""

    force: float

    def to_dict(self) -> dict[str, Any]:
        return super().to_dict() | {"force": self.force}


@dataclass(frozen=True)
class StiffRegion:
    """Elements in ``box`` are ``alpha`` times as stiff at the same density (a contact pad)."""

    box: Box
    alpha: float

    def to_dict(self) -> dict[str, Any]:
        return {"box": self.box.to_dict(), "alpha": self.alpha}


@dataclass(frozen=True)
class Symmetry:
    """The model is the half on one side of the plane ``axis`` = its ``side`` ("min"/"max")
    face; nodes on the plane have their normal component held (rollers)."""

    axis: str
    side: Literal["min", "max"]

    def to_dict(self) -> dict[str, str]:
        return {"axis": self.axis, "side": self.side}

    def box(self, shape: tuple[int, ...]) -> Box:
        """The plane as a box of nodes."""
        k = AXES.index(self.axis)
        at = 0.0 if self.side == "min" else float(shape[k])
        return Box(**{self.axis: (at, at)})


def element_mask(boxes: Sequence[Box], shape: tuple[int, ...]) -> NDArray[np.bool_]:
    """Elements (grid-shaped) whose centres lie in any of the boxes."""
    mask = np.zeros(shape, dtype=bool)
    for b in boxes:
        mask[np.ix_(*b.element_ranges(shape))] = True
    return mask


def region_cells(
    groups: Sequence[Sequence[Box]], shape: tuple[int, ...]
) -> tuple[list[NDArray[np.bool_]], NDArray[np.float64]]:
    """The elements of each group of boxes (those of :func:`element_mask`) on the coarse
    grid that the boxes' bounds cut the domain into: a mask per group and the number of
    elements in each cell. It costs what the boxes do, not what the domain does, so that a
    problem is validated before its size is judged."""
    spans = [[b.element_ranges(shape) for b in group] for group in groups]
    every = [ranges for group in spans for ranges in group]
    cuts = [
        np.unique([0, n, *(r[k].start for r in every), *(r[k].stop for r in every)])
        for k, n in enumerate(shape)
    ]
    masks = []
    for group in spans:
        mask = np.zeros([len(c) - 1 for c in cuts], dtype=bool)
        for ranges in group:
            at = (
                np.arange(*np.searchsorted(c, (r.start, r.stop)))
                for c, r in zip(cuts, ranges, strict=True)
            )
            mask[np.ix_(*at)] = True
        masks.append(mask)
    sizes = [np.diff(c).astype(np.float64) for c in cuts]
    return masks, functools.reduce(np.multiply.outer, sizes)


@dataclass(frozen=True)
class DesignProblem:
    """Maximise the output port's displacement under the input force.

    ``volfrac`` limits the material over the whole domain (passive solid included),
    ``rmin`` is the filter radius in element units, ``e0``/``e_min`` the solid and void
    moduli of modified SIMP with exponent ``penal``; ``move`` is the optimiser's move limit
    per iteration and ``tol`` the convergence bound on the largest change of a design
    variable. A problem built in code is checked by :class:`ProblemSpec` like one read.
    """

    shape: tuple[int, ...]
    supports: tuple[Support, ...]
    input_port: InputPort
    output_port: Port
    volfrac: float = 0.3
    rmin: float = 1.5
    penal: float = 3.0
    nu: float = 0.3
    e0: float = 1.0
    e_min: float = 1e-9
    move: float = 0.1
    tol: float = 0.01
    passive_solid: tuple[Box, ...] = ()
    passive_void: tuple[Box, ...] = ()
    stiff: tuple[StiffRegion, ...] = ()
    symmetry: Symmetry | None = None
    optimiser: str = "oc"
    max_iter: int = 200

    def __post_init__(self) -> None:
        validate_data(ProblemSpec, self.to_dict(), "problem", ProblemError)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON types; :meth:`from_dict` of it gives back an equal problem."""
        return {
            "shape": list(self.shape),
            "supports": [s.to_dict() for s in self.supports],
            "input_port": self.input_port.to_dict(),
            "output_port": self.output_port.to_dict(),
            **{name: getattr(self, name) for name in _SCALARS},
            "passive_solid": [b.to_dict() for b in self.passive_solid],
            "passive_void": [b.to_dict() for b in self.passive_void],
            "stiff": [r.to_dict() for r in self.stiff],
            "symmetry": None if self.symmetry is None else self.symmetry.to_dict(),
            "optimiser": self.optimiser,
            "max_iter": self.max_iter,
        }

    @classmethod
    def from_dict(cls, d: object) -> DesignProblem:
        """Build and validate a problem from a JSON-like dict (the form of :meth:`to_dict`);
        fields other than the shape, supports and ports are optional."""
        return validate_data(ProblemSpec, d, "problem", ProblemError).build()


# -- the schema: what a problem's keys take ---------------------------------------------
_DEFAULT: dict[str, Any] = {f.name: f.default for f in dataclasses.fields(DesignProblem)}


def _two(span: Any) -> Any:
    if not isinstance(span, list | tuple) or len(span) != 2:
        raise ValueError(f"expected [lo, hi], got {span!r}")
    return span


def _ordered(span: tuple[float, float]) -> tuple[float, float]:
    if span[0] > span[1]:
        raise ValueError(f"lower bound {span[0]} exceeds upper bound {span[1]}")
    return span


def _not_zero(force: float) -> float:
    if force == 0.0:
        raise ValueError("must not be zero")
    return force


def _not_null(direction: list[float]) -> list[float]:
    if math.hypot(*direction) == 0.0:
        raise ValueError("must not be zero")
    return direction


Span = Annotated[tuple[StrictFloat, StrictFloat], BeforeValidator(_two), AfterValidator(_ordered)]
"""A closed interval ``[lo, hi]`` along one axis."""


class BoxSpec(Strict):
    """A box: ``[lo, hi]`` for each axis given, the whole extent for one omitted."""

    x: Span | None = None
    y: Span | None = None
    z: Span | None = None

    def build(self) -> Box:
        return Box(self.x, self.y, self.z)


class SupportSpec(Strict):
    """A support: the nodes of ``box`` with the components ``fix`` held."""

    box: BoxSpec
    fix: list[Axis]

    def build(self) -> Support:
        return Support(self.box.build(), tuple(self.fix))


class PortSpec(Strict):
    """A port: the nodes of ``box``, a non-zero ``direction`` and a spring."""

    box: BoxSpec
    direction: Annotated[list[StrictFloat], AfterValidator(_not_null)]
    spring: Annotated[StrictFloat, Field(ge=0.0)]

    def build(self) -> Port:
        return Port(self.box.build(), tuple(self.direction), self.spring)


class InputPortSpec(PortSpec):
    """The input port: a port and the non-zero ``force`` on it."""

    force: Annotated[StrictFloat, AfterValidator(_not_zero)]

    def build(self) -> InputPort:
        return InputPort(self.box.build(), tuple(self.direction), self.spring, self.force)


class StiffSpec(Strict):
    """A stiffer region: the elements of ``box``, ``alpha`` (> 0) times as stiff."""

    box: BoxSpec
    alpha: Annotated[StrictFloat, Field(gt=0.0)]

    def build(self) -> StiffRegion:
        return StiffRegion(self.box.build(), self.alpha)


class SymmetrySpec(Strict):
    """The symmetry plane: an axis and the face (``min`` or ``max``) it lies on."""

    axis: Axis
    side: Literal["min", "max"]

    def build(self) -> Symmetry:
        return Symmetry(self.axis, self.side)


class ProblemSpec(Strict):
    """A design problem's keys (:meth:`DesignProblem.to_dict`'s form) and their rules."""

    shape: list[Annotated[StrictInt, Field(ge=1)]]
    supports: list[SupportSpec]
    input_port: InputPortSpec
    output_port: PortSpec
    volfrac: Annotated[StrictFloat, Field(gt=0.0, lt=1.0)] = _DEFAULT["volfrac"]
    rmin: Annotated[StrictFloat, Field(gt=0.0)] = _DEFAULT["rmin"]
    penal: Annotated[StrictFloat, Field(ge=1.0)] = _DEFAULT["penal"]
    nu: Annotated[StrictFloat, Field(gt=-1.0, lt=0.5)] = _DEFAULT["nu"]
    e0: Annotated[StrictFloat, Field(gt=0.0)] = _DEFAULT["e0"]
    e_min: Annotated[StrictFloat, Field(gt=0.0)] = _DEFAULT["e_min"]
    move: Annotated[StrictFloat, Field(gt=0.0, le=1.0)] = _DEFAULT["move"]
    tol: Annotated[StrictFloat, Field(ge=0.0)] = _DEFAULT["tol"]
    passive_solid: list[BoxSpec] = Field(default_factory=list)
    passive_void: list[BoxSpec] = Field(default_factory=list)
    stiff: list[StiffSpec] = Field(default_factory=list)
    symmetry: SymmetrySpec | None = None
    optimiser: Literal["oc", "mma"] = "oc"
    max_iter: Annotated[StrictInt, Field(ge=1)] = _DEFAULT["max_iter"]

    @field_validator("shape")
    @classmethod
    def _two_or_three(cls, shape: list[int]) -> list[int]:
        if len(shape) not in (2, 3):
            raise ValueError(f"expected 2 or 3 element counts, got {len(shape)}")
        return shape

    @field_validator("supports")
    @classmethod
    def _some(cls, supports: list[SupportSpec]) -> list[SupportSpec]:
        if not supports:
            raise ValueError("at least one support is needed")
        return supports

    @model_validator(mode="after")
    def _fits_the_domain(self) -> Self:
        """The rules that need the domain's shape or several keys, each at its key."""
        shape, axes = tuple(self.shape), AXES[: len(self.shape)]
        found: Found = []

        def under(prefix: Loc, sub: Found) -> None:
            found.extend(((*prefix, *at), m) for at, m in sub)

        for i, s in enumerate(self.supports):
            under(("supports", i, "box"), s.box.build().problems(shape, elements=False))
            if not s.fix or any(a not in axes for a in s.fix):
                found.append((("supports", i, "fix"), f"expected components of {axes}"))
        under(("input_port",), self.input_port.build().problems(shape))
        under(("output_port",), self.output_port.build().problems(shape))
        for name in ("passive_solid", "passive_void"):
            for i, b in enumerate(getattr(self, name)):
                under((name, i), b.build().problems(shape, elements=True))
        for i, r in enumerate(self.stiff):
            under(("stiff", i, "box"), r.box.build().problems(shape, elements=True))
        if self.symmetry is not None and self.symmetry.axis not in axes:
            found.append((("symmetry", "axis"), f"expected one of {axes}"))
        if self.e_min >= self.e0:
            found.append((("e_min",), f"must be below e0 = {self.e0}, got {self.e_min}"))
        found = found or self._volume_problems()  # the masks need every box in the domain
        if found:
            raise invalid("problem", found)
        return self

    def _volume_problems(self) -> Found:
        """The passive regions against each other and the volume limit."""
        (solid, void), cells = region_cells(
            [[b.build() for b in self.passive_solid], [b.build() for b in self.passive_void]],
            tuple(self.shape),
        )
        total = cells.sum()
        if (solid & void).any():
            return [(("passive_void",), "overlaps passive_solid")]
        if cells[solid].sum() / total >= self.volfrac:
            return [(("volfrac",), "the passive solid alone fills the volume limit")]
        if 1.0 - cells[void].sum() / total <= self.volfrac:
            return [(("volfrac",), "the passive void leaves no room below the volume limit")]
        return []

    def build(self) -> DesignProblem:
        """The problem these keys describe."""
        return DesignProblem(
            shape=tuple(self.shape),
            supports=tuple(s.build() for s in self.supports),
            input_port=self.input_port.build(),
            output_port=self.output_port.build(),
            **{name: getattr(self, name) for name in _SCALARS},
            passive_solid=tuple(b.build() for b in self.passive_solid),
            passive_void=tuple(b.build() for b in self.passive_void),
            stiff=tuple(r.build() for r in self.stiff),
            symmetry=None if self.symmetry is None else self.symmetry.build(),
            optimiser=self.optimiser,
            max_iter=self.max_iter,
        )
