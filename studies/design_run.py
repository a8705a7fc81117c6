"""One design request, from the validated request to every file a design leaves: the
optimisation (checkpointed, resumable, cancellable), its exports (densities, STL, record),
the gripper description the simulator loads, the figures and the HTML report. The CLI
(`trusstouch design`) and the zenoh designer service both run requests through here."""

from __future__ import annotations

import dataclasses
import inspect
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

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
from trusstouch.designer.optimise import Checkpoint, Design, optimise
from trusstouch.designer.problem import DesignProblem, ProblemError
from trusstouch.designer.state import IterationRecord
from trusstouch.reports.design_report import (
    comparison_figure,
    convergence_figure,
    density_figure,
    write_design_report,
)
from trusstouch.sim.designed_gripper import designed_gripper, write_designed_gripper

CASES: dict[str, Callable[..., DesignProblem]] = {
    "gripper": gripper_finger,
    "inverter": force_inverter,
}
_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
_KEYS = {"id", "case", "case_options", "problem", "fabrication", "compare_without_stiff"}
FINGER_MM = 100.0
OnIteration = Callable[[str, IterationRecord], None]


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
        """Validate a JSON request; the error names the field at fault."""
        if not isinstance(d, dict):
            raise ProblemError("request: expected a JSON object")
        unknown = set(d) - _KEYS - {"solver"}
        if unknown:
            raise ProblemError(f"request: unknown fields {sorted(unknown)}, known {sorted(_KEYS)}")
        design_id = d.get("id")
        if not isinstance(design_id, str) or not _ID.match(design_id):
            raise ProblemError("id: 1-64 letters, digits, '_', '.' or '-', starting alphanumeric")
        if ("case" in d) == ("problem" in d):
            raise ProblemError("request: give either a case or a problem")
        if "problem" in d:
            problem = DesignProblem.from_dict(d["problem"])
        else:
            problem = _case(d["case"], d.get("case_options", {}))
        fab = d.get("fabrication", {})
        if not isinstance(fab, dict):
            raise ProblemError("fabrication: expected an object")
        fields = {f.name for f in dataclasses.fields(Fabrication)}
        if set(fab) - fields:
            raise ProblemError(f"fabrication: unknown {sorted(set(fab) - fields)}")
        if any(isinstance(v, bool) or not isinstance(v, int | float) for v in fab.values()):
            raise ProblemError("fabrication: every value must be a number")
        # By default the jaw is gripper #6's finger length (5 links of 20 mm) long.
        fab = {"element_size_mm": FINGER_MM / problem.shape[0], **fab}
        try:
            fabrication = Fabrication(**fab)
        except ValueError as e:
            raise ProblemError(str(e)) from e
        compare = d.get("compare_without_stiff", False)
        if not isinstance(compare, bool):
            raise ProblemError("compare_without_stiff: expected true or false")
        if compare and not problem.stiff:
            raise ProblemError("compare_without_stiff: the problem has no stiffer regions")
        solver = d.get("solver", "auto")
        if solver not in SOLVER_NAMES:
            raise ProblemError(f"solver: {solver!r} is not one of {list(SOLVER_NAMES)}")
        return cls(design_id, problem, fabrication, compare, solver)


def _case(name: object, options: object) -> DesignProblem:
    if name not in CASES:
        raise ProblemError(f"case: {name!r} is not one of {sorted(CASES)}")
    if not isinstance(options, dict):
        raise ProblemError("case_options: expected an object")
    factory = CASES[str(name)]
    known = set(inspect.signature(factory).parameters)
    if set(options) - known:
        raise ProblemError(f"case_options: unknown {sorted(set(options) - known)}")
    try:
        return factory(**options)
    except (TypeError, ValueError) as e:
        raise ProblemError(f"case_options: {e}") from e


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
