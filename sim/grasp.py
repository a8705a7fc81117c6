"""One simulated grasp: approach a member at an AoA, close until stall, read the pads.

A :class:`GraspWorld` owns one PyBullet client with the gripper and one member at a time.
Each grasp starts with a newly built gripper body (Bullet keeps solver caches in a body's
joint motors that ``restoreState`` does not reset), so a grasp depends only on its member,
AoA and seed: no state leaks from one grasp to the next, whatever ran before.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np
import pybullet as pb
from numpy.typing import NDArray

from trusstouch.sim.bodies import (
    MM,
    GripperBody,
    MemberMesh,
    create_gripper_body,
    create_member_body,
    pin_palm,
)
from trusstouch.sim.fsr import FsrModel, FsrParams
from trusstouch.sim.gripper_description import GripperDescription
from trusstouch.sim.holding import (
    RESETTLE_S,
    Carriage,
    HangLoad,
    HoldResult,
    RobotMass,
    load_schedule,
    reference_load,
)
from trusstouch.sim.holding import SETTLE_S as HOLD_SETTLE_S
from trusstouch.sim.holding import TIME_STEP_S as HOLD_STEP_S
from trusstouch.skills.catalogue import Member
from trusstouch.skills.errors import InputError
from trusstouch.skills.sections import Section
from trusstouch.skills.tactile import Observation

TIME_STEP_S = 1.0 / 120.0
SETTLE_S = 0.12
"""Hold at stall before the pads are read (the thesis's gripper waits for the TPU to settle)."""
STALL_LAG_MM = 3.0
"""The actuator is stalled when the measured stroke lags the command by this much."""
SERIES_EVERY = 3
"""Record the closing series every this many steps (40 Hz)."""
APPROACH_PRELOAD_MM = 0.3
"""The guarded approach stops this far past first touch of the palm pads."""
BASE_GAIN = 1.0
"""Position gain of the actuator's loop at each finger base (Bullet motor units)."""
FLEXURE_GAIN = 1.0
"""Position gain of the flexures: they carry a blocked link's load back to the actuator."""
PRESS_MM = 10.0
"""Once stalled the actuator keeps pushing: its command runs on this far past the end of the
stroke, so the fingers squeeze the member as the motor's torque limit allows (the stall
force) instead of resting where they touched."""
READ_STEPS = 4
"""The pads are read as the mean contact force over the last steps of the hold (the
firmware averages its ADC samples over ~30 ms)."""


@dataclass(frozen=True)
class PoseJitter:
    """Uniform pose errors at each grasp (DESIGN.md defaults): the arm's placement accuracy."""

    lateral_mm: float = 3.0
    aoa_deg: float = 2.0
    axial_mm: float = 10.0

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


@dataclass(frozen=True)
class SimSettings:
    """Everything besides the gripper and the catalogue that shapes a dataset."""

    jitter: PoseJitter = field(default_factory=PoseJitter)
    fsr: FsrParams = field(default_factory=FsrParams)
    gripper_serial: int = 1
    """Which simulated part of this gripper design: fixes the FSR part-to-part gains."""
    record_series: bool = False
    load_test: bool = False
    """Load-test every grasp with the robot's reference load (``sim.holding``)."""
    robot: RobotMass = field(default_factory=RobotMass)

    def shifted(
        self, jitter: float = 1.0, fsr_noise: float = 1.0, gripper_serial: int | None = None
    ) -> SimSettings:
        """These settings with the pose jitter and the FSR noise (repeatability and ADC
        noise) scaled, or on another simulated part: a condition to test recognition under."""
        if not (np.isfinite([jitter, fsr_noise]).all() and jitter >= 0 and fsr_noise >= 0):
            raise InputError(
                f"jitter and FSR noise scales must be finite and >= 0, got {jitter}, {fsr_noise}"
            )
        j, f = self.jitter, self.fsr
        return replace(
            self,
            jitter=PoseJitter(j.lateral_mm * jitter, j.aoa_deg * jitter, j.axial_mm * jitter),
            fsr=replace(
                f,
                repeatability=f.repeatability * fsr_noise,
                adc_noise_counts=f.adc_noise_counts * fsr_noise,
            ),
            gripper_serial=self.gripper_serial if gripper_serial is None else gripper_serial,
        )

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SimSettings:
        """The settings a dataset's metadata records (:meth:`as_dict`'s)."""
        try:
            robot = d.get("robot")
            return cls(
                jitter=PoseJitter(**d["jitter"]),
                fsr=FsrParams(**d["fsr"]),
                gripper_serial=int(d["gripper_serial"]),
                record_series=bool(d["record_series"]),
                load_test=bool(d.get("load_test", False)),
                robot=RobotMass(**robot) if robot else RobotMass(),
            )
        except (KeyError, TypeError, ValueError) as e:
            raise InputError(f"not the simulator's settings ({e!r}): {d}") from None

    def as_dict(self) -> dict[str, object]:
        d: dict[str, object] = {
            "jitter": self.jitter.as_dict(),
            "fsr": self.fsr.as_dict(),
            "gripper_serial": self.gripper_serial,
            "record_series": self.record_series,
        }
        if self.load_test:  # recorded only when on: datasets without it keep their settings
            d.update(load_test=True, robot=asdict(self.robot))
        return d


def approach_offset_mm(section: Section, lateral_mm: float, palm_half_width_mm: float) -> float:
    """How far below the palm face the section's centroid sits when the palm first touches.

    The guarded approach advances along -y until contact; the first point touched is the
    section's highest point under the palm. Edges are sampled at 0.5 mm.
    """
    ring = section.outer
    seg = np.roll(ring, -1, axis=0) - ring
    steps = np.maximum(1, np.ceil(np.linalg.norm(seg, axis=1) / 0.5)).astype(int)
    pts = np.vstack(
        [
            ring[i] + seg[i] * np.linspace(0, 1, s, endpoint=False)[:, None]
            for i, s in enumerate(steps)
        ]
    )
    under = np.abs(pts[:, 0] + lateral_mm) <= palm_half_width_mm
    top = pts[under, 1].max() if under.any() else pts[:, 1].max()
    return float(top)


class GraspWorld:
    """A headless PyBullet world holding the gripper; grasps one member at a time."""

    def __init__(
        self, gripper: GripperDescription, settings: SimSettings | None = None, gui: bool = False
    ) -> None:
        self.gripper = gripper
        self.settings = settings or SimSettings()
        self.client = pb.connect(pb.GUI if gui else pb.DIRECT)
        self.fsr = FsrModel(self.settings.fsr, gripper.n_fsr, self.settings.gripper_serial)
        self._member: Member | None = None
        self._member_body = -1
        self._meshes: dict[str, MemberMesh] = {}
        self.body = self._build_world(None)
        a = gripper.actuator
        self._angle_per_mm = np.deg2rad(a.closed_angle - a.open_angle) / a.stroke
        self._open_rad = np.deg2rad(a.open_angle)
        f = gripper.fingers
        self._rest = np.full(len(self.body.spring_joints), np.deg2rad(f.rest_curl))

    def close(self) -> None:
        if self.client >= 0:
            pb.disconnect(physicsClientId=self.client)
            self.client = -1

    def __enter__(self) -> GraspWorld:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _open_pose(self) -> None:
        for j in self.body.base_joints:
            pb.resetJointState(self.body.body, j, self._open_rad, 0.0, physicsClientId=self.client)
        for j, r in zip(self.body.spring_joints, self._rest, strict=True):
            pb.resetJointState(self.body.body, j, float(r), 0.0, physicsClientId=self.client)

    def _build_world(self, member: Member | None) -> GripperBody:
        """Build the world from scratch, always in the same order, so that a member's
        grasps never depend on which members were grasped before (Bullet's caches and body
        ids would otherwise differ)."""
        cl = self.client
        pb.resetSimulation(physicsClientId=cl)
        pb.setGravity(0, 0, 0, physicsClientId=cl)
        pb.setPhysicsEngineParameter(
            fixedTimeStep=TIME_STEP_S,
            numSolverIterations=10,
            deterministicOverlappingPairs=1,
            physicsClientId=cl,
        )
        body = create_gripper_body(cl, self.gripper)
        self._pad_index = {link: i for i, link in enumerate(body.pad_links)}
        palm_links = {
            body.pad_links[i] for i, n in enumerate(self.gripper.pad_names) if n.startswith("palm")
        }
        self._finger_links = set(range(pb.getNumJoints(body.body, physicsClientId=cl))) - palm_links
        if member is not None:
            if member.id not in self._meshes:
                self._meshes[member.id] = MemberMesh.of(member.section)
            self._member_body = create_member_body(cl, self._meshes[member.id])
            pb.resetBasePositionAndOrientation(
                self._member_body, [0, -1.0, 0], [0, 0, 0, 1], physicsClientId=cl
            )
        self._member = member
        return body

    def load_member(self, member: Member) -> None:
        """Put ``member`` in a fresh world, parked clear of the gripper."""
        if self._member is None or self._member.id != member.id:
            self.body = self._build_world(member)

    def _fresh_gripper(self) -> None:
        pb.removeConstraint(self.body.pin, physicsClientId=self.client)
        pb.removeBody(self.body.body, physicsClientId=self.client)
        self.body = create_gripper_body(self.client, self.gripper)
        self._open_pose()

    def grasp(
        self, member: Member, aoa_deg: float, seed: int | np.random.SeedSequence
    ) -> Observation:
        """One grasp at the commanded ``aoa_deg``; pose jitter and sensor noise from ``seed``."""
        self.load_member(member)
        cl = self.client
        rng = np.random.default_rng(seed)
        jit = self.settings.jitter
        d_aoa = rng.uniform(-jit.aoa_deg, jit.aoa_deg)
        lateral = rng.uniform(-jit.lateral_mm, jit.lateral_mm)
        axial = rng.uniform(-jit.axial_mm, jit.axial_mm)
        true_aoa = aoa_deg + d_aoa
        self._fresh_gripper()
        body = self.body.body
        section = member.section.rotated(-true_aoa)
        top = approach_offset_mm(section, lateral, self.gripper.palm.width / 2)
        y = -(top + self.gripper.pads.proud - APPROACH_PRELOAD_MM)
        quat = pb.getQuaternionFromEuler([0, 0, np.deg2rad(-true_aoa)])
        pb.resetBasePositionAndOrientation(
            self._member_body, [lateral * MM, y * MM, axial * MM], quat, physicsClientId=cl
        )

        a, f = self.gripper.actuator, self.gripper.fingers
        base, springs = list(self.body.base_joints), list(self.body.spring_joints)
        joints = base + springs
        n_pads = self.gripper.n_fsr
        peak = np.zeros(n_pads)
        series: list[NDArray[np.float64]] = []
        stroke_cmd = 0.0
        stroke_contact = np.nan
        stroke_stall = np.nan
        stalled_at: int | None = None
        settle_steps = round(SETTLE_S / TIME_STEP_S)
        max_steps = int(np.ceil(a.stroke / a.speed / TIME_STEP_S)) + settle_steps
        dstroke = a.speed * TIME_STEP_S
        step = 0
        forces = np.zeros(n_pads)
        held: list[NDArray[np.float64]] = []
        n_springs = len(springs)
        gains = [BASE_GAIN, BASE_GAIN] + [FLEXURE_GAIN] * n_springs
        limits = [a.stall_torque] * 2 + [f.flexure_torque] * n_springs
        curl_per_mm = np.deg2rad(a.curl_per_joint) / a.stroke
        for step in range(max_steps):
            stroke = self._stroke_mm()
            if stalled_at is None:
                if stroke_cmd - stroke > STALL_LAG_MM:
                    stalled_at, stroke_stall = step, stroke
                elif stroke_cmd < a.stroke:
                    stroke_cmd = min(a.stroke, stroke_cmd + dstroke)
                elif stroke >= a.stroke - STALL_LAG_MM:
                    stalled_at, stroke_stall = step, stroke  # full stroke: nothing held
            if stalled_at is not None and step - stalled_at >= settle_steps:
                break
            drive = stroke_cmd if stalled_at is None else a.stroke + PRESS_MM
            target = self._open_rad + drive * self._angle_per_mm
            moving = stalled_at is None and stroke_cmd < a.stroke
            ff_velocity = a.speed * self._angle_per_mm if moving else 0.0
            # Bullet's implicit joint motors: the actuator drives the bases (torque-limited at
            # stall) and curls the flexures (each yields at its flexure torque).
            curl = drive * curl_per_mm
            pb.setJointMotorControlArray(
                body,
                joints,
                pb.POSITION_CONTROL,
                targetPositions=[target, target] + [float(r) + curl for r in self._rest],
                targetVelocities=[ff_velocity, ff_velocity] + [0.0] * n_springs,
                positionGains=gains,
                velocityGains=[1.0] * len(joints),
                forces=limits,
                physicsClientId=cl,
            )
            pb.stepSimulation(physicsClientId=cl)
            if stalled_at is not None and step - stalled_at >= settle_steps - READ_STEPS:
                held.append(self._pad_forces())
            if np.isnan(stroke_contact) or step % SERIES_EVERY == 0:
                forces = self._pad_forces()
                if stalled_at is not None:
                    peak = np.maximum(peak, forces)  # the load peak while held
                if np.isnan(stroke_contact) and self._touching():
                    stroke_contact = stroke
                if self.settings.record_series and step % SERIES_EVERY == 0:
                    series.append(np.concatenate([[step * TIME_STEP_S, stroke], forces]))
        stroke_final = self._stroke_mm()
        forces = np.mean(held, axis=0) if held else self._pad_forces()
        peak = np.maximum(peak, forces)
        sim_s = (step + 1) * TIME_STEP_S
        fsr = self.fsr.read(forces, peak, SETTLE_S, rng)
        enc_noise = rng.normal(0.0, 0.05, 3)  # encoder resolution ~0.1 mm
        encoder = np.array([stroke_contact, stroke_stall, stroke_final]) + enc_noise
        hold = (
            self.load_test(reference_load(self.settings.robot)) if self.settings.load_test else None
        )
        return Observation(
            fsr=fsr,
            encoder_mm=np.nan_to_num(encoder, nan=a.stroke).astype(np.float32),
            member=member.id,
            aoa_deg=float(aoa_deg),
            true_aoa_deg=float(true_aoa),
            lateral_mm=float(lateral),
            axial_mm=float(axial),
            force_n=forces.astype(np.float32),
            sim_time_s=float(sim_s),
            series=np.asarray(series, dtype=np.float32) if series else None,
            load_margin=None if hold is None else hold.margin,
            load_slip_mm=None if hold is None else hold.slip_mm,
            load_rotation_deg=None if hold is None else hold.rotation_deg,
            load_pad_drop=None if hold is None else hold.pad_drop,
            load_pad_shift=None if hold is None else hold.pad_shift,
            load_stroke_change_mm=None if hold is None else hold.stroke_change_mm,
        )

    def load_test(self, load: HangLoad, friction_scale: float = 1.0) -> HoldResult:
        """Load the grasp :meth:`grasp` just made as the robot hanging on it would, ramped
        to ``RAMP_TO`` times ``load`` (:mod:`sim.holding`); the gripper is pinned again
        after, where the test left it (the next grasp builds a new one). ``friction_scale``
        below 1 is a slippery member (grease, ice: the ``slip`` fault) for this test only."""
        cl, palm, member = self.client, self.body.body, self._member_body
        limits = self.gripper.holding
        axis_point, _ = pb.getBasePositionAndOrientation(member, physicsClientId=cl)
        friction = pb.getDynamicsInfo(member, -1, physicsClientId=cl)[1]
        pb.changeDynamics(member, -1, lateralFriction=friction * friction_scale, physicsClientId=cl)
        pb.setPhysicsEngineParameter(fixedTimeStep=HOLD_STEP_S, physicsClientId=cl)
        for _ in range(round(RESETTLE_S / HOLD_STEP_S)):
            pb.stepSimulation(physicsClientId=cl)
        pb.removeConstraint(self.body.pin, physicsClientId=cl)
        carriage = Carriage(cl, palm, np.asarray(axis_point))
        try:
            for _ in range(round(HOLD_SETTLE_S / HOLD_STEP_S)):
                pb.stepSimulation(physicsClientId=cl)
            z0, turn0 = self._palm_slide_turn()
            pads0, stroke0 = self._pad_forces(), self._stroke_mm()
            settle = (abs(z0) * 1000.0, abs(np.rad2deg(turn0)))
            margin, at_full = 0.0, settle  # until the load starts: how it settled
            pads1, stroke1 = pads0, stroke0  # the pads and encoder at the full load
            if settle[1] <= limits.max_settle_deg:
                for f, carried in load_schedule(HOLD_STEP_S):
                    where, _ = pb.getBasePositionAndOrientation(palm, physicsClientId=cl)
                    pb.applyExternalForce(
                        palm, -1, [0, 0, f * load.axial_n], where, pb.WORLD_FRAME,
                        physicsClientId=cl,
                    )  # fmt: skip
                    pb.applyExternalTorque(
                        palm, -1, [0, 0, f * load.torque_nm], pb.WORLD_FRAME, physicsClientId=cl
                    )
                    pb.stepSimulation(physicsClientId=cl)
                    z, turn = self._palm_slide_turn()
                    slip, rot = abs(z - z0) * 1000.0, abs(np.rad2deg(turn - turn0))
                    within = slip <= limits.max_slip_mm and rot <= limits.max_rotation_deg
                    if f <= 1.0:
                        at_full = (slip, rot)
                        pads1, stroke1 = self._pad_forces(), self._stroke_mm()
                    if not within:
                        break
                    margin = carried
        finally:
            carriage.remove()
            pb.setPhysicsEngineParameter(fixedTimeStep=TIME_STEP_S, physicsClientId=cl)
            pb.changeDynamics(member, -1, lateralFriction=friction, physicsClientId=cl)
            self.body = replace(self.body, pin=pin_palm(cl, palm))
        held = margin >= 1.0
        if settle[1] > limits.max_settle_deg:
            reason = f"turned {settle[1]:.1f} deg on the member when the wrist let go"
        elif held:
            reason = f"held {margin:.2f} of the load"
        else:
            reason = f"slipped at {margin:.2f} of the load"
        return HoldResult(
            held=held,
            margin=margin,
            slip_mm=float(at_full[0]),
            rotation_deg=float(at_full[1]),
            settle_mm=settle[0],
            settle_deg=settle[1],
            pad_drop=1.0 - float(pads1.sum()) / max(float(pads0.sum()), 1e-9),
            pad_shift=float(np.abs(pads1 - pads0).max()) / max(float(pads0.sum()), 1e-9),
            stroke_change_mm=stroke1 - stroke0,
            reason=reason,
        )

    def _palm_slide_turn(self) -> tuple[float, float]:
        """The palm's position along the member axis (m) and its turn about it (rad)."""
        pos, q = pb.getBasePositionAndOrientation(self.body.body, physicsClientId=self.client)
        return float(pos[2]), float(2.0 * np.arctan2(q[2], q[3]))

    def _stroke_mm(self) -> float:
        """The encoder: actuator stroke from the mean finger-base angle."""
        states = pb.getJointStates(
            self.body.body, self.body.base_joints, physicsClientId=self.client
        )
        angle = 0.5 * (states[0][0] + states[1][0])
        return float((angle - self._open_rad) / self._angle_per_mm)

    def _pad_forces(self) -> NDArray[np.float64]:
        out = np.zeros(self.gripper.n_fsr)
        for c in pb.getContactPoints(
            bodyA=self.body.body, bodyB=self._member_body, physicsClientId=self.client
        ):
            i = self._pad_index.get(c[3])
            if i is not None:
                out[i] += c[9]
        return out

    def _touching(self) -> bool:
        """Whether a finger (not the palm) touches the member: the encoder's contact mark."""
        return any(
            c[3] in self._finger_links
            for c in pb.getContactPoints(
                bodyA=self.body.body, bodyB=self._member_body, physicsClientId=self.client
            )
        )


_WORLDS: dict[str, GraspWorld] = {}


def cached_world(gripper: GripperDescription, settings: SimSettings) -> GraspWorld:
    """One grasp world per process and configuration, reused across tasks (a dask worker
    builds it once; grasps do not depend on what the world grasped before)."""
    key = gripper.sha256 + json.dumps(settings.as_dict(), sort_keys=True)
    if key not in _WORLDS:
        _WORLDS[key] = GraspWorld(gripper, settings)
    return _WORLDS[key]
