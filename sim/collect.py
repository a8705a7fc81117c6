"""Tactile data collection: every (member, AoA) pair of a target set, N grasps each.

Pairs are independent simulations, run on dask.distributed (a local cluster by default, or
an existing scheduler). Each finished pair is saved at once, atomically, in ``<out>.parts/``;
an interrupted run, rerun with the same settings, resumes from there with no duplicate and no
lost grasp, and the final dataset is assembled atomically when every pair is in. A part file
that does not hold its pair's rows (truncated, corrupt, other columns) is logged and its pair
collected again.
"""

from __future__ import annotations

import logging
import shutil
import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from tqdm import tqdm

from trusstouch.jobs.cluster import dask_client
from trusstouch.sim.grasp import SimSettings, cached_world
from trusstouch.sim.gripper_description import GripperDescription
from trusstouch.skills.catalogue import Catalogue, Member, TargetSet
from trusstouch.skills.dataset import (
    DatasetError,
    DatasetMeta,
    column_problems,
    read_meta,
    schema,
    table_from_observations,
    write_table,
)
from trusstouch.skills.errors import InputError
from trusstouch.skills.files import atomic_path, write_text_atomic
from trusstouch.skills.tactile import SensorLayout

MANIFEST = "manifest.json"
log = logging.getLogger(__name__)


def layout_of(gripper: GripperDescription) -> SensorLayout:
    return SensorLayout(fsr_names=gripper.pad_names)


def grasp_seed(seed: int, member_id: str, aoa_deg: float, grasp: int) -> np.random.SeedSequence:
    """The seed of one grasp: a function of what it is, never of when or where it ran."""
    aoa_key = round((aoa_deg % 360.0) * 1000)
    return np.random.SeedSequence([seed, zlib.crc32(member_id.encode()), aoa_key, grasp])


def grasp_pair(
    gripper: GripperDescription,
    settings: SimSettings,
    member: Member,
    aoa_deg: float,
    seed: int,
    grasps: int,
) -> pa.Table:
    """All grasps of one (member, AoA) pair as dataset rows (runs on a worker)."""
    world = cached_world(gripper, settings)
    obs = [
        world.grasp(member, aoa_deg, grasp_seed(seed, member.id, aoa_deg, k)) for k in range(grasps)
    ]
    canonical = [member.canonical_aoa(aoa_deg)] * grasps
    return table_from_observations(
        obs, layout_of(gripper), canonical, list(range(grasps)), settings.record_series
    )


@dataclass(frozen=True)
class CollectionResult:
    path: Path
    grasps: int
    pairs: int
    resumed_pairs: int
    elapsed_s: float
    sim_time_s: float


def _versions() -> dict[str, str]:
    return {p: metadata.version(p) for p in ("trusstouch", "pybullet", "numpy")}


def collection_meta(
    catalogue: Catalogue,
    target: TargetSet,
    gripper: GripperDescription,
    settings: SimSettings,
    grasps_per_aoa: int,
    seed: int,
) -> DatasetMeta:
    return DatasetMeta(
        layout=layout_of(gripper),
        target_set=target.name,
        members=tuple(m.id for m in target.members),
        aoa_step_deg=target.aoa_step_deg,
        grasps_per_aoa=grasps_per_aoa,
        seed=seed,
        catalogue={"id": catalogue.id, "sha256": catalogue.sha256},
        gripper={"id": gripper.id, "sha256": gripper.sha256},
        settings=settings.as_dict(),
        versions=_versions(),
    )


def _part_name(member_id: str, aoa_deg: float) -> str:
    safe = "".join(c if c.isalnum() or c in "._-" else "_" for c in member_id)
    return f"{safe}__{aoa_deg:+07.2f}.parquet"


def _part_problem(
    path: Path, want: pa.Schema, member_id: str, aoa_deg: float, grasps: int
) -> str | None:
    """Why the part file of a pair cannot be used (unreadable, other columns, not the pair's
    ``grasps`` rows), or None when it can."""
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowException) as e:
        return f"unreadable ({e})"
    problems = column_problems(table.schema, want)
    if problems:
        return "; ".join(problems)
    if table.num_rows != grasps:
        return f"{table.num_rows} rows, expected {grasps}"
    expected = {
        "member": [member_id] * grasps,
        "aoa_deg": [float(np.float32(aoa_deg))] * grasps,
        "grasp": list(range(grasps)),
    }
    wrong = [name for name, values in expected.items() if table[name].to_pylist() != values]
    return f"{', '.join(wrong)} not the pair's" if wrong else None


def collect(
    catalogue: Catalogue,
    target: TargetSet,
    gripper: GripperDescription,
    out: str | Path,
    grasps_per_aoa: int = 20,
    seed: int = 0,
    settings: SimSettings | None = None,
    workers: int = 2,
    scheduler: str | None = None,
    progress: bool = True,
    on_part: Callable[[Path], None] | None = None,
) -> CollectionResult:
    """Collect (or resume collecting) a dataset; ``workers=0`` runs in this process."""
    if grasps_per_aoa < 1:
        raise InputError(f"grasps per AoA must be at least 1, got {grasps_per_aoa}")
    settings = settings or SimSettings()
    out = Path(out)
    meta = collection_meta(catalogue, target, gripper, settings, grasps_per_aoa, seed)
    pairs = list(target.pairs())
    t0 = time.perf_counter()
    if out.exists():
        existing = read_meta(out)
        if existing.same_source(meta):
            return CollectionResult(
                out, len(pairs) * grasps_per_aoa, len(pairs), len(pairs), 0.0, 0.0
            )
        raise DatasetError(f"{out} exists with other settings; remove it or choose another --out")
    parts = out.with_name(out.name + ".parts")
    manifest = parts / MANIFEST
    if manifest.exists():
        previous = DatasetMeta.from_json(manifest.read_text(), str(manifest))
        if not previous.same_source(meta):
            raise DatasetError(
                f"{parts} holds an interrupted collection with other settings; "
                "rerun it with its own settings, or delete the folder"
            )
    else:
        parts.mkdir(parents=True, exist_ok=True)
        write_text_atomic(manifest, meta.to_json())
    want = schema(meta.layout, settings.record_series)
    todo = []
    for m, a in pairs:
        path = parts / _part_name(m.id, a)
        if not path.exists():
            todo.append((m, a))
        elif (why := _part_problem(path, want, m.id, a, grasps_per_aoa)) is not None:
            log.warning("%s: %s; collecting the pair (%s, %g deg) again", path, why, m.id, a)
            todo.append((m, a))
    resumed = len(pairs) - len(todo)
    bar = tqdm(
        total=len(pairs) * grasps_per_aoa,
        initial=resumed * grasps_per_aoa,
        unit="grasp",
        desc=f"set {target.name}",
        disable=not progress,
        smoothing=0.05,
    )
    sim_time = 0.0

    def save(member_id: str, aoa: float, table: pa.Table) -> None:
        nonlocal sim_time
        path = parts / _part_name(member_id, aoa)
        with atomic_path(path) as tmp:
            pq.write_table(table, tmp)
        sim_time += float(np.sum(table["sim_time_s"].to_numpy()))
        bar.update(table.num_rows)
        if on_part is not None:
            on_part(path)

    args = (gripper, settings)
    try:
        if workers == 0 and not scheduler:
            for m, a in todo:
                save(m.id, a, grasp_pair(*args, m, a, seed, grasps_per_aoa))
        elif todo:
            from distributed import as_completed

            with dask_client(workers, scheduler) as client:
                futures = {
                    client.submit(grasp_pair, *args, m, a, seed, grasps_per_aoa, pure=False): (
                        m.id,
                        a,
                    )
                    for m, a in todo
                }
                for fut in as_completed(futures):
                    save(*futures[fut], fut.result())
    finally:
        bar.close()
    tables = [pq.read_table(parts / _part_name(m.id, a)) for m, a in pairs]
    write_table(out, pa.concat_tables(tables), meta)
    shutil.rmtree(parts)
    return CollectionResult(
        out, len(pairs) * grasps_per_aoa, len(pairs), resumed, time.perf_counter() - t0, sim_time
    )
