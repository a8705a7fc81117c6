"""The tower-inspection report: for every member climbed, the truth beside what the robot
recognised, the path drawn on the tower, and a summary."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from trusstouch.reports.figures import new_figure, save_figure
from trusstouch.reports.html import Section, write_report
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


def path_figure(record: ClimbRecord, path: Path) -> Path:
    """The tower's members, the route the grippers took (numbered holds) and the arm."""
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
) -> Path:
    """Write ``tower.html`` and its figure into ``out_dir``; return the page."""
    out_dir.mkdir(parents=True, exist_ok=True)
    steps: list[dict[str, Any]] = list(result.results.get("/climb/steps") or [])
    rows = step_rows(catalogue, record, steps)
    fig = path_figure(record, out_dir / "tower_path.png")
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
