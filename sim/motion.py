"""Joint-space motion planning for the climbing arm on OMPL, with the arm's PyBullet
collision queries as the validity checker.

OMPL's planners run in the arm's seven-joint box; a state is valid when the arm there
touches nothing but the allowed (link, member) pairs. The path found is checked again
joint by joint, as every other motion of the arm is (:meth:`Arm.path_collision`). A
search is cut off after a number of validity checks (``budget``), not after a wall-clock
time, so that a seed gives the same path on any machine however loaded; a wall-clock cap
only guards against a pathological query. OMPL's random numbers are reseeded for every query.
A query may name several goals (:meth:`JointPlanner.plan_any`): one search explores for all
of them, and the path ends at the one it reaches.
"""

from __future__ import annotations

import itertools
import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from trusstouch.sim.arm import PATH_STEP_RAD, Arm, Pose, Vec
from trusstouch.skills.errors import InputError

log = logging.getLogger(__name__)

PLANNERS: dict[str, Callable[[ob.SpaceInformation], ob.Planner]] = {
    "rrt_connect": og.RRTConnect,
    "lbkpiece": og.LBKPIECE1,
    "aorrtc": og.AORRTC,
}
"""The OMPL planners a :class:`JointPlanner` can use, by name. (PRM is left out: it grows
its roadmap on a thread of its own, which deadlocks on a Python validity checker.)"""
DEFAULT_PLANNER = "rrt_connect"
"""Measured on the tower mission's searched transfers (``bench/bench_planners.py``,
``docs/performance.md``): RRT-Connect solves as many as any and fastest; LBKPIECE as many
at twice the time; AORRTC keeps optimising until its budget is spent and solves fewer."""
RANGE_RAD = np.deg2rad(60.0)
"""The longest motion a tree grows by in one step (OMPL's default, a fifth of the joint
box's diagonal, makes every extension a long chain of collision checks that mostly fails)."""
SEARCH_STEP_RAD = 2 * PATH_STEP_RAD
"""The search checks its motions this far apart in the L2 norm (about as often as the
joint-by-joint check, which steps PATH_STEP_RAD in the largest joint); the path found is
then checked joint by joint, and a graze between the search's checks sends it round
again."""
CHECK_BUDGET = 3000
"""Validity checks a query may spend (about 0.7 s of collision queries). Measured on the
tower's transfers, the solved queries need a median of 500, and twice the budget solves
none more."""
WALL_CAP_S = 8.0
"""A safety net only: no query runs longer than this, whatever its budget."""
VERIFY_ATTEMPTS = 2
SHORTCUTS = 40
"""Shortcut attempts when a found path is simplified (OMPL's reduceVertices)."""

ou.setLogLevel(ou.LOG_WARN)


@dataclass(frozen=True)
class Search:
    """A query the straight line did not solve, kept for diagnostics and benchmarks."""

    root: Pose
    q0: Vec
    q1: Vec
    allowed: frozenset[tuple[int, int]]
    solved: bool
    checks: int
    wall_s: float
    goals: int = 1
    """How many goals the search aimed at together (``q1`` the first)."""


@dataclass(frozen=True)
class MotionResult:
    """A planned joint path (the waypoints after the start, ending at the goal), or None,
    with what the search cost."""

    path: list[Vec] | None
    checks: int
    wall_s: float


class JointPlanner:
    """Plans collision-free joint paths for ``arm`` with one of OMPL's planners."""

    def __init__(
        self, arm: Arm, planner: str = DEFAULT_PLANNER, budget: int = CHECK_BUDGET
    ) -> None:
        if planner not in PLANNERS:
            raise InputError(f"unknown planner {planner!r}; known: {sorted(PLANNERS)}")
        self.arm, self.planner, self.budget = arm, planner, budget
        self.searches: list[Search] = []
        """Every query that needed a search, in order."""
        self._solved: dict[tuple[object, ...], list[Vec]] = {}
        self._failed: dict[tuple[object, ...], int] = {}
        """Searches that failed, by query, seed and budget, with the checks they spent (the
        same search fails the same way)."""

    def plan(
        self,
        q0: Vec,
        q1: Vec,
        allowed: set[tuple[int, int]],
        seed: int = 0,
        budget: int | None = None,
        vias: Sequence[Vec] = (),
    ) -> MotionResult:
        """A path q0 -> q1 touching nothing but ``allowed``: the straight line when it is
        clear, or two straight moves through one of ``vias`` (say, poses tucking the arm in
        clear of the truss), else OMPL's search (within ``budget`` checks, default the
        planner's; none with a budget of 0), simplified; its path is checked again joint by
        joint. A query solved before (a look-ahead's, say) is answered with the same path, and
        a search that failed is not run again."""
        return self.plan_any(q0, [q1], allowed, seed, budget, vias)[1]

    def plan_any(
        self,
        q0: Vec,
        goals: Sequence[Vec],
        allowed: set[tuple[int, int]],
        seed: int = 0,
        budget: int | None = None,
        vias: Sequence[Vec] = (),
    ) -> tuple[int, MotionResult]:
        """A path from q0 to one of ``goals`` (best first) and which: as :meth:`plan`, each
        goal's straight line and known path and ``vias`` in turn, then one search towards
        all of them at once (the goal tree grows from the first, the others join it as it
        grows), which explores the arm's space once for every goal."""
        t0 = time.perf_counter()
        arm = self.arm
        keys = [self._key(q0, q1, allowed) for q1 in goals]
        for k, q1 in enumerate(goals):
            if arm.path_collision(q0, q1, allowed) is None:
                return k, MotionResult([q1], 0, time.perf_counter() - t0)
            if keys[k] in self._solved:
                return k, MotionResult(self._solved[keys[k]], 0, time.perf_counter() - t0)
        for k, q1 in enumerate(goals):
            for via in vias:
                if (
                    arm.path_collision(q0, via, allowed) is None
                    and arm.path_collision(via, q1, allowed) is None
                ):
                    return k, MotionResult([via, q1], 0, time.perf_counter() - t0)
        budget = self.budget if budget is None else budget
        if budget <= 0:
            return 0, MotionResult(None, 0, time.perf_counter() - t0)
        failed = (tuple(keys), seed, budget)
        if failed in self._failed:
            # Charged as the search was, so that what is planned after does not depend on
            # what was remembered.
            return 0, MotionResult(None, self._failed[failed], time.perf_counter() - t0)
        spent = 0
        path = None
        for attempt in range(VERIFY_ATTEMPTS):
            with arm.kept():
                path, checks = self._search(q0, goals, allowed, seed + attempt, budget)
            spent += checks
            if path is None or all(
                arm.path_collision(a, b, allowed) is None for a, b in itertools.pairwise(path)
            ):
                break
            # The two checks sample a motion at different points; a graze one of them
            # missed sends the search round again.
            log.debug("OMPL's path grazes the truss between its checks; searching again")
            path = None
        wall = time.perf_counter() - t0
        self.searches.append(
            Search(
                arm.root,
                q0.copy(),
                goals[0].copy(),
                frozenset(allowed),
                path is not None,
                spent,
                wall,
                len(goals),
            )
        )
        if path is None:
            self._failed[failed] = spent
            return 0, MotionResult(None, spent, wall)
        reached = min(range(len(goals)), key=lambda k: float(np.abs(goals[k] - path[-1]).max()))
        path[-1] = goals[reached].copy()
        self._solved[keys[reached]] = path[1:]
        return reached, MotionResult(path[1:], spent, wall)

    def known(self, q0: Vec, q1: Vec, allowed: set[tuple[int, int]]) -> bool:
        """Whether a search has solved this query already (from the arm's root now)."""
        return self._key(q0, q1, allowed) in self._solved

    def _key(self, q0: Vec, q1: Vec, allowed: set[tuple[int, int]]) -> tuple[object, ...]:
        root = self.arm.root
        return (
            np.round(np.concatenate([root.position, root.rotation.ravel(), q0, q1]), 9).tobytes(),
            frozenset(allowed),
        )

    def _search(
        self, q0: Vec, goals: Sequence[Vec], allowed: set[tuple[int, int]], seed: int, budget: int
    ) -> tuple[list[Vec] | None, int]:
        arm = self.arm
        n = len(q0)
        space = ob.RealVectorStateSpace(n)
        bounds = ob.RealVectorBounds(n)
        for j, lim in enumerate(arm.limits):
            bounds.setLow(j, -float(lim))
            bounds.setHigh(j, float(lim))
        space.setBounds(bounds)
        setup = og.SimpleSetup(space)
        checks = [0]

        def valid(state: ob.State) -> bool:
            checks[0] += 1
            q = np.fromiter((state[j] for j in range(n)), np.float64, n)
            return arm._hits(q, allowed) is None

        setup.setStateValidityChecker(valid)
        si = setup.getSpaceInformation()
        si.setStateValidityCheckingResolution(SEARCH_STEP_RAD / space.getMaximumExtent())
        start = space.allocState()
        for j in range(n):
            start[j] = float(q0[j])
        ends = []
        for q1 in goals:
            goal = space.allocState()
            for j in range(n):
                goal[j] = float(q1[j])
            ends.append(goal)
        if len(ends) == 1:  # OMPL's single goal state, as every one-goal query had
            setup.setStartAndGoalStates(start, ends[0])
        else:
            setup.setStartState(start)
            targets = ob.GoalStates(si)
            for goal in ends:
                targets.addState(goal)
            setup.setGoal(targets)
        planner = PLANNERS[self.planner](si)
        if hasattr(planner, "setRange"):
            planner.setRange(RANGE_RAD)
        setup.setPlanner(planner)
        deadline = time.perf_counter() + WALL_CAP_S

        def spent() -> bool:
            return checks[0] >= budget or time.perf_counter() > deadline

        _reseed(seed)
        solved = setup.solve(ob.PlannerTerminationCondition(spent))
        if not setup.haveExactSolutionPath() or not bool(solved):
            return None, checks[0]
        p = setup.getSolutionPath()
        # OMPL's full simplification (simplifySolution) costs more than the search here.
        og.PathSimplifier(si).reduceVertices(p, SHORTCUTS, SHORTCUTS)
        states = [
            np.fromiter((p.getState(k)[j] for j in range(n)), np.float64, n)
            for k in range(p.getStateCount())
        ]
        states[0] = q0.copy()
        return states, checks[0]


def _reseed(seed: int) -> None:
    """OMPL seeds each sampler from one process-wide generator; resetting it before a
    query makes the query repeatable (OMPL logs an error for the reset, not needed here)."""
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)
    try:
        ou.RNG.setSeed(int(seed) % (2**31 - 1) + 1)
    finally:
        ou.setLogLevel(level)
