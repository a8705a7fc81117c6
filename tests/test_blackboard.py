"""Each tree keeps its keys in its own scope and resets only its own keys: what another
tree in the process keeps stays."""

from __future__ import annotations

from pathlib import Path

import py_trees
import pytest

from trusstouch.bt.blackboard import (
    declared,
    owned,
    read,
    reader,
    reset,
    scope_for,
    scoped,
    tree_scope,
)
from trusstouch.bt.missions import build_tree, load_mission
from trusstouch.bt.route import create_climb_route
from trusstouch.skills.errors import InputError

MISSIONS = Path(__file__).parents[1] / "missions"


def test_a_tree_resets_its_own_namespaces_and_nothing_else() -> None:
    store = py_trees.blackboard.Blackboard
    store.set("/other_tree/member", "kept")
    store.set("/climb/steps", ["left over from an earlier run"])
    store.set("/climb/failure", "an earlier failure")
    tree = build_tree(load_mission(MISSIONS / "tower_inspection.yaml"))
    assert "/climb/steps" in owned(tree)
    assert "/other_tree/member" not in owned(tree)
    reset(tree)
    assert "/climb/steps" not in store.storage
    assert "/climb/failure" not in store.storage
    assert store.get("/other_tree/member") == "kept"
    store.unset("/other_tree/member")


def test_a_route_owns_the_keys_its_steps_will_write() -> None:
    """A route builds its steps as it goes; their keys are in its namespaces."""
    store = py_trees.blackboard.Blackboard
    store.set("/climb/steps", ["stale"])
    store.set("/recognise_beam/member", "stale")
    route = create_climb_route(goal="h1.0")
    assert {"/climb/steps", "/recognise_beam/member"} <= set(owned(route))
    reset(route)
    client = reader("test", ["/climb/steps"])
    assert read(client, "/climb/steps", "gone") == "gone"


def test_trees_in_their_own_scopes_share_no_key() -> None:
    """The same mission twice in one process: each tree's keys are under its scope, and
    resetting one leaves the other's alone."""
    store = py_trees.blackboard.Blackboard
    mission = load_mission(MISSIONS / "tower_inspection.yaml")
    with tree_scope("/robot_a") as scope:
        a = build_tree(mission)
    with tree_scope("/robot_b"):
        b = build_tree(mission)
    assert scope == "/robot_a"
    keys_a, keys_b = declared(a)[0], declared(b)[0]
    assert "/robot_a/climb/steps" in keys_a
    assert keys_a.isdisjoint(keys_b)
    assert {k.removeprefix("/robot_a") for k in keys_a} == {
        k.removeprefix("/robot_b") for k in keys_b
    }
    store.set("/robot_a/climb/steps", ["a's step"])
    store.set("/robot_b/climb/steps", ["b's step"])
    reset(a)
    assert "/robot_a/climb/steps" not in store.storage
    assert store.get("/robot_b/climb/steps") == ["b's step"]
    reset(b)


def test_a_route_builds_its_steps_in_its_own_scope() -> None:
    with tree_scope("/robot_a"):
        route = create_climb_route(goal="h1.0")
    assert scope_for("tower inspection #2") == "/tower_inspection_2"
    assert "/robot_a/climb/route" in declared(route)[0]
    assert route.scope == "/robot_a"  # what it builds as it climbs goes there too
    assert scoped("/climb/steps", "/robot_a") == "/robot_a/climb/steps"
    for bad in ("robot", "/robot/", "/a b"):
        with pytest.raises(InputError, match="tree scope"), tree_scope(bad):
            pass
