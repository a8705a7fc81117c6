"""The mission monitor in a real browser (headless Chromium): a replay with its slider and
play button, the static replay page, and a live mission watched by two viewers over zenoh,
one of them joining mid-mission, then a router restart survived."""

from __future__ import annotations

import re
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from monitor_harness import ARTIFACTS, MonitorThread, Router, chromium, page_state, wait_until
from selenium import webdriver
from test_zenoh_drivers import _free_port

from trusstouch.bt.missions import load_mission
from trusstouch.bt.runner import jsonl_sink, read_log
from trusstouch.cli.compose import run_mission
from trusstouch.drivers.monitor import Feed, replay_feed
from trusstouch.reports.monitor_page import write_replay
from trusstouch.skills.model import TactileModel

MISSION = Path(__file__).parent / "data" / "short_tower_mission.yaml"


@pytest.fixture(scope="module")
def run_log(small_model: TactileModel, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The run log of the two-member tower mission on the embedded simulator."""
    path = tmp_path_factory.mktemp("monitor") / "run.jsonl"
    with open(path, "w") as log:
        result = run_mission(load_mission(MISSION), small_model, [jsonl_sink(log)], seed=0)
    assert result.status == "SUCCESS", result.reason
    return path


@pytest.fixture
def browser() -> Iterator[webdriver.Chrome]:
    b = chromium()
    yield b
    b.quit()


def _shot(browser: webdriver.Chrome, name: str) -> None:
    ARTIFACTS.mkdir(exist_ok=True)
    browser.save_screenshot(str(ARTIFACTS / f"{name}.png"))


def _final(log: Path) -> tuple[int, list[tuple[str, str]]]:
    entries = read_log(log)
    steps = next(e["steps"] for e in reversed(entries) if "steps" in e)
    return entries[-1]["tick"], [(s["member"], s["recognised"]) for s in steps]


def test_a_replay_plays_in_tick_order_and_shows_every_panel(
    run_log: Path, browser: webdriver.Chrome
) -> None:
    monitor = MonitorThread(replay_feed(run_log), _free_port())
    try:
        browser.get(monitor.url)
        first = wait_until(lambda: page_state(browser)["rendered"] and page_state(browser), 20)
        assert first["tick"] == 0
        assert first["connection"] == "replay"
        assert first["nodes"]  # the tree is drawn
        browser.find_element("id", "speed").send_keys("50")
        browser.find_element("id", "play").click()
        last_tick, steps = _final(run_log)
        ticks = []

        def played() -> bool:
            ticks.append(page_state(browser)["tick"])
            return ticks[-1] == last_tick

        wait_until(played, 60, 0.05, "the replay to reach its last tick")
        assert ticks == sorted(ticks)  # in tick order
        assert len(set(ticks)) > 3
        end = page_state(browser)
        assert [(r[0], r[2]) for r in end["recognitions"]] == steps
        assert all(r[1] == r[2] for r in end["recognitions"])  # truth beside recognised
        assert end["grasps"] >= 1
        assert len(end["fsr"].split(",")) == 12
        assert end["grippers"] == 2
        assert set(end["nodes"].values()) >= {"SUCCESS"}
        _shot(browser, "monitor-replay")
        # The slider goes back: the first tick's state again.
        browser.execute_script(
            "const s = document.getElementById('slider'); s.value = 0;"
            "s.dispatchEvent(new Event('input'));"
        )
        wait_until(lambda: page_state(browser)["tick"] == 0, 5)
    finally:
        monitor.close()


def test_the_static_replay_opens_from_disk(run_log: Path, browser: webdriver.Chrome) -> None:
    page = write_replay(read_log(run_log), run_log.with_suffix(".html"), "replay")
    browser.get(page.as_uri())
    wait_until(lambda: page_state(browser)["rendered"], 20)
    browser.execute_script(
        "const s = document.getElementById('slider'); s.value = s.max;"
        "s.dispatchEvent(new Event('input'));"
    )
    last_tick, steps = _final(run_log)
    end = wait_until(lambda: (s := page_state(browser))["tick"] == last_tick and s, 10)
    assert [(r[0], r[2]) for r in end["recognitions"]] == steps
    _shot(browser, "monitor-static-replay")


def _mission(model: Path, endpoint: str, listen: bool, pace: float) -> subprocess.Popen[str]:
    where = ["--listen" if listen else "--connect", endpoint]
    args = ["mission", "run", str(MISSION), "--model", str(model), "--publish", *where]
    args += ["--robot", "tower-bot", "--pace", str(pace), "--wait-viewer", "30"]
    return subprocess.Popen(
        [sys.executable, "-m", "trusstouch.cli.main", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def test_two_viewers_watch_a_live_mission_one_joining_late(
    small_model: TactileModel, tmp_path: Path
) -> None:
    model = small_model.save(tmp_path / "set1.model")
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    mission = _mission(model, endpoint, listen=True, pace=0.5)
    early, late = chromium(), chromium()
    feed = Feed("tower-bot: live", "live", "waiting")
    monitor = MonitorThread(feed, _free_port(), robot="tower-bot", connect=[endpoint])
    try:
        early.get(monitor.url)
        ticks: list[int] = []

        def first_recognition() -> bool:
            s = page_state(early)
            ticks.append(s["tick"])
            return bool(s["recognitions"])

        wait_until(first_recognition, 120, 0.05, "the first recognition in the first viewer")
        assert page_state(early)["connection"] == "live"
        late.get(monitor.url)  # joins mid-mission: gets the whole state so far
        joined = wait_until(lambda: (s := page_state(late))["recognitions"] and s, 20)
        assert joined["nodes"]
        assert joined["recognitions"][0] == page_state(early)["recognitions"][0]
        _shot(late, "monitor-live-late-viewer")
        out, _ = mission.communicate(timeout=180)
        assert mission.returncode == 0, out
        final = wait_until(
            lambda: (
                (a := page_state(early))["recognitions"] == page_state(late)["recognitions"]
                and len(a["recognitions"]) == 2
                and a["tick"] == page_state(late)["tick"]
                and a
            ),
            30,
            why="both viewers at the mission's end",
        )
        ticks.append(final["tick"])
        assert ticks == sorted(ticks)  # statuses came in tick order
        assert final["tick"] == int(re.search(r"after (\d+) ticks", out).group(1))
        assert page_state(late)["nodes"] == final["nodes"]
        _shot(early, "monitor-live")
    finally:
        mission.kill()
        monitor.close()
        early.quit()
        late.quit()


@pytest.mark.slow
def test_a_router_restart_shows_reconnecting_then_catches_up(
    small_model: TactileModel, tmp_path: Path
) -> None:
    model = small_model.save(tmp_path / "set1.model")
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    router = Router(endpoint)
    router.start()
    feed = Feed("tower-bot: live", "live", "waiting")
    monitor = MonitorThread(feed, _free_port(), robot="tower-bot", connect=[endpoint])
    mission = _mission(model, endpoint, listen=False, pace=1.0)
    browser = chromium()
    try:
        browser.get(monitor.url)
        wait_until(lambda: page_state(browser)["tick"] > 0, 120, why="the mission's first ticks")
        router.kill()
        wait_until(lambda: page_state(browser)["connection"] == "reconnecting", 20)
        _shot(browser, "monitor-reconnecting")
        router.start()
        wait_until(lambda: page_state(browser)["connection"] == "live", 60, why="live again")
        out, _ = mission.communicate(timeout=240)
        assert mission.returncode == 0, out
        assert "SUCCESS" in out
        wait_until(
            lambda: len(page_state(browser)["recognitions"]) == 2, 60, why="both recognitions"
        )
    finally:
        mission.kill()
        router.kill()
        monitor.close()
        browser.quit()
