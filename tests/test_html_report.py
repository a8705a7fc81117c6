"""The HTML reports escape every text they are given; only the report's own markup
(``markupsafe.Markup``) goes in as it is."""

from __future__ import annotations

from pathlib import Path

from markupsafe import Markup

from trusstouch.reports.html import Row, Section, render, write_report

HOSTILE = "<script>alert('x')</script> & <b>"


def test_text_is_escaped_and_markup_is_kept(tmp_path: Path) -> None:
    page = render(
        HOSTILE,
        [
            Section(
                HOSTILE,
                [HOSTILE, Markup("file <code>{}</code>").format(HOSTILE)],
                tables=[((HOSTILE,), [[HOSTILE], Row([HOSTILE], "fail")])],
                images=[HOSTILE],
            )
        ],
    )
    assert "<script>" not in page
    assert "<b>" not in page
    # <title> and <h1>, the heading, two paragraphs, the header, two cells, src and alt
    assert page.count("&lt;script&gt;") == 10
    assert "file <code>&lt;script&gt;" in page  # the report's own markup, its value escaped
    out = write_report(tmp_path / "r.html", "t", [Section("s", ["a < b"])])
    assert "<p>a &lt; b</p>" in out.read_text()
