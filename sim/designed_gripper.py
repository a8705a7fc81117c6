"""A gripper description from a topology design: the designed jaw becomes the simulated
finger. Its length, thickness, width and mass come from the design's geometry; the stiffness
of its flexure joints from the finite-element output stiffness of the design; the palm,
actuator, pads and contact come from a base description (gripper #6 by default).

The simulated finger is a chain of ``links`` equal links whose joints 1..n-1 are springs of
stiffness k_θ. A tip load F bends joint j by F d_j / k_θ, with d_j = (n - j) l its distance to
the tip, so the tip deflects by F Σ d_j² / k_θ; equating that to the design's output
stiffness k_out gives k_θ = k_out Σ d_j². The flexures' torque limit is k_θ times the curl a
joint makes over the stroke (``actuator.curl_per_joint``).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from trusstouch.designer.export import Fabrication
from trusstouch.designer.optimise import Design
from trusstouch.designer.performance import Performance
from trusstouch.sim.gripper_description import (
    SCHEMA,
    GripperDescription,
    load_gripper,
    parse_gripper,
)
from trusstouch.skills.errors import InputError
from trusstouch.skills.files import write_text_atomic

SOLID = 0.5
"""Density above which an element counts as material."""


def joint_stiffness(output_stiffness: float, links: int, link_length_m: float) -> float:
    """k_θ [N m/rad] of the chain's equal flexures that gives its tip ``output_stiffness``
    [N/m] (the module's docstring derives it)."""
    arms = sum(((links - j) * link_length_m) ** 2 for j in range(1, links))
    return output_stiffness * arms


def designed_gripper(
    design: Design,
    perf: Performance,
    fab: Fabrication,
    design_id: str,
    base: GripperDescription | None = None,
) -> dict[str, Any]:
    """The gripper description (as the YAML document) of ``design``."""
    base = base or load_gripper()
    x = design.densities
    h = fab.element_size_mm
    solid = x > SOLID
    length = x.shape[0] * h
    # Thickness: the median depth of material across the jaw, over the columns that have any.
    depth = solid.sum(axis=1)  # per column (and per z layer in 3D)
    if depth.ndim == 2:
        depth = depth.mean(axis=1)
    columns = depth[depth > 0]
    if len(columns) == 0:
        raise InputError("the design has no material to make a finger of")
    thickness = float(np.median(columns)) * h
    width = fab.thickness_mm if x.ndim == 2 else x.shape[2] * h
    volume_mm3 = float(x.sum()) * h * h * (fab.thickness_mm if x.ndim == 2 else h)
    f = base.fingers
    link_length = length / f.links
    k_theta = joint_stiffness(perf.output_stiffness, f.links, link_length * 1e-3)
    fingers = dataclasses.replace(
        f,
        link_length=round(link_length, 3),
        thickness=round(thickness, 3),
        width=round(width, 3),
        link_mass_kg=round(volume_mm3 * 1e-9 * fab.density_kg_m3 / f.links, 6),
        flexure_torque=round(k_theta * math.radians(base.actuator.curl_per_joint), 6),
    )
    return {
        "schema": SCHEMA,
        "id": design_id,
        "title": (
            f"{base.title}, with the finger of design {design_id} "
            f"(k_out {perf.output_stiffness:.4g} N/m, k_theta {k_theta:.4g} N m/rad)"
        ),
        "palm": dataclasses.asdict(base.palm),
        "fingers": dataclasses.asdict(fingers),
        "actuator": dataclasses.asdict(base.actuator),
        "pads": {
            k: list(v) if isinstance(v, tuple) else v
            for k, v in dataclasses.asdict(base.pads).items()
        },
        "contact": dataclasses.asdict(base.contact),
    }


def write_designed_gripper(path: Path, doc: dict[str, Any]) -> GripperDescription:
    """Write the description atomically, after checking the simulator accepts it."""
    text = (
        "# Gripper description written by the topology designer (trusstouch design).\n"
        + yaml.safe_dump(doc, sort_keys=False)
    )
    gripper = parse_gripper(text, str(path))
    write_text_atomic(path, text)
    return gripper
