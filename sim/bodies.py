"""PyBullet bodies: members extruded from their sections, and the gripper multibody."""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import pybullet as pb

from trusstouch.sim.gripper_description import GripperDescription
from trusstouch.skills.sections import Section

MM = 1e-3
MEMBER_LENGTH_M = 0.16
"""Long enough that the fingers (30 mm wide, plus 10 mm axial jitter) never reach an end."""


def triangulate(ring: np.ndarray) -> list[tuple[int, int, int]]:
    """Ear-clipping triangulation of a simple counter-clockwise polygon (for end caps)."""
    idx = list(range(len(ring)))
    out: list[tuple[int, int, int]] = []

    def cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
        return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))

    guard = 0
    while len(idx) > 3 and guard < 10 * len(ring) ** 2:
        guard += 1
        for k in range(len(idx)):
            i, j, m = idx[k - 1], idx[k], idx[(k + 1) % len(idx)]
            a, b, c = ring[i], ring[j], ring[m]
            if cross(a, b, c) <= 1e-12:
                continue  # reflex or degenerate corner: not an ear
            inside = any(
                cross(a, b, ring[p]) > 0 and cross(b, c, ring[p]) > 0 and cross(c, a, ring[p]) > 0
                for p in idx
                if p not in (i, j, m)
            )
            if not inside:
                out.append((i, j, m))
                del idx[k]
                break
        else:
            break
    if len(idx) == 3:
        out.append((idx[0], idx[1], idx[2]))
    return out


def convex_pieces(ring: np.ndarray) -> list[np.ndarray]:
    """Convex polygons that together are exactly the simple counter-clockwise ``ring``:
    its triangulation, neighbours merged while the merge stays convex (Hertel-Mehlhorn).
    Bullet measures convex shapes far faster than a triangle mesh."""
    pieces = [list(t) for t in triangulate(ring)]
    merged = True
    while merged:
        merged = False
        for a, b in itertools.combinations(range(len(pieces)), 2):
            joined = _joined(pieces[a], pieces[b])
            if joined is not None and is_convex(ring[joined]):
                pieces[a] = joined
                del pieces[b]
                merged = True
                break
    return [ring[p] for p in pieces]


def _joined(p: list[int], q: list[int]) -> list[int] | None:
    """The polygon of vertex indices ``p`` and ``q`` (both counter-clockwise) make across
    an edge they share, or None when they share none."""
    n, m = len(p), len(q)
    for k in range(n):
        i, j = p[k], p[(k + 1) % n]
        for s in range(m):
            if q[s] == j and q[(s + 1) % m] == i:
                return [p[(k + 1 + r) % n] for r in range(n)] + [
                    q[(s + 2 + r) % m] for r in range(m - 2)
                ]
    return None


def prism(ring_m: np.ndarray, length_m: float) -> list[list[float]]:
    """The corners of ``ring_m`` (metres) extruded along z, centred: a convex prism's
    vertices when the ring is convex."""
    half = length_m / 2
    return [[float(x), float(y), z] for z in (-half, half) for x, y in ring_m]


def member_mesh(
    section: Section, length_m: float = MEMBER_LENGTH_M
) -> tuple[list[list[float]], list[int]]:
    """The section's outer ring extruded along z and capped (metres, centred)."""
    ring = section.outer * MM
    n = len(ring)
    vertices = prism(ring, length_m)
    indices: list[int] = []
    for i in range(n):
        j = (i + 1) % n
        indices += [i, j, n + j, i, n + j, n + i]
    for a, b, c in triangulate(ring):
        indices += [n + a, n + b, n + c, c, b, a]
    return vertices, indices


def is_convex(ring: np.ndarray) -> bool:
    """Whether a closed polygon turns the same way at every vertex."""
    d1 = np.roll(ring, -1, axis=0) - ring
    d2 = np.roll(d1, -1, axis=0)
    cross = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    return bool((cross >= -1e-9).all() or (cross <= 1e-9).all())


@dataclass(frozen=True)
class MemberMesh:
    """A member's extruded, capped outline, computed once per member (ear clipping is slow)."""

    vertices: list[list[float]]
    indices: list[int]
    convex: bool

    @classmethod
    def of(cls, section: Section) -> MemberMesh:
        vertices, indices = member_mesh(section)
        return cls(vertices, indices, is_convex(section.outer))


def create_member_body(client: int, mesh: MemberMesh, friction: float = 1.0) -> int:
    """A static member: its outline extruded, as a convex hull where the outline is convex
    (hollow sections: much cheaper contacts) and as a concave triangle mesh otherwise."""
    vertices, indices = mesh.vertices, mesh.indices
    if mesh.convex:
        col = pb.createCollisionShape(pb.GEOM_MESH, vertices=vertices, physicsClientId=client)
    else:
        col = pb.createCollisionShape(
            pb.GEOM_MESH,
            vertices=vertices,
            indices=indices,
            flags=pb.GEOM_FORCE_CONCAVE_TRIMESH,
            physicsClientId=client,
        )
    vis = pb.createVisualShape(
        pb.GEOM_MESH,
        vertices=vertices,
        indices=indices,
        rgbaColor=[0.62, 0.64, 0.68, 1.0],
        physicsClientId=client,
    )
    body = pb.createMultiBody(
        baseMass=0.0,
        baseCollisionShapeIndex=col,
        baseVisualShapeIndex=vis,
        physicsClientId=client,
    )
    # No collision margin: the pads must touch the member's true surface.
    pb.changeDynamics(
        body, -1, lateralFriction=friction, collisionMargin=0.0, physicsClientId=client
    )
    return int(body)


@dataclass(frozen=True)
class GripperBody:
    """Link indices of the gripper multibody: what the grasp loop drives and reads."""

    body: int
    pin: int
    """The constraint holding the palm to the world (the robot's wrist)."""
    base_joints: tuple[int, int]
    spring_joints: tuple[int, ...]
    pad_links: tuple[int, ...]
    """In the order of ``GripperDescription.pad_names``."""


def _box(client: int, half: list[float], offset: list[float], rgba: list[float]) -> tuple[int, int]:
    col = pb.createCollisionShape(
        pb.GEOM_BOX, halfExtents=half, collisionFramePosition=offset, physicsClientId=client
    )
    vis = pb.createVisualShape(
        pb.GEOM_BOX,
        halfExtents=half,
        visualFramePosition=offset,
        rgbaColor=rgba,
        physicsClientId=client,
    )
    return col, vis


PALM_MASS_KG = 0.4
FINGER_RGBA = [0.15, 0.45, 0.85, 1.0]
PAD_RGBA = [0.95, 0.75, 0.1, 1.0]
PALM_RGBA = [0.3, 0.3, 0.32, 1.0]


def pin_palm(client: int, body: int) -> int:
    """Fix the gripper's palm where it is: the robot's wrist holding it."""
    where, turn = pb.getBasePositionAndOrientation(body, physicsClientId=client)
    return int(
        pb.createConstraint(
            body, -1, -1, -1, pb.JOINT_FIXED, [0, 0, 0], [0, 0, 0], where,
            childFrameOrientation=turn, physicsClientId=client,
        )
    )  # fmt: skip


def create_gripper_body(client: int, g: GripperDescription) -> GripperBody:
    """Build the fixed-base gripper: palm, two compliant finger chains and FSR pad links."""
    f, pads = g.fingers, g.pads
    masses: list[float] = []
    cols: list[int] = []
    viss: list[int] = []
    positions: list[list[float]] = []
    inertial: list[list[float]] = []
    parents: list[int] = []
    types: list[int] = []
    axes: list[list[float]] = []
    pad_link: dict[str, int] = {}

    def add(
        mass: float,
        shape: tuple[int, int],
        pos: list[float],
        parent: int,
        jtype: int,
        axis: list[float],
        com: list[float] | None = None,
    ) -> int:
        masses.append(mass)
        inertial.append(com or [0.0, 0.0, 0.0])
        cols.append(shape[0])
        viss.append(shape[1])
        positions.append(pos)
        parents.append(parent)
        types.append(jtype)
        axes.append(axis)
        return len(masses) - 1  # link index

    pad_half = pads.size * MM / 2
    proud = pads.proud * MM
    for i, x in enumerate(pads.palm_x):
        shape = _box(client, [pad_half, proud / 2, pad_half], [0, 0, 0], PAD_RGBA)
        pad_link[f"palm{i}"] = add(
            0.001, shape, [x * MM, -proud / 2, 0], 0, pb.JOINT_FIXED, [0, 0, 1]
        )

    length = f.link_length * MM
    half_t = f.thickness * MM / 2
    half_w = f.width * MM / 2
    base_joints: list[int] = []
    spring_joints: list[int] = []
    for side, sign in (("left", -1.0), ("right", 1.0)):
        # Positive joint angle closes the finger on both sides.
        axis = [0.0, 0.0, -sign]
        parent = 0
        for k in range(f.links):
            shape = _box(client, [half_t, length / 2, half_w], [0, -length / 2, 0], FINGER_RGBA)
            pos = [sign * f.hinge_x * MM, 0.0, 0.0] if k == 0 else [0.0, -length, 0.0]
            link = add(
                f.link_mass_kg,
                shape,
                pos,
                parent,
                pb.JOINT_REVOLUTE,
                axis,
                com=[0.0, -length / 2, 0.0],
            )
            (base_joints if k == 0 else spring_joints).append(link)
            parent = link + 1  # createMultiBody parents are 1-based (0 is the base)
            if k in pads.finger_links:
                pad_shape = _box(client, [proud / 2, pad_half, pad_half], [0, 0, 0], PAD_RGBA)
                pad_pos = [-sign * (half_t + proud / 2), -length / 2, 0.0]
                pad_link[f"{side}{k}"] = add(
                    0.001, pad_shape, pad_pos, link + 1, pb.JOINT_FIXED, [0, 0, 1]
                )

    n = len(masses)
    palm_col, palm_vis = _box(
        client,
        [g.palm.width * MM / 2, g.palm.thickness * MM / 2, g.palm.depth * MM / 2],
        [0, g.palm.thickness * MM / 2, 0],
        PALM_RGBA,
    )
    # A dynamic base pinned to the world: links of a fixed-base multibody are static to
    # Bullet and would never touch the (static) member.
    body = pb.createMultiBody(
        baseMass=PALM_MASS_KG,
        baseCollisionShapeIndex=palm_col,
        baseVisualShapeIndex=palm_vis,
        linkMasses=masses,
        linkCollisionShapeIndices=cols,
        linkVisualShapeIndices=viss,
        linkPositions=positions,
        linkOrientations=[[0, 0, 0, 1]] * n,
        linkInertialFramePositions=inertial,
        linkInertialFrameOrientations=[[0, 0, 0, 1]] * n,
        linkParentIndices=parents,
        linkJointTypes=types,
        linkJointAxis=axes,
        # The two fingers collide with each other (never with their own chain or the palm).
        flags=pb.URDF_USE_SELF_COLLISION | pb.URDF_USE_SELF_COLLISION_EXCLUDE_ALL_PARENTS,
        physicsClientId=client,
    )
    pin = pin_palm(client, body)
    c = g.contact
    for link in range(-1, n):
        pb.changeDynamics(
            body,
            link,
            lateralFriction=c.friction,
            contactStiffness=c.stiffness,
            contactDamping=c.damping,
            physicsClientId=client,
        )
    for j in base_joints + spring_joints:
        # Disable the default velocity motors: springs and the actuator set torques.
        pb.setJointMotorControl2(body, j, pb.VELOCITY_CONTROL, force=0.0, physicsClientId=client)
        pb.changeDynamics(body, j, linearDamping=0.0, angularDamping=0.0, physicsClientId=client)
    return GripperBody(
        body=int(body),
        pin=pin,
        base_joints=(base_joints[0], base_joints[1]),
        spring_joints=tuple(spring_joints),
        pad_links=tuple(pad_link[name] for name in g.pad_names),
    )
