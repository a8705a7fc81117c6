"""The safety rule and the secure-grasp test, on real simulated grasps and by exhaustion."""

from __future__ import annotations

import itertools

import numpy as np

from trusstouch.sim.grasp import GraspWorld
from trusstouch.sim.gripper_description import GripperDescription
from trusstouch.skills.catalogue import Catalogue
from trusstouch.skills.climbing_safety import ClimbState, secure_grasp
from trusstouch.skills.tactile import Observation


def test_verdicts_on_simulated_grasps_say_why(
    world: GraspWorld, catalogue: Catalogue, gripper: GripperDescription
) -> None:
    # Gripper #6 stalls on the member and squeezes it: most grasps of set 3 may carry the
    # robot (85 % over a 30-degree grid when this was tuned); the rest say why not.
    verdicts = []
    for m in catalogue.target_set(3).members:
        for a in (0.0, 50.0, 130.0, -100.0):
            ok, why = secure_grasp(world.grasp(m, a, 1), gripper.pad_names)
            assert why.startswith("secure") == ok
            if not ok:
                assert why.startswith(("no stall", "weak grasp"))
            verdicts.append(ok)
    assert sum(verdicts) >= 0.7 * len(verdicts)


def test_a_stalled_two_finger_grasp_is_secure(gripper: GripperDescription) -> None:
    names = gripper.pad_names
    fsr = np.zeros(12, np.int16)
    fsr[[names.index("left2"), names.index("right2"), names.index("palm1")]] = 700
    enc = np.array([20.0, 48.0, 48.5], np.float32)
    ok, why = secure_grasp(Observation(fsr=fsr, encoder_mm=enc), names)
    assert ok
    assert why == "secure: 3 pads pressing, stalled at 48.0 mm"


def test_unsafe_grasps_are_named(gripper: GripperDescription) -> None:
    names = gripper.pad_names
    full_stroke = Observation(
        fsr=np.full(12, 900, np.int16), encoder_mm=np.array([20.0, 84.0, 85.0], np.float32)
    )
    assert secure_grasp(full_stroke, names)[1].startswith("no stall")
    one_finger = np.zeros(12, np.int16)
    one_finger[[names.index("left1"), names.index("left2"), names.index("palm0")]] = 800
    weak = Observation(fsr=one_finger, encoder_mm=np.array([20.0, 50.0, 50.0], np.float32))
    ok, why = secure_grasp(weak, names)
    assert not ok
    assert why.startswith("weak grasp: 3 pads pressing (2 left, 0 right)")
    nan = Observation(
        fsr=np.full(12, np.nan),  # type: ignore[arg-type]
        encoder_mm=np.array([20.0, 50.0, 50.0], np.float32),
    )
    assert secure_grasp(nan, names)[1].startswith("sensor fault")
    open_wire = np.full(12, 700, np.int16)
    open_wire[names.index("right2")] = -1
    dead = Observation(fsr=open_wire, encoder_mm=np.array([20.0, 50.0, 50.0], np.float32))
    assert secure_grasp(dead, names) == (
        False,
        "sensor fault: an FSR reads below zero (open wire)",
    )


def test_the_holding_gripper_opens_only_if_the_other_is_secure() -> None:
    for holding, secure in itertools.product(itertools.product([False, True], repeat=2), repeat=2):
        state = ClimbState(holding, secure)  # type: ignore[arg-type]
        for g in (0, 1):
            ok, why = state.may_open(g)
            other = 1 - g
            assert ok == (not holding[g] or (holding[other] and secure[other])), (holding, secure)
            if not ok:
                assert why.startswith("denied")
            if ok and holding[g]:  # opening it keeps the robot held by the other one
                after = list(holding)
                after[g] = False
                assert ClimbState(tuple(after), secure).invariant()  # type: ignore[arg-type]
