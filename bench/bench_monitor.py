"""The mission monitor: snapshot to screen (p50, p95) in headless Chromium at the mission's
tick rate (real time), and the mission's ticks per second with 5 viewers against none. The
monitor runs in a process of its own, as an operator runs it; the browsers share this
machine's cores with the mission. Prints its figures; asserts nothing.

    python bench/bench_monitor.py [--viewers 5] [--model M]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from monitor_harness import chromium, page_state, wait_until

from trusstouch.bt.missions import load_mission
from trusstouch.cli.compose import run_mission
from trusstouch.drivers.snapshot_publisher import SnapshotPublisher
from trusstouch.sim.collect import collect
from trusstouch.sim.gripper_description import load_gripper
from trusstouch.skills.catalogue import load_catalogue
from trusstouch.skills.dataset import load_dataset
from trusstouch.skills.model import TactileModel, train_model

SETTLE_S = 5.0
"""How long the browsers are left after their pages load, before the mission starts."""
MISSION = Path(__file__).resolve().parents[1] / "tests" / "data" / "short_tower_mission.yaml"


def _port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _model(path: Path | None, tmp: Path) -> TactileModel:
    if path is not None:
        return TactileModel.load(path)
    catalogue = load_catalogue()
    data = tmp / "set1.parquet"
    collect(
        catalogue,
        catalogue.target_set(1),
        load_gripper(),
        data,
        grasps_per_aoa=4,
        seed=7,
        workers=0,
        progress=False,
    )
    return train_model(load_dataset(data), n_trees=60, seed=0, n_jobs=1)


def _monitor(robot: str, endpoint: str, port: int) -> subprocess.Popen[bytes]:
    """``trusstouch monitor`` in a process of its own, as an operator runs it."""
    args = ["monitor", "--robot", robot, "--connect", endpoint, "--port", str(port)]
    process = subprocess.Popen([sys.executable, "-m", "trusstouch.cli.main", *args])
    url = f"http://127.0.0.1:{port}/"

    def up() -> bool:
        try:
            with urllib.request.urlopen(url, timeout=1):
                return True
        except OSError:
            return False

    wait_until(up, 60, why="the monitor's page")
    return process


def _run(model: TactileModel, viewers: int, pace: float) -> tuple[float, int, list[float]]:
    """Run the mission published to a monitor with ``viewers`` browsers open: wall seconds,
    ticks, and the browsers' snapshot-to-screen latencies."""
    endpoint = f"tcp/127.0.0.1:{_port()}"
    robot = f"bench-{time.monotonic_ns()}"
    port = _port()
    browsers = []
    with SnapshotPublisher(robot, listen=[endpoint]) as publisher:
        monitor = _monitor(robot, endpoint, port)
        try:
            browsers = [chromium(1280, 1000) for _ in range(viewers)]
            for b in browsers:
                b.get(f"http://127.0.0.1:{port}/")
            for b in browsers:
                wait_until(lambda b=b: page_state(b)["connection"] == "live", 30)
            time.sleep(SETTLE_S)  # the pages loaded: the browsers idle before the mission
            start = time.perf_counter()
            result = run_mission(load_mission(MISSION), model, [publisher], seed=0, pace=pace)
            wall = time.perf_counter() - start
            latencies: list[float] = []
            for b in browsers:
                wait_until(lambda b=b: page_state(b)["tick"] == result.ticks, 30)
                latencies += b.execute_script("return window.ttLatencies")
            return wall, result.ticks, latencies
        finally:
            for b in browsers:
                b.quit()
            monitor.terminate()
            monitor.wait(10)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--viewers", type=int, default=5)
    p.add_argument("--model", type=Path)
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        model = _model(args.model, Path(tmp))
        _, ticks, lat = _run(model, 1, pace=1.0)
        ms = 1000 * np.asarray(lat)
        print(
            f"snapshot to screen, 1 viewer, real time ({ticks} ticks, {len(ms)} frames): "
            f"p50 {np.percentile(ms, 50):.1f} ms, p95 {np.percentile(ms, 95):.1f} ms, "
            f"max {ms.max():.1f} ms (target p95 <= 100 ms)"
        )
        rates: dict[int, list[float]] = {0: [], args.viewers: []}
        for _ in range(args.repeats):
            for n in rates:
                wall, ticks, _ = _run(model, n, pace=0.0)
                rates[n].append(ticks / wall)
        none, many = np.median(rates[0]), np.median(rates[args.viewers])
        print(
            f"mission ticks/s at full speed: {none:.0f} with no viewer, {many:.0f} with "
            f"{args.viewers} viewers (ratio {many / none:.3f}; target >= 0.95; medians of "
            f"{args.repeats})"
        )


if __name__ == "__main__":
    main()
