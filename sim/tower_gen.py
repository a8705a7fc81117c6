"""Towers and climbing routes to measure on: a seeded generator of tower descriptions
(``trusstouch-tower/1``) with profiles drawn from a target set, and of missions
(``trusstouch-mission/1``) that climb N members up such a tower on its member graph.

Profiles: the legs are one profile for the whole tower, drawn from the set's angles and
hollow sections (L, SHS, CHS: the shapes lattice-tower legs are made of) whose area is at
least the median area of those (the larger of them, as legs carry the most load); one
string keeps every leg one member whichever way the loader splits per-level legs. The
horizontals and diagonals of each level are drawn uniformly from the whole set. Each
kind's ``roll_deg`` is drawn from 0, 45 and 90 degrees (an angle leg sits at 45 degrees
on its corner, bracing at 0 or 90 in its face), so routes meet the sections at several
AoAs, not one.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np

from trusstouch.sim.tower_graph import REACH_M, member_graph
from trusstouch.sim.truss import SCHEMA, Tower, TrussMember
from trusstouch.skills.catalogue import Catalogue
from trusstouch.skills.errors import InputError

log = logging.getLogger(__name__)

LEG_FAMILIES = ("angle", "square_hollow", "circular_hollow")
ROLLS_DEG = (0.0, 45.0, 90.0)
PANEL_M = 0.8
"""Default panel height: the default tower's."""
WIDTH_RANGE_M = (0.6, 1.6)
"""Face widths allowed: narrower, the X bracing and legs leave no room for the 0.16 m wide
gripper between members near the nodes; wider, a horizontal's middle is beyond reach of
every member but the diagonals crossing it."""
PANEL_RANGE_M = (0.4, 1.2)
"""Panel heights allowed, for the same reasons along the legs."""
HOLD_RANGE = (0.15, 0.85)
"""Where along a member a generated route holds (clear of the nodes)."""
MIN_STEP_M = 0.15
"""The least hold-to-hold distance of a step: two grippers side by side (0.16 m across)."""
STEP_M = 0.35
"""The preferred hold-to-hold distance: where IK most often finds a pose (tower_graph)."""
UP_WEIGHT = 4.0
"""How much likelier the walk takes an upward step than a level or downward one."""
MAX_EXPANSIONS = 3000
"""The walk gives up (no route of N) after backtracking through this many holds."""


class TowerGenError(InputError):
    """Parameters from which no tower or route can be generated."""


def generate_tower(
    levels: int,
    base_width: float = 1.2,
    top_width: float = 1.0,
    height: float | None = None,
    target_set: str = "3",
    seed: int = 0,
    catalogue: Catalogue | None = None,
) -> str:
    """The YAML text of a tower of ``levels`` panels (``height`` default: 0.8 m a panel)
    with profiles from ``target_set``, drawn with ``numpy.random.default_rng(seed)``.

    Raises:
        TowerGenError: levels below 1, widths or panel height out of range.
        CatalogueError: no such target set.

    >>> from trusstouch.skills.catalogue import load_catalogue
    >>> "levels: 4" in generate_tower(4, catalogue=load_catalogue())
    True
    """
    from trusstouch.skills.catalogue import load_catalogue

    catalogue = catalogue or load_catalogue()
    if levels < 1:
        raise TowerGenError(f"levels must be at least 1, got {levels}")
    height = PANEL_M * levels if height is None else height
    lo, hi = WIDTH_RANGE_M
    for name, w in (("base width", base_width), ("top width", top_width)):
        if not lo <= w <= hi:
            raise TowerGenError(f"{name} must be within {lo}..{hi} m, got {w}")
    lo, hi = PANEL_RANGE_M
    if not lo <= height / levels <= hi:
        raise TowerGenError(
            f"panel height (height / levels) must be within {lo}..{hi} m, got {height / levels:.3f}"
        )
    members = catalogue.target_set(target_set).members
    legs = [m for m in members if m.family.name in LEG_FAMILIES]
    if not legs:
        raise TowerGenError(f"target set {target_set} has no angle or hollow section for legs")
    median = float(np.median([m.section.area_mm2 for m in legs]))
    legs = [m for m in legs if m.section.area_mm2 >= median]
    rng = np.random.default_rng(seed)
    leg = legs[int(rng.integers(len(legs)))].id
    horizontals = [members[int(k)].id for k in rng.integers(len(members), size=levels)]
    diagonals = [members[int(k)].id for k in rng.integers(len(members), size=levels)]
    rolls = [ROLLS_DEG[int(k)] for k in rng.integers(len(ROLLS_DEG), size=3)]
    return (
        f"# Generated: trusstouch tower generate --levels {levels} --base-width {base_width:g} "
        f"--top-width {top_width:g} --height {height:g} --set {target_set} --seed {seed}\n"
        f"schema: {SCHEMA}\n"
        f"id: generated-set{target_set}-{levels}l-seed{seed}\n"
        f"base_width: {base_width:g}\n"
        f"top_width: {top_width:g}\n"
        f"height: {height:g}\n"
        f"levels: {levels}\n"
        f"legs: {leg}\n"
        f"horizontals: [{', '.join(horizontals)}]\n"
        f"diagonals: [{', '.join(diagonals)}]\n"
        f"roll_deg: {{legs: {rolls[0]:g}, horizontals: {rolls[1]:g}, diagonals: {rolls[2]:g}}}\n"
    )


def _start_member(tower: Tower) -> str:
    """Leg 0, or its lowest per-level member."""
    names = [m.name for m in tower.members]
    for name in ("leg0", "leg0.0"):
        if name in names:
            return name
    raise TowerGenError(f"tower {tower.id} has no leg0 or leg0.0 to start on")


def _hold_near(member: TrussMember, here: np.ndarray, reach_m: float) -> float | None:
    """Where along ``member`` to hold next from a hold at ``here``: of the points within
    the step range, the one nearest STEP_M away (ties: the higher); None if none is."""
    ts = np.linspace(*HOLD_RANGE, 15)
    d = np.linalg.norm(np.array([member.point(t) for t in ts]) - here, axis=1)
    ok = (d >= MIN_STEP_M) & (d <= reach_m)
    if not ok.any():
        return None
    z = np.array([member.point(t)[2] for t in ts])
    best = min(np.flatnonzero(ok), key=lambda k: (round(abs(d[k] - STEP_M), 6), -z[k]))
    return float(ts[best])


def route_holds(
    tower: Tower,
    n_members: int,
    seed: int,
    start: tuple[str, float] | None = None,
    reach_m: float = REACH_M,
) -> list[tuple[str, float]]:
    """A seeded walk of ``n_members`` distinct members (member, t) from ``start`` (default
    leg 0 at 0.12), each step to a graph neighbour whose hold is within reach of the last
    hold, upward steps ``UP_WEIGHT`` times likelier; it backtracks from dead ends.

    Raises:
        TowerGenError: no such walk (N larger than the tower allows, or a bad start).
    """
    if n_members < 1:
        raise TowerGenError(f"a route needs at least 1 member, got {n_members}")
    name, at = start or (_start_member(tower), 0.12)
    by_name = {m.name: m for m in tower.members}
    if name not in by_name:
        raise TowerGenError(f"tower {tower.id} has no member {name!r} to start on")
    if n_members >= len(by_name):
        raise TowerGenError(
            f"a route of {n_members} distinct members needs more than the "
            f"{len(by_name)} members of tower {tower.id}"
        )
    graph = member_graph(tower, reach_m)
    rng = np.random.default_rng(seed)
    expansions = 0

    def walk(path: list[tuple[str, float]]) -> list[tuple[str, float]] | None:
        nonlocal expansions
        if len(path) == n_members + 1:
            return path
        expansions += 1
        if expansions > MAX_EXPANSIONS:
            return None
        here_name, t = path[-1]
        here = by_name[here_name].point(t)
        seen = {p[0] for p in path}
        options = []
        for other in sorted(graph[here_name]):
            if other in seen:
                continue
            t_next = _hold_near(by_name[other], here, reach_m)
            if t_next is not None:
                options.append((other, t_next, by_name[other].point(t_next)[2] > here[2] + 0.02))
        # A weighted order without replacement: key -log(u) / w, smallest first.
        keys = -np.log(rng.random(len(options))) / np.where([o[2] for o in options], UP_WEIGHT, 1)
        for k in np.argsort(keys, kind="stable"):
            other, t_next, _ = options[int(k)]
            found = walk([*path, (other, t_next)])
            if found is not None:
                return found
        return None

    route = walk([(name, at)])
    if route is None:
        raise TowerGenError(
            f"no route of {n_members} distinct members from {name} on tower {tower.id}"
        )
    return route[1:]


def generate_route(
    tower: Tower,
    n_members: int,
    seed: int,
    tower_file: str | Path,
    start: tuple[str, float] | None = None,
) -> str:
    """The YAML text of a mission climbing :func:`route_holds`'s members, one
    ``climb_to_member`` node each, on the tower described by ``tower_file`` (a path
    relative to the mission file).

    Raises:
        TowerGenError: see :func:`route_holds`.
    """
    name, at = start or (_start_member(tower), 0.12)
    holds = route_holds(tower, n_members, seed, (name, at))
    lines = [
        f"# Generated: trusstouch tower route --members {n_members} --seed {seed}",
        "schema: trusstouch-mission/1",
        f"mission: {tower.id}-route-{n_members}-seed{seed}",
        f"description: {n_members} members up generated tower {tower.id}, climbed and recognised.",
        "world:",
        f"  tower: {json.dumps(Path(tower_file).as_posix())}",
        f"  start: {{member: {name}, at: {at:g}, angle_deg: 180}}",
        "tree:",
        "  sequence:",
        "    name: Climb the route",
        "    memory: true",
        "    children:",
    ]
    for k, (member, t) in enumerate(holds, start=1):
        lines += [
            f"      - {{skill: climb_to_member, name: Climb to {member}, "
            f"params: {{member: {member}, at: {t:.2f}}},",
            f"         remap: {{member: /inspection/member_{k}, aoa_deg: /inspection/aoa_{k}}}}}",
        ]
    return "\n".join(lines) + "\n"
