"""docs/protocol.md states the protocol the code speaks: keys, operations, error codes."""

from __future__ import annotations

import re
from pathlib import Path

from trusstouch.drivers import keys
from trusstouch.drivers.protocol import (
    CLIMBER_OPS,
    DESIGNER_OPS,
    MAX_PAYLOAD_BYTES,
    MAX_SHIFT_DEG,
    OPS,
    RIG_OPS,
    WORLD_OPS,
    ProtocolError,
    parse_climber_request,
    parse_request,
    parse_rig_request,
)

DOC = (Path(__file__).resolve().parents[1] / "docs" / "protocol.md").read_text()


def test_every_key_of_the_code_is_documented() -> None:
    documented = set(re.findall(r"`(trusstouch/@v1/[^`]+)`", DOC))
    code = {keys.gripper_request("<robot>", "<id>", op) for op in OPS}
    code |= {
        keys.gripper_tactile("<robot>", "<id>"),
        keys.gripper_alive("<robot>", "<id>"),
        keys.gripper_state("<robot>", "<id>"),
        keys.skill_snapshot("<robot>"),
        keys.skill_history("<robot>"),
        keys.skill_alive("<robot>"),
    }
    code |= {keys.sim_world(op) for op in WORLD_OPS}
    code |= {keys.rig_request("<rig>", op) for op in RIG_OPS}
    code |= {keys.rig_state("<rig>"), keys.rig_alive("<rig>")}
    code |= {keys.climber_request("<robot>", op) for op in CLIMBER_OPS}
    code |= {keys.designer_request(op) for op in DESIGNER_OPS}
    code |= {keys.designer_progress("<job>"), keys.designer_alive()}
    assert code == documented


def test_error_codes_and_limits_match() -> None:
    table = set(re.findall(r"^\| `([a-z_]+)` \|", DOC, flags=re.M))
    raised = set()
    for op, payload in [
        ("fly", b""),
        ("grasp", b"x" * (MAX_PAYLOAD_BYTES + 1)),
        ("grasp", b"[1]"),
        ("rotate", b'{"shift_deg": "x"}'),
    ]:
        try:
            parse_request(op, payload)
        except ProtocolError as e:
            raised.add(e.code)
    for op, payload in [("fly", b""), ("move", b"{}"), ("move", b'{"member": "h1.0", "t": 2}')]:
        try:
            parse_climber_request(op, payload)
        except ProtocolError as e:
            raised.add(e.code)
    for op, payload in [("spin", b""), ("mount", b'{"member": "L50x50x5"}')]:
        try:
            parse_rig_request(op, payload)
        except ProtocolError as e:
            raised.add(e.code)
    assert raised <= table
    assert {"state", "internal", "fault"} <= table
    assert str(MAX_PAYLOAD_BYTES) in DOC
    assert f"±{MAX_SHIFT_DEG:.0f}" in DOC


def test_serial_protocol_page_lists_the_bridge_commands() -> None:
    from trusstouch.drivers.serial_node import COMMANDS

    serial_doc = (Path(__file__).resolve().parents[1] / "docs" / "serial_protocol.md").read_text()
    documented = set(re.findall(r"^\| `([A-Z])` \|", serial_doc, flags=re.M))
    assert documented == set(COMMANDS.values())
