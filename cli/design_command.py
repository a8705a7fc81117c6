"""`trusstouch design`: one topology design, from a request file or from options."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from tqdm import tqdm

from trusstouch.designer.linsolve import SOLVER_NAMES
from trusstouch.designer.state import IterationRecord
from trusstouch.skills.errors import InputError
from trusstouch.studies.design_run import (
    CASES,
    GIB,
    DesignLimits,
    DesignRequest,
    load_request,
    run_design,
)


def _positive(kind: type[int] | type[float]) -> Callable[[str], float]:
    """An argparse type: a positive, finite number of ``kind``."""

    def parse(text: str) -> float:
        try:
            value = kind(text)
        except ValueError:
            value = 0
        if not (math.isfinite(value) and value > 0):
            raise argparse.ArgumentTypeError(f"expected a positive {kind.__name__}, got {text!r}")
        return value

    return parse


def add_limit_options(p: argparse.ArgumentParser) -> None:
    """The size limits of a design (:class:`DesignLimits`), for `design` and
    `serve designer`."""
    d = DesignLimits()
    p.add_argument(
        "--max-elements",
        type=_positive(int),
        default=d.max_elements,
        help=f"refuse a design of more elements (default {d.max_elements:,})",
    )
    p.add_argument(
        "--max-memory-gib",
        type=_positive(float),
        default=d.max_memory_bytes / GIB,
        help="refuse a design whose estimated peak memory is larger (GiB, default "
        f"{d.max_memory_bytes / GIB:g})",
    )


def limits(args: argparse.Namespace) -> DesignLimits:
    """The limits the ``--max-*`` options give."""
    return DesignLimits(args.max_elements, round(args.max_memory_gib * GIB))


def add_design_parser(sub: Any) -> None:
    p = sub.add_parser(
        "design",
        help="topology-optimise a compliant gripper finger; writes the STL, the record, "
        "the gripper description and a report",
    )
    p.add_argument("--request", type=Path, help="a JSON design request (see the README)")
    p.add_argument("--case", choices=sorted(CASES), default="gripper")
    p.add_argument("--id", help="the design's name (default: the case and its shape)")
    p.add_argument("--dim", type=int, choices=[2, 3], default=2)
    p.add_argument("--nelx", type=int)
    p.add_argument("--nely", type=int)
    p.add_argument("--nelz", type=int, help="3D only")
    p.add_argument("--alpha", type=float, help="stiffness multiplier of the pad (gripper)")
    p.add_argument("--volfrac", type=float)
    p.add_argument("--optimiser", choices=["oc", "mma"])
    p.add_argument("--max-iter", type=int)
    p.add_argument("--element-size-mm", type=float)
    p.add_argument("--thickness-mm", type=float, help="extrusion of a 2D design")
    p.add_argument(
        "--compare-stiff", action="store_true", help="also design it without stiffer regions"
    )
    p.add_argument("--solver", choices=SOLVER_NAMES, default="auto", help="linear solver")
    p.add_argument("--out", type=Path, required=True, help="folder; the design goes in OUT/ID")
    p.add_argument("--resume", action="store_true", help="continue from OUT/ID/checkpoint.npz")
    add_limit_options(p)
    p.set_defaults(func=design)


def _request(args: argparse.Namespace) -> DesignRequest:
    if args.request is not None:
        return load_request(args.request)
    options: dict[str, Any] = {
        k: v
        for k, v in {
            "nelx": args.nelx,
            "nely": args.nely,
            "volfrac": args.volfrac,
            "optimiser": args.optimiser,
            "max_iter": args.max_iter,
        }.items()
        if v is not None
    }
    if args.case == "gripper":
        options["dim"] = args.dim
        if args.nelz is not None:
            options["nelz"] = args.nelz
        if args.alpha is not None:
            options["alpha"] = args.alpha
    elif args.dim == 3 or args.alpha is not None or args.nelz is not None:
        raise InputError("--dim 3, --nelz and --alpha apply to the gripper case only")
    fab = {
        k: v
        for k, v in {
            "element_size_mm": args.element_size_mm,
            "thickness_mm": args.thickness_mm,
        }.items()
        if v is not None
    }
    design_id = args.id or f"{args.case}-{args.dim}d"
    return DesignRequest.from_dict(
        {
            "id": design_id,
            "case": args.case,
            "case_options": options,
            "fabrication": fab,
            "compare_without_stiff": args.compare_stiff,
            "solver": args.solver,
        }
    )


def design(args: argparse.Namespace) -> int:
    request = _request(args)
    limits(args).check(request)
    bars: dict[str, tqdm[Any]] = {}

    def progress(label: str, r: IterationRecord) -> None:
        if label not in bars:
            bars[label] = tqdm(total=request.problem.max_iter, desc=label, unit="it")
        bar = bars[label]
        bar.update(r.iteration - bar.n)
        bar.set_postfix(u_out=f"{r.objective:.4g}", change=f"{r.change:.3f}")

    try:
        record = run_design(request, args.out, progress, resume=args.resume)
    finally:
        for bar in bars.values():
            bar.close()
    run, perf = record["run"], record["performance"]
    settled = "converged" if run["converged"] else "not converged"
    print(
        f"{request.id}: {run['iterations']} iterations ({settled}) "
        f"in {run['wall_time_s']:.2f} s on {run['backend']}; at {perf['u_in'] * 1e3:g} mm input: "
        f"input force {perf['f_in']:.3g} N, output force {perf['f_out']:.3g} N, "
        f"ratio {perf['mechanical_advantage']:.3g}"
    )
    print(f"wrote {args.out / request.id}/ ({', '.join(record['files'].values())})")
    return 0
