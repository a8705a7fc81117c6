"""``trusstouch monitor``: serve the live mission page, or write a replay page."""

from __future__ import annotations

import argparse
import asyncio
import contextlib

from trusstouch.cli.serve_commands import tls_files
from trusstouch.skills.errors import InputError


def monitor(args: argparse.Namespace) -> int:
    from trusstouch.bt.runner import read_log
    from trusstouch.drivers.monitor import Feed, replay_feed, serve
    from trusstouch.reports.monitor_page import write_replay

    if args.static is not None:
        if args.replay is None:
            raise InputError("--static writes a replay: give --replay RUN.jsonl")
        page = write_replay(read_log(args.replay), args.static, f"replay of {args.replay.name}")
        print(page)
        return 0
    if args.replay is not None:
        feed = replay_feed(args.replay)
    else:
        feed = Feed(f"{args.robot}: live", "live", "waiting")
    print(f"monitor: http://{args.host}:{args.port}/ ({feed.title}); Ctrl-C stops it")
    with contextlib.suppress(KeyboardInterrupt):
        asyncio.run(
            serve(
                feed,
                args.host,
                args.port,
                robot=args.robot,
                connect=args.connect or (),
                tls=tls_files(args),
            )
        )
    return 0
