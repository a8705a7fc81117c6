"""Tower sections from a description file."""

from __future__ import annotations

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
    bad.write_text("schema: other\n")
    with pytest.raises(TowerDescriptionError, match="schema"):
        load_tower(catalogue, bad)
