"""The blackboard as the trees use it: a tree starts by resetting only the namespaces its
leaves declared (not the whole process-wide store, which another tree may be using), and
what is read back from it is read through a client that declares the keys it reads."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import py_trees
from py_trees.common import Access

Blackboard = py_trees.blackboard.Blackboard


def declared(root: py_trees.behaviour.Behaviour) -> tuple[set[str], set[str]]:
    """The keys the tree's behaviours registered, and the namespaces they are in."""
    keys: set[str] = set()
    spaces: set[str] = set()
    for node in root.iterate():
        for client in node.blackboards:
            keys |= set(client.read) | set(client.write) | set(client.exclusive)
            spaces |= {ns for ns in client.namespaces if ns != "/"}
    return keys, spaces


def owned(root: py_trees.behaviour.Behaviour) -> list[str]:
    """The keys on the blackboard now that are the tree's: declared, or in its namespaces
    (the subtrees a leaf builds as it runs write there too)."""
    keys, spaces = declared(root)
    return [
        k for k in Blackboard.storage if k in keys or any(k.startswith(f"{s}/") for s in spaces)
    ]


def reset(root: py_trees.behaviour.Behaviour) -> None:
    """Forget what an earlier run of a tree left in this tree's keys."""
    for key in owned(root):
        Blackboard.unset(key)


def reader(name: str, keys: Iterable[str]) -> py_trees.blackboard.Client:
    """A client that reads ``keys`` (absolute)."""
    client = py_trees.blackboard.Client(name=name)
    for key in keys:
        client.register_key(key, access=Access.READ)
    return client


def read(client: py_trees.blackboard.Client, key: str, default: Any = None) -> Any:
    """``key`` through ``client``, or ``default`` while it is not on the blackboard."""
    return client.get(key) if client.exists(key) else default
