"""The design request: a validated, JSON-friendly description of a mechanism problem.

Regions are :class:`Box` es in mesh coordinates: element units, origin at the domain's
lower corner, so the domain is ``[0, nelx] x [0, nely] (x [0, nelz])``. Each axis given is a
closed interval ``[lo, hi]``; an omitted axis spans the whole domain. A box selects the
nodes lying in it (supports, ports) or the elements whose centres lie in it (passive and
stiff regions): ``{"x": [0, 0]}`` is the left edge's nodes, ``{"x": [0, 10], "y": [0, 5]}``
the 10 x 5 elements in that corner.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from trusstouch.skills.errors import InputError

AXES = ("x", "y", "z")
OPTIMISERS = ("oc", "mma")
_TOL = 1e-9
# Scalar fields and their admissible ranges: (lo, lo allowed, hi, hi allowed).
_SCALARS: dict[str, tuple[float, bool, float, bool]] = {
    "volfrac": (0.0, False, 1.0, False),
    "rmin": (0.0, False, math.inf, False),
    "penal": (1.0, True, math.inf, False),
    "nu": (-1.0, False, 0.5, False),
    "e0": (0.0, False, math.inf, False),
    "e_min": (0.0, False, math.inf, False),
    "move": (0.0, False, 1.0, True),
    "tol": (0.0, True, math.inf, False),
}


class ProblemError(InputError):
    """A design request that cannot be solved; the message names the offending field."""


def _fail(where: str, message: str) -> ProblemError:
    return ProblemError(f"{where}: {message}")


def _number(value: object, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise _fail(where, f"expected a finite number, got {value!r}")
    return float(value)


def _integer(value: object, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _fail(where, f"expected an integer, got {value!r}")
    return value


def _numbers(value: object, where: str) -> tuple[float, ...]:
    if isinstance(value, str) or not isinstance(value, Sequence):
        raise _fail(where, f"expected a list of numbers, got {value!r}")
    return tuple(_number(v, f"{where}[{i}]") for i, v in enumerate(value))


def _mapping(value: object, where: str, required: set[str], optional: set[str]) -> dict[str, Any]:
    """``value`` as a dict with exactly the allowed keys."""
    if not isinstance(value, Mapping):
        raise _fail(where, f"expected an object, got {value!r}")
    unknown = set(value) - required - optional
    if unknown:
        raise _fail(where, f"unknown field(s) {sorted(map(str, unknown))}")
    missing = required - set(value)
    if missing:
        raise _fail(where, f"missing field(s) {sorted(missing)}")
    return dict(value)


def _list(value: object, where: str) -> list[Any]:
    if isinstance(value, str) or not isinstance(value, Sequence):
        raise _fail(where, f"expected a list, got {value!r}")
    return list(value)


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

    def check(self, shape: tuple[int, ...], where: str, *, elements: bool) -> None:
        """Raise unless the box lies in the domain and selects at least one node (element)."""
        for k, span in enumerate((self.x, self.y, self.z)):
            if span is None:
                continue
            if k >= len(shape):
                raise _fail(f"{where}.{AXES[k]}", f"axis not in a {len(shape)}D domain")
            lo, hi = span
            if lo > hi:
                raise _fail(f"{where}.{AXES[k]}", f"lower bound {lo} exceeds upper bound {hi}")
            if lo < -_TOL or hi > shape[k] + _TOL:
                raise _fail(
                    f"{where}.{AXES[k]}", f"[{lo}, {hi}] lies outside the domain [0, {shape[k]}]"
                )
        ranges = self.element_ranges(shape) if elements else self.node_ranges(shape)
        if any(len(r) == 0 for r in ranges):
            raise _fail(where, f"selects no {'elements' if elements else 'nodes'}")

    def to_dict(self) -> dict[str, list[float]]:
        spans = zip(AXES, (self.x, self.y, self.z), strict=True)
        return {a: list(s) for a, s in spans if s is not None}

    @classmethod
    def from_dict(cls, d: object, where: str) -> Box:
        m = _mapping(d, where, set(), set(AXES))
        spans: dict[str, tuple[float, float]] = {}
        for axis, value in m.items():
            span = _numbers(value, f"{where}.{axis}")
            if len(span) != 2:
                raise _fail(f"{where}.{axis}", f"expected [lo, hi], got {value!r}")
            spans[axis] = (span[0], span[1])
        return cls(**spans)


@dataclass(frozen=True)
class Support:
    """Nodes in ``box`` have the displacement components ``fix`` (e.g. ``("x", "y")``) held."""

    box: Box
    fix: tuple[str, ...]

    def to_dict(self) -> dict[str, Any]:
        return {"box": self.box.to_dict(), "fix": list(self.fix)}

    @classmethod
    def from_dict(cls, d: object, where: str) -> Support:
        m = _mapping(d, where, {"box", "fix"}, set())
        fix = _list(m["fix"], f"{where}.fix")
        return cls(Box.from_dict(m["box"], f"{where}.box"), tuple(fix))


@dataclass(frozen=True)
class Port:
    """Output port: nodes in ``box``, a ``direction`` and the spring ``spring`` on it.

    With several nodes the port's displacement is their mean along the direction and the
    spring is shared equally between them.
    """

    box: Box
    direction: tuple[float, ...]
    spring: float

    def check(self, shape: tuple[int, ...], where: str) -> None:
        self.box.check(shape, f"{where}.box", elements=False)
        if len(self.direction) != len(shape):
            raise _fail(f"{where}.direction", f"expected {len(shape)} components")
        if math.hypot(*self.direction) == 0.0:
            raise _fail(f"{where}.direction", "must not be zero")
        if self.spring < 0.0:
            raise _fail(f"{where}.spring", f"must be >= 0, got {self.spring}")

    def to_dict(self) -> dict[str, Any]:
        return {"box": self.box.to_dict(), "direction": list(self.direction), "spring": self.spring}

    @classmethod
    def from_dict(cls, d: object, where: str) -> Port:
        m = _mapping(d, where, {"box", "direction", "spring"}, set())
        return cls(
            Box.from_dict(m["box"], f"{where}.box"),
            _numbers(m["direction"], f"{where}.direction"),
            _number(m["spring"], f"{where}.spring"),
        )


@dataclass(frozen=True)
class InputPort(Port):
    """Input (actuator) port: a port loaded by ``force``, shared equally by its nodes."""

    force: float

    def to_dict(self) -> dict[str, Any]:
        return super().to_dict() | {"force": self.force}

    @classmethod
    def from_dict(cls, d: object, where: str) -> InputPort:
        m = _mapping(d, where, {"box", "direction", "spring", "force"}, set())
        port = Port.from_dict({k: m[k] for k in ("box", "direction", "spring")}, where)
        return cls(port.box, port.direction, port.spring, _number(m["force"], f"{where}.force"))


@dataclass(frozen=True)
class StiffRegion:
    """Elements in ``box`` are ``alpha`` times as stiff at the same density (a contact pad)."""

    box: Box
    alpha: float

    def to_dict(self) -> dict[str, Any]:
        return {"box": self.box.to_dict(), "alpha": self.alpha}

    @classmethod
    def from_dict(cls, d: object, where: str) -> StiffRegion:
        m = _mapping(d, where, {"box", "alpha"}, set())
        return cls(Box.from_dict(m["box"], f"{where}.box"), _number(m["alpha"], f"{where}.alpha"))


@dataclass(frozen=True)
class Symmetry:
    """The model is the half on one side of the plane ``axis`` = its ``side`` ("min"/"max")
    face; nodes on the plane have their normal component held (rollers)."""

    axis: str
    side: Literal["min", "max"]

    def to_dict(self) -> dict[str, str]:
        return {"axis": self.axis, "side": self.side}

    @classmethod
    def from_dict(cls, d: object, where: str) -> Symmetry:
        m = _mapping(d, where, {"axis", "side"}, set())
        if m["side"] not in ("min", "max"):
            raise _fail(f"{where}.side", f"expected 'min' or 'max', got {m['side']!r}")
        return cls(m["axis"], m["side"])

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


@dataclass(frozen=True)
class DesignProblem:
    """Maximise the output port's displacement under the input force.

    ``volfrac`` limits the material over the whole domain (passive solid included),
    ``rmin`` is the filter radius in element units, ``e0``/``e_min`` the solid and void
    moduli of modified SIMP with exponent ``penal``; ``move`` is the optimiser's move limit
    per iteration and ``tol`` the convergence bound on the largest change of a design
    variable.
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
        self._check_settings()
        dim = len(self.shape)
        for i, s in enumerate(self.supports):
            s.box.check(self.shape, f"supports[{i}].box", elements=False)
            if not s.fix or any(a not in AXES[:dim] for a in s.fix):
                raise _fail(f"supports[{i}].fix", f"expected components of {AXES[:dim]}")
        self.input_port.check(self.shape, "input_port")
        if self.input_port.force == 0.0:
            raise _fail("input_port.force", "must not be zero")
        self.output_port.check(self.shape, "output_port")
        for name in ("passive_solid", "passive_void"):
            for i, b in enumerate(getattr(self, name)):
                b.check(self.shape, f"{name}[{i}]", elements=True)
        for i, r in enumerate(self.stiff):
            r.box.check(self.shape, f"stiff[{i}].box", elements=True)
            if r.alpha <= 0.0:
                raise _fail(f"stiff[{i}].alpha", f"must be > 0, got {r.alpha}")
        if self.symmetry is not None and self.symmetry.axis not in AXES[:dim]:
            raise _fail("symmetry.axis", f"expected one of {AXES[:dim]}")
        self._check_volume()

    def _check_settings(self) -> None:
        if len(self.shape) not in (2, 3) or any(n < 1 for n in self.shape):
            raise _fail("shape", f"expected 2 or 3 positive element counts, got {self.shape}")
        if not self.supports:
            raise _fail("supports", "at least one support is needed")
        for name, (lo, lo_ok, hi, hi_ok) in _SCALARS.items():
            v = getattr(self, name)
            if not ((lo < v or (lo_ok and v == lo)) and (v < hi or (hi_ok and v == hi))):
                interval = f"{'[' if lo_ok else '('}{lo}, {hi}{']' if hi_ok else ')'}"
                raise _fail(name, f"{v} not in {interval}")
        if self.e_min >= self.e0:
            raise _fail("e_min", f"must be below e0 = {self.e0}, got {self.e_min}")
        if self.optimiser not in OPTIMISERS:
            raise _fail("optimiser", f"unknown optimiser {self.optimiser!r}, expected {OPTIMISERS}")
        if self.max_iter < 1:
            raise _fail("max_iter", f"must be >= 1, got {self.max_iter}")

    def _check_volume(self) -> None:
        solid = element_mask(self.passive_solid, self.shape)
        void = element_mask(self.passive_void, self.shape)
        if (solid & void).any():
            raise _fail("passive_void", "overlaps passive_solid")
        if solid.mean() >= self.volfrac:
            raise _fail("volfrac", "the passive solid alone fills the volume limit")
        if 1.0 - void.mean() <= self.volfrac:
            raise _fail("volfrac", "the passive void leaves no room below the volume limit")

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
        required = {"shape", "supports", "input_port", "output_port"}
        optional = {*_SCALARS, "passive_solid", "passive_void", "stiff", "symmetry"}
        m = _mapping(d, "problem", required, optional | {"optimiser", "max_iter"})
        kw: dict[str, Any] = {name: _number(m[name], name) for name in _SCALARS if name in m}
        shape = _list(m["shape"], "shape")
        kw["shape"] = tuple(_integer(v, f"shape[{i}]") for i, v in enumerate(shape))
        supports = _list(m["supports"], "supports")
        kw["supports"] = tuple(
            Support.from_dict(s, f"supports[{i}]") for i, s in enumerate(supports)
        )
        kw["input_port"] = InputPort.from_dict(m["input_port"], "input_port")
        kw["output_port"] = Port.from_dict(m["output_port"], "output_port")
        for name in ("passive_solid", "passive_void"):
            boxes = _list(m.get(name, []), name)
            kw[name] = tuple(Box.from_dict(b, f"{name}[{i}]") for i, b in enumerate(boxes))
        stiff = _list(m.get("stiff", []), "stiff")
        kw["stiff"] = tuple(StiffRegion.from_dict(r, f"stiff[{i}]") for i, r in enumerate(stiff))
        if m.get("symmetry") is not None:
            kw["symmetry"] = Symmetry.from_dict(m["symmetry"], "symmetry")
        if "optimiser" in m:
            kw["optimiser"] = m["optimiser"]
        if "max_iter" in m:
            kw["max_iter"] = _integer(m["max_iter"], "max_iter")
        return cls(**kw)
