"""The tower's member graph and routes on it, on the default and the small test tower;
the reach rule checked against the arm's inverse kinematics in PyBullet."""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from trusstouch.sim.arm import TIP, Arm, Pose
from trusstouch.sim.tower_graph import (
    REACH_M,
    Graph,
    arm_span_m,
    member_graph,
    shortest_route,
    step_cost_s,
)
from trusstouch.sim.truss import Tower, TrussWorld, load_tower
from trusstouch.skills.catalogue import Catalogue

SMALL = Path(__file__).parent / "data" / "small_tower.yaml"
STANDOFF_M = 0.04
"""Palm face above the member's axis (about the default gripper's on a 50 mm section)."""


@pytest.fixture(scope="module")
def tower(catalogue: Catalogue) -> Tower:
    return load_tower(catalogue)


@pytest.fixture(scope="module")
def graph(tower: Tower) -> Graph:
    return member_graph(tower)


@pytest.fixture(scope="module")
def arm(tower: Tower) -> Iterator[Arm]:
    truss = TrussWorld(tower)
    yield Arm(truss)
    truss.close()


def height(tower: Tower, name: str, t: float) -> float:
    return float({m.name: m for m in tower.members}[name].point(t)[2])


def ik_reaches(arm: Arm, a: str, t_a: float, b: str, t_b: float) -> bool:
    """Whether the arm rooted on ``a`` at ``t_a`` finds a collision-free pose on ``b`` at
    ``t_b``, at any of 4 root and 12 target approaches (the root's own contacts aside)."""
    names = [m.name for m in arm.truss.tower.members]
    i, j = names.index(a), names.index(b)
    ma, mb = arm.truss.tower.members[i], arm.truss.tower.members[j]
    allowed = {(-1, k) for k in range(len(names))} | {(TIP, j)}
    for root in (180.0, 90.0, 0.0, -90.0):
        rot = ma.approach(root)
        arm.set_root(Pose(ma.point(t_a) + rot[:, 1] * STANDOFF_M, rot))
        for angle in range(-150, 181, 30):
            rot_b = mb.approach(float(angle))
            target = Pose(mb.point(t_b) + rot_b[:, 1] * STANDOFF_M, rot_b)
            if arm.solve(target, np.zeros(7), allowed, seed=angle % 997) is not None:
                return True
    return False


def test_edges_join_members_that_meet_and_not_opposite_corners(tower: Tower, graph: Graph) -> None:
    assert pytest.approx(0.67 * arm_span_m()) == REACH_M
    assert 0.6 < REACH_M < 0.8
    e = graph["leg0"]["h1.0"]
    assert e.t_to == pytest.approx(0.1)  # h1.0 starts at leg 0's corner
    assert height(tower, "leg0", e.t_from) == pytest.approx(0.8, abs=0.05)  # level 1
    assert e.distance_m < 0.15
    back = graph["h1.0"]["leg0"]
    assert (back.t_from, back.t_to, back.cost_s) == (e.t_to, e.t_from, e.cost_s)
    for name, edge in graph["leg0"].items():
        assert 0.1 <= edge.t_from <= 0.9, name
        assert 0.1 <= edge.t_to <= 0.9, name
        assert edge.distance_m <= REACH_M
        assert edge.cost_s == pytest.approx(step_cost_s(edge.distance_m))
    # Across the tower: opposite corners and opposite faces are out of reach.
    for a, b in (("leg0", "leg2"), ("leg1", "leg3"), ("h1.0", "h1.2"), ("leg0", "h1.1")):
        assert b not in graph[a], (a, b)
        assert a not in graph[b], (a, b)
    # Neighbouring legs are a face width apart (1.0 m at the top): no edge either.
    assert "leg1" not in graph["leg0"]
    assert step_cost_s(0.5) > step_cost_s(0.1) > step_cost_s(0.0) > 0


def test_reach_rule_agrees_with_inverse_kinematics(tower: Tower, graph: Graph, arm: Arm) -> None:
    e = graph["leg0"]["d0.0a"]
    assert ik_reaches(arm, "leg0", e.t_from, "d0.0a", e.t_to)
    e = member_graph(tower, reach_m=1.0)["h1.0"]["h2.0"]  # parallel: overlap's middle
    assert (e.t_from, e.t_to) == (pytest.approx(0.5), pytest.approx(0.5))
    assert e.distance_m == pytest.approx(0.8, abs=0.01)  # one panel apart
    assert "h2.0" not in graph["h1.0"]
    # Leg 0 and leg 2 at their nearest holdable points: 1.4 m apart, beyond the arm.
    assert not ik_reaches(arm, "leg0", 0.9, "leg2", 0.9)


def test_route_to_the_top_climbs(tower: Tower, graph: Graph) -> None:
    route = shortest_route(graph, "leg0", "h3.1")
    assert route is not None
    assert (route[0], route[-1]) == ("leg0", "h3.1")
    assert len(set(route)) == len(route)
    heights = [height(tower, b, graph[a][b].t_to) for a, b in itertools.pairwise(route)]
    assert heights == sorted(heights)
    assert heights[-1] == pytest.approx(2.4)
    # Deterministic: the same route from a graph built again.
    assert shortest_route(member_graph(tower), "leg0", "h3.1") == route


def test_banning_an_edge_or_member_gives_another_route(graph: Graph) -> None:
    route = shortest_route(graph, "leg0", "h3.1")
    assert route is not None
    step = (route[1], route[0])  # banned both ways
    other = shortest_route(graph, "leg0", "h3.1", banned_edges={step})
    assert other is not None
    assert other != route
    assert all(frozenset(p) != frozenset(step) for p in itertools.pairwise(other))
    cost = sum(graph[a][b].cost_s for a, b in itertools.pairwise(route))
    cost_other = sum(graph[a][b].cost_s for a, b in itertools.pairwise(other))
    assert cost_other >= cost
    avoid = set(route[1:-1]) | set(other[1:-1])
    third = shortest_route(graph, "leg0", "h3.1", banned_members=avoid)
    assert third is not None
    assert not avoid & set(third)
    assert shortest_route(graph, "leg0", "h3.1", banned_members={"h3.1"}) is None
    # Everything next to leg 0 banned: no way off it.
    assert shortest_route(graph, "leg0", "h3.1", banned_members=set(graph["leg0"])) is None
    with pytest.raises(KeyError, match="leg9"):
        shortest_route(graph, "leg9", "h3.1")


def test_small_tower(catalogue: Catalogue) -> None:
    small = load_tower(catalogue, SMALL)
    graph = member_graph(small)
    assert "h1.0" in graph["leg0"]
    assert "leg2" not in graph["leg0"]
    route = shortest_route(graph, "leg0", "h2.2")
    assert route is not None
    assert len(route) >= 3  # h2.2 is not at leg 0's corner
    assert all(b in graph[a] for a, b in itertools.pairwise(route))
