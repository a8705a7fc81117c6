"""trusstouch.designer: stiffness-constrained SIMP design of compliant mechanisms.

Maximises a mechanism's output displacement u_out = Lᵀ U subject to K(x̃) U = F, with
springs at the input (actuator) and output (workpiece) ports, a volume limit, a density
filter, modified SIMP, stiffer pad regions and passive solid/void regions, in 2D (plane
stress Q4) or 3D (H8), by optimality criteria or MMA. Everything is in element units with
modulus ``e0``; :func:`performance` converts a design's figures to N and m.
"""

from trusstouch.designer.cases import force_inverter, gripper_finger
from trusstouch.designer.optimise import Checkpoint, Design, optimise
from trusstouch.designer.performance import Performance, performance
from trusstouch.designer.problem import (
    Box,
    DesignProblem,
    InputPort,
    Port,
    ProblemError,
    StiffRegion,
    Support,
    Symmetry,
)
from trusstouch.designer.state import IterationRecord
from trusstouch.designer.symmetry import full_density

__all__ = [
    "Box",
    "Checkpoint",
    "Design",
    "DesignProblem",
    "InputPort",
    "IterationRecord",
    "Performance",
    "Port",
    "ProblemError",
    "StiffRegion",
    "Support",
    "Symmetry",
    "force_inverter",
    "full_density",
    "gripper_finger",
    "optimise",
    "performance",
]
