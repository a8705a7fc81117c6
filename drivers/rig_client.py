"""The zenoh rig client: a turntable behind the :class:`Rig` interface over the rig
protocol (``<rig>/rig/request/<op>``, docs/protocol.md)."""

from __future__ import annotations

import json
from typing import Any

import zenoh

from trusstouch.drivers import keys
from trusstouch.drivers.gripper_client import LOST, ZenohRequest
from trusstouch.drivers.protocol import RigStateReply
from trusstouch.drivers.session import wait_for_token
from trusstouch.skills.catalogue import Member, wrap_aoa
from trusstouch.skills.gripper_interface import RequestState
from trusstouch.skills.rig_interface import AoaMode, CollectionStopped, PairSkipped
from trusstouch.skills.schema import validate_data

TURN_TIMEOUT_S = 60.0
"""A turntable turns slowly, and mounting can take an operator's minute."""


class RigUnavailable(ConnectionError):
    """The rig did not answer, or its driver is gone."""


class ZenohRig:
    """A client of the rig ``name`` on ``session`` (the caller's: a collection shares one
    session between the gripper and the rig)."""

    mode: AoaMode = "turntable"

    def __init__(
        self, name: str, session: zenoh.Session, timeout_s: float = TURN_TIMEOUT_S
    ) -> None:
        self.name, self.session, self.timeout_s = name, session, timeout_s
        self.mounted: str | None = None

    def _query(self, op: str, body: dict[str, Any]) -> RigStateReply:
        replies = self.session.get(
            keys.rig_request(self.name, op), payload=json.dumps(body), timeout=self.timeout_s
        )
        req = ZenohRequest(op, replies, lambda: True)
        if req.wait(self.timeout_s + 1.0) is not RequestState.DONE:
            if req.code in (LOST, None):
                raise RigUnavailable(f"rig {self.name}: {op}: {req.error or 'no reply'}")
            if req.code == "bad_value":  # this pair cannot be mounted (a member it lacks)
                raise PairSkipped(f"rig {self.name} refused {op}: {req.error}")
            raise CollectionStopped(f"rig {self.name} refused {op}: {req.error}")

        def malformed(problems: list[str]) -> RigUnavailable:
            return RigUnavailable(f"rig {self.name}: {op}: {'; '.join(problems)}")

        return validate_data(RigStateReply, req.body.get("state"), "rig state", malformed)

    def status(self) -> RigStateReply:
        return self._query("status", {})

    def present(self, member: Member, aoa_deg: float) -> None:
        """Mount ``member`` (when another one is on the rig) or turn it to ``aoa_deg``; the
        rig's reply must say it is there."""
        if self.mounted != member.id:
            self.mounted = None
            state = self._query("mount", {"member": member.id, "aoa_deg": aoa_deg})
        else:
            state = self._query("turn", {"aoa_deg": aoa_deg})
        want = float(wrap_aoa(aoa_deg))
        if state.member != member.id or abs(float(wrap_aoa(state.aoa_deg - want))) > 1e-6:
            raise PairSkipped(
                f"rig {self.name} reports {state.member} at {state.aoa_deg:+.1f} deg, "
                f"not {member.id} at {want:+.1f} deg"
            )
        self.mounted = member.id

    def wait_alive(self, limit_s: float = 10.0) -> None:
        """Wait for the rig's driver (raise :class:`RigUnavailable` when it never comes)."""
        if not wait_for_token(self.session, keys.rig_alive(self.name), limit_s):
            raise RigUnavailable(f"rig {self.name}: no driver answers (liveliness)")
