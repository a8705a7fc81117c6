"""What the monitor's tests and its benchmark share: the monitor server in a thread of its
own, headless Chromium (Debian's chromium and chromium-driver) driven by selenium, and a
zenoh router in a process that can be killed and started again."""

from __future__ import annotations

import asyncio
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from selenium import webdriver
from selenium.webdriver.chrome.options import Options
from selenium.webdriver.chrome.service import Service

from trusstouch.drivers.monitor import Feed, serve

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
ARTIFACTS = Path(__file__).resolve().parents[1] / "test-artifacts"


class MonitorThread:
    """``trusstouch monitor`` serving ``feed`` on ``port``, in a thread, until closed."""

    def __init__(
        self, feed: Feed, port: int, robot: str | None = None, connect: Sequence[str] = ()
    ) -> None:
        self.url = f"http://127.0.0.1:{port}/"
        self.loop = asyncio.new_event_loop()
        self.ready = threading.Event()
        self.error: BaseException | None = None
        self._stop: asyncio.Event | None = None

        async def main() -> None:
            self._stop = asyncio.Event()
            started = asyncio.Event()
            task = asyncio.create_task(
                serve(feed, port=port, robot=robot, connect=connect, ready=started, stop=self._stop)
            )
            await asyncio.wait(
                [task, asyncio.create_task(started.wait())], return_when="FIRST_COMPLETED"
            )
            self.ready.set()
            await task

        def run() -> None:
            try:
                self.loop.run_until_complete(main())
            except BaseException as e:  # reported by the test that started it
                self.error = e
                self.ready.set()

        self.thread = threading.Thread(target=run, daemon=True)
        self.thread.start()
        self.ready.wait(30)
        if self.error is not None:
            raise self.error

    def close(self) -> None:
        if self._stop is not None:
            self.loop.call_soon_threadsafe(self._stop.set)
        self.thread.join(10)


def chromium(width: int = 1280, height: int = 1400) -> webdriver.Chrome:
    """A headless Chromium."""
    options = Options()
    options.binary_location = CHROMIUM
    for arg in (
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        f"--window-size={width},{height}",
    ):
        options.add_argument(arg)
    return webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)


def page_state(browser: webdriver.Chrome) -> dict[str, Any]:
    """What the page shows now, read from its elements."""
    state: dict[str, Any] = browser.execute_script(
        """
        const rows = [...document.querySelectorAll('#recognitions tr')]
            .map(r => [...r.cells].map(c => c.textContent));
        const nodes = {};
        for (const li of document.querySelectorAll('#tree li[data-id]')) {
          nodes[li.dataset.id] = li.dataset.status;
        }
        return {
          tick: Number(document.getElementById('tick').dataset.tick ?? -1),
          connection: document.getElementById('connection').dataset.state,
          recognitions: rows, nodes: nodes,
          grasps: Number(document.getElementById('heatmap').dataset.grasps ?? 0),
          fsr: document.getElementById('pads').dataset.fsr ?? '',
          grippers: document.querySelectorAll('#safety .gripper').length,
          rendered: window.ttRendered, latencies: window.ttLatencies.length,
        };
        """
    )
    return state


def wait_until(
    what: Callable[[], Any], timeout_s: float, every_s: float = 0.1, why: str = "condition"
) -> Any:
    """Poll ``what`` until it gives something true; fail with ``why`` after the timeout."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        got = what()
        if got:
            return got
        time.sleep(every_s)
    raise AssertionError(f"timed out after {timeout_s:.0f} s waiting for {why}")


class Router:
    """A zenoh router in its own process, listening on ``endpoint``."""

    def __init__(self, endpoint: str) -> None:
        self.endpoint = endpoint
        self.process: subprocess.Popen[bytes] | None = None

    def start(self) -> None:
        code = (
            "import time; from trusstouch.drivers.session import open_session; "
            f"s = open_session('router', listen=[{self.endpoint!r}]); time.sleep(3600)"
        )
        self.process = subprocess.Popen([sys.executable, "-c", code])

    def kill(self) -> None:
        if self.process is not None:
            self.process.kill()
            self.process.wait(10)
            self.process = None
