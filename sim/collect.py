"""Tactile data collection: every (member, AoA) pair of a target set, N grasps each.

Pairs are independent simulations, run on dask.distributed (a local cluster by default, or
an existing scheduler). Each finished pair is saved at once (:class:`PartStore`), so that an
interrupted run, rerun with the same settings, resumes with no duplicate and no lost grasp.
"""

from __future__ import annotations

import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import numpy as np
import pyarrow as pa
from tqdm import tqdm

from trusstouch.jobs.cluster import dask_client
from trusstouch.sim.grasp import SimSettings, cached_world
from trusstouch.sim.gripper_description import GripperDescription
from trusstouch.skills.catalogue import Catalogue, Member, TargetSet
from trusstouch.skills.collection_parts import PartStore
from trusstouch.skills.dataset import DatasetMeta, table_from_observations
from trusstouch.skills.errors import InputError
from trusstouch.skills.tactile import SensorLayout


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
        obs,
        layout_of(gripper),
        canonical,
        list(range(grasps)),
        settings.record_series,
        settings.load_test,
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
    meta = collection_meta(catalogue, target, gripper, settings, grasps_per_aoa, seed)
    pairs = list(target.pairs())
    t0 = time.perf_counter()
    store = PartStore(out, meta, settings.record_series, settings.load_test)
    if store.complete:
        return CollectionResult(
            store.out, len(pairs) * grasps_per_aoa, len(pairs), len(pairs), 0.0, 0.0
        )
    todo = store.missing(pairs)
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
        path = store.save(member_id, aoa, table)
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
    store.assemble(pairs)
    return CollectionResult(
        store.out,
        len(pairs) * grasps_per_aoa,
        len(pairs),
        resumed,
        time.perf_counter() - t0,
        sim_time,
    )
