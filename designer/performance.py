"""Figures of merit of a finished design in physical units (N, m).

The model is in element units with modulus E0; a physical element of edge ``h`` [m], of
thickness ``t`` [m] in 2D (plane stress), made of a material of modulus ``E`` [Pa], scales
lengths by h, stiffnesses by (E / E0) t in 2D or (E / E0) h in 3D, and forces by the
product. The port springs of the problem are part of the model and scale with it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trusstouch.designer.linsolve import one_blas_thread
from trusstouch.designer.model import MechanismModel
from trusstouch.designer.optimise import Design
from trusstouch.skills.errors import InputError


@dataclass(frozen=True)
class Performance:
    """``u_in`` [m] is the prescribed input displacement and ``f_in`` [N] the force it takes
    (input spring excluded: the actuator drives the port); ``u_out`` [m] and ``f_out`` [N]
    are the output displacement and the force on the output spring k_out (the workpiece);
    ``output_stiffness`` [N/m] is the force per unit output displacement for a load at
    the output port along its direction with the input held and no springs attached."""

    u_in: float
    f_in: float
    u_out: float
    f_out: float
    mechanical_advantage: float
    geometric_advantage: float
    output_stiffness: float


@one_blas_thread
def performance(
    design: Design,
    *,
    u_in: float,
    element_size: float,
    youngs_modulus: float,
    thickness: float | None = None,
    solver: str = "direct",
) -> Performance:
    """Input/output forces and displacements at input displacement ``u_in`` [m] and the
    output stiffness; ``thickness`` [m] is required in 2D and refused in 3D.

    A multi-node port moves by its nodes' mean displacement and shares loads equally; a
    held input has zero mean displacement along its direction.
    """
    p = design.problem
    if (thickness is None) != (len(p.shape) == 3):
        raise InputError("thickness is required for a 2D design and meaningless in 3D")
    model = MechanismModel(p, solver)
    xphys = design.densities.ravel()
    l_in, l_out = model.input.selector, model.output.selector
    structure = model.structure(xphys)
    # Driven input, output on its spring: unit input force, scaled to the displacement.
    loaded = model.solver.factorise(structure + model.output.spring)
    u_unit = loaded.solve(l_in[:, None])[:, 0]
    per_force = float(l_in @ u_unit)  # input displacement per unit input force
    gain = float(l_out @ u_unit) / per_force  # u_out / u_in
    # Output stiffness: unit output load, the input's reaction cancelling its displacement.
    free = model.solver.factorise(structure).solve(np.column_stack((l_out, l_in)))
    reaction = -float(l_in @ free[:, 0]) / float(l_in @ free[:, 1])
    stiffness = 1.0 / float(l_out @ (free[:, 0] + reaction * free[:, 1]))

    scale = youngs_modulus / p.e0 * (thickness if thickness is not None else element_size)
    f_in = scale * u_in / per_force
    u_out = gain * u_in
    f_out = scale * p.output_port.spring * u_out
    return Performance(
        u_in=u_in,
        f_in=f_in,
        u_out=u_out,
        f_out=f_out,
        mechanical_advantage=f_out / f_in,
        geometric_advantage=gain,
        output_stiffness=scale * stiffness,
    )
