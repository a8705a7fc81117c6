"""A tree resets only its own keys: what another tree in the process keeps stays."""

from __future__ import annotations

from pathlib import Path

import py_trees

from trusstouch.bt.blackboard import owned, read, reader, reset
from trusstouch.bt.missions import build_tree, load_mission
from trusstouch.bt.route import create_climb_route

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
