"""One design request, from the validated request to every file a design leaves: the
optimisation (checkpointed, resumable, cancellable), its exports (densities, STL, record),
the gripper description the simulator loads, the figures and the HTML report. The CLI
(`trusstouch design`) and the zenoh designer service both run requests through here."""

from __future__ import annotations

import dataclasses
import inspect
import json
import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Self

import pydantic
from pydantic import (
    AfterValidator,
    ConfigDict,
    Field,
    PrivateAttr,
    StrictBool,
    StrictFloat,
    model_validator,
)

from trusstouch.designer.cases import force_inverter, gripper_finger
from trusstouch.designer.export import (
    Fabrication,
    design_record,
    figures,
    write_densities,
    write_record,
    write_stl,
)
from trusstouch.designer.linsolve import SOLVER_NAMES
from trusstouch.designer.optimise import Checkpoint, Design, estimate_memory, optimise
from trusstouch.designer.problem import DesignProblem, Found, ProblemError, ProblemSpec
from trusstouch.designer.state import IterationRecord
from trusstouch.reports.design_report import (
    comparison_figure,
    convergence_figure,
    density_figure,
    write_design_report,
)
from trusstouch.sim.designed_gripper import designed_gripper, write_designed_gripper
from trusstouch.skills.errors import InputError
from trusstouch.skills.files import TextFileError, read_text
from trusstouch.skills.schema import (
    Document,
    SchemaError,
    Strict,
    bounded_json,
    invalid,
    message,
    read_yaml,
    validate,
    validate_data,
)

CASES: dict[str, Callable[..., DesignProblem]] = {
    "gripper": gripper_finger,
    "inverter": force_inverter,
}
_MAKE_CASE = {
    name: pydantic.validate_call(config=ConfigDict(strict=True, allow_inf_nan=False))(factory)
    for name, factory in CASES.items()
}
"""Each case's factory with its options checked against its signature."""
_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
FINGER_MM = 100.0
OnIteration = Callable[[str, IterationRecord], None]
Positive = Annotated[StrictFloat, Field(gt=0.0)]


@dataclass(frozen=True)
class DesignRequest:
    """A design to make: its problem (a standard case or a full problem), how it is made
    (by default at the element size that makes the jaw 100 mm long), and whether to design
    it again without its stiffer regions for comparison."""

    id: str
    problem: DesignProblem
    fabrication: Fabrication = dataclasses.field(default_factory=Fabrication)
    compare_without_stiff: bool = False
    solver: str = "auto"

    @classmethod
    def from_dict(cls, d: object) -> DesignRequest:
        """Validate a JSON request (a payload); each error names the key at fault."""
        return validate_data(RequestSpec, d, "request", ProblemError).request()


GIB = 1024**3


def gib(n: float) -> str:
    """``n`` bytes in GiB, for a message."""
    return f"{n / GIB:,.1f} GiB"


class DesignTooLarge(ProblemError):
    """A design request over the limits of the run that was to take it."""


@dataclass(frozen=True)
class DesignLimits:
    """The largest design a run takes: ``max_elements`` elements, and ``max_memory_bytes``
    of memory at its peak as :func:`estimate_memory` has it. The defaults leave two thirds
    of a 24 GiB machine to everything else: 8 GiB is the 2D gripper case at about
    640 x 320 elements (its filter radius grows with its height), or 800 x 400 with
    ``rmin`` 1.5, and the 3D one at 50 x 25 x 12."""

    max_elements: int = 500_000
    max_memory_bytes: int = 8 * GIB

    def check(self, request: DesignRequest) -> None:
        """Refuse ``request`` (:class:`DesignTooLarge`, with the estimate) if it is over."""
        shape = request.problem.shape
        elements = math.prod(shape)
        found = []
        if elements > self.max_elements:
            size = " x ".join(map(str, shape))
            found.append(f"{size} = {elements:,} elements, over the limit of {self.max_elements:,}")
        need = estimate_memory(request.problem)
        if need.total > self.max_memory_bytes:
            parts = f"assembly {gib(need.assembly)}, filter {gib(need.filter)}, "
            parts += f"factorisation {gib(need.factorisation)}"
            found.append(
                f"the design needs an estimated {gib(need.total)} ({parts}), "
                f"over the limit of {gib(self.max_memory_bytes)}"
            )
        if found:
            raise DesignTooLarge([f"request: {line}" for line in found])


def load_request(path: str | Path) -> DesignRequest:
    """The request of a JSON file; each error names the file, the line and the key."""
    try:
        text = read_text(path)
    except TextFileError as e:
        where = str(path) if e.line is None else f"{path}:{e.line}"
        raise ProblemError(f"{where}: cannot read: {e}") from e
    try:
        data = bounded_json(text, str(path))
    except json.JSONDecodeError as e:
        raise ProblemError(f"{path}:{e.lineno}: not JSON: {e.msg}") from e
    except SchemaError as e:  # nested too deep, an integer too large
        raise ProblemError(e.problems) from e
    try:  # JSON is YAML, which gives the lines (JSON's own parser reads the numbers)
        lines = read_yaml(text, str(path)).lines
    except SchemaError:  # JSON that PyYAML does not read (a tab in the indent): no lines
        lines = {}
    return validate(RequestSpec, Document(str(path), data, lines), ProblemError).request()


def _design_id(name: str) -> str:
    if not _ID.match(name):
        raise ValueError(
            f"must be 1-64 letters, digits, '_', '.' or '-', starting alphanumeric, got {name!r}"
        )
    return name


def _case_name(name: str) -> str:
    if name not in CASES:
        raise ValueError(f"must be one of {sorted(CASES)}, got {name!r}")
    return name


def _solver(name: str) -> str:
    if name not in SOLVER_NAMES:
        raise ValueError(f"must be one of {list(SOLVER_NAMES)}, got {name!r}")
    return name


class FabricationSpec(Strict):
    """How the design is made; a key left out takes :class:`Fabrication`'s default, but
    the element size defaults to the one that makes the jaw 100 mm long."""

    element_size_mm: Positive | None = None
    thickness_mm: Positive | None = None
    youngs_modulus_pa: Positive | None = None
    density_kg_m3: Positive | None = None
    u_in_mm: Positive | None = None

    def build(self, shape: tuple[int, ...]) -> Fabrication:
        # By default the jaw is gripper #6's finger length (5 links of 20 mm) long.
        return Fabrication(
            **{"element_size_mm": FINGER_MM / shape[0], **self.model_dump(exclude_none=True)}
        )


class RequestSpec(Strict):
    """A design request's keys: an id, a standard case (with its options) or a full
    problem, and how the design is made and run."""

    id: Annotated[str, AfterValidator(_design_id)]
    case: Annotated[str, AfterValidator(_case_name)] | None = None
    case_options: dict[str, Any] = Field(default_factory=dict)
    problem: ProblemSpec | None = None
    fabrication: FabricationSpec = FabricationSpec()
    compare_without_stiff: StrictBool = False
    solver: Annotated[str, AfterValidator(_solver)] = "auto"
    _problem: DesignProblem = PrivateAttr()

    @model_validator(mode="after")
    def _one_problem(self) -> Self:
        """Either a case or a problem; the case is made here, so that its options' errors
        name their keys."""
        if (self.case is None) == (self.problem is None):
            raise ValueError("give either a case or a problem")
        if self.problem is None:
            self._problem = _case(str(self.case), self.case_options)
        elif "case_options" in self.model_fields_set:
            raise invalid("request", [(("case_options",), "only with a case")])
        else:
            self._problem = self.problem.build()
        if self.compare_without_stiff and not self._problem.stiff:
            found: Found = [(("compare_without_stiff",), "the problem has no stiffer regions")]
            raise invalid("request", found)
        return self

    def request(self) -> DesignRequest:
        """The request these keys describe."""
        problem = self._problem
        fabrication = self.fabrication.build(problem.shape)
        return DesignRequest(self.id, problem, fabrication, self.compare_without_stiff, self.solver)


def _case(name: str, options: dict[str, Any]) -> DesignProblem:
    """The case ``name`` made with ``options``; a problem is reported at its option's key
    (``case_options.nelx``), or at ``case_options`` for the problem the options make."""
    try:
        return _MAKE_CASE[name](**options)
    except pydantic.ValidationError as e:
        known = list(inspect.signature(CASES[name]).parameters)
        found: Found = [
            (
                ("case_options", *err["loc"]),
                f"unknown option; expected one of {known}"
                if err["type"] == "unexpected_keyword_argument"
                else message(err),
            )
            for err in e.errors()
        ]
    except InputError as e:  # the factory's own check, or the problem's (ProblemError)
        found = [(("case_options",), line) for line in str(e).splitlines()]
    raise invalid("request", found)


def run_design(
    request: DesignRequest,
    out_dir: Path,
    on_iteration: OnIteration | None = None,
    should_stop: Callable[[], bool] | None = None,
    resume: bool = False,
) -> dict[str, Any]:
    """Design ``request`` into ``out_dir/<id>/`` and give its record. The run checkpoints
    every 10 iterations; with ``resume`` it continues from the checkpoint when there is one.
    A cancelled run (``should_stop``) keeps its checkpoint and densities and its record says
    so; nothing else is exported."""
    out = out_dir / request.id
    out.mkdir(parents=True, exist_ok=True)
    checkpoint = Checkpoint(out / "checkpoint.npz")
    fab = request.fabrication

    def report(label: str) -> Callable[[IterationRecord], None] | None:
        return None if on_iteration is None else lambda r: on_iteration(label, r)

    design = optimise(
        request.problem,
        solver=request.solver,
        on_iteration=report("design"),
        should_stop=should_stop,
        checkpoint=checkpoint,
        resume=checkpoint.path if resume and checkpoint.path.exists() else None,
    )
    files = {"densities": write_densities(out / "densities.npz", design).name}
    perf = figures(design, fab)
    if design.cancelled:
        record = {"id": request.id, **design_record(design, fab, perf, files)}
        write_record(out / "design.json", record)
        return record
    files["stl"] = write_stl(out / "design.stl", design, fab).name
    gripper = designed_gripper(design, perf, fab, request.id)
    files["gripper"] = "gripper.yaml"
    write_designed_gripper(out / files["gripper"], gripper)
    images = [
        density_figure(out / "density.png", design, fab, f"design {request.id}").name,
        convergence_figure(out / "convergence.png", design).name,
    ]
    comparison = []
    if request.compare_without_stiff:
        plain = _without_stiff(request, report("without stiffer regions"))
        images.append(
            comparison_figure(
                out / "stiff_comparison.png",
                [("with stiffer regions", design), ("without", plain)],
                fab,
            ).name
        )
        for label, d, p in (
            ("with stiffer regions", design, perf),
            ("without", plain, figures(plain, fab)),
        ):
            comparison.append((label, d.objective, p.output_stiffness, p.f_out))
    files["report"] = "report.html"
    record = {"id": request.id, **design_record(design, fab, perf, files)}
    record["gripper"] = gripper["fingers"]
    if comparison:
        record["comparison"] = [
            {"design": c[0], "objective": c[1], "output_stiffness": c[2], "f_out": c[3]}
            for c in comparison
        ]
    write_record(out / "design.json", record)
    write_design_report(out / files["report"], record, images, comparison)
    return record


def _without_stiff(
    request: DesignRequest, on_iteration: Callable[[IterationRecord], None] | None
) -> Design:
    plain = dataclasses.replace(request.problem, stiff=())
    return optimise(plain, solver=request.solver, on_iteration=on_iteration)
