"""Lattice-tower sections built from a description file: legs, horizontal and diagonal
bracing, each a catalogue member along a segment, and the tower as static PyBullet bodies
for collision queries (neighbouring members block some approaches: ``sim.climber``).

Members are named ``leg{i}`` (corner i, bottom to top; ``leg{i}.{lv}``, one per panel, when
the legs change profile per level), ``h{lv}.{i}`` (the ring at level lv = 1..levels) and
``d{lv}.{i}a`` / ``d{lv}.{i}b`` (the X in face i of panel lv = 0..levels-1)."""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal, get_args

import numpy as np
import pybullet as pb
from numpy.typing import NDArray
from pydantic import (
    AfterValidator,
    Discriminator,
    Field,
    StrictFloat,
    StrictInt,
    Tag,
    ValidationInfo,
    field_validator,
)

from trusstouch.sim.bodies import MM, convex_pieces, is_convex, member_mesh, prism
from trusstouch.skills.catalogue import Catalogue, Member, wrap_aoa
from trusstouch.skills.files import read_description
from trusstouch.skills.schema import SchemaError, Strict, expect_schema, read_yaml, validate

Schema = Literal["trusstouch-tower/1"]
SCHEMA: str = get_args(Schema)[0]


class TowerDescriptionError(SchemaError):
    """A tower description that is missing, malformed or names unknown members."""


@dataclass(frozen=True)
class TrussMember:
    """One member of the truss: ``member``'s section along ``start`` -> ``end`` (metres)."""

    name: str
    member: Member
    start: NDArray[np.float64]
    end: NDArray[np.float64]
    roll_deg: float = 0.0
    """How the section is turned about the axis from the frame's AoA 0: a gripper
    approaching at frame angle ``a`` meets the section at AoA ``a - roll_deg``."""

    @property
    def axis(self) -> NDArray[np.float64]:
        d = self.end - self.start
        return np.asarray(d / np.linalg.norm(d))

    @property
    def length_m(self) -> float:
        return float(np.linalg.norm(self.end - self.start))

    def frame(self) -> NDArray[np.float64]:
        """Columns x, y, z of the member's frame: z along its axis; y, the AoA-0 approach,
        as close to the world's horizontal as the axis allows."""
        z = self.axis
        ref = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        x = np.cross(ref, z)
        x /= np.linalg.norm(x)
        return np.column_stack([x, np.cross(z, x), z])

    def point(self, t: float) -> NDArray[np.float64]:
        return np.asarray(self.start + t * (self.end - self.start))

    def section_frame(self) -> NDArray[np.float64]:
        """The frame of the section's own axes (the frame turned by ``roll_deg``)."""
        return np.asarray(self.frame() @ _rot_z(self.roll_deg))

    def approach(self, angle_deg: float) -> NDArray[np.float64]:
        """The right-handed frame of a gripper approaching at frame angle ``angle_deg``:
        columns across, approach (from the member towards the palm) and the member axis."""
        f = self.frame()
        a = np.deg2rad(angle_deg)
        y = np.cos(a) * f[:, 1] - np.sin(a) * f[:, 0]
        return np.column_stack([np.cross(y, f[:, 2]), y, f[:, 2]])

    def section_aoa(self, angle_deg: float) -> float:
        """The AoA to the section of an approach at frame angle ``angle_deg``."""
        return float(wrap_aoa(angle_deg - self.roll_deg))


def _rot_z(deg: float) -> NDArray[np.float64]:
    c, s = np.cos(np.deg2rad(deg)), np.sin(np.deg2rad(deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class Tower:
    id: str
    members: tuple[TrussMember, ...]
    sha256: str


KINDS = ("legs", "horizontals", "diagonals")
Length = Annotated[StrictFloat, Field(gt=0)]


def _known(name: str, info: ValidationInfo) -> str:
    """A member name the catalogue (the validation context's ``catalogue``) knows."""
    catalogue: Catalogue = (info.context or {})["catalogue"]
    catalogue.member(name)  # raises, with the known names, for an unknown one
    return name


MemberName = Annotated[str, AfterValidator(_known)]


def _per_level_form(spec: object) -> str | None:
    return "<one>" if isinstance(spec, str) else "<per-level>" if isinstance(spec, list) else None


PerLevel = Annotated[
    Annotated[MemberName, Tag("<one>")] | Annotated[list[MemberName], Tag("<per-level>")],
    Discriminator(
        _per_level_form,
        custom_error_type="member_names",
        custom_error_message="must be a member name or a list of one per level",
    ),
]
"""One member for every level, or a list of one per level (bottom to top)."""


class Rolls(Strict):
    """How each kind of section is turned about its axis (degrees)."""

    legs: StrictFloat = 0.0
    horizontals: StrictFloat = 0.0
    diagonals: StrictFloat = 0.0


class TowerFile(Strict):
    """A tower description file; member names are checked against the catalogue."""

    schema_: Schema = Field(alias="schema")
    id: str = "tower"
    base_width: Length
    top_width: Length
    height: Length
    levels: Annotated[StrictInt, Field(ge=1)]
    legs: PerLevel
    horizontals: PerLevel
    diagonals: PerLevel
    roll_deg: Rolls = Rolls()

    @field_validator(*KINDS)
    @classmethod
    def _one_per_level(cls, spec: str | list[str], info: ValidationInfo) -> str | list[str]:
        levels = info.data.get("levels")
        if isinstance(spec, list) and levels is not None and len(spec) != levels:
            raise ValueError(f"give one member or a list of {levels}, got {len(spec)}")
        return spec

    def per_level(self, catalogue: Catalogue, kind: str) -> list[Member]:
        """The members of ``kind``, one per level."""
        spec: str | list[str] = getattr(self, kind)
        names = [spec] * self.levels if isinstance(spec, str) else spec
        return [catalogue.member(n) for n in names]


def load_tower(catalogue: Catalogue, path: str | Path | None = None) -> Tower:
    """Build the tower of a description file (default: the packaged section)."""
    text, source = read_description(
        path, "trusstouch.sim.data", "tower_section.yaml", "tower", TowerDescriptionError
    )
    doc = read_yaml(text, source, TowerDescriptionError)
    expect_schema(doc, SCHEMA, "a tower description", TowerDescriptionError)
    spec = validate(TowerFile, doc, TowerDescriptionError, {"catalogue": catalogue})
    base, top, height, levels = spec.base_width, spec.top_width, spec.height, spec.levels
    kinds = {k: spec.per_level(catalogue, k) for k in KINDS}
    corners = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=np.float64) / 2

    def ring(z: float) -> NDArray[np.float64]:
        w = base + (top - base) * z / height
        return np.column_stack([corners * w, np.full(4, z)])

    zs = np.linspace(0.0, height, levels + 1)
    rings = [ring(z) for z in zs]
    leg, hor, dia = (getattr(spec.roll_deg, k) for k in KINDS)
    out: list[TrussMember] = []
    for i in range(4):
        if isinstance(spec.legs, str):  # one profile: each leg one member, bottom to top
            out.append(TrussMember(f"leg{i}", kinds["legs"][0], rings[0][i], rings[-1][i], leg))
            continue
        for lv in range(levels):  # one profile per level: a member per panel
            out.append(
                TrussMember(f"leg{i}.{lv}", kinds["legs"][lv], rings[lv][i], rings[lv + 1][i], leg)
            )
    for lv, r in enumerate(rings[1:], start=1):
        m = kinds["horizontals"][lv - 1]
        for i in range(4):
            out.append(TrussMember(f"h{lv}.{i}", m, r[i], r[(i + 1) % 4], hor))
    for lv in range(levels):
        lo, hi = rings[lv], rings[lv + 1]
        m = kinds["diagonals"][lv]
        for i in range(4):
            j = (i + 1) % 4
            out.append(TrussMember(f"d{lv}.{i}a", m, lo[i], hi[j], dia))
            out.append(TrussMember(f"d{lv}.{i}b", m, lo[j], hi[i], dia))
    return Tower(spec.id, tuple(out), hashlib.sha256(text.encode()).hexdigest())


def quaternion(frame: NDArray[np.float64]) -> list[float]:
    """A quaternion (x, y, z, w) for a rotation matrix."""
    m = frame
    w = np.sqrt(max(0.0, 1.0 + m[0, 0] + m[1, 1] + m[2, 2])) / 2
    x = np.copysign(np.sqrt(max(0.0, 1.0 + m[0, 0] - m[1, 1] - m[2, 2])) / 2, m[2, 1] - m[1, 2])
    y = np.copysign(np.sqrt(max(0.0, 1.0 - m[0, 0] + m[1, 1] - m[2, 2])) / 2, m[0, 2] - m[2, 0])
    z = np.copysign(np.sqrt(max(0.0, 1.0 - m[0, 0] - m[1, 1] + m[2, 2])) / 2, m[1, 0] - m[0, 1])
    return [float(x), float(y), float(z), float(w)]


Box = tuple[Sequence[float], Sequence[float]]
"""An axis-aligned box's lowest and highest corners, as Bullet gives them."""
BAND_M = 1e-4
"""Distances this near a query's threshold are asked of a member's mesh: Bullet's distances
to the convex pieces and to the mesh's triangles differ by up to 8 um (measured), and the
mesh is the member's shape that answers."""


class TrussWorld:
    """The tower's members as static PyBullet bodies, for collision queries."""

    def __init__(self, tower: Tower) -> None:
        self.tower = tower
        self.client = pb.connect(pb.DIRECT)
        self.bodies: list[int] = []
        """The members as triangle meshes (their surfaces), in the tower's order."""
        for tm in tower.members:
            vertices, indices = member_mesh(tm.member.section, tm.length_m)
            col = pb.createCollisionShape(
                pb.GEOM_MESH,
                vertices=vertices,
                indices=indices,
                flags=pb.GEOM_FORCE_CONCAVE_TRIMESH,
                physicsClientId=self.client,
            )
            self.bodies.append(self._placed(tm, [col]))
        pb.performCollisionDetection(physicsClientId=self.client)  # fills the broadphase
        boxes = [pb.getAABB(b, physicsClientId=self.client) for b in self.bodies]
        self.box_lo = np.asarray([b[0] for b in boxes], dtype=np.float64).reshape(-1, 3)
        self.box_hi = np.asarray([b[1] for b in boxes], dtype=np.float64).reshape(-1, 3)
        """The members' bounding boxes (they never move), for the arm's broadphase."""
        self._boxes = list(zip(self.box_lo.tolist(), self.box_hi.tolist(), strict=True))
        # Made after the broadphase is filled: Bullet would otherwise collide each piece with
        # the mesh it lies in (1.6 s for a tower of 40 members).
        outlines: dict[str, list[NDArray[np.float64]] | None] = {}
        self._hulls: list[int] = []
        """Each member's convex hull: nothing near it, nothing near the member."""
        self._pieces: list[int | None] = []
        """Each member as convex pieces (one body, a link a piece), None where the section
        is convex and the hull is the member."""
        for tm in tower.members:
            ring = tm.member.section.outer * MM
            if tm.member.id not in outlines:
                outlines[tm.member.id] = None if is_convex(ring) else convex_pieces(ring)
            pieces = outlines[tm.member.id]
            self._hulls.append(self._convex(tm, [ring]))
            self._pieces.append(None if pieces is None else self._convex(tm, pieces))

    def _convex(self, tm: TrussMember, rings: list[NDArray[np.float64]]) -> int:
        """A body placed as member ``tm`` of the convex outlines ``rings`` (metres) extruded
        along it."""
        cl = self.client
        shapes = [
            pb.createCollisionShape(
                pb.GEOM_MESH, vertices=prism(r, tm.length_m), physicsClientId=cl
            )
            for r in rings
        ]
        return self._placed(tm, shapes)

    def _placed(self, tm: TrussMember, shapes: list[int]) -> int:
        """A static body placed as member ``tm`` (its section frame at its middle) of the
        collision ``shapes``: the first the base, each other a link fixed to it."""
        n = len(shapes) - 1
        mid = (tm.start + tm.end) / 2
        return int(
            pb.createMultiBody(
                0.0,
                shapes[0],
                -1,
                mid.tolist(),
                quaternion(tm.section_frame()),
                linkMasses=[0.0] * n,
                linkCollisionShapeIndices=shapes[1:],
                linkVisualShapeIndices=[-1] * n,
                linkPositions=[[0.0, 0.0, 0.0]] * n,
                linkOrientations=[[0.0, 0.0, 0.0, 1.0]] * n,
                linkInertialFramePositions=[[0.0, 0.0, 0.0]] * n,
                linkInertialFrameOrientations=[[0.0, 0.0, 0.0, 1.0]] * n,
                linkParentIndices=[0] * n,
                linkJointTypes=[pb.JOINT_FIXED] * n,
                linkJointAxis=[[0.0, 0.0, 1.0]] * n,
                physicsClientId=self.client,
            )
        )

    def touches(self, body: int, link: int, j: int, within: float) -> bool:
        """Whether ``link`` of ``body`` comes within ``within`` of member ``j``'s mesh.
        Asked of the convex hull first (most links near a member's box are nowhere near
        the member), then of its convex pieces; the mesh itself, slow where a link is in it,
        answers only a distance within ``BAND_M`` of ``within``."""
        cl = self.client
        reach = within + BAND_M
        points = pb.getClosestPoints(
            body, self._hulls[j], reach, linkIndexA=link, physicsClientId=cl
        )
        pieces = self._pieces[j]
        if points and pieces is not None:
            points = pb.getClosestPoints(body, pieces, reach, linkIndexA=link, physicsClientId=cl)
        if not points:
            return False
        if min(c[8] for c in points) < within - BAND_M:
            return True
        mesh = self.bodies[j]
        return bool(pb.getClosestPoints(body, mesh, within, linkIndexA=link, physicsClientId=cl))

    def near(self, boxes: Sequence[Box], margin: float) -> list[tuple[int, int]]:
        """The (box, member) pairs, box by box and members in order, whose bounding boxes
        come within ``margin`` of each other. (In plain floats: a query has a few boxes,
        and a few members come near them.)"""
        lo = [(x - margin, y - margin, z - margin) for (x, y, z), _ in boxes]
        hi = [(x + margin, y + margin, z + margin) for _, (x, y, z) in boxes]
        around_lo = np.min(lo, axis=0)
        around_hi = np.max(hi, axis=0)
        few = np.flatnonzero(
            np.all((around_lo <= self.box_hi) & (around_hi >= self.box_lo), axis=1)
        ).tolist()
        near = []
        for i, (a, b) in enumerate(zip(lo, hi, strict=True)):
            for j in few:
                c, d = self._boxes[j]
                if (
                    a[0] <= d[0] and a[1] <= d[1] and a[2] <= d[2]
                    and b[0] >= c[0] and b[1] >= c[1] and b[2] >= c[2]
                ):  # fmt: skip
                    near.append((i, j))
        return near

    def close(self) -> None:
        pb.disconnect(physicsClientId=self.client)
