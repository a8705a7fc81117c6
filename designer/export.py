"""What a finished design leaves behind: its surface as STL (2D designs extruded, 3D by
marching cubes), its densities, and a JSON design record with the figures of merit."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from skimage.measure import marching_cubes
from stl import mesh as stl_mesh

from trusstouch.designer.optimise import Design
from trusstouch.designer.performance import Performance, performance
from trusstouch.designer.symmetry import full_density
from trusstouch.skills.errors import InputError
from trusstouch.skills.files import atomic_path, write_text_atomic

RECORD_SCHEMA = "trusstouch-design/1"


@dataclass(frozen=True)
class Fabrication:
    """How the design is made: the edge of one element, the extrusion of a 2D design, and
    the printed material (Shore 85A TPU by default)."""

    element_size_mm: float = 1.0
    thickness_mm: float = 30.0
    youngs_modulus_pa: float = 26e6
    density_kg_m3: float = 1210.0
    u_in_mm: float = 1.0
    """Input displacement at which the forces are reported (the thesis's table 3.2)."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not np.isfinite(v) or v <= 0:
                raise InputError(f"fabrication.{f.name} must be a positive number, got {v}")


def figures(design: Design, fab: Fabrication) -> Performance:
    """The design's forces, displacements and output stiffness in N and m."""
    thickness = fab.thickness_mm * 1e-3 if design.densities.ndim == 2 else None
    return performance(
        design,
        u_in=fab.u_in_mm * 1e-3,
        element_size=fab.element_size_mm * 1e-3,
        youngs_modulus=fab.youngs_modulus_pa,
        thickness=thickness,
    )


def surface(
    design: Design, fab: Fabrication, level: float = 0.5
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """The closed iso-surface x̃ = ``level`` of the full (mirrored) design in millimetres:
    (vertices, triangles). A 2D design is extruded by ``fab.thickness_mm``."""
    x = full_density(design)
    h = fab.element_size_mm
    if x.ndim == 2:
        layers = max(2, round(fab.thickness_mm / h))
        x = np.repeat(x[:, :, None], layers, axis=2)
        spacing = (h, h, fab.thickness_mm / layers)
    else:
        spacing = (h, h, h)
    padded = np.pad(x, 1)  # void all round, so the surface closes
    if padded.max() <= level:
        raise InputError(f"the design has no material above density {level}")
    verts, faces, _, _ = marching_cubes(padded, level=level, spacing=spacing)
    # Element centres sit at (i + 0.5) h; the padding shifted them by one element. The
    # density rises inwards, so marching cubes winds the triangles inwards: turn them out.
    return verts - np.asarray(spacing) * 0.5, faces[:, ::-1].astype(np.int64)


def write_stl(path: Path, design: Design, fab: Fabrication) -> Path:
    """Binary STL of :func:`surface`, written atomically."""
    verts, faces = surface(design, fab)
    body = stl_mesh.Mesh(np.zeros(len(faces), dtype=stl_mesh.Mesh.dtype))
    body.vectors[:] = verts[faces]
    with atomic_path(path) as tmp:
        body.save(str(tmp))
    return path


def write_densities(path: Path, design: Design) -> Path:
    """The physical densities (half model as designed) and the full design, as .npz."""
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez_compressed(f, densities=design.densities, full=full_density(design))
    return path


def design_record(
    design: Design, fab: Fabrication, perf: Performance, files: dict[str, str]
) -> dict[str, Any]:
    """The JSON design record: the problem, how it was made, how the run went, the figures
    of merit ``perf`` (:func:`figures`: input force, output force and their ratio at
    ``fab.u_in_mm``), the files."""
    last = design.history[-1] if design.history else None
    return {
        "schema": RECORD_SCHEMA,
        "problem": design.problem.to_dict(),
        "fabrication": dataclasses.asdict(fab),
        "run": {
            "iterations": design.iterations,
            "converged": design.converged,
            "cancelled": design.cancelled,
            "backend": design.backend,
            "wall_time_s": round(design.wall_time, 3),
            "objective": design.objective,
            "volume": last.volume if last else None,
            "grayness": last.grayness if last else None,
        },
        "performance": dataclasses.asdict(perf),
        "files": files,
    }


def write_record(path: Path, record: dict[str, Any]) -> Path:
    write_text_atomic(path, json.dumps(record, indent=2) + "\n")
    return path
