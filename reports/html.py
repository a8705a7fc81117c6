"""A small HTML report: headings, paragraphs, tables and figures.

Every text is escaped: a paragraph with markup of the report's own (a link, a code span) is
a :class:`markupsafe.Markup`, built with ``Markup(...).format(...)`` so that the values put
into it are escaped too."""

from __future__ import annotations

import html
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from markupsafe import Markup, escape

from trusstouch.skills.files import write_text_atomic

STYLE = """
body { font-family: system-ui, sans-serif; max-width: 1100px; margin: 2em auto; color: #222; }
table { border-collapse: collapse; margin: 1em 0; }
td, th { border: 1px solid #bbb; padding: 4px 10px; text-align: right; }
th { background: #eee; } td:first-child, th:first-child { text-align: left; }
img { max-width: 100%; border: 1px solid #ddd; margin: 0.5em 0; }
.warn { color: #a30; font-weight: bold; } .ok { color: #070; font-weight: bold; }
tr.fail td { background: #fde8e8; color: #a30; font-weight: bold; }
tr.fail td:last-child { text-align: left; }
"""


@dataclass(frozen=True)
class Row:
    """A table row set apart by ``css`` (a class of :data:`STYLE`, e.g. ``fail``); its
    last cell spans the columns the row leaves."""

    cells: Sequence[object]
    css: str


@dataclass
class Section:
    heading: str
    paragraphs: list[str | Markup] = field(default_factory=list)
    """Plain text (escaped), or :class:`markupsafe.Markup`."""
    tables: list[tuple[Sequence[str], Sequence[Sequence[object] | Row]]] = field(
        default_factory=list
    )
    images: list[str] = field(default_factory=list)
    """Paths relative to the report's folder."""


def _cell(v: object) -> str:
    if isinstance(v, float):
        return f"{v:.3f}"
    return html.escape(str(v))


def _row(row: Sequence[object] | Row, columns: int) -> str:
    if not isinstance(row, Row):
        return "<tr>" + "".join(f"<td>{_cell(c)}</td>" for c in row) + "</tr>"
    *cells, last = row.cells
    span = max(1, columns - len(cells))
    return (
        f"<tr class='{html.escape(row.css)}'>"
        + "".join(f"<td>{_cell(c)}</td>" for c in cells)
        + f"<td colspan='{span}'>{_cell(last)}</td></tr>"
    )


def render(title: str, sections: Sequence[Section]) -> str:
    out = [
        f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}"
        f"</title><style>{STYLE}</style></head><body><h1>{html.escape(title)}</h1>"
    ]
    for s in sections:
        out.append(f"<h2>{html.escape(s.heading)}</h2>")
        out += [f"<p>{escape(p)}</p>" for p in s.paragraphs]
        for header, rows in s.tables:
            out.append(
                "<table><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in header) + "</tr>"
            )
            out += [_row(r, len(header)) for r in rows]
            out.append("</table>")
        out += [f"<img src='{html.escape(i)}' alt='{html.escape(i)}'>" for i in s.images]
    out.append("</body></html>")
    return "\n".join(out)


def write_report(path: str | Path, title: str, sections: Sequence[Section]) -> Path:
    """Write the report atomically; figures are expected beside it."""
    write_text_atomic(path, render(title, sections))
    return Path(path)
