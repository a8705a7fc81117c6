"""Design requests: validation with errors naming the field, dict round trip, the cases,
their estimated memory and the limits a run puts on it."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import tracemalloc
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from trusstouch.designer.cases import force_inverter, gripper_finger
from trusstouch.designer.filter import filter_matrix
from trusstouch.designer.optimise import estimate_memory, filter_reach
from trusstouch.designer.problem import (
    Box,
    DesignProblem,
    ProblemError,
    StiffRegion,
    element_mask,
    region_cells,
)
from trusstouch.studies.design_run import (
    GIB,
    DesignLimits,
    DesignRequest,
    DesignTooLarge,
    load_request,
)


def _inverter_dict() -> dict[str, Any]:
    return force_inverter(12, 6).to_dict()


@pytest.mark.parametrize(
    "problem",
    [force_inverter(), gripper_finger(), gripper_finger(dim=3), gripper_finger(60, 30, alpha=1.0)],
)
def test_round_trip_through_json(problem: DesignProblem) -> None:
    assert DesignProblem.from_dict(json.loads(json.dumps(problem.to_dict()))) == problem


def test_benchmark_sizes() -> None:
    assert gripper_finger().shape == (120, 60)
    assert gripper_finger(dim=3).shape == (40, 20, 10)


def test_optional_fields_take_defaults() -> None:
    d = _inverter_dict()
    minimal = {k: d[k] for k in ("shape", "supports", "input_port", "output_port")}
    problem = DesignProblem.from_dict(minimal)
    assert problem.volfrac == 0.3
    assert problem.optimiser == "oc"
    assert problem.symmetry is None


def _set(d: dict[str, Any], path: str, value: object) -> dict[str, Any]:
    *keys, last = path.split(".")
    node: Any = d
    for key in keys:
        node = node[int(key)] if key.isdigit() else node[key]
    if last.isdigit():
        node[int(last)] = value
    else:
        node[last] = value
    return d


@pytest.mark.parametrize(
    ("path", "value", "message"),
    [
        ("shape", [12, 6, 3, 2], "shape"),
        ("shape", [12, 0], "shape"),
        ("shape", [12.5, 6], r"shape\[0\]"),
        ("volfrac", 1.0, "volfrac"),
        ("volfrac", 0.0, "volfrac"),
        ("rmin", 0.0, "rmin"),
        ("penal", 0.5, "penal"),
        ("e_min", 2.0, "e_min"),
        ("nu", 0.5, "nu"),
        ("move", 0.0, "move"),
        ("max_iter", 0, "max_iter"),
        ("optimiser", "sqp", "optimiser"),
        ("supports", [], "supports"),
        ("supports.0.fix", ["w"], r"supports\[0\].fix"),
        ("supports.0.box", {"x": [0, 13]}, r"supports\[0\].box.x.*outside"),
        ("supports.0.box", {"x": [3, 1]}, r"supports\[0\].box.x"),
        ("supports.0.box", {"x": [0.2, 0.8]}, r"supports\[0\].box: selects no nodes"),
        ("supports.0.box", {"z": [0, 1]}, r"supports\[0\].box.z"),
        ("input_port.box", {"x": [-1, 0]}, r"input_port.box.x"),
        ("input_port.direction", [1, 0, 0], r"input_port.direction"),
        ("input_port.direction", [0, 0], r"input_port.direction"),
        ("input_port.force", 0.0, r"input_port.force"),
        ("output_port.spring", -1.0, r"output_port.spring"),
        ("output_port.box", {"y": [7, 8]}, r"output_port.box.y"),
        ("passive_void", [{"x": [0, 0.2]}], r"passive_void\[0\]: selects no elements"),
        ("passive_solid", [{"x": [0, 12]}], "volfrac"),
        ("stiff", [{"box": {"x": [0, 2]}, "alpha": 0.0}], r"stiff\[0\].alpha"),
        ("symmetry", {"axis": "z", "side": "min"}, "symmetry.axis"),
        ("symmetry", {"axis": "y", "side": "top"}, "symmetry.side"),
    ],
)
def test_bad_problems_name_the_field(path: str, value: object, message: str) -> None:
    with pytest.raises(ProblemError, match=message):
        DesignProblem.from_dict(_set(_inverter_dict(), path, value))


def test_unknown_and_missing_fields() -> None:
    d = _inverter_dict()
    with pytest.raises(ProblemError, match=r"problem: volume: unknown key; expected one of \["):
        DesignProblem.from_dict(d | {"volume": 0.3})
    del d["output_port"]
    with pytest.raises(ProblemError, match=r"problem: output_port: required"):
        DesignProblem.from_dict(d)


def test_every_problem_is_named_at_its_key() -> None:
    d = _inverter_dict() | {"volfrac": float("nan"), "max_iter": True}
    d["supports"][0]["box"] = {"x": [0], "y": "low"}
    d["stiff"] = [{"box": {"x": [0, 2]}, "alpha": "2"}]
    with pytest.raises(ProblemError) as e:
        DesignProblem.from_dict(d)
    assert sorted(e.value.problems) == [
        "problem: max_iter: must be a valid integer, got True",
        "problem: stiff[0].alpha: must be a valid number, got '2'",
        "problem: supports[0].box.x: expected [lo, hi], got [0]",
        "problem: supports[0].box.y: expected [lo, hi], got 'low'",
        "problem: volfrac: must be a finite number, got nan",
    ]
    # The checks against the domain's shape, once every key is well formed: all of them.
    d = _inverter_dict() | {"e_min": 2.0}
    d["supports"][0] = {"box": {"x": [0, 13], "z": [0, 1]}, "fix": ["x"]}
    d["output_port"]["direction"] = [1.0, 0.0, 0.0]
    with pytest.raises(ProblemError) as e:
        DesignProblem.from_dict(d)
    assert e.value.problems == [
        "problem: supports[0].box.x: [0.0, 13.0] lies outside the domain [0, 12]",
        "problem: supports[0].box.z: axis not in a 2D domain",
        "problem: output_port.direction: expected 2 components, got 3",
        "problem: e_min: must be below e0 = 1.0, got 2.0",
    ]


def test_a_problem_built_in_code_is_checked_too() -> None:
    problem = force_inverter(12, 6)
    with pytest.raises(
        ProblemError, match=r"^problem: stiff\[0\].box.y: \[5.0, 9.0\] lies outside"
    ):
        dataclasses.replace(problem, stiff=(StiffRegion(Box(y=(5, 9)), 2.0),))
    with pytest.raises(ProblemError, match=r"^problem: volfrac: must be less than 1, got 2"):
        force_inverter(12, 6, volfrac=2)


def test_overlapping_passive_regions() -> None:
    d = _inverter_dict() | {"passive_solid": [{"x": [0, 2]}], "passive_void": [{"x": [1, 3]}]}
    with pytest.raises(ProblemError, match="passive_void: overlaps passive_solid"):
        DesignProblem.from_dict(d)


def test_box_selection_convention() -> None:
    shape = (10, 4)
    corner = Box(x=(0, 2), y=(0, 1))
    assert corner.element_ranges(shape) == (range(0, 2), range(0, 1))
    assert corner.node_ranges(shape) == (range(0, 3), range(0, 2))
    assert Box(x=(10, 10)).node_ranges(shape) == (range(10, 11), range(0, 5))


def test_a_case_refuses_a_size_of_zero_or_less() -> None:
    # 0 used to stand for the default size: nelx = 0 designed 120 x 60.
    for size in ({"nelx": 0}, {"nely": 0}, {"nelx": -5}, {"nelz": 0, "dim": 3}):
        with pytest.raises(ProblemError, match=r"shape\[\d\]: must be greater than or equal to 1"):
            gripper_finger(**size)  # type: ignore[arg-type]
    with pytest.raises(ProblemError, match=r"shape\[1\]"):
        force_inverter(60, 0)


def test_region_cells_select_what_element_mask_does() -> None:
    rng = np.random.default_rng(3)
    for shape in [(12, 7), (9, 5, 4)]:
        groups = [
            [
                Box(*(tuple(sorted(rng.uniform(0, n, 2))) for n in shape))  # type: ignore[arg-type]
                for _ in range(rng.integers(0, 4))
            ]
            for _ in range(2)
        ]
        masks, cells = region_cells(groups, shape)
        assert cells.sum() == np.prod(shape)
        full = [element_mask(g, shape) for g in groups]
        for mask, exact in zip(masks, full, strict=True):
            assert cells[mask].sum() == exact.sum()
        assert cells[masks[0] & masks[1]].sum() == (full[0] & full[1]).sum()


def test_a_problem_is_validated_at_the_cost_of_its_boxes_not_its_domain() -> None:
    d = force_inverter(20000, 20000).to_dict()  # 4e8 elements
    d["passive_solid"] = [{"x": [0, 10], "y": [0, 10]}]
    d["passive_void"] = [{"x": [100, 200]}]
    tracemalloc.start()
    try:
        DesignProblem.from_dict(d)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 1024**2  # the element masks took 400 MB each


def test_the_estimate_counts_the_filter_as_it_is_built() -> None:
    for rmin, dim in [(1.0, 2), (1.2, 3), (1.5, 2), (2.0, 3), (3.0, 2), (6.0, 2), (2.5, 3)]:
        shape = (15,) * dim
        rows = filter_matrix(shape, rmin, np.ones(15**dim)).getnnz(axis=1)
        assert rows.max() == filter_reach(rmin, dim)  # an element far from the edges
    assert filter_reach(1000.0, 2) == pytest.approx(np.pi * 1000.0**2)


@pytest.mark.slow
def test_the_estimate_is_above_the_peak_of_a_real_run(tmp_path: Path) -> None:
    request = {"id": "peak", "case": "gripper", "case_options": {"nelx": 240, "nely": 120}}
    run = (
        "import resource, sys; from pathlib import Path;"
        "from trusstouch.studies.design_run import DesignRequest, run_design;"
        f"r = {request!r}; r['case_options']['max_iter'] = 2;"
        "run_design(DesignRequest.from_dict(r), Path(sys.argv[1]));"
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024)"
    )
    out = subprocess.run(
        [sys.executable, "-c", run, str(tmp_path)], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    peak = int(out.stdout.split()[-1])
    estimate = estimate_memory(DesignRequest.from_dict(request).problem).total
    # Within a factor of two of the measured peak, either way: the peak of the same run
    # was 0.66 GB alone and 1.38 GB once in the full suite (the estimate says 0.88 GB), so
    # the estimate is a first filter and the memory watchdog is the hard limit.
    assert peak / 2 < estimate < 2 * peak, (peak, estimate)


def test_limits_refuse_with_the_estimate_and_the_limit() -> None:
    request = DesignRequest.from_dict({"id": "x", "case": "gripper"})
    DesignLimits().check(request)  # the default design is well within the defaults
    with pytest.raises(DesignTooLarge) as refused:
        DesignLimits(max_elements=7199, max_memory_bytes=GIB // 4).check(request)
    assert refused.value.problems == [
        "request: 120 x 60 = 7,200 elements, over the limit of 7,199",
        "request: the design needs an estimated 0.4 GiB (assembly 0.0 GiB, filter 0.0 GiB, "
        "factorisation 0.1 GiB), over the limit of 0.2 GiB",
    ]


@pytest.mark.parametrize(
    ("text", "says"),
    [
        (
            '{"id": "x", "case": "gripper", "case_options": ' + "[" * 5000 + "]" * 5000 + "}",
            "nests 5001 levels deep",
        ),
        (
            '{"id": "x", "case": "gripper", "case_options": {"nelx": ' + "9" * 400 + "}}",
            "(400 digits) is beyond",
        ),
    ],
)
def test_a_request_file_too_deep_or_with_a_huge_number_is_refused(
    tmp_path: Path, text: str, says: str
) -> None:
    path = tmp_path / "request.json"
    path.write_text(text)
    with pytest.raises(ProblemError) as refused:
        load_request(path)
    assert str(refused.value).startswith(f"{path}")
    assert says in str(refused.value)
