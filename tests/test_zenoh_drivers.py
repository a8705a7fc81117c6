"""The gripper protocol over real zenoh sessions on loopback (multicast scouting off): the
simulator node in its own process, the client behind the Recognise-beam subtree, bad
payloads, and a driver that dies and comes back."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import py_trees
import pytest
import zenoh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from py_trees.common import Status

from trusstouch.bt.recognise_beam import create_recognise_beam_subtree
from trusstouch.drivers import keys
from trusstouch.drivers.gripper_client import ZenohGripper
from trusstouch.drivers.protocol import (
    OPS,
    ProtocolError,
    json_object,
    observation_from_json,
    parse_climber_request,
    parse_designer_request,
    parse_request,
    parse_world_request,
)
from trusstouch.drivers.session import open_session
from trusstouch.skills.dataset import load_dataset
from trusstouch.skills.gripper_interface import RequestState
from trusstouch.skills.model import TactileModel, train_model
from trusstouch.skills.schema import MAX_DEPTH, MAX_INTEGER


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Node:
    """`trusstouch serve sim` in a subprocess, as a router on a loopback port."""

    def __init__(self, port: int, *extra: str) -> None:
        self.endpoint = f"tcp/127.0.0.1:{port}"
        self.cmd = [
            sys.executable,
            "-m",
            "trusstouch.cli.main",
            "serve",
            "sim",
            "--listen",
            self.endpoint,
            "--member",
            "T50x50x6",
            "--aoa",
            "180",
            *extra,
        ]
        self.proc: subprocess.Popen[bytes] | None = None

    def start(self) -> Node:
        self.proc = subprocess.Popen(self.cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()  # "serving ..." once the token is declared
        assert b"serving" in line, line
        return self

    def kill(self) -> None:
        assert self.proc is not None
        self.proc.kill()
        self.proc.wait()

    def stop(self) -> str:
        assert self.proc is not None
        self.proc.send_signal(signal.SIGTERM)
        out, _ = self.proc.communicate(timeout=20)
        return out.decode()


@pytest.fixture(scope="module")
def model(small: Path) -> TactileModel:
    return train_model(load_dataset(small), n_trees=40, seed=0, n_jobs=1)


@pytest.fixture(scope="module")
def node() -> Iterator[Node]:
    n = Node(_free_port()).start()
    yield n
    assert "requests served" in n.stop()


def _wait(req: object, limit_s: float = 10.0) -> RequestState:
    deadline = time.monotonic() + limit_s
    while time.monotonic() < deadline:
        state = req.poll()  # type: ignore[attr-defined]
        if state is not RequestState.PENDING:
            return state  # type: ignore[no-any-return]
        time.sleep(0.005)
    raise AssertionError("request still pending")


def _tick(
    root: py_trees.behaviour.Behaviour,
    gripper: ZenohGripper,
    model: TactileModel,
    limit_s: float = 30.0,
) -> dict[str, object]:
    py_trees.blackboard.Blackboard.clear()
    tree = py_trees.trees.BehaviourTree(root)
    tree.setup(gripper=gripper, model=model)
    deadline = time.monotonic() + limit_s
    while root.status not in (Status.SUCCESS, Status.FAILURE) and time.monotonic() < deadline:
        tree.tick()
        time.sleep(0.005)
    store = py_trees.blackboard.Blackboard.storage
    return {
        "status": root.status,
        "member": store.get("/recognise_beam/member"),
        "failure": store.get("/recognise_beam/failure"),
    }


def test_subtree_runs_unchanged_over_the_zenoh_client(node: Node, model: TactileModel) -> None:
    with ZenohGripper(connect=[node.endpoint]) as gripper:
        out = _tick(create_recognise_beam_subtree(), gripper, model)
        assert out["status"] is Status.SUCCESS, out["failure"]
        assert out["member"] == "T50x50x6"
        assert gripper.holding
        assert _wait(gripper.release()) is RequestState.DONE
        assert not gripper.holding


def test_requests_are_validated_and_state_is_published(node: Node) -> None:
    states: list[dict[str, object]] = []
    with ZenohGripper(connect=[node.endpoint]) as gripper:
        sub = gripper.session.declare_subscriber(
            keys.gripper_state("sim-robot", "g0"),
            lambda s: states.append(json.loads(s.payload.to_string())),
        )
        deadline = time.monotonic() + 5
        while not states:  # until the subscription reaches the node: an open gripper's
            # release is answered, and every answered request publishes the state
            assert time.monotonic() < deadline, "no state published"
            assert _wait(gripper.release()) is RequestState.DONE
            time.sleep(0.02)
        opened = len(states)
        bad = gripper.rotate(1e9)
        assert _wait(bad) is RequestState.FAILED
        assert bad.error is not None
        assert bad.error.startswith("bad_value")
        holding = gripper.grasp()
        assert _wait(holding) is RequestState.DONE
        twice = gripper.grasp()
        assert _wait(twice) is RequestState.FAILED
        assert twice.error is not None
        assert "already holding" in twice.error
        assert _wait(gripper.release()) is RequestState.DONE
        deadline = time.monotonic() + 3
        while (not states[opened:] or states[-1]["holding"]) and time.monotonic() < deadline:
            time.sleep(0.02)
        sub.undeclare()
    after = [s["holding"] for s in states[opened:]]
    assert True in after  # after the grasp
    assert after[-1] is False  # after the release, the last


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    op=st.sampled_from([*OPS, "explode", ""]),
    payload=st.one_of(
        st.binary(max_size=300),
        st.dictionaries(
            st.text(max_size=8),
            st.one_of(st.none(), st.booleans(), st.integers(), st.floats(), st.text(max_size=8)),
            max_size=3,
        ).map(lambda d: json.dumps(d).encode()),
    ),
)
def test_random_payloads_get_an_answer_and_the_node_keeps_serving(
    node: Node, op: str, payload: bytes
) -> None:
    with open_session("client", connect=[node.endpoint]) as s:
        key = (
            keys.gripper_request("sim-robot", "g0", op)
            if op
            else "trusstouch/@v1/sim-robot/gripper/g0/request"
        )
        replies = list(s.get(key, payload=payload, timeout=3.0))
        if op in OPS:
            assert len(replies) == 1  # every request to a real op is answered
            r = replies[0]
            if r.err is not None:
                err = json.loads(r.err.payload.to_string())
                assert set(err) == {"code", "message"}
        status = list(s.get(keys.gripper_request("sim-robot", "g0", "status"), timeout=3.0))
        assert status[0].ok is not None
        if (
            replies
            and replies[0].ok is not None
            and json.loads(replies[0].ok.payload.to_string())["state"]["holding"]
        ):
            s.get(keys.gripper_request("sim-robot", "g0", "release"), timeout=3.0).recv()


def _every_reply(s: zenoh.Session, key: str, payload: bytes = b"") -> list[zenoh.Reply]:
    """All replies to a query, none merged (zenoh consolidates replies on one key)."""
    return list(
        s.get(key, payload=payload, timeout=3.0, consolidation=zenoh.ConsolidationMode.NONE)
    )


def _error(reply: zenoh.Reply) -> dict[str, str]:
    assert reply.err is not None, "an error reply"
    return json.loads(reply.err.payload.to_string())  # type: ignore[no-any-return]


def test_every_key_below_a_request_prefix_is_answered_once(node: Node) -> None:
    requests = f"{keys.gripper('sim-robot', 'g0')}/request"
    status = keys.gripper_request("sim-robot", "g0", "status")
    with open_session("client", connect=[node.endpoint]) as s:
        for key in (
            f"{requests}/fly",
            requests,
            f"{requests}/grasp/now",
            f"{requests}/*",  # a wildcard runs no operation (it used to run them all)
            keys.sim_world("fly"),
        ):
            replies = _every_reply(s, key)
            assert len(replies) == 1, key
            err = _error(replies[0])
            assert err["code"] == "unknown_op", key
            assert "operation" in err["message"]
            assert (
                "known: ['grasp', 'release', 'rotate', 'status', 'calibrate']" in err["message"]
                or "known: ['load', 'set_aoa', 'reset']" in err["message"]
            )
        for key in (status, keys.sim_world("reset")):
            replies = _every_reply(s, key)
            assert len(replies) == 1, key
            assert replies[0].ok is not None
        state = json.loads(_every_reply(s, status)[0].ok.payload.to_string())  # type: ignore[union-attr]
        assert state["state"]["holding"] is False  # the wildcard query did not grasp


@pytest.mark.parametrize(
    ("payload", "says"),
    [
        (b"[" * 30000 + b"]" * 30000, "payload nests 30000 levels deep; at most 64 are taken"),
        (b'{"shift_deg": ' + b"[" * 64 + b"]" * 64 + b"}", "payload nests 65 levels deep"),
        (
            b'{"shift_deg": ' + b"9" * 400 + b"}",
            "payload: integer 99999999999999999999... (400 digits) is beyond "
            "±9007199254740991 (2**53 - 1)",
        ),
        (b'{"shift_deg": -' + b"1" * 5000 + b"}", "(5001 digits)"),
        (b'{"shift_deg": 9007199254740992}', "integer 9007199254740992 is beyond"),
    ],
)
def test_deep_nesting_and_huge_integers_are_bad_payloads(payload: bytes, says: str) -> None:
    with pytest.raises(ProtocolError) as refused:
        parse_request("rotate", payload)
    assert refused.value.code == "bad_payload"
    assert says in str(refused.value)


def test_json_within_the_bounds_is_read() -> None:
    nested = json.loads("[" * 63 + "]" * 63)
    assert json_object(b'{"a": ' + b"[" * 63 + b"]" * 63 + b"}") == {"a": nested}
    # Brackets in strings are not nesting, and an escaped quote does not end a string.
    assert json_object(b'{"s": "' + b"[{" * 100 + b'\\"]"}') == {"s": "[{" * 100 + '"]'}
    assert json_object(b'{"n": -9007199254740991, "m": 1e400}') == {
        "n": -(2**53 - 1),
        "m": float("inf"),  # a float is read as such (the models refuse infinities)
    }


def test_the_protocol_page_states_the_payload_bounds() -> None:
    doc = " ".join((Path(__file__).parents[1] / "docs" / "protocol.md").read_text().split())
    assert f"nested deeper than {MAX_DEPTH} levels" in doc
    assert MAX_INTEGER == 2**53 - 1
    assert "an integer beyond ±(2^53 - 1)" in doc


def test_a_deep_or_huge_payload_gets_bad_payload_over_zenoh(node: Node) -> None:
    rotate = keys.gripper_request("sim-robot", "g0", "rotate")
    with open_session("client", connect=[node.endpoint]) as s:
        for payload in (b"[" * 30000 + b"]" * 30000, b'{"shift_deg": ' + b"9" * 400 + b"}"):
            (reply,) = _every_reply(s, rotate, payload)
            assert _error(reply)["code"] == "bad_payload"
        assert _every_reply(s, keys.gripper_request("sim-robot", "g0", "status"))[0].ok


def test_oversized_payload_is_refused() -> None:
    with pytest.raises(ProtocolError, match="exceeds"):
        parse_request("grasp", b"{" + b" " * 70000 + b"}")
    with pytest.raises(ProtocolError, match="unknown operation"):
        parse_request("fly", b"")


@pytest.mark.parametrize(
    ("parse", "op", "payload", "code", "message"),
    [
        (
            parse_request,
            "rotate",
            b'{"shift_deg": NaN}',
            "bad_value",
            "rotate request: shift_deg: must be a finite number, got nan",
        ),
        (
            parse_request,
            "rotate",
            b'{"shift_deg": 400}',
            "bad_value",
            "rotate request: shift_deg: must be less than or equal to 360, got 400",
        ),
        (
            parse_request,
            "grasp",
            b'{"force": 1}',
            "bad_payload",
            "grasp request: force: unknown key; expected one of []",
        ),
        (
            parse_world_request,
            "load",
            b'{"set": 1, "aoa_deg": -Infinity}',
            "bad_value",
            "load request: aoa_deg: must be a finite number, got -inf",
        ),
        (
            parse_world_request,
            "load",
            b'{"member": "L50x50x5", "set": "1"}',
            "bad_payload",
            "load request: (top): takes either a member or a set",
        ),
        (
            parse_climber_request,
            "move",
            b'{"member": "h1.0", "t": 0.2, "then": ["d0.0a", NaN]}',
            "bad_value",
            "move request: then[1]: must be a finite number, got nan",
        ),
        (
            parse_climber_request,
            "move",
            b'{"member": "h1.0", "t": 0.2, "tolerance": null}',
            "bad_value",
            "move request: tolerance: must not be null",
        ),
        (
            parse_designer_request,
            "cancel",
            b'{"job": 7}',
            "bad_value",
            "cancel request: job: must be a valid string, got 7",
        ),
    ],
)
def test_a_refusal_names_the_request_the_key_and_the_problem(
    parse: Callable[[str, bytes], dict[str, object]],
    op: str,
    payload: bytes,
    code: str,
    message: str,
) -> None:
    with pytest.raises(ProtocolError) as refused:
        parse(op, payload)
    assert (refused.value.code, str(refused.value)) == (code, message)


def test_every_problem_of_a_request_is_refused_on_one_line() -> None:
    with pytest.raises(ProtocolError) as refused:
        parse_climber_request("move", b'{"t": 2, "speed": 1}')
    assert refused.value.code == "bad_payload"  # a key missing, another unknown
    assert str(refused.value) == (
        "move request: member: required; "
        "move request: t: must be less than or equal to 1, got 2; "
        "move request: speed: unknown key; "
        "expected one of ['member', 'onward', 't', 'then', 'tolerance']"
    )


def test_a_request_is_read_as_its_model_reads_it() -> None:
    assert parse_world_request("load", b'{"set": 1}') == {"set": "1"}  # a set named by number
    assert parse_request("rotate", b'{"shift_deg": 5}') == {"shift_deg": 5.0}
    assert parse_climber_request("route", b'{"goal": "h2.0"}') == {"goal": "h2.0"}


def test_a_malformed_observation_in_a_reply_names_the_key() -> None:
    obs = observation_from_json({"fsr": [3, 4], "encoder_mm": [1, 2.5]})
    assert obs.fsr.dtype == np.int16
    assert obs.encoder_mm.tolist() == [1.0, 2.5]
    with pytest.raises(ProtocolError) as refused:
        observation_from_json({"fsr": [3, 4.5], "encoder_mm": [1.0, float("nan")]})
    assert str(refused.value) == (
        "observation: fsr[1]: must be a valid integer, got 4.5; "
        "observation: encoder_mm[1]: must be a finite number, got nan"
    )


def test_driver_lost_mid_grasp_then_picked_up_again(model: TactileModel) -> None:
    port = _free_port()
    node = Node(port, "--real-time").start()
    with ZenohGripper(connect=[node.endpoint], timeout_s=3.0) as gripper:
        root = create_recognise_beam_subtree(timeout_s=3.0)
        py_trees.blackboard.Blackboard.clear()
        tree = py_trees.trees.BehaviourTree(root)
        tree.setup(gripper=gripper, model=model)
        tree.tick()  # the grasp is sent; the node takes ~0.4 s to close
        node.kill()
        deadline = time.monotonic() + 10
        while root.status is Status.RUNNING and time.monotonic() < deadline:
            tree.tick()
            time.sleep(0.01)
        assert root.status is Status.FAILURE
        assert "driver lost" in str(
            py_trees.blackboard.Blackboard.storage["/recognise_beam/failure"]
        )
        again = Node(port).start()  # a restarted driver on the same endpoint
        deadline = time.monotonic() + 15
        state = RequestState.FAILED
        while state is not RequestState.DONE and time.monotonic() < deadline:
            state = _wait(gripper.status())
            time.sleep(0.2)
        assert state is RequestState.DONE
        assert "requests served" in again.stop()


def test_mission_runs_over_zenoh(
    node: Node, model: TactileModel, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from trusstouch.cli.main import main

    mission = tmp_path / "one.yaml"
    mission.write_text(
        "schema: trusstouch-mission/1\nmission: over-zenoh\ntree:\n  sequence:\n"
        "    name: Recognise\n    memory: true\n    children:\n"
        "      - {skill: recognise_beam, remap: {member: /inspection/member}}\n"
        "      - {skill: release}\n"
    )
    model_path = model.save(tmp_path / "m.model")
    log = tmp_path / "run.jsonl"
    assert (
        main(
            [
                "mission",
                "run",
                str(mission),
                "--model",
                str(model_path),
                "--driver",
                node.endpoint,
                "--log",
                str(log),
            ]
        )
        == 0
    )
    assert '"/inspection/member": "T50x50x6"' in capsys.readouterr().out
    assert log.read_text().count("\n") >= 3


def test_world_control(node: Node, model: TactileModel) -> None:
    with open_session("client", connect=[node.endpoint]) as s:

        def world(op: str, body: dict[str, object]) -> tuple[bool, str]:
            r = s.get(keys.sim_world(op), payload=json.dumps(body), timeout=3.0).recv()
            return (r.ok is not None, (r.ok or r.err).payload.to_string())  # type: ignore[union-attr]

        ok, text = world("load", {"member": "SHS50x50x4", "aoa_deg": 30})
        assert ok, text
        with ZenohGripper(connect=[node.endpoint]) as gripper:
            out = _tick(create_recognise_beam_subtree(), gripper, model)
            assert out["member"] == "SHS50x50x4"
            assert not world("set_aoa", {"aoa_deg": 10})[0]  # holding: refused
            assert "state" in world("reset", {})[1]
            assert _wait(gripper.release()) is RequestState.DONE
        assert world("set_aoa", {"aoa_deg": 10})[0]
        ok, text = world("load", {"member": "NOPE"})
        assert not ok
        assert "bad_value" in text
        both = world("load", {"member": "L50x50x5", "set": "1"})[1]
        assert "bad_payload" in both
        assert "load request: (top): takes either a member or a set" in both
        assert world("load", {"set": "1"})[0]
        assert world("reset", {})[0]  # back to the T 50 the node started with


@pytest.mark.parametrize("mutual", [False, True])
def test_tls_and_mutual_tls(tmp_path: Path, mutual: bool) -> None:
    from tls_certs import make_certificates

    from trusstouch.drivers.session import TlsFiles

    certs = make_certificates(tmp_path)
    port = _free_port()
    endpoint = f"tls/localhost:{port}"
    server = [
        "--tls-ca",
        str(certs / "ca.pem"),
        "--tls-cert",
        str(certs / "server.pem"),
        "--tls-key",
        str(certs / "server-key.pem"),
        *(["--mtls"] if mutual else []),
    ]
    node = Node(port, *server)
    node.endpoint = endpoint
    node.cmd[node.cmd.index("--listen") + 1] = endpoint
    node.start()
    try:
        client = TlsFiles(
            certs / "ca.pem", certs / "client.pem", certs / "client-key.pem", mutual=mutual
        )
        with ZenohGripper(connect=[endpoint], tls=client) as gripper:
            assert _wait(gripper.status()) is RequestState.DONE
        no_cert = TlsFiles(certs / "ca.pem", mutual=mutual)
        if mutual:  # the listener demands a client certificate
            with pytest.raises(ConnectionError, match=f"tls/localhost:{port}"):
                ZenohGripper(connect=[endpoint], tls=no_cert)
        else:
            with ZenohGripper(connect=[endpoint], tls=no_cert) as gripper:
                assert _wait(gripper.status()) is RequestState.DONE
        with pytest.raises(ConnectionError):  # plain TCP cannot talk to a TLS listener
            ZenohGripper(connect=[f"tcp/127.0.0.1:{port}"])
    finally:
        node.stop()
