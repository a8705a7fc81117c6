"""Datasets from a gripper on a rig, over real zenoh sessions on loopback: `serve sim` as
the rig and as the gripper, the serial bridge with the firmware emulator as the gripper, a
collection killed midway and resumed, injected faults retried and counted, the operator
prompt driven through a pseudo-terminal; then comparing, training and studying on it."""

from __future__ import annotations

import json
import os
import pty
import re
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest
from PIL import Image

from trusstouch.cli.main import main
from trusstouch.drivers.firmware_emulator import FirmwareEmulator
from trusstouch.drivers.gripper_client import ZenohGripper
from trusstouch.drivers.rig_client import ZenohRig
from trusstouch.drivers.rig_collection import RigCollectionResult, rig_collect
from trusstouch.drivers.serial_node import SerialBridgeNode
from trusstouch.drivers.session import open_session
from trusstouch.drivers.sim_node import SimNode
from trusstouch.sim.grasp import GraspWorld
from trusstouch.sim.gripper_description import GripperDescription
from trusstouch.sim.sim_gripper import SimMember
from trusstouch.skills.catalogue import Catalogue, load_catalogue
from trusstouch.skills.dataset import (
    DatasetError,
    RigSource,
    combine,
    load_dataset,
)
from trusstouch.skills.errors import InputError
from trusstouch.skills.model import TactileModel, train_model
from trusstouch.studies.recognition_study import run_recognition_study

MEMBERS = ("L50x50x5", "T50x50x6")


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _source(mode: str = "turntable", retries: int = 3) -> RigSource:
    return RigSource(
        gripper_serial="G6-0042",
        rig="bench",
        aoa_mode=mode,  # type: ignore[arg-type]
        driver="sim-robot/g0",
        notes="flange of the T slightly bent",
        retries=retries,
    )


def _collect_on_sim(
    catalogue: Catalogue,
    gripper: GripperDescription,
    out: Path,
    members: tuple[str, ...],
    grasps: int,
    faults: dict[str, float] | None = None,
    retries: int = 3,
) -> RigCollectionResult:
    """A collection against a simulator node (router) from a client session."""
    endpoint = f"tcp/127.0.0.1:{_port()}"
    start = [SimMember(catalogue.member("IPE80"), 0.0)]
    with (
        open_session("router", listen=[endpoint]) as node_session,
        SimNode(node_session, start, rig="bench", seed=3, faults=faults),
        open_session("client", connect=[endpoint]) as session,
    ):
        rig = ZenohRig("bench", session)
        rig.wait_alive()
        return rig_collect(
            catalogue,
            catalogue.target_set(1),
            gripper,
            ZenohGripper("sim-robot", "g0", session=session),
            rig,
            out,
            grasps,
            _source(retries=retries),
            members=members,
            progress=False,
        )


@pytest.fixture(scope="module")
def rig_dataset(
    tmp_path_factory: pytest.TempPathFactory, catalogue: Catalogue, gripper: GripperDescription
) -> Path:
    """Two members of set 1 on the simulator as a rig, 2 grasps a pair, no faults."""
    out = tmp_path_factory.mktemp("rig") / "bench.parquet"
    r = _collect_on_sim(catalogue, gripper, out, MEMBERS, 2)
    assert (r.stored, r.skipped, r.faulty_tries) == (144, 0, 0)
    return out


def test_a_rig_dataset_records_its_source_and_is_what_the_gripper_read(
    rig_dataset: Path, small_model: TactileModel
) -> None:
    ds = load_dataset(rig_dataset)
    assert isinstance(ds.meta.source, RigSource)
    assert ds.meta.source.gripper_serial == "G6-0042"
    assert ds.meta.source.rig == "bench"
    assert ds.meta.members == MEMBERS
    assert ds.meta.skipped == ()
    assert len(ds) == 2 * 36 * 2
    assert np.all(ds.true_aoa_deg == ds.aoa_deg)
    # The rig turned the member: a model trained on the simulator's own set-1 data
    # recognises the member of most single grasps (by chance it would be 1 in 4).
    best = [
        small_model.class_member[np.argmax(v)]
        for v in small_model.forest.predict_proba(ds.features(encoder=small_model.use_encoder))
    ]
    assert np.mean(np.asarray(best) == ds.member) > 0.8


def test_faults_are_retried_counted_and_never_stored(
    tmp_path: Path, catalogue: Catalogue, gripper: GripperDescription
) -> None:
    out = tmp_path / "faulty.parquet"
    faults = {"error": 0.2, "out_of_range": 0.1, "nan": 0.1}
    r = _collect_on_sim(catalogue, gripper, out, MEMBERS[:1], 2, faults, retries=1)
    ds = load_dataset(out)  # validation passes: no faulty reading was stored
    assert r.stored == len(ds)
    assert r.stored + r.skipped == 72
    assert r.skipped == len(ds.meta.skipped) > 0
    assert r.faulty_tries >= 2 * r.skipped  # a skipped grasp was tried twice
    reasons = {k.reason.split(":")[0] for k in ds.meta.skipped}
    assert reasons <= {"the node reported fault", "readings failed validation"}
    stored = set(zip(ds.aoa_deg.tolist(), ds.grasp.tolist(), strict=True))
    for k in ds.meta.skipped:
        assert k.attempts == 2
        assert (float(np.float32(k.aoa_deg)), k.grasp) not in stored


class Served:
    """`trusstouch serve sim` in a subprocess (a router on a loopback port)."""

    def __init__(self, *extra: str) -> None:
        self.endpoint = f"tcp/127.0.0.1:{_port()}"
        cmd = [sys.executable, "-m", "trusstouch.cli.main", "serve", "sim"]
        self.proc = subprocess.Popen(
            [*cmd, "--listen", self.endpoint, "--rig", "bench", *extra],
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
        )
        assert self.proc.stdout is not None
        assert b"serving" in self.proc.stdout.readline()

    def stop(self) -> None:
        self.proc.send_signal(signal.SIGTERM)
        self.proc.communicate(timeout=20)


@pytest.fixture
def served() -> Iterator[Served]:
    node = Served()
    yield node
    node.stop()


def _rig_collect_cmd(endpoint: str, out: Path, *extra: str) -> list[str]:
    return [
        sys.executable, "-m", "trusstouch.cli.main", "rig", "collect",
        "--driver", endpoint, "--robot", "sim-robot", "--set", "1", "--members", MEMBERS[0],
        "--grasps-per-aoa", "1", "--out", str(out), "--gripper-serial", "G6-0042", *extra,
    ]  # fmt: skip


def test_a_killed_collection_resumes_with_nothing_lost_or_duplicated(
    tmp_path: Path, served: Served
) -> None:
    out = tmp_path / "killed.parquet"
    parts = tmp_path / "killed.parquet.parts"
    cmd = _rig_collect_cmd(served.endpoint, out, "--rig", "bench")
    first = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while len(list(parts.glob("*.parquet"))) < 8 and time.monotonic() < deadline:
        time.sleep(0.02)
    first.kill()
    first.wait()
    kept = {p.name: pq.read_table(p).to_pylist() for p in parts.glob("*.parquet")}
    assert 8 <= len(kept) < 36
    assert not out.exists()
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert again.returncode == 0, again.stderr
    assert f"36 grasps of 36 pairs stored ({len(kept)} pairs resumed)" in again.stdout
    ds = load_dataset(out)  # every (member, AoA, grasp) once
    assert len(ds) == 36
    assert sorted(ds.aoa_deg.tolist()) == list(range(-170, 190, 10))
    rows = pq.read_table(out).to_pylist()
    for part in kept.values():  # the parts kept were not grasped again
        assert part[0] in rows
    assert not parts.exists()


def _read_until(
    fd: int, pattern: re.Pattern[str], buffer: list[str], limit_s: float = 60
) -> re.Match[str]:
    deadline = time.monotonic() + limit_s
    while time.monotonic() < deadline:
        text = "".join(buffer)
        if (m := pattern.search(text)) is not None:
            buffer[:] = [text[m.end() :]]
            return m
        try:
            buffer.append(os.read(fd, 4096).decode(errors="replace"))
        except OSError:
            break
    raise AssertionError(f"no {pattern.pattern!r} in {''.join(buffer)[-500:]!r}")


PROMPT = re.compile(r"(mount|turn) (\S+) at ([+-]\d+) deg, then press Enter .*?> ")


def _operate(
    endpoint: str, cmd: list[str], answers: dict[int, str], stop_after: int | None
) -> tuple[int, int]:
    """Run ``cmd`` on a pseudo-terminal and be its operator: turn the member on the sim's
    rig as each prompt says, then answer (Enter, or ``answers[k]`` at the k-th prompt);
    ``quit`` at prompt ``stop_after``. The prompts answered and the exit status."""
    master, slave = pty.openpty()
    proc = subprocess.Popen(cmd, stdin=slave, stdout=slave, stderr=slave, close_fds=True)
    os.close(slave)
    buffer: list[str] = []
    asked = 0
    with open_session("client", connect=[endpoint]) as session:
        rig = ZenohRig("bench", session)
        catalogue = load_catalogue()
        while proc.poll() is None:
            try:
                m = _read_until(master, PROMPT, buffer, limit_s=30)
            except AssertionError:
                proc.wait(timeout=30)  # the collection ended: no more prompts
                break
            asked += 1
            if asked == stop_after:
                os.write(master, b"quit\n")
                break
            rig.present(catalogue.member(m.group(2)), float(m.group(3)))  # the operator's hands
            os.write(master, (answers.get(asked, "") + "\n").encode())
    code = proc.wait(timeout=60)
    os.close(master)
    return asked, code


def test_the_operator_prompt_through_a_pseudo_terminal(tmp_path: Path, served: Served) -> None:
    out = tmp_path / "by_hand.parquet"
    log = tmp_path / "by_hand.parquet.operator.jsonl"
    cmd = _rig_collect_cmd(served.endpoint, out, "--prompt", "--rig", "hand-turned bench")
    asked, code = _operate(served.endpoint, cmd, {}, stop_after=4)
    assert (asked, code) == (4, 1)
    assert not out.exists()
    asked, code = _operate(served.endpoint, cmd, {2: "skip", 5: "flange looks bent"}, None)
    assert (asked, code) == (33, 0)  # the 3 pairs done before the quit are not asked again
    ds = load_dataset(out)
    assert isinstance(ds.meta.source, RigSource)
    assert ds.meta.source.aoa_mode == "prompt"
    assert len(ds) == 35
    assert [k.reason for k in ds.meta.skipped] == ["skipped by the operator"]
    entries = [json.loads(line) for line in log.read_text().splitlines()]
    assert len(entries) == 4 + 33
    assert [e["answer"] for e in entries].count("quit") == 1
    assert "flange looks bent" in [e["answer"] for e in entries]
    assert entries[0]["prompt"].startswith(f"mount {MEMBERS[0]} at -170 deg")
    assert entries[1]["prompt"].startswith(f"turn {MEMBERS[0]} at -160 deg")


def test_the_serial_bridge_on_the_sim_rig_with_corrupt_frames(
    tmp_path: Path, catalogue: Catalogue, gripper: GripperDescription
) -> None:
    """The gripper is the firmware emulator behind the serial bridge; it grasps whatever
    `serve sim`'s rig keys say is mounted; every 5th frame is corrupt and retried."""
    endpoint = f"tcp/127.0.0.1:{_port()}"
    out = tmp_path / "serial.parquet"
    with (
        open_session("router", listen=[endpoint]) as node_session,
        SimNode(node_session, [SimMember(catalogue.member("IPE80"), 0.0)], rig="bench"),
        open_session("client", connect=[endpoint]) as emulator_session,
    ):
        turntable = ZenohRig("bench", emulator_session)

        def mounted() -> tuple[Any, float]:
            state = turntable.status()
            return catalogue.member(str(state.member)), state.aoa_deg

        emulator = FirmwareEmulator(catalogue.member("IPE80"), 0.0, 5, mounted, corrupt_every=5)
        try:
            with (
                SerialBridgeNode(node_session, emulator.port_name, robot="lab"),
                open_session("client", connect=[endpoint]) as session,
            ):
                rig = ZenohRig("bench", session)
                rig.wait_alive()
                r = rig_collect(
                    catalogue,
                    catalogue.target_set(1),
                    gripper,
                    ZenohGripper("lab", "g0", session=session),
                    rig,
                    out,
                    1,
                    _source(),
                    members=MEMBERS[1:],
                    progress=False,
                )
        finally:
            emulator.close()
    assert (r.stored, r.skipped) == (36, 0)
    assert r.faulty_tries == emulator.grasps // 5 >= 7
    ds = load_dataset(out)
    # Each stored grasp is the emulator's grasp of the member at the AoA the rig was at.
    kept = [k for k in range(emulator.grasps) if (k + 1) % 5 != 0]
    with GraspWorld(gripper) as world:
        for row in (0, 17, 35):
            obs = world.grasp(
                catalogue.member(MEMBERS[1]),
                float(ds.aoa_deg[row]),
                np.random.SeedSequence([5, kept[row]]),
            )
            assert ds.fsr[row].tolist() == obs.fsr.tolist()


def test_dataset_check_compares_a_rig_dataset_with_a_simulated_one(
    rig_dataset: Path, small: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["dataset", "check", str(rig_dataset), "--against", str(small),
                 "--out-dir", str(tmp_path)]) == 0  # fmt: skip
    printed = capsys.readouterr().out
    assert "recorded on rig 'bench' (turntable) with gripper serial 'G6-0042'" in printed
    assert "2 members in common" in printed
    assert printed.count(" KS ") == 12
    found = re.search(r"mean gap ([\d.]+) % \(([\d.]+) % expected from grasp-to", printed)
    assert found is not None
    gap, scatter = float(found.group(1)), float(found.group(2))
    assert 0.0 < gap < 2 * scatter  # the same simulator: no more apart than scatter makes it
    figure = tmp_path / f"{rig_dataset.stem}_vs_{small.stem}.png"
    assert Image.open(figure).size[0] > 600


def test_training_on_real_and_simulated_data_records_both(
    rig_dataset: Path, small: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    model = tmp_path / "mixed.model"
    assert main(["train", "--dataset", str(rig_dataset), "--dataset", str(small),
                 "--out", str(model), "--trees", "20"]) == 0  # fmt: skip
    assert "trained on 144 real, 576 simulated grasps" in capsys.readouterr().out
    training = TactileModel.load(model).training
    assert [(d["source"], d["grasps"]) for d in training["datasets"]] == [
        ("rig", 144),
        ("sim", 576),
    ]


def test_datasets_that_cannot_be_mixed_are_refused(rig_dataset: Path, small: Path) -> None:
    rig, sim = load_dataset(rig_dataset), load_dataset(small)
    with pytest.raises(DatasetError, match="AoA step differ"):
        combine([rig, replace(sim, meta=replace(sim.meta, aoa_step_deg=15.0))])
    other = {"id": "other", "sha256": "0" * 64}
    with pytest.raises(DatasetError, match="gripper description"):
        train_model([rig, replace(sim, meta=replace(sim.meta, gripper=other))], n_trees=5)


def test_metadata_of_the_wrong_format_is_refused(rig_dataset: Path, tmp_path: Path) -> None:
    table = pq.read_table(rig_dataset)
    meta = json.loads(table.schema.metadata[b"trusstouch"])
    for edit, says in (
        (lambda m: m.pop("source"), "records its source"),
        (lambda m: m.update(format="trusstouch-dataset/1"), "has no source"),
        (lambda m: m["source"].update(aoa_mode="robot"), "aoa_mode"),
    ):
        bad = json.loads(json.dumps(meta))
        edit(bad)
        path = tmp_path / "bad.parquet"
        pq.write_table(table.replace_schema_metadata({b"trusstouch": json.dumps(bad)}), path)
        with pytest.raises(DatasetError, match=says):
            load_dataset(path)


def test_the_recognition_study_replays_a_rig_dataset(rig_dataset: Path, tmp_path: Path) -> None:
    with pytest.raises(InputError, match="recorded on a rig"):
        run_recognition_study(rig_dataset, tmp_path, closed_loop=True, workers=0, progress=False)
    doc = run_recognition_study(rig_dataset, tmp_path, workers=0, progress=False, stride=4)
    assert {r["mode"] for r in doc["results"]} == {"replay"}
    assert all(r["correct_member_pct"] > 50 for r in doc["results"])


def test_bad_fault_options_are_refused(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["serve", "sim", "--faults", "smoke=0.5"]) == 2
    assert "--faults 'smoke=0.5': expected KIND=P" in capsys.readouterr().err


def test_no_router_is_one_clear_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    endpoint = f"tcp/127.0.0.1:{_port()}"  # nobody listens
    out = tmp_path / "none.parquet"
    assert main(["rig", "collect", "--driver", endpoint, "--set", "1", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"trusstouch: error: zenoh client session at {endpoint}")
    assert not out.exists()
