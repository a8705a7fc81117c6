"""The recognition study's report: table 5.2 of the thesis for every policy, and the
grasp-by-grasp belief and policy scores of its worked examples (figs. 5.5-5.9)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from trusstouch.reports.figures import new_figure, save_figure
from trusstouch.reports.html import Row, Section, write_report
from trusstouch.skills.catalogue import aoa_grid

FIGURE_POLICIES = ("info_gain", "thesis (tau=0.15)")
"""Whose worked examples are drawn (every policy's are in the JSON)."""


def _case_figure(name: str, history: dict[str, Any], path: Path) -> str:
    steps = history["steps"]
    members = history["members"]
    aoas = aoa_grid(10)
    fig = new_figure(12, 2.6 * len(steps))
    for i, st in enumerate(steps):
        ax = fig.add_subplot(len(steps), 2, 2 * i + 1)
        belief = np.asarray(st["belief"])
        ax.imshow(
            belief,
            aspect="auto",
            cmap="magma_r",
            interpolation="nearest",
            extent=(aoas[0] - 5, aoas[-1] + 5, len(members) - 0.5, -0.5),
        )
        ax.set_yticks(range(len(members)), members, fontsize=7)
        ax.set_xlabel("AoA at this grasp (deg)", fontsize=8)
        shift = "" if i == 0 else f" after turning {st['shift_deg']:+.0f} deg"
        ax.set_title(
            f"grasp {i + 1}{shift}: belief; best {st['best_member']} at "
            f"{st['best_aoa_deg']:+.0f} deg, p = {st['confidence']:.3f}",
            fontsize=8,
        )
        ax2 = fig.add_subplot(len(steps), 2, 2 * i + 2)
        if st["scores"]:
            shifts = np.array([float(k) for k in st["scores"]])
            vals = np.array(list(st["scores"].values()))
            o = np.argsort(shifts)
            ax2.plot(shifts[o], vals[o], ".-")
            ax2.axvline(st["next_shift_deg"], color="tab:red", lw=1)
            ax2.set_title(
                f"score of each candidate shift; chosen {st['next_shift_deg']:+.0f} deg", fontsize=8
            )
        else:
            ax2.text(
                0.5,
                0.5,
                f"stopped: {history['result']['reason']}",
                ha="center",
                va="center",
                transform=ax2.transAxes,
            )
            ax2.set_axis_off()
        ax2.set_xlabel("candidate shift (deg)", fontsize=8)
    fig.suptitle(name, fontsize=10)
    fig.subplots_adjust(hspace=0.55)
    save_figure(fig, path)
    return path.name


def write_recognition_report(doc: dict[str, Any], out_dir: Path) -> Path:
    header = (
        "policy",
        "correct member %",
        "correct member and AoA %",
        "mean grasps",
        "median grasps",
        "max grasps",
        "budget spent %",
    )
    sections = [
        Section(
            "Study",
            [
                f"Set {doc['target_set']}: recognition from each of its {doc['starts']} starting "
                f"(member, AoA) pairs. The model (100-tree forest) is trained on "
                f"{doc['train_grasps_per_pair']} grasps of every pair; offline replay draws the "
                f"{doc['held_out_grasps_per_pair']} held-out grasps; closed loop grasps the live "
                f"simulator. Stop at member confidence {doc['confidence']} or after "
                f"{doc['budget']} grasps. AoA counts as correct up to the member's symmetry. Votes "
                f"are calibrated as (vote + {doc['calibration']['vote_floor']})^"
                f"{doc['calibration']['vote_power']}."
            ],
        )
    ]
    for mode in ("replay", "closed_loop"):
        rows = [
            [
                r["policy"],
                f"{r['correct_member_pct']:.1f}",
                f"{r['correct_pair_pct']:.1f}",
                f"{r['mean_grasps']:.2f}",
                f"{r['median_grasps']:.0f}",
                r["max_grasps"],
                f"{r['budget_spent_pct']:.1f}",
            ]
            for r in doc["results"]
            if r["mode"] == mode
        ]
        if rows:
            title = "Offline replay" if mode == "replay" else "Closed loop, live simulator"
            sections.append(Section(title, [], [(header, rows)]))
    images = []
    shown = [
        (n, h)
        for n, h in sorted(doc["histories"].items())
        if n.startswith("replay/") and n.split("/")[1] in FIGURE_POLICIES
    ]
    for i, (name, history) in enumerate(shown):
        images.append(_case_figure(name, history, out_dir / f"case_{i:02d}.png"))
    sections.append(
        Section(
            "Worked examples (thesis figs. 5.5-5.9)",
            [
                "Grasp by grasp: the posterior over (member, AoA) and each candidate shift's score "
                "(information I_a for the thesis policy, expected member-entropy reduction in bits "
                "for info_gain)."
            ],
            images=images,
        )
    )
    if "robustness" in doc:
        sections.append(_robustness_section(doc["robustness"], out_dir))
    return write_report(
        out_dir / "recognition.html", "Active recognition (thesis chapter 5)", sections
    )


def _robustness_section(rob: dict[str, Any], out_dir: Path) -> Section:
    """The table of conditions and the reliability diagram (stated confidence against
    observed accuracy, one line a condition)."""
    header = (
        "condition",
        "member %",
        "member and AoA %",
        "mean grasps",
        "max grasps",
        "confident wrong %",
        "unknown member %",
        "budget spent %",
    )
    rows = [
        [
            r["condition"],
            f"{r['correct_member_pct']:.1f}",
            f"{r['correct_pair_pct']:.1f}",
            f"{r['mean_grasps']:.2f}",
            r["max_grasps"],
            f"{r['confident_wrong_pct']:.1f}",
            f"{r['unknown_pct']:.1f}",
            f"{r['budget_spent_pct']:.1f}",
        ]
        for r in rob["results"]
    ]
    fig = new_figure(6, 5)
    ax = fig.add_subplot(1, 1, 1)
    ax.plot([0, 1], [0, 1], color="0.6", lw=1, ls="--", label="calibrated")
    for r in rob["results"]:
        if r["reliability"]:
            ax.plot(
                [b["stated"] for b in r["reliability"]],
                [b["observed"] for b in r["reliability"]],
                marker="o",
                label=r["condition"],
            )
    ax.set_xlabel("stated confidence (member posterior x P(known member) at the stop)")
    ax.set_ylabel("observed accuracy (correct member, answers naming one)")
    points = [
        v for r in rob["results"] for b in r["reliability"] for v in (b["stated"], b["observed"])
    ]
    lo = min([0.95, *points]) - 0.005  # the stops sit near the threshold: zoom on them
    ax.set_xlim(lo, 1.0005)
    ax.set_ylim(lo, 1.0005)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Reliability of the stated confidence")
    save_figure(fig, out_dir / "reliability.png")
    text = (
        f"A model trained on every grasp of the dataset recognises in closed loop ({rob['policy']},"
        f" {rob['starts']} starts) under the conditions it was trained at and shifted ones;"
        " 'members left out': each member recognised by a model trained without it, where"
        " every answer is wrong and a confident one is the dangerous failure. The open-set"
        " test weighs each grasp's evidence as 'a member the model knows' against 'one it"
        " does not' (densities fitted on replays through forests trained without each member"
        " in turn, of that member and of grasps of the others they never saw); an 'unknown"
        " member' answer names no member and is"
        " left out of the reliability diagram."
    )
    tables: list[tuple[Sequence[str], Sequence[Sequence[object] | Row]]] = [(header, rows)]
    if rob.get("left_out"):
        tables.append(
            (
                ("member left out", "mean grasps", "confident wrong %", "unknown member %"),
                [
                    [
                        r["member"],
                        f"{r['mean_grasps']:.2f}",
                        f"{r['confident_wrong_pct']:.1f}",
                        f"{r['unknown_pct']:.1f}",
                    ]
                    for r in rob["left_out"]
                ],
            )
        )
    return Section("Robustness", [text], tables, ["reliability.png"])
