"""A running mission watched as Groot2 watches it: BT.CPP's own Groot2Publisher serves a
mirror of the tree, and a client in another process speaks Groot2's request/reply protocol
to it (tests/groot2_client.py): the whole tree, then the statuses changing as it ticks."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import py_trees
import pytest
from lxml import etree
from test_zenoh_drivers import _free_port

from trusstouch.bt.missions import Mission, build_tree, load_mission
from trusstouch.cli.compose import run_mission
from trusstouch.drivers.groot2_bridge import Groot2Bridge
from trusstouch.skills.errors import InputError
from trusstouch.skills.model import TactileModel

MISSION = Path(__file__).resolve().parents[1] / "missions" / "inspect_pair.xml"
CLIENT = Path(__file__).with_name("groot2_client.py")


def _free_port_pair() -> int:
    """A port free together with the next one: the publisher binds both (REQ/REP, PUB)."""
    for _ in range(50):
        port = _free_port()
        with socket.socket() as a, socket.socket() as b:
            try:
                a.bind(("", port))
                b.bind(("", port + 1))
            except OSError:
                continue
        return port
    raise RuntimeError("no two consecutive free ports on loopback")


def test_groot2_sees_the_whole_tree_then_its_statuses_change(small_model: TactileModel) -> None:
    port = _free_port_pair()
    clients: list[subprocess.Popen[str]] = []
    trees: list[etree._Element] = []

    def watch(mission: Mission, root: py_trees.behaviour.Behaviour) -> Groot2Bridge:
        bridge = Groot2Bridge(mission, root, port)
        client = subprocess.Popen(
            [sys.executable, str(CLIENT), str(port), "30"], stdout=subprocess.PIPE, text=True
        )
        clients.append(client)
        assert client.stdout is not None
        trees.append(etree.fromstring(json.loads(client.stdout.readline())["tree"].encode()))
        return bridge  # the client has the tree: the mission starts

    result = run_mission(load_mission(MISSION), small_model, seed=0, watch=[watch], pace=0.05)
    assert result.status == "SUCCESS", result.reason
    client = clients[0]
    client.terminate()
    out, _ = client.communicate(timeout=10)
    samples: list[dict[str, str]] = [json.loads(line)["statuses"] for line in out.splitlines()]

    # The whole tree, as the mission has it: names, controls, one uid per node.
    tree = trees[0]
    main = tree.find("BehaviorTree")
    assert main is not None
    assert main.get("ID") == "InspectPair"
    uids = [e for e in main.iter() if e.get("_uid") is not None]
    nodes = {e.get("name"): e for e in uids}
    assert nodes["Inspect the pair"].tag == "Sequence"
    assert nodes["Recognise or let go"].tag == "Fallback"
    assert nodes["recognise_beam"].tag == "RecogniseBeam"
    assert len(uids) == 13  # the root; per member its sequence, move, fallback (2), release
    # The statuses followed ours: each recognition ran, then succeeded; the fallback's
    # other child never ran (both members were recognised).
    first, second = nodes["recognise_beam"].get("_uid"), nodes["recognise_beam #2"].get("_uid")
    letgo = nodes["Let go of an unknown member"].get("_uid")
    assert len(samples) >= 4, samples
    assert {s[first] for s in samples} >= {"RUNNING"}
    assert {s[second] for s in samples} >= {"RUNNING"}
    assert any(s[nodes["Member 1"].get("_uid")] == "SUCCESS" for s in samples)
    assert {s[letgo] for s in samples} == {"IDLE"}


def test_a_port_in_use_is_refused_by_name() -> None:
    port = _free_port_pair()
    mission = load_mission(MISSION)
    root = build_tree(mission)
    with (
        Groot2Bridge(mission, root, port),
        pytest.raises(InputError, match=f"Groot2 publisher on port {port}"),
    ):
        Groot2Bridge(mission, root, port)
