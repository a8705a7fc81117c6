"""A behaviour tree drawn with matplotlib (PNG or SVG), without Graphviz: an outline, one
row a node, indented by depth, with elbow connectors that never cross. A subtree that
repeats one drawn above (the same kinds and names all the way down, e.g. the Recognise-beam
subtree of every climbing step) is drawn once; later it is one row naming that row."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import py_trees

from trusstouch.reports.figures import new_figure, save_figure

SYMBOLS = {
    py_trees.composites.Sequence: "→",
    py_trees.composites.Selector: "?",
    py_trees.composites.Parallel: "⇉",
}
COLOURS = {"→": "#f5b041", "?": "#5dade2", "⇉": "#af7ac5", "◇": "#d5dbdb", "": "#abebc6"}
INDENT = 0.28
"""Inches a level of the tree is indented."""
ROW_IN = 0.24
"""Inches a row takes."""


def _symbol(node: py_trees.behaviour.Behaviour) -> str:
    for cls, sym in SYMBOLS.items():
        if isinstance(node, cls):
            return sym
    return "◇" if isinstance(node, py_trees.decorators.Decorator) else ""


@dataclass(frozen=True)
class _Row:
    depth: int
    label: str
    symbol: str
    parent: int | None
    """The row of the node's parent."""


def outline(root: py_trees.behaviour.Behaviour) -> list[_Row]:
    """The rows of the drawing, repeated subtrees folded into a reference."""
    shapes: dict[int, tuple[object, ...]] = {}

    def shape(node: py_trees.behaviour.Behaviour) -> tuple[object, ...]:
        if id(node) not in shapes:
            shapes[id(node)] = (type(node), node.name, *(shape(c) for c in node.children))
        return shapes[id(node)]

    rows: list[_Row] = []
    drawn: dict[tuple[object, ...], int] = {}

    def walk(node: py_trees.behaviour.Behaviour, depth: int, parent: int | None) -> None:
        label = f"{_symbol(node)} {node.name}".strip()
        key = shape(node)
        if node.children and key in drawn:
            rows.append(_Row(depth, f"{label}  (as row {drawn[key] + 1})", "◇", parent))
            return
        row = len(rows)
        if node.children:
            drawn[key] = row
        rows.append(_Row(depth, label, _symbol(node), parent))
        for child in node.children:
            walk(child, depth + 1, row)

    walk(root, 0, None)
    return rows


def draw_tree(root: py_trees.behaviour.Behaviour, path: str | Path) -> Path:
    """The tree as an outline with its rows numbered (see the module); .png or .svg by
    the suffix."""
    rows = outline(root)
    depth = max(r.depth for r in rows)
    longest = max(len(r.label) for r in rows)
    gutter = 0.1 + 0.06 * len(str(len(rows)))
    width = gutter + INDENT * depth + 0.075 * longest + 0.6
    fig = new_figure(width, ROW_IN * len(rows) + 0.3)
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    for k, r in enumerate(rows):
        x = gutter + INDENT * r.depth
        ax.text(gutter - 0.08, -k, str(k + 1), ha="right", va="center", fontsize=6, color="0.5")
        if r.parent is not None:
            px = gutter + INDENT * rows[r.parent].depth + INDENT / 3
            ax.plot([px, px, x], [-r.parent - 0.3, -k, -k], color="0.55", lw=0.7, zorder=1)
        ax.text(
            x,
            -k,
            r.label,
            ha="left",
            va="center",
            fontsize=7,
            zorder=2,
            bbox={"boxstyle": "round,pad=0.25", "fc": COLOURS[r.symbol], "ec": "0.3", "lw": 0.5},
        )
    ax.set_xlim(0.0, width)
    ax.set_ylim(-len(rows) + 0.4, 0.6)
    ax.axis("off")
    return save_figure(fig, path)
