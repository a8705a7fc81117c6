"""`trusstouch design` -> `trusstouch sim collect` -> `trusstouch train`: a designed finger
becomes the simulated finger, is grasped with and learned from; and the design's files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from stl import mesh as stl_mesh

from trusstouch.cli.main import main
from trusstouch.sim.gripper_description import load_gripper
from trusstouch.skills.dataset import load_dataset
from trusstouch.skills.model import TactileModel
from trusstouch.studies.design_run import DesignRequest, run_design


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
