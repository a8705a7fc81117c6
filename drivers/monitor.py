"""``trusstouch monitor``: a live web page of a running mission, for an operator at the
tower's foot and for a mission author debugging a tree.

A :class:`Feed` holds the run log's entries so far: live, from a robot's zenoh snapshots
(the history queryable first, so a monitor that starts mid-mission has the whole state, then
the snapshot stream; the publisher's liveliness token tells live from reconnecting), or a
JSONL log for a replay. aiohttp serves the page and one WebSocket per viewer. A viewer gets
every entry so far when it joins, then whatever came since its last send, in one message:
a slow browser jumps to the newest state and never holds up the feed or the mission.
"""

from __future__ import annotations

import asyncio
import json
import logging
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import zenoh
from aiohttp import WSMsgType, web

from trusstouch.bt.runner import read_log
from trusstouch.drivers.keys import skill_alive, skill_history, skill_snapshot
from trusstouch.drivers.session import TlsFiles, open_session
from trusstouch.reports.monitor_page import page_html
from trusstouch.skills.errors import InputError

log = logging.getLogger(__name__)

DEFAULT_PORT = 8765
RETRY_S = 1.0
"""How often a live monitor tries its endpoints until one answers."""


class Feed:
    """The entries of one mission and the source's state ("live", "reconnecting",
    "waiting" for a mission, or "replay"); viewers wait on :attr:`changed`."""

    def __init__(self, title: str, mode: str, status: str) -> None:
        self.title, self.mode, self.status = title, mode, status
        self.entries: list[dict[str, Any]] = []
        self.changed = asyncio.Condition()
        self.generation = 0
        """Bumped when the entries are replaced (a new mission, a history after an outage)."""

    async def add(self, entry: dict[str, Any]) -> None:
        async with self.changed:
            self.entries.append(entry)
            self.changed.notify_all()

    async def replace(self, entries: list[dict[str, Any]]) -> None:
        async with self.changed:
            self.entries = entries
            self.generation += 1
            self.changed.notify_all()

    async def set_status(self, status: str) -> None:
        async with self.changed:
            self.status = status
            self.changed.notify_all()


FEED: web.AppKey[Feed] = web.AppKey("feed", Feed)
VIEWERS: web.AppKey[set[web.WebSocketResponse]] = web.AppKey("viewers")


class ZenohSource:
    """Feeds a :class:`Feed` from a robot's snapshots over zenoh, as a client of the robot's
    router (or of the robot). The session is opened once an endpoint answers, retrying
    every second, so the monitor may start first; a router restart is survived, seen as
    "reconnecting" until the mission's token is back."""

    def __init__(
        self,
        feed: Feed,
        loop: asyncio.AbstractEventLoop,
        robot: str,
        connect: Sequence[str],
        tls: TlsFiles | None = None,
    ) -> None:
        if not connect:
            raise InputError("a live monitor needs --connect ENDPOINT: the robot's router")
        self.feed, self.loop, self.robot = feed, loop, robot
        self.connect, self.tls = list(connect), tls
        self.session: zenoh.Session | None = None
        self._undeclare: list[Any] = []
        self._stop = threading.Event()
        self._opener = threading.Thread(target=self._open, name="monitor zenoh", daemon=True)
        self._opener.start()

    def _open(self) -> None:
        while not self._stop.is_set():
            try:
                session = open_session("client", connect=self.connect, tls=self.tls)
            except ConnectionError as e:
                log.debug("monitor: %s; trying again", e)
                self._stop.wait(RETRY_S)
                continue
            self._undeclare = [
                session.declare_subscriber(skill_snapshot(self.robot), self._sample),
                session.liveliness().declare_subscriber(
                    skill_alive(self.robot), self._liveliness, history=True
                ),
            ]
            self.session = session
            return

    def _call(self, coroutine: Any) -> None:
        asyncio.run_coroutine_threadsafe(coroutine, self.loop)

    def _sample(self, sample: zenoh.Sample) -> None:
        try:
            entry = json.loads(sample.payload.to_bytes())
        except (UnicodeDecodeError, json.JSONDecodeError) as e:
            log.warning("snapshot on %s is not JSON: %s", sample.key_expr, e)
            return
        if isinstance(entry, dict):
            self._call(self.feed.add(entry))

    def _liveliness(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            self._call(self._catch_up())
        else:
            self._call(self.feed.set_status("reconnecting"))

    async def _catch_up(self) -> None:
        """The mission's whole history (it may have run on while we were cut off)."""
        history = await asyncio.to_thread(self._history)
        if history is not None:
            await self.feed.replace(history)
        await self.feed.set_status("live")

    def _history(self) -> list[dict[str, Any]] | None:
        if self.session is None:
            return None
        for reply in self.session.get(skill_history(self.robot), timeout=5.0):
            if reply.ok is not None:
                entries = json.loads(reply.ok.payload.to_bytes())
                return [e for e in entries if isinstance(e, dict)]
        return None

    def close(self) -> None:
        self._stop.set()
        self._opener.join()
        for declared in self._undeclare:
            declared.undeclare()
        if self.session is not None:
            self.session.close()


def replay_feed(path: Path) -> Feed:
    """A feed of a JSONL run log, for the page's time slider."""
    entries = read_log(path)
    if not entries:
        raise InputError(f"{path}: no entries to replay")
    feed = Feed(f"replay of {path.name}", "replay", "replay")
    feed.entries = entries
    return feed


class _Cursor:
    """How far one viewer has been sent: entries, the feed's generation and status."""

    def __init__(self) -> None:
        self.sent, self.generation, self.status = 0, -1, ""

    def behind(self, feed: Feed) -> bool:
        return (
            len(feed.entries) > self.sent
            or feed.generation != self.generation
            or feed.status != self.status
        )

    def next_message(self, feed: Feed) -> dict[str, Any]:
        """What the viewer lacks, in one message (call with the feed's lock held)."""
        if feed.generation != self.generation:
            msg: dict[str, Any] = {"kind": "reset", "title": feed.title, "mode": feed.mode}
            msg["entries"] = list(feed.entries)
        else:
            msg = {"kind": "entries", "entries": feed.entries[self.sent :]}
        self.sent, self.generation, self.status = len(feed.entries), feed.generation, feed.status
        msg["status"] = feed.status
        return msg


async def _viewer(request: web.Request) -> web.WebSocketResponse:
    feed = request.app[FEED]
    ws = web.WebSocketResponse(heartbeat=10.0)
    await ws.prepare(request)
    request.app[VIEWERS].add(ws)
    reader = asyncio.create_task(_drain(ws, feed))
    cursor = _Cursor()
    try:
        while not ws.closed:
            async with feed.changed:
                await feed.changed.wait_for(lambda: ws.closed or cursor.behind(feed))
                if ws.closed:
                    break
                msg = cursor.next_message(feed)
            await ws.send_json(msg)  # a slow viewer waits here, alone
    except ConnectionError:
        pass  # the viewer went away mid-send
    finally:
        reader.cancel()
        request.app[VIEWERS].discard(ws)
    return ws


async def _drain(ws: web.WebSocketResponse, feed: Feed) -> None:
    """Read (and ignore) what the browser sends, so that a close is noticed at once."""
    async for msg in ws:
        if msg.type == WSMsgType.ERROR:
            break
    async with feed.changed:
        feed.changed.notify_all()


def make_app(feed: Feed) -> web.Application:
    """The monitor's web application: ``/`` the page, ``/ws`` the viewers' socket."""
    app = web.Application()
    app[FEED] = feed
    app[VIEWERS] = set()
    page = page_html(feed.mode)

    async def index(request: web.Request) -> web.Response:
        return web.Response(text=page, content_type="text/html")

    async def wake(app: web.Application) -> None:  # closing sockets end their waits
        async with feed.changed:
            feed.changed.notify_all()

    app.router.add_get("/", index)
    app.router.add_get("/ws", _viewer)
    app.on_shutdown.append(wake)
    return app


async def serve(
    feed: Feed,
    host: str = "127.0.0.1",
    port: int = DEFAULT_PORT,
    robot: str | None = None,
    connect: Sequence[str] = (),
    tls: TlsFiles | None = None,
    ready: asyncio.Event | None = None,
    stop: asyncio.Event | None = None,
) -> None:
    """Serve ``feed`` (fed from zenoh when ``robot`` is given) until ``stop`` is set."""
    app = make_app(feed)
    runner = web.AppRunner(app)
    await runner.setup()
    source = None
    try:
        site = web.TCPSite(runner, host, port)
        try:
            await site.start()
        except OSError as e:
            raise InputError(f"monitor on {host}:{port}: {e.strerror}") from None
        if robot is not None:
            source = ZenohSource(feed, asyncio.get_running_loop(), robot, connect, tls)
        log.info("monitor on http://%s:%d/ (%s)", host, port, feed.title)
        if ready is not None:
            ready.set()
        await (stop or asyncio.Event()).wait()
    finally:
        if source is not None:
            source.close()
        viewers: set[web.WebSocketResponse] = app[VIEWERS]
        for ws in list(viewers):
            await ws.close()
        await runner.cleanup()
