"""The load test in the contact simulation: a grasp loaded as the robot hanging on it,
the dataset columns it fills, and the rule-against-physics section of the realism report."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from trusstouch.reports.realism import realism_report
from trusstouch.sim.collect import collect, grasp_seed
from trusstouch.sim.grasp import GraspWorld, SimSettings
from trusstouch.sim.gripper_description import (
    GripperDescription,
    GripperDescriptionError,
    parse_gripper,
)
from trusstouch.sim.holding import HangLoad, RobotMass, reference_load
from trusstouch.skills.catalogue import Catalogue
from trusstouch.skills.dataset import DatasetError, load_dataset


def test_a_wrapped_tee_holds_an_angle_slides_and_an_angle_on_its_toes_turns(
    world: GraspWorld, catalogue: Catalogue
) -> None:
    load = reference_load()
    assert load.axial_n == pytest.approx(RobotMass().total_kg * 9.81)
    seed = np.random.SeedSequence([0, 11])
    world.grasp(catalogue.member("T50x50x6"), 40.0, seed)
    wrapped = world.load_test(load)
    angle = catalogue.member("L40x40x4")
    world.grasp(angle, 20.0, seed)
    slides = world.load_test(load)
    world.grasp(angle, 0.0, seed)
    toes = world.load_test(load)
    limits = world.gripper.holding
    assert wrapped.held
    assert wrapped.margin >= 1.0
    assert wrapped.reason.startswith("held")
    assert wrapped.slip_mm <= limits.max_slip_mm
    assert wrapped.rotation_deg <= limits.max_rotation_deg
    assert not slides.held
    assert 0.0 < slides.margin < 1.0
    assert slides.reason.startswith("slipped at")
    assert slides.slip_mm > limits.max_slip_mm or slides.rotation_deg > limits.max_rotation_deg
    assert not toes.held
    assert toes.margin == 0.0  # never loaded
    assert toes.settle_deg > limits.max_settle_deg
    assert toes.reason.startswith("turned")


def test_without_friction_a_grasp_holds_no_load_along_the_member(
    world: GraspWorld, catalogue: Catalogue
) -> None:
    """Through the fast ramp alone the palm's inertia would carry part of the load; the
    pause at the full load is what tells."""
    load = HangLoad(-reference_load().axial_n, 0.0)
    for member, aoa in (("T50x50x6", 40.0), ("IPE80", 0.0)):
        world.grasp(catalogue.member(member), aoa, np.random.SeedSequence([1, 5]))
        assert world.load_test(load).held  # on the member as it is ...
        world.grasp(catalogue.member(member), aoa, np.random.SeedSequence([1, 5]))
        slippery = world.load_test(load, friction_scale=0.01)
        assert not slippery.held  # ... and not on one with a hundredth of its friction
        assert slippery.margin < 1.0


def test_a_load_test_changes_no_reading_and_leaks_into_no_later_grasp(
    world: GraspWorld, catalogue: Catalogue
) -> None:
    member, seed = catalogue.member("L50x50x5"), np.random.SeedSequence([3, 1])
    before = world.grasp(member, 40.0, seed)
    first = world.load_test(reference_load())
    again = world.grasp(member, 40.0, seed)  # the pin put back, a new gripper built
    assert np.array_equal(before.fsr, again.fsr)
    assert world.load_test(reference_load()) == first  # deterministic


def test_collected_load_tests_and_the_holding_section(
    tmp_path: Path, catalogue: Catalogue, gripper: GripperDescription
) -> None:
    out = tmp_path / "loaded.parquet"
    settings = SimSettings(load_test=True, robot=RobotMass(payload_kg=0.5))
    target = dataclasses.replace(catalogue.target_set(1), aoa_step_deg=30.0)  # load tests cost
    collect(catalogue, target, gripper, out, grasps_per_aoa=2,
            settings=settings, workers=0, progress=False)  # fmt: skip
    ds = load_dataset(out)
    assert ds.load is not None
    assert ds.meta.settings["robot"]["payload_kg"] == 0.5
    m, a = str(ds.member[5]), float(ds.aoa_deg[5])
    with GraspWorld(gripper, settings) as again:  # the columns are the world's own tests
        obs = again.grasp(catalogue.member(m), a, grasp_seed(0, m, a, int(ds.grasp[5])))
    assert obs.load_margin == pytest.approx(float(ds.load.margin[5]))
    assert 0.0 <= float(ds.load.margin.min()) <= float(ds.load.margin.max()) <= 2.0
    report = tmp_path / "realism"
    realism_report(ds, catalogue, report, folds=2)
    doc = json.loads((report / "holding.json").read_text())
    held = int((ds.load.margin >= 1.0).sum())
    assert sum(p["held"] for p in doc["profiles"]) == held
    assert sum(p["false_secure"] for p in doc["profiles"]) == len(doc["false_secure"])
    assert "Secure grasps against the load test" in (report / "realism.html").read_text()
    assert (report / "holding_map.png").stat().st_size > 10_000
    table = pq.read_table(out)
    margin = table["load_margin"].to_numpy().copy()
    margin[0] = np.nan
    bad = table.set_column(table.schema.get_field_index("load_margin"), "load_margin", [margin])
    pq.write_table(bad.replace_schema_metadata(table.schema.metadata), tmp_path / "bad.parquet")
    with pytest.raises(DatasetError, match="load_margin is NaN or infinite in 1 rows"):
        load_dataset(tmp_path / "bad.parquet")


def test_the_holding_limits_are_validated() -> None:
    from importlib import resources

    text = (resources.files("trusstouch.sim.data") / "gripper6.yaml").read_text()
    assert parse_gripper(text, "g.yaml").holding.max_slip_mm == 3.0
    without = text[: text.index("holding:")]
    assert parse_gripper(without, "g.yaml").holding.max_rotation_deg == 8.0  # the default
    bad = text.replace("max_slip_mm: 3.0", "max_slip_mm: -1")
    with pytest.raises(GripperDescriptionError, match=r"holding\.max_slip_mm"):
        parse_gripper(bad, "g.yaml")
