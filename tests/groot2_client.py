"""A Groot2 client for the tests: speaks the request/reply protocol of BT.CPP's
Groot2Publisher (ZeroMQ REQ to its port) as Groot2 does, in a process of its own.

A request is a header of 6 bytes, protocol 2 (uint8), the request type (a character) and a
request id (uint32, little-endian); the reply's first frame echoes them followed by the
tree's 16-byte id, its second frame is the answer. ``T`` answers the whole tree as XML
(every node with its ``_uid``), ``S`` every node's status as (uid uint16, status uint8).

    python groot2_client.py PORT SECONDS

prints one JSON line with the tree's XML, then one per change of the statuses
(``{"uid": status}``; 10 and above mean reset to idle), polling at 100 Hz.
"""

from __future__ import annotations

import json
import random
import struct
import sys
import time

import zmq

PROTOCOL = 2
STATUS = {0: "IDLE", 1: "RUNNING", 2: "SUCCESS", 3: "FAILURE", 4: "SKIPPED"}


def request(socket: zmq.Socket[bytes], kind: str) -> bytes:
    rid = random.getrandbits(32)
    socket.send(struct.pack("<BcI", PROTOCOL, kind.encode(), rid))
    header, body = socket.recv_multipart()
    protocol, echoed, got = struct.unpack("<BcI", header[:6])
    if protocol != PROTOCOL or echoed != kind.encode() or got != rid:
        raise RuntimeError(f"reply header {header!r} does not match request {kind!r} {rid}")
    return body


def statuses(body: bytes) -> dict[int, str]:
    out = {}
    for offset in range(0, len(body) - len(body) % 3, 3):
        uid, status = struct.unpack_from("<HB", body, offset)
        out[uid] = STATUS.get(status, "IDLE" if status >= 10 else str(status))
    return out


def main() -> None:
    port, seconds = int(sys.argv[1]), float(sys.argv[2])
    context = zmq.Context()
    socket = context.socket(zmq.REQ)
    socket.setsockopt(zmq.RCVTIMEO, 5000)
    socket.setsockopt(zmq.LINGER, 0)
    socket.connect(f"tcp://127.0.0.1:{port}")
    print(json.dumps({"tree": request(socket, "T").decode()}), flush=True)
    last: dict[int, str] | None = None
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        now = statuses(request(socket, "S"))
        if now != last:
            print(json.dumps({"statuses": now}), flush=True)
            last = now
        time.sleep(0.01)
    socket.close()
    context.term()


if __name__ == "__main__":
    main()
