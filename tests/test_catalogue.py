"""Member geometry against the standards, symmetry canonicalisation, catalogue loading."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from trusstouch.skills.catalogue import (
    Catalogue,
    CatalogueError,
    aoa_grid,
    load_catalogue,
    wrap_aoa,
)

# (area cm2, mass kg/m, e cm or None, relative tolerance) from the standards' tables.
# e: distance of the centroid from the heel (angles) or from the web's back (channels).
STANDARD = {
    "L40x40x4": (3.08, 2.42, 1.12, 0.01),
    "L50x50x5": (4.80, 3.77, 1.40, 0.01),
    "L65x65x7": (8.70, 6.83, 1.85, 0.01),
    "L75x75x6": (8.73, 6.85, 2.05, 0.01),
    "L100x100x8": (15.5, 12.2, 2.74, 0.01),
    "IPE80": (7.64, 6.0, None, 0.01),
    "IPE100": (10.3, 8.1, None, 0.01),
    "SHS50x50x4": (7.19, 5.64, None, 0.01),
    "SHS60x60x4": (8.79, 6.90, None, 0.01),
    "CHS48.3x3.2": (4.53, 3.56, None, 0.01),
    "CHS60.3x3.2": (5.74, 4.51, None, 0.015),
    # Tapered flanges are modelled (channels) or ignored (tees): looser tolerance.
    "UPN80": (11.0, 8.64, 1.45, 0.025),
    "UPN100": (13.5, 10.6, 1.55, 0.025),
    "T40x40x5": (3.77, 2.96, None, 0.03),
    "T50x50x6": (5.66, 4.44, None, 0.03),
    "T60x60x7": (7.94, 6.23, None, 0.03),
}


def test_every_member_has_a_standard_reference(catalogue: Catalogue) -> None:
    assert set(catalogue.members) == set(STANDARD)


@pytest.mark.parametrize("member_id", sorted(STANDARD))
def test_geometry_matches_the_standard(catalogue: Catalogue, member_id: str) -> None:
    area, mass, e, tol = STANDARD[member_id]
    m = catalogue.member(member_id)
    s = m.section
    assert s.area_mm2 / 100 == pytest.approx(area, rel=tol)
    assert s.mass_kg_m == pytest.approx(mass, rel=tol)
    assert np.allclose(s.centroid_mm, 0.0, atol=1e-9)
    if e is not None:
        # The heel / web back is the section's leftmost edge.
        assert -s.outer[:, 0].min() / 10 == pytest.approx(e, rel=0.03)


def test_target_sets(catalogue: Catalogue) -> None:
    s3 = catalogue.target_set(3)
    assert len(list(s3.pairs())) == 324  # the thesis's 324 unique pairs of set #3
    families = [m.family.name for m in s3.members]
    assert families.count("angle") >= 3
    assert families.count("tee") >= 3
    assert len(catalogue.target_set("1").members) < len(catalogue.target_set("2").members)


def test_aoa_grid_and_wrap() -> None:
    g = aoa_grid(10)
    assert len(g) == 36
    assert g.min() == -170
    assert g.max() == 180
    assert wrap_aoa(-180.0) == 180.0
    assert wrap_aoa(190.0) == -170.0
    with pytest.raises(CatalogueError, match="does not divide"):
        aoa_grid(7)


@pytest.mark.parametrize(
    ("member_id", "aoa", "canonical"),
    [
        ("SHS50x50x4", 100.0, 10.0),
        ("SHS50x50x4", -170.0, 10.0),
        ("SHS50x50x4", 180.0, 0.0),
        ("IPE80", -90.0, 90.0),
        ("IPE80", 180.0, 0.0),
        ("IPE80", 170.0, 170.0),
        ("IPE80", -10.0, 170.0),
        ("L50x50x5", -40.0, -40.0),
        ("CHS48.3x3.2", 130.0, 0.0),
    ],
)
def test_canonical_aoa(catalogue: Catalogue, member_id: str, aoa: float, canonical: float) -> None:
    m = catalogue.member(member_id)
    assert m.canonical_aoa(aoa) == pytest.approx(canonical)


@pytest.mark.parametrize(
    ("member_id", "aoa", "truth", "error"),
    [
        ("L50x50x5", 170.0, -170.0, 20.0),  # across the wrap
        ("L50x50x5", 90.0, -90.0, 180.0),  # an angle has no symmetry
        ("IPE80", 10.0, -170.0, 0.0),  # half a turn maps an I-beam onto itself
        ("SHS50x50x4", 85.0, 0.0, 5.0),
        ("CHS48.3x3.2", 130.0, 0.0, 0.0),
    ],
)
def test_aoa_error_respects_symmetry(
    catalogue: Catalogue, member_id: str, aoa: float, truth: float, error: float
) -> None:
    assert catalogue.member(member_id).aoa_error_deg(aoa, truth) == pytest.approx(error)


def test_symmetric_aoas_share_contact_geometry(catalogue: Catalogue) -> None:
    for m in catalogue.members.values():
        for rot in m.symmetry_deg:
            a, b = m.section.rotated(30.0), m.section.rotated(30.0 + rot)
            # Same point set, up to the order of the outline's vertices.
            d = np.linalg.norm(a.outer[:, None, :] - b.outer[None, :, :], axis=2).min(axis=1)
            assert d.max() < 1e-6, (m.id, rot)
            assert m.canonical_aoa(30.0) == pytest.approx(m.canonical_aoa(30.0 + rot))


def test_pairs_without_symmetric_aoas(catalogue: Catalogue) -> None:
    s = catalogue.target_set(3)
    unique = list(s.pairs(include_symmetric=False))
    per = {m.id: sum(1 for mm, _ in unique if mm.id == m.id) for m in s.members}
    assert per["IPE80"] == 18
    assert per["SHS50x50x4"] == 9
    assert per["L50x50x5"] == 36


def test_user_catalogue_and_errors(tmp_path: Path) -> None:
    good = tmp_path / "mine.yaml"
    good.write_text(
        "schema: trusstouch-catalogue/1\nid: mine\nmembers:\n"
        "  L30: {family: angle, dims: {h: 30, b: 30, t: 3, r1: 5, r2: 2.5}}\n"
        "sets:\n  a: {members: [L30]}\n"
    )
    c = load_catalogue(good)
    assert c.target_set("a").members[0].section.area_mm2 > 0
    bad_family = tmp_path / "bad.yaml"
    bad_family.write_text(good.read_text().replace("angle", "zed"))
    with pytest.raises(CatalogueError, match=r"members\.L30\.family"):
        load_catalogue(bad_family)
    missing_dim = tmp_path / "missing.yaml"
    missing_dim.write_text(good.read_text().replace(" r2: 2.5", ""))
    with pytest.raises(CatalogueError, match=r"missing \['r2'\]"):
        load_catalogue(missing_dim)
    with pytest.raises(CatalogueError, match="cannot read"):
        load_catalogue(tmp_path / "nope.yaml")
    unknown = tmp_path / "unknown.yaml"
    unknown.write_text(good.read_text().replace("[L30]", "[L31]"))
    with pytest.raises(CatalogueError, match=r"sets\.a\.members\[0\]: unknown member 'L31'"):
        load_catalogue(unknown)
    with pytest.raises(CatalogueError, match="unknown member 'X'"):
        c.member("X")


GOOD = """\
schema: trusstouch-catalogue/1
id: mine
members:
  L30:
    family: angle
    dims: {h: 30, b: 30, t: 3, r1: 5, r2: 2.5}
  C20: {family: circular_hollow, dims: {d: 20, t: 2}}
sets:
  a: {members: [L30, C20]}
"""


def _problems(tmp_path: Path, text: str) -> list[str]:
    """The problem lines of a catalogue file with ``text``, without the file's name."""
    path = tmp_path / "cat.yaml"
    path.write_text(text)
    with pytest.raises(CatalogueError) as e:
        load_catalogue(path)
    assert all(p.startswith(f"{path}:") for p in e.value.problems)
    return [p.removeprefix(f"{path}:") for p in e.value.problems]


def test_catalogue_errors_name_line_and_key(tmp_path: Path) -> None:
    bad = GOOD.replace("h: 30", "h: .nan").replace("t: 3,", "t: -3,")
    bad = bad.replace("circular_hollow", "oval").replace("id: mine", "id: mine\ncolour: red")
    assert _problems(tmp_path, bad) == [
        "3: colour: unknown key; expected one of "
        "['aoa_step_deg', 'id', 'members', 'schema', 'sets']",
        "7: members.L30.dims.h: must be a finite number, got nan",
        "7: members.L30.dims.t: must be greater than or equal to 0, got -3",
        "8: members.C20.family: must be one of ['angle', 'tee', 'i_beam', 'channel', "
        "'square_hollow', 'circular_hollow'], got 'oval'",
    ]


def test_catalogue_checks_sections_sets_and_the_aoa_step(tmp_path: Path) -> None:
    no_area = GOOD.replace("{d: 20, t: 2}", "{d: 0, t: 0}")
    assert _problems(tmp_path, no_area) == [
        "7: members.C20.dims: the dimensions give no valid section (float division by zero)"
    ]
    missing = GOOD.replace(", r2: 2.5", ", r3: 1")
    [line] = _problems(tmp_path, missing)
    assert line.startswith("6: members.L30.dims: missing ['r2'], unknown ['r3']; angle takes")
    unknown = GOOD.replace("[L30, C20]", "[L30, X1, X2]")
    assert _problems(tmp_path, unknown) == [
        "9: sets.a.members[1]: unknown member 'X1'; known: L30, C20",
        "9: sets.a.members[2]: unknown member 'X2'; known: L30, C20",
    ]
    empty = GOOD + "  b: {members: []}\n"
    assert _problems(tmp_path, empty) == ["10: sets.b.members: must name at least one member"]
    step = GOOD.replace("id: mine", "id: mine\naoa_step_deg: 7")
    assert _problems(tmp_path, step) == [
        "3: aoa_step_deg: AoA step 7.0 deg does not divide 360 deg"
    ]


def test_a_file_of_another_kind_is_one_line(tmp_path: Path) -> None:
    gripper = "schema: trusstouch-gripper/1\nid: g\npalm: {width: 1}\n"
    assert _problems(tmp_path, gripper) == [
        "1: schema: must be 'trusstouch-catalogue/1', got 'trusstouch-gripper/1': "
        "not a catalogue file"
    ]
    assert _problems(tmp_path, "id: x\n") == [
        "1: schema: required: a catalogue file declares 'schema: trusstouch-catalogue/1'"
    ]
    assert _problems(tmp_path, "schema: [\n") == [
        "2: not valid YAML: expected the node content, but found '<stream end>'"
    ]


def test_a_hostile_catalogue_is_refused_naming_the_file(tmp_path: Path) -> None:
    path = tmp_path / "cat.yaml"
    named = f"^cannot read catalogue {re.escape(str(path))}"
    path.write_bytes(GOOD.replace("id: mine", "id: miné").encode("latin-1"))
    with pytest.raises(CatalogueError, match=f"{named}:2: not UTF-8 text"):
        load_catalogue(path)
    assert _problems(tmp_path, GOOD + "  b: &b {members: [L30, *b]}\n") == [
        "10: alias *b is inside the node it names (a recursive alias)"
    ]
    path.write_text(GOOD + "#" * 2**20)
    with pytest.raises(CatalogueError, match=f"{named}: 1048[0-9]+ bytes"):
        load_catalogue(path)
