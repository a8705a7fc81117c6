"""The command line end to end: real files in, PNG/HTML/Parquet out, clear errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from trusstouch.cli.demo import main as demo_main
from trusstouch.cli.main import main


def _png(path: Path) -> bool:
    return path.exists() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_catalogue_list_and_figure(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["catalogue", "list"]) == 0
    out = capsys.readouterr().out
    assert "L50x50x5" in out
    assert "set 3:" in out
    assert "324 member-AoA pairs" in out
    fig = tmp_path / "aoa.png"
    assert main(["catalogue", "figure", "--out", str(fig)]) == 0
    assert _png(fig)


def test_sim_show_writes_pictures(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert (
        main(["sim", "show", "--member", "L50x50x5", "--aoa", "40", "--out-dir", str(tmp_path)])
        == 0
    )
    assert _png(tmp_path / "L50x50x5_+40_grasp.png")
    assert _png(tmp_path / "L50x50x5_+40_fsr.png")
    assert "encoder_mm" in capsys.readouterr().out


def test_bad_inputs_give_one_clear_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sim", "show", "--member", "L1x1x1", "--aoa", "0"]) == 2
    assert "unknown member 'L1x1x1'" in capsys.readouterr().err
    assert main(["dataset", "check", str(tmp_path / "missing.parquet")]) == 2
    assert "no such dataset file" in capsys.readouterr().err
    assert main(["sim", "collect", "--set", "9", "--out", str(tmp_path / "x.parquet")]) == 2
    assert "unknown target set '9'" in capsys.readouterr().err


def test_a_bug_is_not_passed_off_as_bad_input(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """Only the project's own input errors are exit 2; any other exception propagates."""

    def broken(*_: object) -> None:
        raise ValueError("a bug, not bad input")

    monkeypatch.setattr("trusstouch.cli.catalogue_commands.load_catalogue", broken)
    with pytest.raises(ValueError, match="a bug"):
        main(["catalogue", "list"])
    assert "trusstouch: error" not in capsys.readouterr().err


def test_log_level_shows_what_the_libraries_log(
    small: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    out = tmp_path / "m.model"
    args = ["train", "--dataset", str(small), "--out", str(out), "--trees", "3"]
    assert main(["--log-level", "info", *args]) == 0
    assert any(
        r.name == "trusstouch.skills.model" and "written" in r.getMessage() for r in caplog.records
    )
    caplog.clear()
    assert main(args) == 0  # the default, warning, leaves information out
    assert not [r for r in caplog.records if r.name.startswith("trusstouch")]


@pytest.mark.slow
def test_demo_end_to_end_on_a_small_set(tmp_path: Path) -> None:
    args = [
        "--out-dir",
        str(tmp_path),
        "--set",
        "1",
        "--grasps-per-aoa",
        "3",
        "--workers",
        "2",
        "--recognition-stride",
        "12",
        "--mission",
        str(Path(__file__).parent / "data" / "short_tower_mission.yaml"),
    ]
    assert demo_main(args) == 0
    index = (tmp_path / "index.html").read_text()
    for name in (
        "aoa_convention.png",
        "set1_summed_fsr.png",
        "set1_patterns.png",
        "realism/member_confusion.png",
        "L50x50x5_+40_grasp.png",
        "tower/tower_path.png",
    ):
        assert name in index
        assert _png(tmp_path / name)
    tower = (tmp_path / "tower" / "tower.html").read_text()
    assert "Tower inspection: short-climb" in tower
    assert "h1.0" in tower  # the first member of the route has its row
    realism = json.loads((tmp_path / "realism" / "realism.json").read_text())
    assert 0.0 < realism["pair_accuracy"] <= 1.0
    assert main(["dataset", "check", str(tmp_path / "set1.parquet")]) == 0
    assert (
        main(
            [
                "dataset",
                "plots",
                str(tmp_path / "set1.parquet"),
                "--out-dir",
                str(tmp_path / "plots"),
                "--pair",
                "T50x50x6",
                "CHS48.3x3.2",
            ]
        )
        == 0
    )
    assert _png(tmp_path / "plots" / "set1_patterns_T50x50x6_CHS48.3x3.2.png")
