"""The Climb-route skill: name only the goal member and let the robot find the way.

    Climb route to <goal>  (a decorator whose child is swapped as the climb goes on)
    └── Plan the route  |  Climb to <next member>  |  Open and replan

The route is planned on the climber's map of the tower (the quickest chain of members each
reachable from the last). Every member on it is climbed with the Climb-to-member subtree,
so every intermediate member is recognised, held securely and checked against the map
before the load moves onto it; the safety rule is the same. When a step fails, the robot
still hangs where it was and the free gripper is opened. A step that failed in the
climbing (no motion to the member even after the step's own wider look and shift of the
hold, or no secure hold on it) is avoided at once; one that failed in the recognition is
tried once more at another hold (a wider tolerance) before it is avoided. The route is then
planned again from where the robot is, up to ``replans`` times before the skill fails.

The route taken (each planned route, each failed step and why) is kept under
``/climb/route`` for the log and the report.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

import py_trees
from py_trees.common import Access, Status

from trusstouch.bt.behaviours import NAMESPACE, Release
from trusstouch.bt.blackboard import current_scope, scoped, tree_scope
from trusstouch.bt.climb import CLIMB, climber_of, create_climb_to_member, recognition_params
from trusstouch.bt.params import (
    Budget,
    Confidence,
    Count,
    Fraction,
    MemberName,
    Seconds,
    Seed,
    Tolerance,
    checked,
)
from trusstouch.skills.climber_interface import Climber

log = logging.getLogger(__name__)

SAFETY = "safety invariant"
"""A failure of the safety monitor ends the route at once: nothing is retried after it."""
WIDER_TOLERANCE = 0.45
"""The second try at a member that failed: a hold anywhere but its very ends."""


class _PlanRoute(py_trees.behaviour.Behaviour):
    """Stands in as the child while the route is planned (instantly, in ``update``)."""

    def update(self) -> Status:
        return Status.SUCCESS


class ClimbRoute(py_trees.decorators.Decorator):
    """Climb to ``goal`` through whichever members the route takes (see the module)."""

    def __init__(
        self,
        name: str,
        goal: str,
        at: float | None,
        tolerance: float,
        replans: int,
        step: dict[str, Any],
        stop_short: bool = False,
    ) -> None:
        super().__init__(name=name, child=_PlanRoute("Plan the route"))
        self.goal, self.at, self.tolerance, self.replans = goal, at, tolerance, replans
        self.step = step
        self.stop_short = stop_short
        """Stop at the member before the goal, by another way than the direct step (a
        Climb-to-member's detour, which then steps to the goal itself)."""
        self.stopped: list[str] = []
        """With ``stop_short``: the members the route set out from, over every run of this
        node (run again when the move after it failed); no step from them to the goal."""
        self.bb = self.attach_blackboard_client(name=name, namespace=scoped(CLIMB))
        for key in ("route", "failure"):
            self.bb.register_key(key, access=Access.WRITE)
        self.recognition = self.attach_blackboard_client(
            name=f"{name} reader", namespace=scoped(NAMESPACE)
        )
        self.recognition.register_key("failure", access=Access.WRITE)
        self.climber: Climber | None = None
        self.kwargs: dict[str, Any] = {}
        self.scope = current_scope()
        """The tree's scope: the steps built as the route goes keep their keys in it."""

    def setup(self, **kwargs: Any) -> None:
        self.climber = climber_of(self.name, kwargs)
        self.kwargs = kwargs

    def initialise(self) -> None:
        self.avoid: list[tuple[str, str]] = [(m, self.goal) for m in self.stopped]
        self.failed: list[dict[str, str]] = []
        self.planned: list[list[str]] = []
        self.remaining: list[tuple[str, float]] = []
        self.here: str | None = None
        self.tries: dict[str, int] = {}
        self.target: str | None = None
        self._swap(lambda: _PlanRoute("Plan the route"))

    def _swap(self, build: Callable[[], py_trees.behaviour.Behaviour]) -> None:
        """Build a child in the tree's scope and put it in as the decorated subtree (set up
        like the rest of the tree)."""
        with tree_scope(self.scope):
            child = build()
        for node in child.iterate():
            node.setup(**self.kwargs)
        child.parent = self
        self.decorated = child
        self.children = [child]

    def _publish(self) -> None:
        self.bb.route = {
            "goal": self.goal,
            "planned": self.planned,
            "failed": self.failed,
        }

    def _plan(self) -> Status:
        assert self.climber is not None
        route = self.climber.plan_route(self.goal, self.avoid)
        if route is None:
            why = f"no route to {self.goal} on the map"
            if self.failed:
                why += f" after {len(self.failed)} failed steps (last: {self.failed[-1]['reason']})"
            self.bb.failure = why
            self.feedback_message = why
            self._publish()
            return Status.FAILURE
        if self.stop_short and route[0][0] not in self.stopped:
            self.stopped.append(route[0][0])
            self.avoid.append((route[0][0], self.goal))  # the step that failed: go round
            return self._plan()
        self.here = route[0][0]
        self.remaining = route[1:]
        self.planned.append([m for m, _ in route])
        self._publish()
        log.info("%s: route %s", self.name, " -> ".join(m for m, _ in route))
        if not self.remaining:
            self.feedback_message = f"at {self.goal}"
            return Status.SUCCESS
        return self._next()

    def _next(self) -> Status:
        # A step's failure is read from these keys: clear what an earlier step left there.
        self.bb.failure = None
        self.recognition.failure = None
        if self.stop_short and len(self.remaining) == 1:
            self.feedback_message = f"{self.goal} is next"
            self._publish()
            return Status.SUCCESS
        member, t = self.remaining.pop(0)
        if member == self.goal and self.at is not None:
            t = self.at
        tries = self.tries.get(member, 0)
        tolerance = self.tolerance if tries == 0 else WIDER_TOLERANCE
        self.target = member
        then = self.remaining[0] if self.remaining else (None, 0.5)
        self._swap(
            lambda: create_climb_to_member(
                f"Climb to {member}",
                member=member,
                at=t,
                tolerance=tolerance,
                then=then[0],
                then_at=then[1],
                detour=False,
                seed=int(self.step.get("seed", 0)) + tries,
                **{k: v for k, v in self.step.items() if k != "seed"},
            )
        )
        self.feedback_message = f"climbing to {member} (route to {self.goal})"
        return Status.RUNNING

    def update(self) -> Status:
        child = self.decorated
        if child.status is Status.RUNNING:
            return Status.RUNNING
        if isinstance(child, _PlanRoute):
            return self._plan()
        if self.target is None:  # the opening after a failed step is done: replan
            return self._plan()
        member = self.target
        if child.status is Status.SUCCESS:
            self.here = member
            if member == self.goal:
                self.feedback_message = f"at {self.goal}"
                self._publish()
                return Status.SUCCESS
            return self._next()
        climbing = self.bb.failure
        reason = str(climbing or self.recognition.failure or "failed")
        self.failed.append({"from": self.here or "", "member": member, "reason": reason})
        self.tries[member] = self.tries.get(member, 0) + 1
        if reason.startswith(SAFETY) or len(self.failed) > self.replans:
            self.bb.failure = f"{reason} (route to {self.goal}: {len(self.failed)} failed steps)"
            self.feedback_message = self.bb.failure
            self._publish()
            return Status.FAILURE
        # The step has tried other holds itself (the wider look, the shift, the hold
        # attempts): a climbing failure is not tried again, a recognition failure once.
        if (climbing is not None or self.tries[member] >= 2) and self.here is not None:
            self.avoid.append((self.here, member))
        log.info("%s: %s failed (%s); opening and replanning", self.name, member, reason)
        self.target = None
        timeout_s = float(self.step.get("timeout_s", 30.0))
        self._swap(lambda: Release("Open to replan", timeout_s=timeout_s))
        self.feedback_message = f"{member} failed: replanning"
        return Status.RUNNING


@checked
def create_climb_route(
    name: str = "Climb route",
    goal: MemberName = "",
    at: Fraction | None = None,
    tolerance: Tolerance = 0.25,
    replans: Count = 4,
    policy: str = "info_gain",
    confidence: Confidence = 0.99,
    budget: Budget = 8,
    timeout_s: Seconds = 30.0,
    seed: Seed = 0,
) -> py_trees.behaviour.Behaviour:
    """Climb to ``goal`` (at ``at`` along it, default the route's choice) by a route the
    robot plans; every member on the way is climbed as by ``climb_to_member`` with the
    given recognition parameters."""
    step = recognition_params(policy, confidence, budget, timeout_s, seed)
    return ClimbRoute(name, goal, at, tolerance, replans, step)
