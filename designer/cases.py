"""Standard design problems: the textbook force inverter and the gripper finger."""

from __future__ import annotations

from pydantic import PositiveInt

from trusstouch.designer.problem import (
    Box,
    DesignProblem,
    InputPort,
    Port,
    StiffRegion,
    Support,
    Symmetry,
)
from trusstouch.skills.errors import InputError


def force_inverter(
    nelx: PositiveInt = 60,
    nely: PositiveInt = 30,
    *,
    volfrac: float = 0.3,
    rmin: float = 1.5,
    penal: float = 3.0,
    k_in: float = 1.0,
    k_out: float = 0.1,
    optimiser: str = "oc",
    move: float = 0.1,
    max_iter: int = 200,
    tol: float = 0.01,
) -> DesignProblem:
    """Sigmund's force inverter, laid out as in the mechanism version of his 99-line code.

    Half model, symmetric about the top edge: a unit force pushes the top-left corner in +x
    against the input spring; the output is the top-right corner's displacement in -x
    against the output spring; the two lowest nodes of the left edge are clamped. With a
    much softer output spring (0.001) the output hangs on a one-node hinge.
    """
    return DesignProblem(
        shape=(nelx, nely),
        supports=(Support(Box(x=(0, 0), y=(0, 1)), ("x", "y")),),
        input_port=InputPort(Box(x=(0, 0), y=(nely, nely)), (1.0, 0.0), k_in, 1.0),
        output_port=Port(Box(x=(nelx, nelx), y=(nely, nely)), (-1.0, 0.0), k_out),
        symmetry=Symmetry("y", "max"),
        volfrac=volfrac,
        rmin=rmin,
        penal=penal,
        optimiser=optimiser,
        move=move,
        max_iter=max_iter,
        tol=tol,
    )


def gripper_finger(
    nelx: PositiveInt | None = None,
    nely: PositiveInt | None = None,
    *,
    dim: int = 2,
    nelz: PositiveInt = 10,
    alpha: float = 5.0,
    volfrac: float = 0.3,
    rmin: float | None = None,
    k_in: float = 1.0,
    k_out: float = 0.1,
    optimiser: str = "oc",
    move: float = 0.1,
    max_iter: int = 200,
    tol: float = 0.01,
) -> DesignProblem:
    """A compliant gripper jaw, half model about the bottom edge (y = 0).

    The actuator pushes the left end of the symmetry line in +x; the jaw closes on an
    object held in a passive void at the right end of the symmetry line: the output is the
    mean displacement in -y of the void's upper face (the pad), whose elements are
    ``alpha`` times stiffer (the FSR). The upper sixth of the left edge is clamped. The 3D
    version extrudes this layout over ``nelz`` elements in z. Defaults: 120 x 60 in 2D,
    40 x 20 x 10 in 3D; ``rmin`` defaults to 1.5 elements per 60 of height.
    """
    if dim not in (2, 3):
        raise InputError(f"dim must be 2 or 3, got {dim}")
    nelx = (120 if dim == 2 else 40) if nelx is None else nelx
    nely = (60 if dim == 2 else 20) if nely is None else nely
    shape = (nelx, nely) if dim == 2 else (nelx, nely, nelz)
    jaw_x, jaw_y = round(0.8 * nelx), round(0.2 * nely)
    pad = max(1, round(0.05 * nely))
    direction = (0.0, -1.0) if dim == 2 else (0.0, -1.0, 0.0)
    push = (1.0, 0.0) if dim == 2 else (1.0, 0.0, 0.0)
    return DesignProblem(
        shape=shape,
        supports=(Support(Box(x=(0, 0), y=(nely - nely / 6, nely)), ("x", "y", "z")[:dim]),),
        input_port=InputPort(Box(x=(0, 0), y=(0, 0)), push, k_in, 1.0),
        output_port=Port(Box(x=(jaw_x, nelx), y=(jaw_y, jaw_y)), direction, k_out),
        passive_void=(Box(x=(jaw_x, nelx), y=(0, jaw_y)),),
        stiff=(StiffRegion(Box(x=(jaw_x, nelx), y=(jaw_y, jaw_y + pad)), alpha),),
        symmetry=Symmetry("y", "min"),
        volfrac=volfrac,
        rmin=rmin if rmin is not None else max(1.2, 1.5 * nely / 60),
        optimiser=optimiser,
        move=move,
        max_iter=max_iter,
        tol=tol,
    )
