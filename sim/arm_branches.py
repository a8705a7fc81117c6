"""The arm's inverse kinematics in closed form, over its one degree of redundancy.

The arm (roll, yaw, pitch, elbow, pitch, yaw, roll) has two yaw joints fixed by its two
grippers: the first sits a wrist and a short link along the holding gripper's chain, the
last as far back from the free gripper's palm. The three pitch joints between them turn
about one axis ``n``, so the yaw joints, the pitch joints and the elbow lie in one plane
whose normal is ``n``; ``n`` may turn about the line between the yaw joints (the angle
``phi``), and for each ``phi`` the chain closes in at most eight ways (the signs of the
first and last short links in that plane, elbow up or down). Each is exact: every pose it
gives puts the free gripper at its target. Joint limits are left to the caller.
"""

from __future__ import annotations

import itertools

import numpy as np
from numpy.typing import NDArray

Vec = NDArray[np.float64]

PHI_STEPS = 120
"""Samples of the redundancy angle over a full turn (3 deg apart)."""
SIGNS = tuple(itertools.product((1.0, -1.0), repeat=3))
"""The eight closings: the signs of the first and last short links, elbow up or down."""


def _unit(v: Vec) -> tuple[Vec, Vec]:
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(norm, 1e-12), norm[..., 0]


def _signed_angle(a: Vec, b: Vec, axis: Vec) -> Vec:
    """The angle turning unit vectors ``a`` onto ``b`` about ``axis`` (rows)."""
    return np.asarray(
        np.arctan2(np.einsum("ij,ij->i", np.cross(a, b), axis), np.einsum("ij,ij->i", a, b))
    )


def branches(
    root_position: Vec,
    root_rotation: Vec,
    tip_position: Vec,
    tip_rotation: Vec,
    offsets_m: tuple[float, ...],
    phi_steps: int = PHI_STEPS,
) -> tuple[Vec, NDArray[np.int64]]:
    """Joint angles (k x 7, each in [-pi, pi]) that put the tip gripper's palm at
    ``tip_position``/``tip_rotation`` with the root gripper's palm at ``root_*``, for
    ``phi_steps`` turns of the pitch plane and every closing of the chain at each.

    ``offsets_m`` are the distances along the chain (root palm, the seven joints, tip palm;
    as :attr:`ArmGeometry.offsets_m`): the two long ones either side of the elbow equal.
    With the angles, which of the eight closings (0-7) each row is of.
    """
    wrist, short, _, upper, fore, _, _, _ = offsets_m
    if not np.isclose(upper, fore):
        raise ValueError(f"closed-form IK needs equal upper arm and forearm, got {offsets_m}")
    length = upper
    y0 = root_rotation[:, 1]
    # The tip link is turned half a turn about z: its chain runs against the palm's approach.
    chain_end = -tip_rotation[:, 1]
    yaw_root = root_position + (wrist + short) * y0
    yaw_tip = tip_position - (wrist + short) * chain_end
    across, span = _unit(yaw_tip - yaw_root)
    if span < 1e-9:
        return np.zeros((0, 7)), np.zeros(0, dtype=np.int64)
    a, _ = _unit(np.cross(across, [1.0, 0.0, 0.0]))
    if np.linalg.norm(np.cross(across, [1.0, 0.0, 0.0])) < 0.1:
        a, _ = _unit(np.cross(across, [0.0, 1.0, 0.0]))
    b = np.cross(across, a)
    phi = np.linspace(0.0, 2 * np.pi, phi_steps, endpoint=False)
    n = np.cos(phi)[:, None] * a + np.sin(phi)[:, None] * b
    # The first and last short links: the grippers' chain directions seen in the plane.
    u0, u_norm = _unit(y0 - (n @ y0)[:, None] * n)
    v0, v_norm = _unit(chain_end - (n @ chain_end)[:, None] * n)
    # The eight closings at once (first axis): signs of the short links, elbow up or down.
    su, sv, elbow = (np.asarray(SIGNS)[:, k, None, None] for k in range(3))
    n = np.broadcast_to(n, (len(SIGNS), *n.shape))
    u, v = su * u0, sv * v0
    pitch_root = yaw_root + short * u
    pitch_tip = yaw_tip - short * v
    e, r = _unit(pitch_tip - pitch_root)
    closes = (u_norm > 1e-6) & (v_norm > 1e-6) & (r <= 2 * length) & (r > 1e-9)
    half = np.sqrt(np.maximum(length**2 - (r / 2) ** 2, 0.0))
    elbow_at = (pitch_root + pitch_tip) / 2 + elbow * half[..., None] * np.cross(n, e)
    w1 = (elbow_at - pitch_root) / length
    w2 = (pitch_tip - elbow_at) / length
    rows = closes.ravel()
    flat = [x.reshape(-1, 3)[rows] for x in (n, u, w1, w2, v)]
    closing = np.repeat(np.arange(len(SIGNS)), phi_steps)[rows]
    return _angles(root_rotation, tip_rotation, *flat), closing


def _angles(root_rotation: Vec, tip_rotation: Vec, n: Vec, u: Vec, w1: Vec, w2: Vec, v: Vec) -> Vec:
    """The seven joint angles of chains whose pitch axis is ``n`` and whose links run
    along ``u`` (short), ``w1``, ``w2`` (long), ``v`` (short), one chain a row."""
    # After the root's roll and yaw the link frame is [n, u, n x u]: Ry(q0) Rz(q1) in the
    # root's frame.
    n_l, u_l = n @ root_rotation, u @ root_rotation
    z_l = np.cross(n_l, u_l)
    q0 = np.arctan2(z_l[:, 0], z_l[:, 2])
    q1 = np.arctan2(n_l[:, 1], u_l[:, 1])
    q2 = _signed_angle(u, w1, n)
    q3 = _signed_angle(w1, w2, n)
    q4 = _signed_angle(w2, v, n)
    # The last link frame [n, v, n x v] turns by Rz(q5) Ry(q6) onto the tip link's frame.
    tip_link = tip_rotation * np.asarray([-1.0, -1.0, 1.0])
    frame = np.stack([n, v, np.cross(n, v)], axis=2)
    m = np.einsum("kji,jl->kil", frame, tip_link)
    q5 = np.arctan2(-m[:, 0, 1], m[:, 1, 1])
    q6 = np.arctan2(-m[:, 2, 0], m[:, 2, 2])
    return np.stack([q0, q1, q2, q3, q4, q5, q6], axis=1)
