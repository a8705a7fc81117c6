"""The blackboard as the trees use it. py_trees has one process-wide store, so each tree
is built inside its own scope (:func:`tree_scope`): its behaviours' keys go under the
scope (``/tower-inspection/climb/steps``), and two trees of different scopes in one process
never share a key. A tree starts by resetting only its own keys (:func:`reset`), and what
is read back is read through a client that declares the keys it reads."""

from __future__ import annotations

import contextlib
import re
from collections.abc import Iterable, Iterator
from contextvars import ContextVar
from typing import Any

import py_trees
from py_trees.common import Access

from trusstouch.skills.errors import InputError

Blackboard = py_trees.blackboard.Blackboard
_SCOPE: ContextVar[str] = ContextVar("trusstouch_tree_scope", default="")


@contextlib.contextmanager
def tree_scope(scope: str) -> Iterator[str]:
    """Behaviours built inside keep their keys under ``scope`` (``""``: the store's root,
    as py_trees itself does; otherwise ``/name``)."""
    if scope and not re.fullmatch(r"(/[A-Za-z0-9_.-]+)+", scope):
        raise InputError(f"tree scope {scope!r}: expected '' or /name (letters, digits, _.-)")
    token = _SCOPE.set(scope)
    try:
        yield scope
    finally:
        _SCOPE.reset(token)


def current_scope() -> str:
    """The scope of the tree being built."""
    return _SCOPE.get()


def scope_for(name: str) -> str:
    """A tree scope named after ``name`` (a mission's name, a robot's)."""
    return "/" + (re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_") or "tree")


def scoped(key: str, scope: str | None = None) -> str:
    """The absolute ``key`` inside ``scope`` (by default, the tree being built's)."""
    return (current_scope() if scope is None else scope) + key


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
