"""Tick a mission's tree against whichever drivers it is given, with a JSONL run log
(which drivers, the embedded simulator's or zenoh clients, is chosen in
``trusstouch.cli.compose``).

Each log entry is a tick's snapshot: ``tick``, ``time_s``, the nodes whose status
``changed`` and the ``belief``; on a climbing robot also ``climber`` (``root``, and per
gripper ``holding`` and ``secure``) whenever it differs from the last one logged, from tick
0 (the start) on, so that :func:`check_climber_log` can check the safety rule from the log
alone.
"""

from __future__ import annotations

import json
import logging
import uuid
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, Protocol

import py_trees
from py_trees.common import Status

from trusstouch.bt.behaviours import NAMESPACE, RESULTS
from trusstouch.bt.blackboard import owned, read, reader, reset, scope_for, scoped, tree_scope
from trusstouch.bt.climb import CLIMB
from trusstouch.bt.missions import Mission, build_tree
from trusstouch.skills.climber_interface import Climber
from trusstouch.skills.errors import InputError
from trusstouch.skills.model import TactileModel

log = logging.getLogger(__name__)

TICK_S = 0.05
FAILURES = (f"{CLIMB}/failure", f"{NAMESPACE}/failure")
"""Where a mission's failure is said: the climbing's, else the recognition's."""
WATCHED = (
    f"{NAMESPACE}/recogniser",
    f"{NAMESPACE}/observation",
    f"{CLIMB}/steps",
    *(f"{NAMESPACE}/{k}" for k in RESULTS),
)
"""What the run log reports as it changes: the belief, the last grasp, the recognitions
published, the climbed steps."""


@dataclass(frozen=True)
class RunResult:
    status: str
    reason: str
    ticks: int
    sim_s: float
    results: dict[str, Any]
    """The mission's own blackboard keys (outside ``/recognise_beam``) at the end."""


def _belief_snapshot(rec: Any) -> dict[str, Any] | None:
    """The recogniser's belief now, in brief."""
    if rec is None or not rec.grasps:
        return None
    step = rec.result.history[-1]
    top = sorted(step.member_marginal.items(), key=lambda kv: -kv[1])[:3]
    return {
        "best": step.best_member,
        "aoa_deg": step.best_aoa_deg,
        "confidence": round(step.confidence, 6),
        "top": [[m, round(p, 6)] for m, p in top],
        "grasps": len(rec.result.history),
    }


def _jsonable(v: Any) -> Any:
    if isinstance(v, str | int | float | bool) or v is None:
        return v
    if isinstance(v, list | tuple):
        return [_jsonable(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    return str(v)


Sink = Callable[[dict[str, Any]], None]


def jsonl_sink(log: IO[str]) -> Sink:
    """Append each snapshot to a JSONL log, flushed at once: a crash keeps the log so far."""

    def write(entry: dict[str, Any]) -> None:
        log.write(json.dumps(entry) + "\n")
        log.flush()

    return write


def read_log(path: Path) -> list[dict[str, Any]]:
    """The entries of a JSONL run log.

    Raises:
        ValueError: ``FILE:LINE`` of a line that is not a JSON object.
    """
    entries = []
    for n, line in enumerate(path.read_text().splitlines(), start=1):
        try:
            entry = json.loads(line)
        except json.JSONDecodeError as e:
            raise InputError(f"{path}:{n}: not JSON: {e.msg}") from None
        if not isinstance(entry, dict):
            raise InputError(f"{path}:{n}: not a log entry (a JSON object)")
        entries.append(entry)
    return entries


def check_climber_log(entries: Iterable[dict[str, Any]]) -> list[str]:
    """The safety rule, from a run log's ``climber`` states alone: in every state a gripper
    holds, and a gripper stops holding only where, in the state logged before, the other
    held securely. One line per violation; a log with no climber state is one too."""
    problems = []
    last: dict[str, Any] | None = None
    for entry in entries:
        state = entry.get("climber")
        if state is None:
            continue
        tick, holding = entry.get("tick"), state["holding"]
        if not any(holding):
            problems.append(f"tick {tick}: both grippers open")
        for g in (0, 1):
            o = 1 - g
            if last is None or not last["holding"][g] or holding[g]:
                continue
            if not (last["holding"][o] and last["secure"][o]):
                was = "not secure" if last["holding"][o] else "not holding"
                problems.append(f"tick {tick}: gripper {g} let go while gripper {o} was {was}")
        last = state
    if last is None:
        problems.append("no climber state in the log (not a climbing robot's run?)")
    return problems


class StatusChanges(py_trees.visitors.VisitorBase):
    """The nodes whose status a tick changed, from py_trees' visitor hook rather than a walk
    of the whole tree: the nodes the tick visited, and those it (or a stop between ticks)
    may have reset, which are the ones that were not INVALID."""

    def __init__(self) -> None:
        super().__init__(full=False)
        self.visited: list[py_trees.behaviour.Behaviour] = []
        self.last: dict[uuid.UUID, str] = {}
        self.live: dict[uuid.UUID, py_trees.behaviour.Behaviour] = {}
        self.ids: dict[uuid.UUID, int] = {}
        """Each node's number in the log, given in the order they are first seen."""
        self.grown = True
        """A node not yet numbered was ticked (a route built a step): send the tree."""

    def run(self, behaviour: py_trees.behaviour.Behaviour) -> None:
        self.visited.append(behaviour)
        if behaviour.id not in self.ids:
            self.grown = True

    def structure(self, root: py_trees.behaviour.Behaviour) -> list[dict[str, Any]]:
        """The tree now, ``{id, name, kind, parent}`` per node, parents before children and
        children in order."""
        self.grown = False
        out: list[dict[str, Any]] = []

        def walk(node: py_trees.behaviour.Behaviour, parent: int | None) -> None:
            number = self.ids.setdefault(node.id, len(self.ids))
            out.append({"id": number, "name": node.name, "kind": _kind(node), "parent": parent})
            for child in node.children:
                walk(child, number)

        walk(root, None)
        return out

    def take(self) -> list[dict[str, Any]]:
        """``{id, node, status, message}`` for each node whose status changed since the
        last call, in the order the tick visited them."""
        candidates = {n.id: n for n in self.visited}
        candidates.update((k, v) for k, v in self.live.items() if k not in candidates)
        self.visited = []
        out = []
        for key, node in candidates.items():
            status = node.status.value
            if self.last.get(key, Status.INVALID.value) != status:
                self.last[key] = status
                out.append(
                    {
                        "id": self.ids.get(key),
                        "node": node.name,
                        "status": status,
                        "message": node.feedback_message,
                    }
                )
            if node.status is Status.INVALID:
                self.live.pop(key, None)
            else:
                self.live[key] = node
        return out


def _kind(node: py_trees.behaviour.Behaviour) -> str:
    for cls, kind in (
        (py_trees.composites.Sequence, "sequence"),
        (py_trees.composites.Selector, "selector"),
        (py_trees.composites.Parallel, "parallel"),
        (py_trees.decorators.Decorator, "decorator"),
    ):
        if isinstance(node, cls):
            return kind
    return "leaf"


class Monitor(Protocol):
    """Something that watches a run's tree as it goes (a Groot2 bridge): ``update`` after
    every tick, ``close`` once when the run ends."""

    def update(self) -> None: ...

    def close(self) -> None: ...


Watch = Callable[[Mission, py_trees.behaviour.Behaviour], Monitor]
"""Builds a :class:`Monitor` of the mission's tree when a run starts."""


class MissionRun:
    """A mission's tree ticked one step at a time, so that a loop can interleave other work
    (the ground-station link) and pause or abort it. Set up with ``drivers`` (``gripper=``,
    and ``climber=`` on a climbing robot); each tick's changed nodes and belief go to every
    sink (a JSONL log, a zenoh publisher), and each ``watch`` builds a monitor of the tree.
    The tree's keys are in ``scope`` (by default named after the mission:
    ``bt.blackboard``); ``results`` are given without it."""

    def __init__(
        self,
        mission: Mission,
        model: TactileModel,
        drivers: dict[str, Any],
        clock: Callable[[], float],
        sinks: Sequence[Sink] = (),
        max_s: float = 600.0,
        scope: str | None = None,
        watch: Sequence[Watch] = (),
    ) -> None:
        self.clock, self.sinks, self.max_s = clock, sinks, max_s
        self.start = clock()
        with tree_scope(scope_for(mission.name) if scope is None else scope) as self.scope:
            self.root = build_tree(mission)
        reset(self.root)
        self.reader = reader("Mission run", [self.key(k) for k in (*FAILURES, *WATCHED)])
        self.tree = py_trees.trees.BehaviourTree(self.root)
        self.changes = StatusChanges()
        self.tree.setup(clock=clock, model=model, **drivers)
        self.ticks = 0
        self.climber: Climber | None = drivers.get("climber")
        self._climber_logged: dict[str, Any] | None = None
        self._result: RunResult | None = None
        self._logged: dict[str, Any] = {}
        """What of the watched keys the log has reported (to report each change once)."""
        self.monitors = [make(mission, self.root) for make in watch]
        self._log()  # tick 0: the climber's state at the start

    def key(self, key: str) -> str:
        """A key of the mission (``/climb/steps``) as it is on the blackboard."""
        return scoped(key, self.scope)

    @property
    def progress(self) -> int:
        """The share (0-100) of the mission's top-level steps done."""
        steps = self.root.children or [self.root]
        done = sum(c.status is Status.SUCCESS for c in steps)
        return min(99, round(100 * done / len(steps))) if self._result is None else 100

    def tick(self) -> RunResult | None:
        """Tick once: None while the mission runs, then its result (every call after)."""
        if self._result is not None:
            return self._result
        if self.clock() - self.start >= self.max_s:
            self.root.stop(Status.INVALID)
            return self._finish("RUNNING", f"ran out of time ({self.max_s:.0f} s)")
        self._tick_tree()
        self.ticks += 1
        self._log()
        for monitor in self.monitors:
            monitor.update()
        if self.root.status is Status.SUCCESS:
            return self._finish("SUCCESS", "mission complete")
        if self.root.status is Status.FAILURE:
            failure = next(filter(None, (read(self.reader, self.key(k)) for k in FAILURES)), None)
            return self._finish("FAILURE", str(failure or self.root.feedback_message))
        return None

    def _tick_tree(self) -> None:
        """Tick the root once, the log's visitor seeing each node the tick visits.
        (``BehaviourTree.tick`` also walks the whole tree after every tick, for visitors that
        want every node, which the runner has none of: 1560 behaviours on a generated
        tower's route, after each of its thousands of ticks.)"""
        for node in self.root.tick():
            if self.sinks:
                node.visit(self.changes)

    def abort(self, reason: str) -> RunResult:
        """Preempt the tree (every running leaf cancels its request) and end ABORTED."""
        if self._result is None:
            self.root.stop(Status.INVALID)
            self._finish("ABORTED", f"aborted: {reason}")
        assert self._result is not None
        return self._result

    def _climber_state(self) -> dict[str, Any] | None:
        if self.climber is None:
            return None
        state = self.climber.state
        return {
            "root": self.climber.root,
            "holding": list(state.holding),
            "secure": list(state.secure),
        }

    def _log(self) -> None:
        if not self.sinks:
            return  # nothing to log to: no state queries (a zenoh climber's are round trips)
        changed = self.changes.take() if self.ticks else []
        climber = self._climber_state()
        climber_changed = climber != self._climber_logged
        rec = read(self.reader, self.key(f"{NAMESPACE}/recogniser"))
        news = self._news(rec)
        if changed or climber_changed or news:
            entry = {
                "tick": self.ticks,
                "time_s": round(self.clock() - self.start, 3),
                "changed": changed,
                "belief": _belief_snapshot(rec),
                **news,
            }
            if climber_changed:
                entry["climber"] = self._climber_logged = climber
            for sink in self.sinks:
                sink(entry)

    def _news(self, rec: Any) -> dict[str, Any]:
        """What changed since the last entry beyond statuses: the tree's shape (``tree``),
        the posterior after a grasp (``grid``), the grasp's readings (``grasp``), a finished
        recognition (``recognition``) and the climbed steps (``steps``)."""
        news: dict[str, Any] = {}
        if self.changes.grown:
            news["tree"] = self.changes.structure(self.root)
        if rec is not None and rec.grasps and self._once("grid", rec, rec.grasps):
            step = rec.result.history[-1]
            news["grid"] = {
                "members": list(rec.belief.members),
                "aoas_deg": [float(a) for a in rec.belief.aoas_deg],
                "p": [[round(float(p), 5) for p in row] for row in step.belief],
                "next_shift_deg": step.next_shift_deg,
            }
        history = read(self.reader, self.key(f"{NAMESPACE}/history"))
        if history is not None and self._once("recognition", history):
            news["recognition"] = {
                k: _jsonable(read(self.reader, self.key(f"{NAMESPACE}/{k}"))) for k in RESULTS[:-1]
            }
        obs = read(self.reader, self.key(f"{NAMESPACE}/observation"))
        if obs is not None and self._once("grasp", obs):
            news["grasp"] = {
                "fsr": [int(v) for v in obs.fsr],
                "encoder_mm": [round(float(v), 3) for v in obs.encoder_mm],
            }
        steps = read(self.reader, self.key(f"{CLIMB}/steps")) or []
        if steps and self._once("steps", len(steps)):
            news["steps"] = _jsonable(steps)
        return news

    def _once(self, what: str, *version: Any) -> bool:
        """Whether ``what`` is at a ``version`` (objects by identity, numbers by value) the
        log has not reported yet. The objects are kept, so that their ids stay theirs."""
        seen = self._logged.get(what)
        if (
            seen is not None
            and len(seen) == len(version)
            and all(
                a is b or (isinstance(a, int) and a == b)
                for a, b in zip(seen, version, strict=True)
            )
        ):
            return False
        self._logged[what] = version
        return True

    def _finish(self, status: str, reason: str) -> RunResult:
        self._log()  # what stopping the tree changed (an abort, running out of time)
        storage = py_trees.blackboard.Blackboard.storage
        inside = len(self.scope)
        results = {
            k[inside:]: _jsonable(storage[k])
            for k in owned(self.root)
            if not k[inside:].startswith(NAMESPACE)
        }
        self.tree.shutdown()
        for monitor in self.monitors:
            monitor.close()
        self._result = RunResult(status, reason, self.ticks, self.clock() - self.start, results)
        log.info("%s: %s after %d ticks (%s)", self.tree.root.name, status, self.ticks, reason)
        return self._result


def tick_mission(
    mission: Mission,
    model: TactileModel,
    drivers: dict[str, Any],
    clock: Callable[[], float],
    wait: Callable[[], None],
    sinks: Sequence[Sink] = (),
    max_s: float = 600.0,
    on_tick: Callable[[int], None] | None = None,
    abort: Callable[[], str | None] | None = None,
    watch: Sequence[Watch] = (),
) -> RunResult:
    """Run the mission to its end (:class:`MissionRun`), calling ``wait()`` between ticks
    and ``on_tick(tick)`` after each; when ``abort()`` gives a reason the run ends
    ABORTED."""
    run = MissionRun(mission, model, drivers, clock, sinks, max_s, watch=watch)
    while True:
        reason = abort() if abort is not None else None
        if reason is not None:
            return run.abort(reason)
        before = run.ticks
        result = run.tick()
        if on_tick is not None and run.ticks > before:
            on_tick(run.ticks)
        if result is not None:
            return result
        wait()
