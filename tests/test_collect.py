"""Collection: deterministic across workers, resumable after an interruption or a kill."""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
import pytest

from trusstouch.sim.collect import CollectionResult, collect
from trusstouch.sim.grasp import SimSettings
from trusstouch.sim.gripper_description import load_gripper
from trusstouch.skills.catalogue import load_catalogue
from trusstouch.skills.dataset import DatasetError, load_dataset, read_meta


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Set #1, one grasp per pair, collected in one uninterrupted in-process run."""
    out = tmp_path_factory.mktemp("ref") / "ref.parquet"
    _set1(out)
    return out


def _set1(out: Path, **overrides: Any) -> CollectionResult:
    """Collect set #1, one grasp per pair, seed 3, in process, unless overridden."""
    kw: dict[str, Any] = {"grasps_per_aoa": 1, "seed": 3, "workers": 0, "progress": False}
    kw.update(overrides)
    return collect(load_catalogue(), load_catalogue().target_set(1), load_gripper(), out, **kw)


def _rows(path: Path) -> list[dict[str, object]]:
    return pq.read_table(path).to_pylist()


def test_dask_workers_give_the_same_dataset(tmp_path: Path, reference: Path) -> None:
    out = tmp_path / "dask.parquet"
    r = _set1(out, workers=2)
    assert r.grasps == 144
    assert r.resumed_pairs == 0
    assert _rows(out) == _rows(reference)
    assert not out.with_name(out.name + ".parts").exists()


def test_resume_after_interrupt(
    tmp_path: Path, reference: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """Resume keeps the good parts and collects again the pairs of damaged ones."""
    out = tmp_path / "int.parquet"
    saved: list[Path] = []

    def stop_after_five(part: Path) -> None:
        saved.append(part)
        if len(saved) == 5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        _set1(out, on_part=stop_after_five)
    parts = out.with_name(out.name + ".parts")
    assert not out.exists()
    assert len(list(parts.glob("*.parquet"))) == 5
    truncated, garbage, emptied = saved[:3]
    truncated.write_bytes(truncated.read_bytes()[: truncated.stat().st_size // 2])
    garbage.write_bytes(b"PAR1" + b"\0" * 100 + b"PAR1")
    pq.write_table(pq.read_table(emptied).slice(0, 0), emptied)
    with caplog.at_level(logging.WARNING, logger="trusstouch.skills.collection_parts"):
        r = _set1(out)
    assert r.resumed_pairs == 2
    assert _rows(out) == _rows(reference)  # no duplicate, no lost grasp, same values
    damaged = [rec.getMessage() for rec in caplog.records]
    assert len(damaged) == 3
    for part, why in (
        (truncated, "unreadable"),
        (garbage, "unreadable"),
        (emptied, "grasps [0] neither stored nor skipped"),
    ):
        assert any(m.startswith(f"{part}: {why}") and "collecting" in m for m in damaged), damaged
    again = _set1(out)
    assert again.elapsed_s == 0.0  # already complete


def test_resume_after_kill(tmp_path: Path, reference: Path) -> None:
    out = tmp_path / "kill.parquet"
    parts = out.with_name(out.name + ".parts")
    cmd = [
        sys.executable,
        "-m",
        "trusstouch.cli.main",
        "sim",
        "collect",
        "--set",
        "1",
        "--grasps-per-aoa",
        "1",
        "--seed",
        "3",
        "--workers",
        "0",
        "--out",
        str(out),
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and len(list(parts.glob("*.parquet"))) < 10:
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    done = len(list(parts.glob("*.parquet")))
    assert 10 <= done < 144
    assert not out.exists()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    assert _rows(out) == _rows(reference)


def test_resume_refuses_other_settings(tmp_path: Path) -> None:
    out = tmp_path / "mix.parquet"

    def stop(part: Path) -> None:
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        _set1(out, on_part=stop)
    with pytest.raises(DatasetError, match="interrupted collection with other settings"):
        _set1(out, seed=4)
    with pytest.raises(DatasetError, match="interrupted collection with other settings"):
        _set1(out, settings=SimSettings(gripper_serial=2))


def test_complete_output_with_other_settings_is_not_overwritten(reference: Path) -> None:
    before = reference.read_bytes()
    with pytest.raises(DatasetError, match="exists with other settings"):
        _set1(reference, grasps_per_aoa=2)
    assert reference.read_bytes() == before
    assert len(load_dataset(reference)) == 144


def test_the_conditions_are_set_on_the_command_line_and_recorded(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from trusstouch.cli.main import main

    out = tmp_path / "shifted.parquet"
    args = ["sim", "collect", "--set", "1", "--grasps-per-aoa", "1", "--workers", "0",
            "--out", str(out)]  # fmt: skip
    assert main([*args, "--jitter", "6", "4", "20", "--fsr-noise-scale", "3"]) == 0
    settings = read_meta(out).settings
    assert settings["jitter"] == {"lateral_mm": 6.0, "aoa_deg": 4.0, "axial_mm": 20.0}
    assert settings["fsr"]["repeatability"] == pytest.approx(3 * 0.02)
    assert main([*args, "--jitter-scale", "2"]) == 2  # other settings: refused, kept
    assert "exists with other settings" in capsys.readouterr().err
    assert main([*args[:-1], str(tmp_path / "x.parquet"), "--jitter-scale", "-1"]) == 2
    assert "must be finite and >= 0" in capsys.readouterr().err
