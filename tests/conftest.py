"""Shared fixtures: the default catalogue and gripper, and one grasp world per session."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from trusstouch.sim.collect import collect
from trusstouch.sim.grasp import GraspWorld, SimSettings
from trusstouch.sim.gripper_description import GripperDescription, load_gripper
from trusstouch.skills.catalogue import Catalogue, load_catalogue
from trusstouch.skills.dataset import load_dataset
from trusstouch.skills.model import TactileModel, train_model


@pytest.fixture(scope="session")
def catalogue() -> Catalogue:
    return load_catalogue()


@pytest.fixture(scope="session")
def gripper() -> GripperDescription:
    return load_gripper()


@pytest.fixture(scope="session")
def world(gripper: GripperDescription) -> Iterator[GraspWorld]:
    w = GraspWorld(gripper)
    yield w
    w.close()


@pytest.fixture(scope="session")
def small(
    tmp_path_factory: pytest.TempPathFactory, catalogue: Catalogue, gripper: GripperDescription
) -> Path:
    """Set #1, 4 grasps per (member, AoA), seed 7, with closing series: a real dataset."""
    out = tmp_path_factory.mktemp("ds") / "set1.parquet"
    collect(
        catalogue,
        catalogue.target_set(1),
        gripper,
        out,
        grasps_per_aoa=4,
        seed=7,
        settings=SimSettings(record_series=True),
        workers=0,
        progress=False,
    )
    return out


@pytest.fixture(scope="session")
def small_model(small: Path) -> TactileModel:
    """The recogniser's model of the small set (60 trees)."""
    return train_model(load_dataset(small), n_trees=60, seed=0, n_jobs=1)
