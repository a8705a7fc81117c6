"""Whether a grasp carries the robot: a load test in the contact simulation.

After a grasp, the palm is let go of the wrist's pin and loaded, the member fixed, with
what the holding gripper carries when the robot hangs on it. Of that wrench only two parts
are carried by friction alone: the force along the member (the grasp slides) and the
torque about the member's axis (it turns). The rest (pull-out, bending) is carried by the
fingers' wrap and the palm, and is left to a carriage that lets the palm slide along and
turn about the member axis only. The test runs at a finer time step than the grasp. The
palm first settles unloaded (a soft grasp on an asymmetric section twists a little when
the wrist lets go), then the load is ramped up to the robot's, held there for a moment and
ramped on past it to measure the margin, while the palm's slip and rotation from where it
settled, the pads and the encoder are watched. A grasp holds when slip and rotation stay
under the gripper description's limits through the pause at the full load.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as pb
from numpy.typing import NDArray

GRAVITY = 9.81
TIME_STEP_S = 1.0 / 960.0
"""The load test's time step, an eighth of the grasp's. At the grasp's 1/120 s the pads'
soft contacts (about 145 Hz for a finger link on its pad) are not resolved: the palm, let
go, rocks on them and slides under loads it carries at finer steps. Of 216 set-3 grasps,
39 % held the reference load at 1/120 s, 63 % at 1/240 s, 80 % at 1/480 s, 87 % at 1/960 s
and 87 % at 1/1920 s."""
RESETTLE_S = 0.03
"""Before the wrist lets go, the grasp rests this long at the finer step, still pinned, so
that its contacts first come to rest at that step (let go at once, the palm turns on the
change of step, the more the finer the step)."""
SETTLE_S = 0.05
"""The palm, let go unloaded, settles this long before the load is applied."""
RAMP_S = 0.05
"""The load rises from zero to the robot's over this time, and on to ``RAMP_TO`` times it
at the same rate: fast, because the contact model creeps under a steady friction load,
which real static friction does not."""
DWELL_S = 0.1
"""At the robot's full load the ramp pauses this long, and a grasp holds only if it holds
through the pause. Through a fast ramp the palm's own inertia carries part of the load (a
grasp without friction reaches 0.6 of it on a 0.1 s ramp); through the pause it does not:
the gripper's 0.58 kg, short of the reference load by 2 %, slides 3 mm in 0.1 s. A longer
pause loses grasps to the contact model's creep instead: over 0.3 s, 79 % of 216 set-3
grasps held against 87 %, and half of those lost had carried twice the load on the ramp."""
RAMP_TO = 2.0
"""How far past the robot's load the test goes: the margin is measured up to twice it."""
CARRIAGE_KG = 0.05


@dataclass(frozen=True)
class HangLoad:
    """What friction must carry when the robot hangs on the gripper: the force along the
    member (N) and the torque about its axis (N m), in the gripper's frame."""

    axial_n: float
    torque_nm: float


@dataclass(frozen=True)
class RobotMass:
    """The mass the holding gripper carries: the arm, the other gripper and a payload."""

    arm_kg: float = 1.2
    """Seven joint modules and two 0.36 m links of the arm (sim.arm.ArmGeometry)."""
    gripper_kg: float = 0.5
    """The other gripper: palm, actuator, fingers and electronics."""
    payload_kg: float = 0.3
    """Inspection sensors and cabling (a setting)."""

    @property
    def total_kg(self) -> float:
        return self.arm_kg + self.gripper_kg + self.payload_kg

    @property
    def weight_n(self) -> float:
        return self.total_kg * GRAVITY


REFERENCE_COM_OFFSET_M = 0.02


def hang_load(
    chain: NDArray[np.float64],
    robot: RobotMass,
    axis_point: NDArray[np.float64],
    axis: NDArray[np.float64],
) -> HangLoad:
    """What the tip gripper's grasp carries once the robot hangs on it alone, posed as
    ``chain`` (``Arm.joint_positions``: the root palm, the seven joints, the tip palm): the
    arm's mass spread over its joints, the other gripper's at its palm, the payload at the
    elbow. The force along ``axis`` (the member axis, as the palm frame's z) and the torque
    of the weight about the member's axis line through ``axis_point``."""
    masses = np.zeros(len(chain))
    masses[0] = robot.gripper_kg
    masses[1:-1] = robot.arm_kg / (len(chain) - 2)
    masses[len(chain) // 2] += robot.payload_kg
    weight = np.array([0.0, 0.0, -GRAVITY])
    arms = chain - np.asarray(axis_point)
    torque = np.cross(arms, masses[:, None] * weight).sum(axis=0)
    return HangLoad(float(masses.sum() * weight @ axis), float(torque @ axis))


def reference_load(robot: RobotMass | None = None) -> HangLoad:
    """The load the secure-grasp rule is calibrated against: the robot hanging from a
    vertical member (its whole weight along it) with its centre of mass 2 cm off the
    member's vertical plane, as a slightly leaning body is (the torque about a member that
    is not quite vertical)."""
    r = robot or RobotMass()
    return HangLoad(r.weight_n, r.weight_n * REFERENCE_COM_OFFSET_M)


@dataclass(frozen=True)
class HoldResult:
    """A load test: whether the grasp held the full load, the largest fraction of it held
    (up to ``RAMP_TO``), the palm's slip and rotation at the full load (or where it let
    go), and what the pads and the encoder showed meanwhile."""

    held: bool
    margin: float
    """Where the ramp was when the grasp let go (just under 1: during the pause at the full
    load). The fast ramp overstates it by the palm's inertia: without friction, about 0.6."""
    slip_mm: float
    rotation_deg: float
    settle_mm: float
    settle_deg: float
    pad_drop: float
    """1 - the summed pad force at the full load (or where the grasp let go, if before)
    over the summed force unloaded: what the pads show the robot."""
    pad_shift: float
    """The largest change of one pad's force meanwhile, over the summed force unloaded."""
    stroke_change_mm: float
    reason: str


def load_schedule(step_s: float) -> list[tuple[float, float]]:
    """The load test's load, step by step, as (fraction of the load applied, fraction held
    once that step is within the limits): the ramp to the full load, the pause at it (held
    only at its end: until then the grasp has held just short of the load), the ramp on."""
    n = round(RAMP_S / step_s)
    up = [(k / n, k / n) for k in range(1, n)]
    dwell = [(1.0, (n - 1) / n)] * round(DWELL_S / step_s) + [(1.0, 1.0)]
    on = [(1.0 + k / n, 1.0 + k / n) for k in range(1, round((RAMP_TO - 1.0) * n) + 1)]
    return up + dwell + on


class Carriage:
    """The palm on a carriage that slides along the member axis (through ``axis_point``,
    world frame, along z) and on which it turns about that axis: two ball joints on the
    axis make the hinge, a prismatic constraint the slide."""

    def __init__(self, client: int, palm: int, axis_point: np.ndarray) -> None:
        self.client, self.palm = client, palm
        p0, _ = pb.getBasePositionAndOrientation(palm, physicsClientId=client)
        self.body = pb.createMultiBody(CARRIAGE_KG, -1, -1, p0, physicsClientId=client)
        pb.setCollisionFilterGroupMask(self.body, -1, 0, 0, physicsClientId=client)
        self.constraints = [
            pb.createConstraint(
                self.body, -1, -1, -1, pb.JOINT_PRISMATIC, [0, 0, 1], [0, 0, 0], p0,
                physicsClientId=client,
            )
        ]  # fmt: skip
        for dz in (-0.05, 0.05):
            pivot = list(np.add(axis_point, [0.0, 0.0, dz]) - np.asarray(p0))
            self.constraints.append(
                pb.createConstraint(
                    palm, -1, self.body, -1, pb.JOINT_POINT2POINT, [0, 0, 0], pivot, pivot,
                    physicsClientId=client,
                )
            )  # fmt: skip

    def remove(self) -> None:
        for c in self.constraints:
            pb.removeConstraint(c, physicsClientId=self.client)
        pb.removeBody(self.body, physicsClientId=self.client)
