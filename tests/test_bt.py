"""The Recognise-beam subtree ticked against the in-process simulator and a scripted double."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import py_trees
import pytest
from py_trees.common import Access, Status

from trusstouch.bt.recognise_beam import create_recognise_beam_subtree
from trusstouch.bt.scripted_gripper import NEVER, ScriptedGripper, Step
from trusstouch.sim.grasp import GraspWorld
from trusstouch.sim.sim_gripper import SimClock, SimGripper, SimMember
from trusstouch.skills.catalogue import Catalogue
from trusstouch.skills.model import TactileModel
from trusstouch.skills.tactile import Observation

KEYS = ("member", "aoa_deg", "confidence", "grasps", "history", "failure")


@pytest.fixture(scope="module")
def model(small_model: TactileModel) -> TactileModel:
    return small_model


def _run(
    root: py_trees.behaviour.Behaviour, clock: SimClock, max_ticks: int = 3000, **setup: Any
) -> dict[str, Any]:
    py_trees.blackboard.Blackboard.clear()
    tree = py_trees.trees.BehaviourTree(root)
    tree.setup(clock=clock, **setup)
    for _ in range(max_ticks):
        tree.tick()
        if root.status in (Status.SUCCESS, Status.FAILURE):
            break
        clock.advance(0.05)
    reader = py_trees.blackboard.Client(name="test reader")
    out: dict[str, Any] = {"status": root.status, "message": root.feedback_message}
    for k in KEYS:
        reader.register_key(f"/recognise_beam/{k}", access=Access.READ)
        out[k] = (
            reader.get(f"/recognise_beam/{k}") if reader.exists(f"/recognise_beam/{k}") else None
        )
    return out


@pytest.mark.parametrize(
    ("member_id", "aoa"), [("L50x50x5", -40.0), ("T50x50x6", 180.0), ("SHS50x50x4", 30.0)]
)
def test_subtree_recognises_members_in_the_simulator(
    member_id: str, aoa: float, model: TactileModel, world: GraspWorld, catalogue: Catalogue
) -> None:
    clock = SimClock()
    gripper = SimGripper(world, [SimMember(catalogue.member(member_id), aoa)], clock, seed=4)
    out = _run(create_recognise_beam_subtree(), clock, gripper=gripper, model=model)
    assert out["status"] is Status.SUCCESS, out["failure"]
    assert out["member"] == member_id
    assert out["confidence"] >= 0.99
    assert 1 <= out["grasps"] == len(out["history"]) <= 8
    assert gripper.holding  # the recognised member is held
    truth = catalogue.member(member_id)
    # A small model (set 1, 4 grasps per pair) places the AoA within one 10-degree step.
    assert truth.aoa_error_deg(out["aoa_deg"], gripper.aoa_deg) <= 10.0


def _frame(model: TactileModel, fill: float = 0.0) -> Observation:
    fsr = np.full(model.layout.n_fsr, fill)
    return Observation(
        fsr=fsr.astype(np.int16) if np.isfinite(fill) else fsr,  # type: ignore[arg-type]
        encoder_mm=np.full(3, 40.0, np.float32),
    )


def test_preemption_mid_grasp_leaves_the_gripper_open(model: TactileModel) -> None:
    clock = SimClock()
    gripper = ScriptedGripper([Step(_frame(model), delay_s=2.0)], clock)
    root = create_recognise_beam_subtree()
    py_trees.blackboard.Blackboard.clear()
    tree = py_trees.trees.BehaviourTree(root)
    tree.setup(clock=clock, gripper=gripper, model=model)
    tree.tick()
    clock.advance(0.5)
    tree.tick()
    assert root.status is Status.RUNNING
    root.stop(Status.INVALID)  # a higher-priority branch takes over
    assert gripper.cancelled == ["grasp"]
    assert not gripper.holding


def test_budget_exhaustion_fails_with_the_reason(model: TactileModel) -> None:
    """(Blank frames fit no member: without the open-set check they spend the budget.)"""
    clock = SimClock()
    gripper = ScriptedGripper([Step(_frame(model, 0.0))], clock)
    out = _run(
        create_recognise_beam_subtree(budget=3, confidence=0.999999),
        clock,
        gripper=gripper,
        model=dataclasses.replace(model, evidence_floor=None),
    )
    assert out["status"] is Status.FAILURE
    assert out["failure"].startswith("grasp budget spent: 3 grasps")
    assert gripper.grasps == 3
    assert len(gripper.rotations) == 2


def test_driver_timeout_fails_in_simulated_time(model: TactileModel) -> None:
    clock = SimClock()
    gripper = ScriptedGripper([Step(_frame(model), delay_s=NEVER)], clock)
    out = _run(create_recognise_beam_subtree(timeout_s=2.0), clock, gripper=gripper, model=model)
    assert out["status"] is Status.FAILURE
    assert "driver timeout" in out["failure"]
    assert 2.0 < clock.now < 2.2
    assert gripper.cancelled == ["grasp"]


def test_nan_frame_is_a_sensor_fault(model: TactileModel) -> None:
    clock = SimClock()
    gripper = ScriptedGripper([Step(_frame(model, np.nan))], clock)
    out = _run(create_recognise_beam_subtree(), clock, gripper=gripper, model=model)
    assert out["status"] is Status.FAILURE
    assert out["failure"].startswith("sensor fault: FSR frame has non-finite readings")


def test_setup_names_what_is_missing(model: TactileModel) -> None:
    tree = py_trees.trees.BehaviourTree(create_recognise_beam_subtree())
    with pytest.raises(KeyError, match="needs gripper"):
        tree.setup(model=model)
    with pytest.raises(KeyError, match="needs model"):
        py_trees.trees.BehaviourTree(create_recognise_beam_subtree()).setup(
            gripper=ScriptedGripper([Step()], SimClock())
        )


def test_a_member_the_model_does_not_know_can_end_unknown(
    model: TactileModel, world: GraspWorld, catalogue: Catalogue
) -> None:
    """The set-1 model has no I-beam: here its grasps fit none of its members well enough
    (the open-set check), and the subtree fails saying so, with the member held open."""
    clock = SimClock()
    gripper = SimGripper(world, [SimMember(catalogue.member("IPE80"), 90.0)], clock, seed=4)
    out = _run(create_recognise_beam_subtree(), clock, gripper=gripper, model=model)
    assert out["status"] is Status.FAILURE
    assert str(out["failure"]).startswith("unknown member: 8 grasps fit no member the model knows")
    assert model.evidence_floor is not None
    assert f"below {model.evidence_floor:.2f}" in out["failure"]
