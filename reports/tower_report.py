"""The tower-inspection report: for every member climbed, the truth beside what the robot
recognised, the path drawn on the tower, and a summary. When the mission fails, a row for
the failed step says why, and the part of the route not climbed is drawn dashed.

The route is the members the mission names (``bt.missions.route_targets``), as pairs of
member name and ``at`` (None: the middle).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from trusstouch.reports.figures import new_figure, save_figure
from trusstouch.reports.html import Row, Section, write_report
from trusstouch.sim.climber import SimClimber
from trusstouch.sim.truss import Tower
from trusstouch.skills.catalogue import Catalogue

STEP_HEADER = (
    "#",
    "member",
    "truth",
    "recognised",
    "correct",
    "true AoA",
    "AoA",
    "AoA error",
    "confidence",
    "grasps",
    "time (s)",
)
"""The columns of :func:`step_rows`."""
KIND_COLOURS = {"l": "#555555", "h": "#2b6cb0", "d": "#9c9c9c"}
Route = Sequence[tuple[str, float | None]]


@dataclass(frozen=True)
class ClimbRecord:
    """What the simulated robot did, read off it after the mission."""

    tower: Tower
    holds: list[dict[str, Any]]
    """Per hold (the start first): member, profile, t, aoa_deg (truth), position, sim_s."""
    arm: NDArray[np.float64]
    """The arm's joint positions at the end (root palm .. tip palm)."""
    denied: int
    grasps: int

    @classmethod
    def of(cls, climber: SimClimber) -> ClimbRecord:
        return cls(
            climber.tower,
            [asdict(h) for h in climber.holds],
            climber.arm.joint_positions(),
            climber.denied,
            climber.grasps,
        )


class MissionResult(Protocol):
    """What the report reads of a mission run (``bt.runner.RunResult``)."""

    @property
    def status(self) -> str: ...
    @property
    def reason(self) -> str: ...
    @property
    def ticks(self) -> int: ...
    @property
    def sim_s(self) -> float: ...
    @property
    def results(self) -> dict[str, Any]: ...


def step_rows(catalogue: Catalogue, record: ClimbRecord, steps: list[dict[str, Any]]) -> list[Any]:
    """One table row per climbed member: truth from the simulator, the rest from the tree."""
    rows = []
    for i, step in enumerate(steps, start=1):
        truth = record.holds[i] if i < len(record.holds) else None
        profile = truth["profile"] if truth else "?"
        ok = step["recognised"] == profile
        err = (
            catalogue.member(profile).aoa_error_deg(step["aoa_deg"], truth["aoa_deg"])
            if truth
            else float("nan")
        )
        rows.append(
            [
                i,
                step["member"],
                profile,
                step["recognised"],
                "yes" if ok else "NO",
                f"{truth['aoa_deg']:+.0f}" if truth else "?",
                f"{step['aoa_deg']:+.0f}",
                f"{err:.0f}",
                f"{step['confidence']:.4f}",
                step["grasps"],
                f"{step['time_s']:.1f}",
            ]
        )
    return rows


def route_reached(route: Route, steps: Sequence[dict[str, Any]]) -> int:
    """How many of the route's members, in order, the climbed steps reached (the steps may
    hold intermediate members between them)."""
    climbed = [s["member"] for s in steps]
    at = 0
    for k, (member, _) in enumerate(route):
        if member not in climbed[at:]:
            return k
        at = climbed.index(member, at) + 1
    return len(route)


def failure_row(
    record: ClimbRecord, result: MissionResult, route: Route, steps: Sequence[dict[str, Any]]
) -> Row | None:
    """The failed step (its number, the route member it was for, that member's profile,
    the reason), set apart; None for a mission that succeeded."""
    if result.status == "SUCCESS":
        return None
    k = route_reached(route, steps)
    member = route[k][0] if k < len(route) else "?"
    profiles = {tm.name: tm.member.id for tm in record.tower.members}
    return Row(
        [len(steps) + 1, member, profiles.get(member, "?"), f"{result.status}: {result.reason}"],
        "fail",
    )


def unclimbed_route(
    record: ClimbRecord, route: Route, steps: Sequence[dict[str, Any]]
) -> NDArray[np.float64]:
    """The route not climbed as points: the last hold, then each member not reached at its
    ``at``; empty when the whole route was climbed."""
    rest = route[route_reached(route, steps) :]
    if not rest or not record.holds:
        return np.empty((0, 3))
    by_name = {tm.name: tm for tm in record.tower.members}
    points = [np.asarray(record.holds[-1]["position"], dtype=np.float64)]
    points += [by_name[m].point(0.5 if t is None else t) for m, t in rest if m in by_name]
    return np.vstack(points)


def member_rows(
    catalogue: Catalogue,
    record: ClimbRecord,
    result: MissionResult,
    route: Route = (),
) -> list[Any]:
    """:func:`step_rows`, and the :func:`failure_row` when the mission failed."""
    steps: list[dict[str, Any]] = list(result.results.get("/climb/steps") or [])
    rows = step_rows(catalogue, record, steps)
    failed = failure_row(record, result, route, steps)
    return rows if failed is None else [*rows, failed]


def path_figure(
    record: ClimbRecord,
    path: Path,
    unclimbed: NDArray[np.float64] | None = None,
    failed: str | None = None,
) -> Path:
    """The tower's members, the route the grippers took (numbered holds), the arm, and
    the route not climbed (dashed, from the last hold) with the failed member in red."""
    fig = new_figure(7.5, 8.5)
    ax: Any = fig.add_subplot(projection="3d")
    for tm in record.tower.members:
        seg = np.vstack([tm.start, tm.end])
        ax.plot(
            *seg.T, color=KIND_COLOURS.get(tm.name[0], "#999"), lw=1.2 if tm.name[0] == "d" else 2
        )
    pts = np.asarray([h["position"] for h in record.holds])
    if len(pts):
        ax.plot(*pts.T, color="#d97706", lw=2.5, marker="o", ms=6, label="holds (route)")
        for i, p in enumerate(pts):
            ax.text(*p, f" {i}", color="#b45309", fontsize=9, fontweight="bold")
    if unclimbed is not None and len(unclimbed) > 1:
        ax.plot(
            *unclimbed.T,
            color="#8a8a8a",
            lw=2,
            ls="--",
            marker="o",
            mfc="none",
            ms=6,
            label="route not climbed",
        )
    by_name = {tm.name: tm for tm in record.tower.members}
    if failed in by_name:
        seg = np.vstack([by_name[failed].start, by_name[failed].end])
        ax.plot(*seg.T, color="#dc2626", lw=4, label=f"failed step: {failed}")
    if len(record.arm):
        ax.plot(*record.arm.T, color="#16a34a", lw=4, label="the robot at the end")
    w = max(np.abs(np.vstack([m.start for m in record.tower.members])[:, :2]).max(), 0.5)
    top = max(float(m.end[2]) for m in record.tower.members)
    ax.set_xlim(-w * 1.3, w * 1.3)
    ax.set_ylim(-w * 1.3, w * 1.3)
    ax.set_zlim(0, top * 1.05)
    ax.set_box_aspect((1, 1, top / (2.6 * w)))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.view_init(elev=18, azim=-70)
    ax.legend(loc="upper left")
    ax.set_title(f"{record.tower.id}: the climb (hold 0 is the start)")
    return save_figure(fig, path)


def write_tower_report(
    out_dir: Path,
    catalogue: Catalogue,
    mission_name: str,
    result: MissionResult,
    record: ClimbRecord,
    wall_s: float,
    route: Route = (),
) -> Path:
    """Write ``tower.html`` and its figure into ``out_dir``; return the page. ``route``:
    the members the mission names, for "k of N" and the failed step."""
    out_dir.mkdir(parents=True, exist_ok=True)
    steps: list[dict[str, Any]] = list(result.results.get("/climb/steps") or [])
    rows: list[Any] = step_rows(catalogue, record, steps)
    failed = failure_row(record, result, route, steps)
    fig = path_figure(
        record,
        out_dir / "tower_path.png",
        unclimbed_route(record, route, steps),
        None if failed is None else str(failed.cells[1]),
    )
    correct = sum(1 for r in rows if r[4] == "yes")
    grasps = [int(s["grasps"]) for s in steps]
    summary: list[list[object]] = [
        ["mission", mission_name],
        ["result", f"{result.status}: {result.reason}"],
        ["members climbed and recognised", f"{len(steps)}"],
        ["recognised correctly", f"{correct} of {len(steps)}"],
        [
            "grasps per member (mean, max)",
            f"{np.mean(grasps):.2f}, {max(grasps)}" if grasps else "-",
        ],
        ["grasps in all", record.grasps],
        ["simulated time (s)", f"{result.sim_s:.1f}"],
        ["wall time (s)", f"{wall_s:.1f}"],
        ["ticks, each with the safety monitor", result.ticks],
        ["unsafe openings refused by the robot", record.denied],
    ]
    if route:
        reached = f"{route_reached(route, steps)} of {len(route)} members"
        summary.insert(2, ["route members reached", reached])
    if failed is not None:
        rows.append(failed)
    return write_report(
        out_dir / "tower.html",
        f"Tower inspection: {mission_name}",
        [
            Section("Summary", tables=[(("", ""), summary)]),
            Section(
                "Members",
                [
                    "Truth is the simulator's: the profile of the member and the section AoA "
                    "of the grasp that came to hold the robot. The AoA error is up to the "
                    "section's symmetry."
                ],
                [(STEP_HEADER, rows)],
            ),
            Section("The path on the tower", images=[fig.name]),
        ],
    )
