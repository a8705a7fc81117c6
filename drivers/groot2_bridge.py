"""Watch a running mission in Groot2: a BehaviorTree.CPP tree of the mission's shape whose
nodes follow ours, served by BT.CPP's own ``Groot2Publisher`` (behaviortreepy).

The mirror is the mission as exported to BT.CPP XML (``bt.btcpp``): its composites are
BT.CPP's, each skill is an action whose status is our skill's, set after every tick of our
tree, and the mirror is ticked once then. Groot2 attaches on the publisher's port (1667 by
default: REQ/REP there, PUB on the next) and sees the whole tree and each node's status.
behaviortreepy cannot declare ports for Python nodes, so the mirror's skills carry their
names only (the exported XML has the ports).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Mapping
from typing import Any
from xml.sax.saxutils import quoteattr

import py_trees
from py_trees.common import Status

from trusstouch.bt.btcpp import CONTROLS, node_id
from trusstouch.bt.missions import Mission
from trusstouch.skills.errors import InputError

log = logging.getLogger(__name__)

GROOT2_PORT = 1667
MIN_LIFETIME_S = 0.1
"""BT.CPP 4.8's publisher can hang when destroyed within a few ms of its creation."""


def _bt() -> Any:
    try:
        import behaviortreepy
    except ImportError as e:  # an optional dependency: the [groot2] extra
        raise InputError("Groot2 needs behaviortreepy: pip install 'trusstouch[groot2]'") from e
    return behaviortreepy


class Groot2Bridge:
    """Mirror ``root`` (the py_trees tree built from ``mission``) to Groot2 on ``port``.

    ``update()`` after each tick of ours; ``close()`` at the end (also as a context manager).
    """

    def __init__(
        self, mission: Mission, root: py_trees.behaviour.Behaviour, port: int = GROOT2_PORT
    ) -> None:
        bt = _bt()
        self._status = {
            Status.RUNNING: bt.NodeStatus.RUNNING,
            Status.SUCCESS: bt.NodeStatus.SUCCESS,
            Status.FAILURE: bt.NodeStatus.FAILURE,
            Status.INVALID: bt.NodeStatus.RUNNING,
        }
        self.leaves: dict[str, py_trees.behaviour.Behaviour] = {}
        xml = self._mirror_xml(mission, root)
        factory = bt.BehaviorTreeFactory()
        follow: Callable[[Any], Any] = self._follow
        for skill in {node_id(str(s)) for s in _skills(mission.tree)}:
            factory.register_simple_stateful_action(skill, follow, follow, lambda node: None)
        self.tree = factory.create_tree_from_text(xml)
        try:
            self.publisher = bt.Groot2Publisher(self.tree, port)
        except RuntimeError as e:
            raise InputError(f"Groot2 publisher on port {port}: {e}") from None
        self.port = port
        self._opened = time.monotonic()
        self._done = False

    def _follow(self, node: Any) -> Any:
        ours = self.leaves.get(node.name())
        return self._status[Status.INVALID if ours is None else ours.status]

    def _mirror_xml(self, mission: Mission, root: py_trees.behaviour.Behaviour) -> str:
        """The mission's shape as BT.CPP XML, each skill named uniquely (its name, with
        ``#n`` after a repeated one) and mapped to our behaviour."""
        seen: dict[str, int] = {}

        def walk(node: Mapping[str, Any], ours: py_trees.behaviour.Behaviour) -> str:
            for kind in ("sequence", "selector"):
                if kind in node:
                    body = node[kind]
                    pairs = zip(body["children"], ours.children, strict=True)
                    inner = "".join(walk(c, b) for c, b in pairs)
                    tag = CONTROLS[kind, bool(body["memory"])]
                    return f'<{tag} name="{_esc(ours.name)}">{inner}</{tag}>'
            name = str(node.get("name", node["skill"]))
            seen[name] = seen.get(name, 0) + 1
            unique = name if seen[name] == 1 else f"{name} #{seen[name]}"
            self.leaves[unique] = ours
            return f'<{node_id(str(node["skill"]))} name="{_esc(unique)}"/>'

        body = walk(mission.tree, root)
        return (
            f'<root BTCPP_format="4" main_tree_to_execute="{_esc(mission.name)}">'
            f'<BehaviorTree ID="{_esc(mission.name)}">{body}</BehaviorTree></root>'
        )

    def update(self) -> None:
        """Tick the mirror once, its skills taking our skills' statuses."""
        if not self._done:
            self.tree.tick_once()

    def close(self) -> None:
        """Stop serving (after one last update)."""
        if self._done:
            return
        self.update()
        self._done = True
        time.sleep(max(0.0, MIN_LIFETIME_S - (time.monotonic() - self._opened)))
        del self.publisher
        log.info("Groot2 publisher on port %d closed", self.port)

    def __enter__(self) -> Groot2Bridge:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _skills(node: Mapping[str, Any]) -> list[str]:
    for kind in ("sequence", "selector"):
        if kind in node:
            return [s for c in node[kind]["children"] for s in _skills(c)]
    return [str(node["skill"])]


def _esc(text: str) -> str:
    return quoteattr(text)[1:-1]
