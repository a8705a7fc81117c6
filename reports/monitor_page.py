"""The mission monitor's page: one HTML file with its style and script inlined (nothing
fetched at run time), served live by ``trusstouch monitor`` or written as a static replay
of a run log that any browser opens from disk."""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import Any

from markupsafe import escape

from trusstouch.skills.files import write_text_atomic

ASSETS = "trusstouch.reports.monitor"


def _asset(name: str) -> str:
    return resources.files(ASSETS).joinpath(name).read_text()


def _script_json(element_id: str, data: Any) -> str:
    """``data`` in a JSON script element (``</`` escaped, so no text can end the element)."""
    text = json.dumps(data, separators=(",", ":")).replace("</", "<\\/")
    return f'<script id="{element_id}" type="application/json">{text}</script>'


def page_html(mode: str, entries: list[dict[str, Any]] | None = None) -> str:
    """The page: ``mode`` "live" or "replay" (entries come from the server's WebSocket) or
    "static" (``entries`` embedded: a replay without a server)."""
    if mode not in ("live", "replay", "static"):
        raise ValueError(f"monitor page mode {mode!r}")
    data = _script_json("tt-config", {"mode": mode})
    if mode == "static":
        data += _script_json("tt-entries", entries or [])
    return (
        _asset("index.html")
        .replace("/*TT-CSS*/", _asset("monitor.css"))
        .replace("<!--TT-DATA-->", data)
        .replace("/*TT-JS*/", _asset("monitor.js").replace("</", "<\\/"))
    )


def write_replay(entries: list[dict[str, Any]], out: str | Path, title: str) -> Path:
    """A static replay page of a run log's entries (time slider, play and pause)."""
    html = page_html("static", entries).replace(
        "<title>trusstouch monitor</title>", f"<title>{escape(title)}</title>"
    )
    write_text_atomic(out, html)
    return Path(out)
