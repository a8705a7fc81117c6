"""Dataset collection with a real gripper on a rig: for every (member, AoA) pair of a
target set, the rig presents the member, and the gripper grasps through the gripper
protocol, is read and released, N times.

The dataset is of the simulated collection's format and validation, its source recorded
(gripper serial, rig, operator's notes), and it resumes after an interruption the same way
(:class:`PartStore`: a pair is kept once all its grasps are done). A grasp that the node
reports as a fault, or whose readings fail validation, is tried again up to ``retries``
times and then recorded as skipped, never stored; a driver that is gone stops the
collection, to be resumed.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from importlib import metadata
from pathlib import Path

from tqdm import tqdm

from trusstouch.drivers.gripper_client import LOST, MALFORMED, ZenohGripper, ZenohRequest
from trusstouch.sim.gripper_description import GripperDescription
from trusstouch.skills.catalogue import Catalogue, Member, TargetSet
from trusstouch.skills.collection_parts import PartStore
from trusstouch.skills.dataset import (
    DatasetMeta,
    RigSource,
    Skipped,
    read_meta,
    table_from_observations,
)
from trusstouch.skills.errors import InputError
from trusstouch.skills.gripper_interface import RequestState
from trusstouch.skills.rig_interface import CollectionStopped, PairSkipped, Rig
from trusstouch.skills.tactile import Observation, SensorFault, SensorLayout

GRASP_TIMEOUT_S = 30.0
log = logging.getLogger(__name__)


class DriverLost(ConnectionError):
    """The gripper's driver stopped answering: the collection stops, to be resumed."""


@dataclass(frozen=True)
class RigCollectionResult:
    path: Path
    stored: int
    """Grasps in the dataset (resumed pairs included)."""
    skipped: int
    """Grasps recorded as skipped, resumed pairs included."""
    faulty_tries: int
    """Tries that failed in this run (retried or, at the last, skipped)."""
    pairs: int
    resumed_pairs: int
    elapsed_s: float


def rig_meta(
    catalogue: Catalogue,
    target: TargetSet,
    members: Sequence[Member],
    gripper: GripperDescription,
    source: RigSource,
    grasps_per_aoa: int,
) -> DatasetMeta:
    return DatasetMeta(
        layout=SensorLayout(fsr_names=gripper.pad_names),
        target_set=target.name,
        members=tuple(m.id for m in members),
        aoa_step_deg=target.aoa_step_deg,
        grasps_per_aoa=grasps_per_aoa,
        seed=0,
        catalogue={"id": catalogue.id, "sha256": catalogue.sha256},
        gripper={"id": gripper.id, "sha256": gripper.sha256},
        settings={},
        versions={p: metadata.version(p) for p in ("trusstouch", "eclipse-zenoh", "numpy")},
        source=source,
    )


class _Grasper:
    """Grasps, reads and releases through one gripper driver, with its retries."""

    def __init__(
        self, gripper: ZenohGripper, layout: SensorLayout, retries: int, timeout_s: float
    ) -> None:
        self.gripper, self.layout = gripper, layout
        self.retries, self.timeout_s = retries, timeout_s
        self.faulty_tries = 0

    def _wait(self, op: str, request: Callable[[], ZenohRequest]) -> ZenohRequest:
        req = request()
        if req.wait(self.timeout_s) is not RequestState.DONE and req.code in (LOST, None):
            raise DriverLost(f"gripper driver lost during {op}: {req.error or 'no reply'}")
        return req

    def release(self) -> None:
        """Open the gripper; one that will not open stops the collection (the rig must not
        turn a member the gripper holds)."""
        for _ in range(self.retries + 1):
            if self._wait("release", self.gripper.release).state is RequestState.DONE:
                return
        raise CollectionStopped("the gripper does not open: stopped with the member held")

    def once(self) -> tuple[Observation | None, str, float]:
        """One grasp: its reading, or None and why it cannot be kept; its duration."""
        t0 = time.monotonic()
        req = self._wait("grasp", self.gripper.grasp)
        took = time.monotonic() - t0
        try:
            if req.code == MALFORMED:
                return None, f"readings failed validation: {req.error}", took
            if req.state is not RequestState.DONE:
                return None, f"the node reported {req.error}", took
            if req.observation is None:
                return None, "the grasp's reply has no reading", took
            req.observation.validate(self.layout)
            return req.observation, "", took
        except SensorFault as e:
            return None, f"readings failed validation: {e}", took
        finally:
            self.release()

    def grasp(self, member: Member, aoa_deg: float, k: int) -> tuple[Observation, float] | Skipped:
        """Grasp ``k`` of a pair and its duration, tried up to ``retries`` more times, or
        the record of its skipping."""
        why, tries = "", self.retries + 1
        for attempt in range(1, tries + 1):
            obs, why, took = self.once()
            if obs is not None:
                return obs, took
            self.faulty_tries += 1
            log.info("%s at %+g deg, grasp %d, try %d: %s", member.id, aoa_deg, k, attempt, why)
        log.warning("%s at %+g deg, grasp %d skipped after %d tries", member.id, aoa_deg, k, tries)
        return Skipped(member=member.id, aoa_deg=aoa_deg, grasp=k, attempts=tries, reason=why)


def rig_collect(
    catalogue: Catalogue,
    target: TargetSet,
    description: GripperDescription,
    gripper: ZenohGripper,
    rig: Rig,
    out: str | Path,
    grasps_per_aoa: int,
    source: RigSource,
    members: Sequence[str] | None = None,
    progress: bool = True,
    grasp_timeout_s: float = GRASP_TIMEOUT_S,
) -> RigCollectionResult:
    """Collect (or resume collecting) ``target`` (only ``members`` of it, when given) on
    ``rig`` with ``gripper``, described by ``description``."""
    if grasps_per_aoa < 1:
        raise InputError(f"grasps per AoA must be at least 1, got {grasps_per_aoa}")
    chosen = _members(target, members)
    meta = rig_meta(catalogue, target, chosen, description, source, grasps_per_aoa)
    pairs = [(m, a) for m, a in target.pairs() if m in chosen]
    t0 = time.monotonic()
    store = PartStore(out, meta, with_series=False)
    if store.complete:
        skipped_before = len(read_meta(store.out).skipped)
        n = len(pairs) * grasps_per_aoa - skipped_before
        return RigCollectionResult(store.out, n, skipped_before, 0, len(pairs), len(pairs), 0.0)
    todo = store.missing(pairs)
    grasper = _Grasper(gripper, meta.layout, source.retries, grasp_timeout_s)
    bar = tqdm(
        total=len(pairs) * grasps_per_aoa,
        initial=(len(pairs) - len(todo)) * grasps_per_aoa,
        unit="grasp",
        desc=f"set {target.name} on {rig.name}",
        disable=not progress,
        smoothing=0.1,
    )
    skipped_now = 0
    try:
        grasper.release()  # a collection killed mid-grasp may have left it closed
        for member, aoa in todo:
            skipped: list[Skipped] = []
            rows: list[Observation] = []
            indices: list[int] = []
            try:
                with tqdm.external_write_mode():
                    rig.present(member, aoa)
            except PairSkipped as e:
                log.warning("%s at %+g deg: %s", member.id, aoa, e)
                skipped = [
                    Skipped(member=member.id, aoa_deg=aoa, grasp=k, attempts=1, reason=str(e))
                    for k in range(grasps_per_aoa)
                ]
            else:
                for k in range(grasps_per_aoa):
                    got = grasper.grasp(member, aoa, k)
                    if isinstance(got, Skipped):
                        skipped.append(got)
                    else:
                        rows.append(_as_recorded(*got, member, aoa))
                        indices.append(k)
                    bar.update()
            table = table_from_observations(
                rows, meta.layout, [member.canonical_aoa(aoa)] * len(rows), indices, False
            )
            store.save(member.id, aoa, table, skipped)
            skipped_now += len(skipped)
            bar.set_postfix(skipped=skipped_now, refresh=False)
    finally:
        bar.close()
    skipped = store.assemble(pairs)
    return RigCollectionResult(
        store.out,
        len(pairs) * grasps_per_aoa - len(skipped),
        len(skipped),
        grasper.faulty_tries,
        len(pairs),
        len(pairs) - len(todo),
        time.monotonic() - t0,
    )


def _members(target: TargetSet, chosen: Sequence[str] | None) -> list[Member]:
    if not chosen:
        return list(target.members)
    ids = [m.id for m in target.members]
    unknown = [c for c in chosen if c not in ids]
    if unknown:
        raise InputError(f"members {unknown} are not in target set {target.name}: {ids}")
    return [m for m in target.members if m.id in chosen]


def _as_recorded(obs: Observation, took_s: float, member: Member, aoa_deg: float) -> Observation:
    """A rig's grasp with the truth a rig knows: the pair it presented, the AoA it set."""
    return replace(
        obs,
        member=member.id,
        aoa_deg=aoa_deg,
        true_aoa_deg=aoa_deg,
        lateral_mm=0.0,
        axial_mm=0.0,
        sim_time_s=took_s,
    )
