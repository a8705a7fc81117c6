"""Opening zenoh sessions the way trusstouch deploys them: explicit endpoints, multicast
scouting off (tests and robots on loopback or behind a router), TLS or mutual TLS when
certificates are given, always closed."""

from __future__ import annotations

import abc
import json
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Self

import zenoh

from trusstouch.skills.errors import InputError


@dataclass(frozen=True)
class TlsFiles:
    """PEM files for ``tls/...`` endpoints: the CA that signed the peers' certificates, this
    side's certificate and key, and whether the listener demands client certificates."""

    ca: Path
    certificate: Path | None = None
    key: Path | None = None
    mutual: bool = False

    def block(self, listening: bool, connecting: bool) -> dict[str, object]:
        for p in (self.ca, self.certificate, self.key):
            if p is not None and not Path(p).is_file():
                raise FileNotFoundError(f"TLS file {p} does not exist")
        out: dict[str, object] = {"root_ca_certificate": str(self.ca), "enable_mtls": self.mutual}
        if self.certificate is not None and self.key is not None:
            if listening:
                out.update(
                    listen_certificate=str(self.certificate), listen_private_key=str(self.key)
                )
            if connecting:
                out.update(
                    connect_certificate=str(self.certificate), connect_private_key=str(self.key)
                )
        return out


def session_config(
    mode: str = "peer",
    listen: Sequence[str] = (),
    connect: Sequence[str] = (),
    tls: TlsFiles | None = None,
) -> zenoh.Config:
    """A session config: ``mode`` peer, client or router; endpoints like tcp/127.0.0.1:7447
    or tls/localhost:7447."""
    if mode not in ("peer", "client", "router"):
        raise InputError(f"zenoh mode must be peer, client or router, got {mode!r}")
    cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps(mode))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    if listen:
        cfg.insert_json5("listen/endpoints", json.dumps(list(listen)))
    if connect:
        cfg.insert_json5("connect/endpoints", json.dumps(list(connect)))
    if tls is not None:
        cfg.insert_json5("transport/link/tls", json.dumps(tls.block(bool(listen), bool(connect))))
    return cfg


def open_session(
    mode: str = "peer",
    listen: Sequence[str] = (),
    connect: Sequence[str] = (),
    tls: TlsFiles | None = None,
) -> zenoh.Session:
    """Open a session; an unreachable or refused endpoint raises ConnectionError naming it."""
    try:
        return zenoh.open(session_config(mode, listen, connect, tls))
    except zenoh.ZError as e:
        where = ", ".join([*listen, *connect]) or "(no endpoint)"
        raise ConnectionError(f"zenoh {mode} session at {where}: {e}") from e


class Closeable(abc.ABC):
    """A driver object that owns zenoh resources: ``with`` closes it."""

    @abc.abstractmethod
    def close(self) -> None:
        """Release the sessions, publishers and queryables."""

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def token_alive(session: zenoh.Session, key: str, timeout_s: float = 1.0) -> bool:
    """Whether a liveliness token is declared on ``key`` (its driver is there)."""
    return any(r.ok is not None for r in session.liveliness().get(key, timeout=timeout_s))


def wait_for_token(session: zenoh.Session, key: str, limit_s: float) -> bool:
    """Whether the token on ``key`` appears within ``limit_s`` (a session that has just
    opened takes a moment to join the router)."""
    deadline = time.monotonic() + limit_s
    while not token_alive(session, key):
        if time.monotonic() > deadline:
            return False
        time.sleep(0.1)
    return True
