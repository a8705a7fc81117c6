"""`trusstouch design` -> `trusstouch sim collect` -> `trusstouch train`: a designed finger
becomes the simulated finger, is grasped with and learned from; and the design's files."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from stl import mesh as stl_mesh

from trusstouch.cli.main import main
from trusstouch.designer.cases import force_inverter
from trusstouch.designer.linsolve import SOLVER_NAMES
from trusstouch.designer.problem import ProblemError
from trusstouch.sim.gripper_description import load_gripper
from trusstouch.skills.dataset import load_dataset
from trusstouch.skills.model import TactileModel
from trusstouch.studies.design_run import DesignRequest, load_request, run_design


def _png(path: Path) -> bool:
    return path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_design_collect_train_end_to_end(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["design", "--out", str(tmp_path), "--id", "finger", "--nelx", "60", "--nely", "30"]
    assert main([*args, "--max-iter", "40", "--element-size-mm", "1.6667"]) == 0
    assert "input force" in capsys.readouterr().out
    out = tmp_path / "finger"
    record = json.loads((out / "design.json").read_text())
    assert record["schema"] == "trusstouch-design/1"
    assert record["run"]["iterations"] == 40
    perf = record["performance"]
    assert perf["f_in"] > 0
    assert perf["f_out"] > 0
    assert perf["mechanical_advantage"] == pytest.approx(perf["f_out"] / perf["f_in"])
    for png in ("density.png", "convergence.png"):
        assert _png(out / png)
    assert "table 3.2" in (out / "report.html").read_text()
    # The STL is the full (mirrored) jaw, inside 60 x 60 elements of 1.6667 mm, extruded 30 mm.
    body = stl_mesh.Mesh.from_file(str(out / "design.stl"))
    size = body.max_ - body.min_
    assert (size[:2] <= 100 + 1e-3).all()
    assert (size[:2] > 80).all()
    assert size[2] == pytest.approx(30, abs=0.1)
    volume, _, _ = body.get_mass_properties()
    solid = np.load(out / "densities.npz")["full"]
    assert volume == pytest.approx(solid.sum() * 1.6667**2 * 30, rel=0.1)

    gripper = load_gripper(out / "gripper.yaml")
    assert gripper.id == "finger"
    assert gripper.fingers.link_length == pytest.approx(100 / gripper.fingers.links, abs=0.1)
    assert gripper.fingers.flexure_torque == pytest.approx(record["gripper"]["flexure_torque"])

    data = tmp_path / "set1.parquet"
    grip = ["--gripper", str(out / "gripper.yaml")]
    collect = ["sim", "collect", *grip, "--set", "1", "--grasps-per-aoa", "1"]
    assert main([*collect, "--out", str(data), "--workers", "0"]) == 0
    assert load_dataset(data).meta.gripper["id"] == "finger"
    model = tmp_path / "finger.model"
    assert main(["train", "--dataset", str(data), "--out", str(model), "--trees", "20"]) == 0
    assert TactileModel.load(model).training["gripper"]["id"] == "finger"


def test_a_3d_design_renders_and_exports(tmp_path: Path) -> None:
    args = ["design", "--out", str(tmp_path), "--id", "cube", "--dim", "3", "--solver", "direct"]
    assert main([*args, "--nelx", "12", "--nely", "6", "--nelz", "4", "--max-iter", "8"]) == 0
    out = tmp_path / "cube"
    assert json.loads((out / "design.json").read_text())["run"]["backend"] == "multifrontal"
    assert _png(out / "density.png")
    assert stl_mesh.Mesh.from_file(str(out / "design.stl")).vectors.shape[0] > 100
    assert load_gripper(out / "gripper.yaml").fingers.width == pytest.approx(4 * 100 / 12, abs=1e-3)


def test_bad_design_requests_give_one_clear_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"id": "b", "case": "gripper", "case_options": {"volfrac": 0}}))
    assert main(["design", "--request", str(bad), "--out", str(tmp_path)]) == 2
    assert "volfrac" in capsys.readouterr().err
    bad.write_text("{")
    assert main(["design", "--request", str(bad), "--out", str(tmp_path)]) == 2
    assert "not JSON" in capsys.readouterr().err
    assert main(["design", "--case", "inverter", "--dim", "3", "--out", str(tmp_path)]) == 2
    assert "gripper case only" in capsys.readouterr().err


def test_request_file_errors_name_the_line_and_key(tmp_path: Path) -> None:
    problem = force_inverter(12, 6).to_dict() | {"volfrac": float("nan")}
    problem["supports"][0]["fix"] = ["x", "w"]
    bad = tmp_path / "bad.json"
    request = {"id": "b", "problem": problem, "fabrication": {"u_in_mm": 0}, "solver": "x"}
    bad.write_text(json.dumps(request, indent=2))  # NaN: Python's JSON writes and reads it
    lines = bad.read_text().splitlines()

    def line(key: str, after: int = 0) -> int:
        return next(n for n, text in enumerate(lines, 1) if n > after and f'"{key}"' in text)

    with pytest.raises(ProblemError) as e:
        load_request(bad)
    fix = line("fix")
    assert e.value.problems == [
        f"{bad}:{fix + 2}: problem.supports[0].fix[1]: must be 'x', 'y' or 'z', got 'w'",
        f"{bad}:{line('volfrac')}: problem.volfrac: must be a finite number, got nan",
        f"{bad}:{line('u_in_mm')}: fabrication.u_in_mm: must be greater than 0, got 0",
        f"{bad}:{line('solver')}: solver: must be one of {list(SOLVER_NAMES)}, got 'x'",
    ]
    bad.write_text('{"id": "b",\n "case": "gripper",\n "case_options": {"nelx": 60.5, "dim": 4}}')
    with pytest.raises(ProblemError) as e:
        load_request(bad)
    assert e.value.problems == [f"{bad}:3: case_options.nelx: must be a valid integer, got 60.5"]
    bad.write_text('{"id": "b",\n "case": "gripper",\n "case_options": {"dim": 4}}')
    with pytest.raises(ProblemError, match=rf"^{re.escape(str(bad))}:3: case_options: dim must be"):
        load_request(bad)
    # A payload has no lines: the key path alone.
    with pytest.raises(ProblemError) as e:
        DesignRequest.from_dict({"id": "x", "case": "inverter", "case_options": {"volfrac": 2}})
    assert e.value.problems == [
        "request: case_options: problem: volfrac: must be less than 1, got 2.0"
    ]


def test_an_interrupted_design_resumes_to_the_same_result(tmp_path: Path) -> None:
    request = DesignRequest.from_dict(
        {
            "id": "r",
            "case": "inverter",
            "case_options": {"nelx": 24, "nely": 12, "tol": 0.0, "max_iter": 30},
        }
    )
    whole = run_design(request, tmp_path / "whole")
    seen: list[int] = []
    cut = run_design(
        request,
        tmp_path / "cut",
        lambda label, r: seen.append(r.iteration),
        should_stop=lambda: len(seen) >= 17,
    )
    assert cut["run"]["cancelled"]
    assert cut["run"]["iterations"] == 17
    assert "stl" not in cut["files"]  # a cancelled design exports nothing but its densities
    resumed = run_design(request, tmp_path / "cut", resume=True)
    assert resumed["run"]["iterations"] == 30
    assert resumed["run"]["objective"] == whole["run"]["objective"]
    np.testing.assert_array_equal(
        np.load(tmp_path / "cut" / "r" / "densities.npz")["densities"],
        np.load(tmp_path / "whole" / "r" / "densities.npz")["densities"],
    )
