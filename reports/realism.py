"""Is the simulation too easy? Single-grasp confusions of a simple classifier.

A simulator that makes recognition trivially easy is a defect (DESIGN.md): on set #3 a
single grasp must leave real confusions between neighbouring sizes and symmetric poses.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from markupsafe import Markup
from sklearn.metrics import confusion_matrix
from sklearn.model_selection import StratifiedKFold, cross_val_predict
from sklearn.neighbors import KNeighborsClassifier
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler

from trusstouch.reports.figures import new_figure, save_figure
from trusstouch.reports.holding import holding, holding_map, holding_section
from trusstouch.reports.html import Section, write_report
from trusstouch.skills.catalogue import Catalogue, aoa_difference
from trusstouch.skills.dataset import LABEL_SEPARATOR, Dataset
from trusstouch.skills.errors import InputError
from trusstouch.skills.files import write_text_atomic

TOO_EASY_PAIR_ACCURACY = 0.97


@dataclass(frozen=True)
class RealismFigures:
    pair_accuracy: float
    member_accuracy: float
    pair_accuracy_fsr_only: float
    errors: int
    errors_neighbour_size: float
    """Share of member errors that confuse two sizes of the same shape family."""
    errors_symmetric_aoa: float
    """Share of pair errors with the right member at an AoA of the same symmetry orbit."""
    errors_near_aoa: float
    """Share of pair errors with the right member within 20 deg of the true AoA."""
    too_easy: bool


def _classifier() -> object:
    return make_pipeline(StandardScaler(), KNeighborsClassifier(n_neighbors=5))


def realism_report(
    ds: Dataset, catalogue: Catalogue, out_dir: str | Path, folds: int = 5, seed: int = 0
) -> RealismFigures:
    """Cross-validated k-NN (k = 5) on single grasps; report, figures and JSON in ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    y = ds.labels("pair")
    counts = np.unique(y, return_counts=True)[1]
    folds = int(min(folds, counts.min()))
    if folds < 2:
        raise InputError("the realism report needs at least 2 grasps of every (member, AoA)")
    cv = StratifiedKFold(folds, shuffle=True, random_state=seed)
    pred = cross_val_predict(_classifier(), ds.features(encoder=True), y, cv=cv)
    pred_fsr = cross_val_predict(_classifier(), ds.features(encoder=False), y, cv=cv)
    true_m = ds.member
    pred_split = np.char.partition(pred.astype(str), LABEL_SEPARATOR)
    pred_m, pred_a = pred_split[:, 0], pred_split[:, 2].astype(float)
    wrong = pred != y
    member_wrong = pred_m != true_m
    family = {m.id: m.family.name for m in catalogue.members.values()}
    same_family = np.array([family[a] == family[b] for a, b in zip(true_m, pred_m, strict=True)])
    right_member_wrong_aoa = wrong & ~member_wrong
    same_pose = np.array(
        [
            catalogue.member(m).same_pose(a, t)
            for m, a, t in zip(true_m, pred_a, ds.aoa_deg, strict=True)
        ]
    )
    symmetric = right_member_wrong_aoa & same_pose
    d_aoa = np.abs(aoa_difference(pred_a, ds.aoa_deg))
    near = right_member_wrong_aoa & (d_aoa <= 20.0)
    n_err = int(wrong.sum())

    def share(mask: np.ndarray, base: np.ndarray) -> float:
        return float(mask.sum() / max(int(base.sum()), 1))

    fig = RealismFigures(
        pair_accuracy=float(1 - wrong.mean()),
        member_accuracy=float(1 - member_wrong.mean()),
        pair_accuracy_fsr_only=float((pred_fsr == y).mean()),
        errors=n_err,
        errors_neighbour_size=share(member_wrong & same_family, member_wrong),
        errors_symmetric_aoa=share(symmetric, wrong),
        errors_near_aoa=share(near, wrong),
        too_easy=bool(1 - wrong.mean() > TOO_EASY_PAIR_ACCURACY),
    )
    members = list(ds.meta.members)
    cm = confusion_matrix(true_m, pred_m, labels=members, normalize="true")
    f = new_figure(7, 6)
    ax = f.add_subplot(1, 1, 1)
    im = ax.imshow(cm, cmap="Blues", vmin=0, vmax=1)
    ax.set_xticks(range(len(members)), members, rotation=60, ha="right", fontsize=8)
    ax.set_yticks(range(len(members)), members, fontsize=8)
    for i in range(len(members)):
        for j in range(len(members)):
            if cm[i, j] >= 0.005:
                ax.text(
                    j,
                    i,
                    f"{100 * cm[i, j]:.0f}",
                    ha="center",
                    va="center",
                    fontsize=7,
                    color="white" if cm[i, j] > 0.5 else "black",
                )
    ax.set_xlabel("predicted member")
    ax.set_ylabel("true member")
    ax.set_title("single grasp, member part of the (member, AoA) prediction (%)")
    f.colorbar(im, ax=ax, fraction=0.046)
    save_figure(f, out / "member_confusion.png")
    write_text_atomic(out / "realism.json", json.dumps(asdict(fig), indent=2))
    verdict = (
        Markup(
            "<span class='warn'>Too easy: single-grasp (member, AoA) accuracy above {:.0f} %:"
            " revisit contact, compliance and noise.</span>"
        )
        if fig.too_easy
        else Markup("<span class='ok'>Not trivially separable</span> (threshold {:.0f} %).")
    ).format(100 * TOO_EASY_PAIR_ACCURACY)
    rows = [
        ("(member, AoA) accuracy, FSR + encoder", fig.pair_accuracy),
        ("(member, AoA) accuracy, FSR only", fig.pair_accuracy_fsr_only),
        ("member accuracy (from the pair prediction)", fig.member_accuracy),
        ("member errors between sizes of one shape family", fig.errors_neighbour_size),
        ("pair errors at a symmetric AoA of the right member", fig.errors_symmetric_aoa),
        ("pair errors within 20 deg of the right member's AoA", fig.errors_near_aoa),
    ]
    sections = [
        Section(
            "Single-grasp separability",
            [
                Markup(
                    "{} grasps, {} (member, AoA) classes, {} grasps each; k-NN (k = 5,"
                    " standardised inputs), {}-fold stratified cross-validation. {}"
                ).format(len(ds), len(np.unique(y)), ds.meta.grasps_per_aoa, folds, verdict)
            ],
            [(("figure", "value"), rows)],
            ["member_confusion.png"],
        )
    ]
    if ds.load is not None:  # collected with --load-test: the rule against the physics
        h = holding(ds)
        holding_map(h, out / "holding_map.png")
        write_text_atomic(out / "holding.json", json.dumps(h.as_dict(), indent=2))
        sections.append(holding_section(h, "holding_map.png"))
    write_report(out / "realism.html", f"Realism of set {ds.meta.target_set}", sections)
    return fig
