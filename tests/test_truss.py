"""Tower sections from a description file."""

from __future__ import annotations

import itertools
import re
from pathlib import Path

import numpy as np
import pytest

from trusstouch.sim.truss import Tower, TowerDescriptionError, load_tower
from trusstouch.skills.catalogue import Catalogue


@pytest.fixture(scope="module")
def tower(catalogue: Catalogue) -> Tower:
    return load_tower(catalogue)


def test_tower_geometry(tower: Tower) -> None:
    kinds = [m.name[0] for m in tower.members]
    assert kinds.count("l") == 4
    assert kinds.count("h") == 4 * 3
    assert kinds.count("d") == 8 * 3
    leg = tower.members[0]
    assert leg.member.id == "L65x65x7"
    assert leg.start[2] == 0.0
    assert leg.end[2] == pytest.approx(2.4)
    # Mixed profiles, one per level, bottom to top.
    by_name = {m.name: m for m in tower.members}
    assert [by_name[f"h{lv}.0"].member.id for lv in (1, 2, 3)] == ["T60x60x7", "UPN80", "IPE80"]
    assert [by_name[f"d{lv}.0a"].member.id for lv in (0, 1, 2)] == [
        "L50x50x5",
        "T50x50x6",
        "SHS50x50x4",
    ]
    assert leg.roll_deg == 45.0
    assert leg.section_aoa(45.0) == 0.0  # the approach along the section's own AoA 0
    assert np.hypot(*leg.start[:2]) > np.hypot(*leg.end[:2])  # the section tapers
    for m in tower.members:
        f = m.frame()
        assert np.allclose(f.T @ f, np.eye(3))
        assert np.allclose(f[:, 2], m.axis)
        for angle in (0.0, 70.0, -120.0):
            g = m.approach(angle)
            assert np.allclose(g.T @ g, np.eye(3))
            assert np.linalg.det(g) == pytest.approx(1.0)  # right-handed: a rotation
            assert np.allclose(g[:, 2], m.axis)


def test_bad_tower_descriptions(catalogue: Catalogue, tmp_path: Path) -> None:
    bad = tmp_path / "t.yaml"
    bad.write_text(
        "schema: trusstouch-tower/1\nbase_width: 1\ntop_width: 1\nheight: 2\n"
        "levels: 2\nlegs: L1\nhorizontals: L50x50x5\ndiagonals: L50x50x5\n"
    )
    with pytest.raises(ValueError, match="unknown member 'L1'"):
        load_tower(catalogue, bad)
    bad.write_text(
        "schema: trusstouch-tower/1\nbase_width: 1\ntop_width: 1\nheight: 2\n"
        "levels: 2\nlegs: L50x50x5\nhorizontals: [L50x50x5]\ndiagonals: L50x50x5\n"
    )
    with pytest.raises(TowerDescriptionError, match="horizontals: give one member or a list of 2"):
        load_tower(catalogue, bad)
    with pytest.raises(TowerDescriptionError, match="cannot read"):
        load_tower(catalogue, tmp_path / "none.yaml")
    bad.write_text("id: x\nschema: other\n")
    with pytest.raises(TowerDescriptionError) as e:
        load_tower(catalogue, bad)
    # Another kind of file: that alone, not every key a tower has and it lacks.
    assert e.value.problems == [
        f"{bad}:2: schema: must be 'trusstouch-tower/1', got 'other': not a tower description"
    ]


def test_tower_errors_name_the_line_and_key(catalogue: Catalogue, tmp_path: Path) -> None:
    bad = tmp_path / "t.yaml"
    bad.write_text(
        "schema: trusstouch-tower/1\n"
        "base_width: .nan\n"
        "top_width: -1\n"
        "height: true\n"
        "levels: 2\n"
        "legs: {a: 1}\n"
        "horizontals: L50x50x5\n"
        "diagonals: [L50x50x5, X9]\n"
        "roll_deg: {legs: 45, braces: 3}\n"
    )
    with pytest.raises(TowerDescriptionError) as e:
        load_tower(catalogue, bad)
    problems = [p.split(";")[0] for p in e.value.problems]  # the known keys and members cut
    assert problems == [
        f"{bad}:2: base_width: must be a finite number, got nan",
        f"{bad}:3: top_width: must be greater than 0, got -1",
        f"{bad}:4: height: must be a valid number, got True",
        f"{bad}:6: legs: must be a member name or a list of one per level",
        f"{bad}:8: diagonals[1]: unknown member 'X9'",
        f"{bad}:9: roll_deg.braces: unknown key",
    ]
    bad.write_text("schema: trusstouch-tower/1\nlevels: 0\n")
    with pytest.raises(
        TowerDescriptionError, match=rf"{re.escape(str(bad))}:2: levels: must be greater than or"
    ):
        load_tower(catalogue, bad)
    bad.write_text("schema: [trusstouch-tower/1\n")
    with pytest.raises(TowerDescriptionError, match=rf"{re.escape(str(bad))}:2: not valid YAML"):
        load_tower(catalogue, bad)


def test_legs_take_a_profile_per_level(catalogue: Catalogue, tmp_path: Path) -> None:
    text = (
        "schema: trusstouch-tower/1\nbase_width: 1.2\ntop_width: 1.0\nheight: 2.4\nlevels: 3\n"
        "legs: {legs}\nhorizontals: L50x50x5\ndiagonals: L50x50x5\n"
    )
    path = tmp_path / "t.yaml"
    path.write_text(text.format(legs="[L65x65x7, L50x50x5, L40x40x4]"))
    by_name = {m.name: m for m in load_tower(catalogue, path).members}
    assert "leg0" not in by_name
    for i in range(4):
        legs = [by_name[f"leg{i}.{lv}"] for lv in range(3)]
        assert [m.member.id for m in legs] == ["L65x65x7", "L50x50x5", "L40x40x4"]
        assert [m.start[2] for m in legs] == pytest.approx([0.0, 0.8, 1.6])
        assert legs[-1].end[2] == pytest.approx(2.4)
        for lower, upper in itertools.pairwise(legs):
            assert np.allclose(lower.end, upper.start)  # one straight corner, panel by panel
    path.write_text(text.format(legs="L50x50x5"))
    legs = [m for m in load_tower(catalogue, path).members if m.name.startswith("leg")]
    assert [m.name for m in legs] == ["leg0", "leg1", "leg2", "leg3"]
    assert legs[0].length_m > 2.4
