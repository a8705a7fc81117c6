"""Figures and the HTML page of a topology design: the density (a render of the iso-surface
in 3D), the convergence, designs side by side (with and without stiffer regions, as the
thesis's figure 3.5), and the figures of merit (its table 3.2)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from markupsafe import Markup
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from trusstouch.designer.export import Fabrication, surface
from trusstouch.designer.optimise import Design
from trusstouch.designer.symmetry import full_density
from trusstouch.reports.figures import new_figure, save_figure
from trusstouch.reports.html import Section, write_report


def _draw_density(ax: Any, design: Design, fab: Fabrication) -> None:
    x = full_density(design)
    if x.ndim == 2:
        extent = (0, x.shape[0] * fab.element_size_mm, 0, x.shape[1] * fab.element_size_mm)
        ax.imshow(x.T, origin="lower", cmap="gray_r", vmin=0, vmax=1, extent=extent)
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
        return
    verts, faces = surface(design, fab)
    mesh = Poly3DCollection(verts[faces], facecolors=_shade(verts[faces]), edgecolor="none")
    ax.add_collection3d(mesh)
    lo, hi = verts.min(axis=0), verts.max(axis=0)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(tuple(hi - lo))
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_zlabel("z [mm]")


def _shade(triangles: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
    """Lambert shading of each triangle under a light from the upper front."""
    n = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    light = np.array([0.4, -0.5, 0.77])
    level = 0.35 + 0.65 * np.abs(n @ light)
    return np.column_stack([0.55 * level, 0.65 * level, 0.7 * level, np.ones_like(level)])


def density_figure(path: Path, design: Design, fab: Fabrication, title: str) -> Path:
    """The full (mirrored) design: densities in 2D, the iso-surface x̃ = 0.5 in 3D."""
    fig = new_figure(7, 4.5)
    ax = fig.add_subplot(projection="3d" if design.densities.ndim == 3 else None)
    _draw_density(ax, design, fab)
    ax.set_title(title)
    return save_figure(fig, path)


def convergence_figure(path: Path, design: Design) -> Path:
    """Output displacement, volume, grayness and the largest change per iteration."""
    h = design.history
    it = [r.iteration for r in h]
    fig = new_figure(9, 3.2)
    ax1, ax2 = fig.subplots(1, 2)
    ax1.plot(it, [r.objective for r in h], color="C0")
    ax1.set_xlabel("iteration")
    ax1.set_ylabel("u_out (model units)")
    ax1.set_title("objective")
    for name, color in (("volume", "C1"), ("grayness", "C2"), ("change", "C3")):
        ax2.plot(it, [getattr(r, name) for r in h], label=name, color=color)
    ax2.axhline(design.problem.volfrac, color="C1", ls=":", lw=1)
    ax2.axhline(design.problem.tol, color="C3", ls=":", lw=1)
    ax2.set_xlabel("iteration")
    ax2.set_yscale("log")
    ax2.legend()
    ax2.set_title("volume, grayness, change")
    return save_figure(fig, path)


def comparison_figure(path: Path, designs: Sequence[tuple[str, Design]], fab: Fabrication) -> Path:
    """Designs side by side, each titled with its label and objective."""
    three_d = designs[0][1].densities.ndim == 3
    fig = new_figure(5 * len(designs), 3.8)
    for i, (label, d) in enumerate(designs, start=1):
        ax = fig.add_subplot(1, len(designs), i, projection="3d" if three_d else None)
        _draw_density(ax, d, fab)
        ax.set_title(f"{label}\nu_out = {d.objective:.4g}")
    return save_figure(fig, path)


def performance_rows(record: dict[str, Any]) -> list[list[object]]:
    p = record["performance"]
    return [
        ["input displacement", f"{p['u_in'] * 1e3:.3g} mm"],
        ["input force", f"{p['f_in']:.4g} N"],
        ["output displacement", f"{p['u_out'] * 1e3:.4g} mm"],
        ["output force (on k_out)", f"{p['f_out']:.4g} N"],
        ["output / input force", f"{p['mechanical_advantage']:.4g}"],
        ["output / input displacement", f"{p['geometric_advantage']:.4g}"],
        ["output stiffness (input held)", f"{p['output_stiffness']:.4g} N/m"],
    ]


def write_design_report(
    path: Path, record: dict[str, Any], images: Sequence[str], comparison: Sequence[Any] = ()
) -> Path:
    """The page of one design: run, figures of merit, the gripper it makes, the pictures.
    ``comparison`` rows are (label, objective, output stiffness, output force)."""
    run, shape = record["run"], record["problem"]["shape"]
    status = "converged" if run["converged"] else "cancelled" if run["cancelled"] else "stopped"
    sections = [
        Section(
            "Run",
            [
                f"{len(shape)}D, {' x '.join(map(str, shape))} elements,"
                f" optimiser {record['problem']['optimiser']}, solver {run['backend']}:"
                f" {status} after {run['iterations']} iterations in {run['wall_time_s']:.2f} s.",
                f"Volume fraction {run['volume']:.3f} (limit {record['problem']['volfrac']}),"
                f" grayness {run['grayness']:.3f}.",
            ],
        ),
        Section(
            "Figures of merit (thesis table 3.2)",
            [f"Material E = {record['fabrication']['youngs_modulus_pa'] / 1e6:.3g} MPa."],
            tables=[(("quantity", "value"), performance_rows(record))],
        ),
    ]
    if comparison:
        header = ("design", "u_out (model)", "output stiffness [N/m]", "output force [N]")
        sections.append(
            Section(
                "With and without stiffer regions (thesis figure 3.5)",
                tables=[(header, [list(r) for r in comparison])],
            )
        )
    if "gripper" in record:
        g = record["gripper"]
        sections.append(
            Section(
                "Simulated finger",
                [
                    Markup(
                        "<code>{}</code>: {} links of {} mm, {} mm thick, {} mm wide, flexure"
                        " torque {:.4g} N m. Use it with"
                        " <code>trusstouch sim collect --gripper</code>."
                    ).format(
                        record["files"].get("gripper", ""),
                        g["links"],
                        g["link_length"],
                        g["thickness"],
                        g["width"],
                        g["flexure_torque"],
                    )
                ],
            )
        )
    sections.append(Section("Pictures", images=list(images)))
    return write_report(path, f"Topology design {record.get('id', '')}", sections)
