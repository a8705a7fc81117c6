"""Gripper description files: the default loads, and bad files name the line and the key."""

from __future__ import annotations

import dataclasses
from importlib import resources
from pathlib import Path

import pytest
import yaml

from trusstouch.sim.gripper_description import (
    SCHEMA,
    GripperDescription,
    GripperDescriptionError,
    load_gripper,
    parse_gripper,
)

DEFAULT = resources.files("trusstouch.sim.data").joinpath("gripper6.yaml").read_text()


def _problems(text: str) -> list[str]:
    with pytest.raises(GripperDescriptionError) as e:
        parse_gripper(text, "g.yaml")
    return e.value.problems


def _line(key: str) -> int:
    """The line of the default file that starts with ``key:`` (indented or not)."""
    lines = DEFAULT.splitlines()
    return next(n for n, text in enumerate(lines, 1) if text.strip().startswith(f"{key}:"))


def test_the_default_is_gripper6(gripper: GripperDescription) -> None:
    assert gripper.id == "gripper6"
    assert gripper.fingers.links == 5
    assert gripper.pads.palm_x == (-18.0, 18.0)
    assert gripper.n_fsr == 12


def test_a_description_written_from_the_dataclasses_reads_back(
    gripper: GripperDescription,
) -> None:
    doc = {"schema": SCHEMA, "id": "copy", "title": gripper.title}
    for part in ("palm", "fingers", "actuator", "pads", "contact"):
        fields = dataclasses.asdict(getattr(gripper, part))
        doc[part] = {k: list(v) if isinstance(v, tuple) else v for k, v in fields.items()}
    copy = parse_gripper(yaml.safe_dump(doc, sort_keys=False), "copy.yaml")
    assert dataclasses.replace(copy, id=gripper.id, sha256=gripper.sha256) == gripper


def test_bad_numbers_name_line_and_key() -> None:
    bad = DEFAULT.replace("stroke: 85", "stroke: .nan").replace("links: 5 ", "links: true ")
    bad = bad.replace("friction: 0.6", "friction: -1").replace("width: 74", "width: '74'")
    assert _problems(bad) == [
        f"g.yaml:{_line('width')}: palm.width: must be a valid number, got '74'",
        f"g.yaml:{_line('links')}: fingers.links: must be a valid integer, got True",
        f"g.yaml:{_line('stroke')}: actuator.stroke: must be a finite number, got nan",
        f"g.yaml:{_line('friction')}: contact.friction: must be greater than or equal to 0, got -1",
    ]


def test_pads_must_sit_on_the_palm_and_on_links_that_exist() -> None:
    bad = DEFAULT.replace("[-18, 18]", "[-18, 40]").replace("[0, 1, 2, 3, 4]", "[0, 1, 5]")
    assert _problems(bad) == [
        f"g.yaml:{_line('palm_x')}: pads.palm_x[1]: places a 16 mm pad off the palm: "
        "|x| + size/2 = 48 mm > palm.width/2 = 37 mm",
        f"g.yaml:{_line('finger_links')}: pads.finger_links[2]: no link 5: "
        "the fingers have links 0..4",
    ]


def test_missing_and_unknown_keys() -> None:
    bad = DEFAULT.replace("  depth: 36", "  colour: 36").replace("id: gripper6", "id: ''")
    assert _problems(bad) == [
        f"g.yaml:{_line('id')}: id: must not be empty",
        f"g.yaml:{_line('palm')}: palm.depth: required",
        f"g.yaml:{_line('depth')}: palm.colour: unknown key; "
        "expected one of ['depth', 'thickness', 'width']",
    ]


def test_a_file_of_another_kind_is_one_line(tmp_path: Path) -> None:
    catalogue = "schema: trusstouch-catalogue/1\nmembers: {}\n"
    assert _problems(catalogue) == [
        "g.yaml:1: schema: must be 'trusstouch-gripper/1', got 'trusstouch-catalogue/1': "
        "not a gripper description"
    ]
    assert _problems("- 1\n") == [
        "g.yaml:1: schema: required: a gripper description declares 'schema: trusstouch-gripper/1'"
    ]
    with pytest.raises(GripperDescriptionError, match="cannot read gripper description"):
        load_gripper(tmp_path / "nope.yaml")
