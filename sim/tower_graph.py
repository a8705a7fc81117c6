"""The tower as a graph for route planning: members are nodes, and an edge joins two
members when the robot, holding one, can plausibly reach a hold on the other.

The test is geometric, a pure function of the :class:`Tower`: the nearest points of the
two members' holdable parts (t in [T_LO, T_HI], away from the nodes' gussets) lie within
``reach_m`` of each other. Each edge carries where those points are along each member,
their distance and an estimate of the step's motion time, so a route search can weigh
steps by time, as the Climbot literature does with its transition regions.

Measured (``python bench/bench_tower_reach.py``: default tower, the arm rooted at 40
random holds whose holding gripper is clear of the other members, 30 random points on
other members each; IK by :meth:`Arm.solve` at 12 approach angles with the climber's
allowed set, the holding gripper on its member and the free one on its target), the share
of holds for which IK finds a collision-free pose, by hold-to-hold distance:

    0.2-0.3 m 71 %, 0.3-0.4 74 %, 0.4-0.5 87 %, 0.5-0.6 70 %, 0.6-0.7 67 %,
    0.7-0.8 47 %, 0.8-0.9 43 %, 0.9-1.0 13 %, 1.0-1.1 2 %, 1.1-1.2 0 %

(the span palm to palm is 1.04 m). REACH_M is where the share falls below two thirds:
0.70 m, 0.67 of the span. The edges' own points are harder: only 135 of the 624 directed
edges have a ``t_from`` where the holding gripper is clear (nearest points mostly sit
beside a node, among its other members), and of those IK finds a pose at ``t_to`` for
47 %; so the points are where a step is shortest, and a planner should search holds
around them. Straight 0.15 m retreats (134) move the gripper at a median 0.353 m/s at
the joint speed (quartiles 0.26, 0.46), against the 0.377 m/s of
:func:`cartesian_speed_m_s`.
"""

from __future__ import annotations

import heapq
import logging
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from trusstouch.sim.arm import ArmGeometry
from trusstouch.sim.sim_gripper import RELEASE_S
from trusstouch.sim.truss import Tower, TrussMember

log = logging.getLogger(__name__)

T_LO, T_HI = 0.1, 0.9
"""The holdable part of a member: its ends carry the node's gussets and other members."""
REACH_FRACTION = 0.67
"""The share of the arm's palm-to-palm span within which a step is plausible: IK finds a
pose for at least two thirds of the holds up to there (the module's table)."""
RETRACT_M = 0.15
"""The straight retreat from and approach to a member at either end of a step."""
GRASPS_PER_STEP = 2
"""A grasp, and one regrasp to recognise the member or hold it securely."""
GRASP_S = 0.46
"""A grasp's closing time in the contact simulation (median over set 3 at four AoAs)."""


def arm_span_m(geometry: ArmGeometry | None = None) -> float:
    """Palm to palm with the arm straight: 1.04 m for the default arm."""
    return float(sum((geometry or ArmGeometry()).offsets_m))


def arm_reach_m(geometry: ArmGeometry | None = None) -> float:
    """The hold-to-hold distance of the graph's edges: ``REACH_FRACTION`` of the span."""
    return REACH_FRACTION * arm_span_m(geometry)


REACH_M = arm_reach_m()
"""0.70 m for the default arm."""

Graph = dict[str, dict[str, "Edge"]]


@dataclass(frozen=True)
class Edge:
    """A step from a hold on one member to a hold on another."""

    t_from: float
    """Where along the member stepped from the hold is (0 at its start, 1 at its end)."""
    t_to: float
    """Where along the member stepped to the new hold is."""
    distance_m: float
    cost_s: float
    """Estimated time of the step (:func:`step_cost_s`)."""


def cartesian_speed_m_s(geometry: ArmGeometry | None = None) -> float:
    """The gripper's speed through space when the arm's slowest joint runs at its speed:
    the joint rate times the lever of one long link (upper arm or forearm)."""
    g = geometry or ArmGeometry()
    return float(np.deg2rad(g.joint_speed_dps) * g.long_m)


def step_cost_s(distance_m: float, geometry: ArmGeometry | None = None) -> float:
    """Time of a step: ``GRASPS_PER_STEP * GRASP_S + RELEASE_S + (2 RETRACT_M + d) / v``
    with v the :func:`cartesian_speed_m_s`: back off the old member, move ``d``, approach
    the new one, grasp it twice and open the old gripper. 2.0 s + d / (0.377 m/s) for the
    default arm."""
    motion_m = 2 * RETRACT_M + distance_m
    return GRASPS_PER_STEP * GRASP_S + RELEASE_S + motion_m / cartesian_speed_m_s(geometry)


def _nearest(a: TrussMember, b: TrussMember) -> tuple[float, float]:
    """Parameters (s on ``a``, t on ``b``) of the nearest points of the members' holdable
    parts. Parallel members (stacked horizontals) meet at the middle of their overlap."""
    p0, d1 = a.point(T_LO), a.point(T_HI) - a.point(T_LO)
    q0, d2 = b.point(T_LO), b.point(T_HI) - b.point(T_LO)
    r = p0 - q0
    aa, ee, bb = float(d1 @ d1), float(d2 @ d2), float(d1 @ d2)
    c, f = float(d1 @ r), float(d2 @ r)
    denom = aa * ee - bb * bb
    if denom <= 1e-9 * aa * ee:  # parallel: the overlap of b's projection onto a
        lo, hi = sorted((-c / aa, (bb - c) / aa))
        s = (max(lo, 0.0) + min(hi, 1.0)) / 2 if lo <= 1.0 and hi >= 0.0 else float(lo > 1.0)
        t = float(np.clip((bb * s + f) / ee, 0.0, 1.0))
    else:
        s = float(np.clip((bb * f - c * ee) / denom, 0.0, 1.0))
        t = (bb * s + f) / ee
        if not 0.0 <= t <= 1.0:
            t = min(max(t, 0.0), 1.0)
            s = float(np.clip((bb * t - c) / aa, 0.0, 1.0))
    return T_LO + (T_HI - T_LO) * s, T_LO + (T_HI - T_LO) * t


def member_graph(
    tower: Tower, reach_m: float = REACH_M, geometry: ArmGeometry | None = None
) -> Graph:
    """Every member's neighbours and the edge to each: ``graph[a][b]`` steps from ``a`` to
    ``b`` (``graph[b][a]`` is the same step backwards)."""
    graph: Graph = {m.name: {} for m in tower.members}
    members = tower.members
    for i, a in enumerate(members):
        for b in members[i + 1 :]:
            s, t = _nearest(a, b)
            d = float(np.linalg.norm(a.point(s) - b.point(t)))
            if d > reach_m:
                continue
            cost = step_cost_s(d, geometry)
            graph[a.name][b.name] = Edge(s, t, d, cost)
            graph[b.name][a.name] = Edge(t, s, d, cost)
    log.debug("%s: %d members, %d edges", tower.id, len(graph), sum(map(len, graph.values())) // 2)
    return graph


def shortest_route(
    graph: Graph,
    start: str,
    goal: str,
    banned_edges: Iterable[tuple[str, str]] = frozenset(),
    banned_members: Iterable[str] = frozenset(),
) -> list[str] | None:
    """The quickest route (members from ``start`` to ``goal``, both included) by total step
    cost, or None when there is none. A banned edge (a, b) is banned both ways (a step that
    failed); a banned member is never held. Ties go to the lexicographically first route."""
    if start not in graph or goal not in graph:
        raise KeyError(f"the tower has no member {start if start not in graph else goal!r}")
    bans = {frozenset(e) for e in banned_edges}
    avoid = set(banned_members)
    if start in avoid or goal in avoid:
        return None
    queue: list[tuple[float, list[str]]] = [(0.0, [start])]
    done: set[str] = set()
    while queue:
        cost, route = heapq.heappop(queue)
        here = route[-1]
        if here in done:
            continue
        if here == goal:
            return route
        done.add(here)
        for name, edge in sorted(graph[here].items()):
            if name in done or name in avoid or frozenset((here, name)) in bans:
                continue
            heapq.heappush(queue, (cost + edge.cost_s, [*route, name]))
    return None


HOLD_GRID = np.round(np.arange(0.15, 0.851, 0.1), 3)
"""The holds a route may use on each member (clear of the nodes' gussets)."""
MIN_STEP_M = 0.15
"""The least hold-to-hold distance of a step: two grippers side by side (0.16 m across)."""


def hold_route(
    tower: Tower,
    start: tuple[str, float],
    goal: str,
    avoid: Iterable[tuple[str, str]] = (),
    reach_m: float = REACH_M,
    geometry: ArmGeometry | None = None,
) -> list[tuple[str, float]] | None:
    """The quickest chain of holds (member, t) from the hold ``start`` to a hold on
    ``goal``, each within ``reach_m`` of the last and at least ``MIN_STEP_M`` from it, by
    total :func:`step_cost_s`; a step between two members in ``avoid`` (either way) is
    never taken. None when there is no such chain.

    A member graph alone would let a long member (a leg) carry the robot from its bottom
    to its top in one step; searching holds keeps every step within the arm's reach."""
    by_name = {m.name: m for m in tower.members}
    if start[0] not in by_name or goal not in by_name:
        raise KeyError(f"the tower has no member {start[0] if start[0] not in by_name else goal!r}")
    bans = {frozenset(e) for e in avoid}
    holds = [(m.name, float(t)) for m in tower.members for t in HOLD_GRID]
    points = np.asarray([by_name[n].point(t) for n, t in holds])
    origin = (start[0], float(start[1]))
    queue: list[tuple[float, tuple[str, float], list[tuple[str, float]]]] = [
        (0.0, origin, [origin])
    ]
    done: set[tuple[str, float]] = set()
    while queue:
        cost, here, route = heapq.heappop(queue)
        if here in done:
            continue
        if here[0] == goal:
            return route
        done.add(here)
        d = np.linalg.norm(points - by_name[here[0]].point(here[1]), axis=1)
        for k in np.flatnonzero((d >= MIN_STEP_M) & (d <= reach_m)):
            nxt = holds[int(k)]
            if nxt[0] == here[0] or nxt in done or frozenset((here[0], nxt[0])) in bans:
                continue
            step = cost + step_cost_s(float(d[k]), geometry)
            heapq.heappush(queue, (step, nxt, [*route, nxt]))
    return None
