"""`trusstouch tower ...`: generate tower descriptions and climbing routes up them."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

from trusstouch.sim.tower_gen import PANEL_M, generate_route, generate_tower
from trusstouch.sim.truss import load_tower
from trusstouch.skills.catalogue import load_catalogue
from trusstouch.skills.files import write_text_atomic


def add_tower_parser(sub: Any) -> None:
    tower = sub.add_parser("tower", help="generated towers and routes").add_subparsers(
        dest="command", required=True
    )
    p = tower.add_parser("generate", help="a tower description with profiles from a target set")
    p.add_argument("--catalogue", type=Path, help="catalogue YAML (default: the packaged one)")
    p.add_argument("--levels", type=int, required=True, help="panels stacked up the tower")
    p.add_argument("--base-width", type=float, default=1.2, help="leg spacing at the bottom (m)")
    p.add_argument("--top-width", type=float, default=1.0, help="leg spacing at the top (m)")
    p.add_argument("--height", type=float, help=f"metres (default: {PANEL_M} m a level)")
    p.add_argument("--set", dest="target_set", default="3", help="target set of the profiles")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, required=True, help="tower YAML to write")
    p.set_defaults(func=generate)
    p = tower.add_parser("route", help="a mission climbing N distinct members up a tower")
    p.add_argument("--catalogue", type=Path, help="catalogue YAML (default: the packaged one)")
    p.add_argument("--tower", type=Path, required=True, help="a tower description file")
    p.add_argument("--members", type=int, required=True, help="members to climb")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, required=True, help="mission YAML to write")
    p.set_defaults(func=route)


def generate(args: argparse.Namespace) -> int:
    text = generate_tower(
        args.levels,
        args.base_width,
        args.top_width,
        args.height,
        args.target_set,
        args.seed,
        load_catalogue(args.catalogue),
    )
    write_text_atomic(args.out, text)
    print(args.out)
    return 0


def route(args: argparse.Namespace) -> int:
    tower = load_tower(load_catalogue(args.catalogue), args.tower)
    relative = os.path.relpath(args.tower.resolve(), args.out.resolve().parent)
    write_text_atomic(args.out, generate_route(tower, args.members, args.seed, relative))
    print(args.out)
    return 0
