"""Resumable dataset collection: every finished (member, AoA) pair is saved at once,
atomically, in ``<out>.parts/`` beside a manifest of the collection's metadata. An
interrupted collection, rerun with the same metadata, resumes from there with no duplicate
and no lost grasp; a part that does not hold its pair (truncated, corrupt, other columns)
is logged and its pair collected again; the dataset is assembled atomically when every pair
is in. The simulated collection and the rig's share it.
"""

from __future__ import annotations

import json
import logging
import shutil
from collections.abc import Iterable, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from trusstouch.skills.catalogue import Member
from trusstouch.skills.dataset import (
    DatasetError,
    DatasetMeta,
    Skipped,
    column_problems,
    read_meta,
    schema,
    write_table,
)
from trusstouch.skills.files import atomic_path, write_text_atomic

MANIFEST = "manifest.json"
SKIPPED_KEY = b"trusstouch-skipped"
"""A part's metadata: the grasps of its pair tried and not stored."""
log = logging.getLogger(__name__)

Pair = tuple[Member, float]


def part_name(member_id: str, aoa_deg: float) -> str:
    safe = "".join(c if c.isalnum() or c in "._-" else "_" for c in member_id)
    return f"{safe}__{aoa_deg:+07.2f}.parquet"


class PartStore:
    """The parts of one collection into ``out`` with ``meta``. ``complete`` says that
    ``out`` is already there, from the same source; one from another is refused, as is an
    interrupted collection with other metadata."""

    def __init__(
        self, out: str | Path, meta: DatasetMeta, with_series: bool, with_load: bool = False
    ) -> None:
        self.out, self.meta = Path(out), meta
        self.parts = self.out.with_name(self.out.name + ".parts")
        self.schema = schema(meta.layout, with_series, with_load)
        self.complete = False
        if self.out.exists():
            if not read_meta(self.out).same_source(meta):
                raise DatasetError(
                    f"{self.out} exists with other settings; remove it or choose another --out"
                )
            self.complete = True
            return
        manifest = self.parts / MANIFEST
        if manifest.exists():
            previous = DatasetMeta.from_json(manifest.read_text(), str(manifest))
            if not previous.same_source(meta):
                raise DatasetError(
                    f"{self.parts} holds an interrupted collection with other settings; "
                    "rerun it with its own settings, or delete the folder"
                )
        else:
            self.parts.mkdir(parents=True, exist_ok=True)
            write_text_atomic(manifest, meta.to_json())

    def path(self, member_id: str, aoa_deg: float) -> Path:
        return self.parts / part_name(member_id, aoa_deg)

    def missing(self, pairs: Iterable[Pair]) -> list[Pair]:
        """The pairs without a usable part, in order."""
        todo = []
        for m, a in pairs:
            path = self.path(m.id, a)
            if not path.exists():
                todo.append((m, a))
            elif (why := self._problem(path, m.id, a)) is not None:
                log.warning("%s: %s; collecting the pair (%s, %g deg) again", path, why, m.id, a)
                todo.append((m, a))
        return todo

    def _problem(self, path: Path, member_id: str, aoa_deg: float) -> str | None:
        """Why the part of a pair cannot be used (unreadable, other columns, not every grasp
        of the pair once, as a row or as skipped), or None when it can."""
        try:
            table = pq.read_table(path)
            skipped = _skipped_of(table.schema)
        except (OSError, pa.ArrowException, ValueError, DatasetError) as e:
            return f"unreadable ({e})"
        problems = column_problems(table.schema, self.schema)
        if problems:
            return "; ".join(problems)
        if set(table["member"].to_pylist()) - {member_id}:
            return "member not the pair's"
        if set(table["aoa_deg"].to_pylist()) - {float(np.float32(aoa_deg))}:
            return "aoa_deg not the pair's"
        grasps = sorted(table["grasp"].to_pylist() + [k.grasp for k in skipped])
        expected = list(range(self.meta.grasps_per_aoa))
        missing = sorted(set(expected) - set(grasps))
        if missing:
            return f"grasps {missing} neither stored nor skipped"
        return None if grasps == expected else "grasps repeated or out of range"

    def save(
        self, member_id: str, aoa_deg: float, table: pa.Table, skipped: Sequence[Skipped] = ()
    ) -> Path:
        """Keep a finished pair: its rows, and the grasps of it that were skipped."""
        body = json.dumps([k.model_dump() for k in skipped]).encode()
        table = table.replace_schema_metadata({SKIPPED_KEY: body})
        path = self.path(member_id, aoa_deg)
        with atomic_path(path) as tmp:
            pq.write_table(table, tmp)
        return path

    def assemble(self, pairs: Sequence[Pair]) -> list[Skipped]:
        """Write the dataset of every pair's part (atomically) and remove the parts; the
        grasps skipped on the way, which its metadata records."""
        tables = [pq.read_table(self.path(m.id, a)) for m, a in pairs]
        skipped = [k for t in tables for k in _skipped_of(t.schema)]
        rows = pa.concat_tables([t.replace_schema_metadata(None) for t in tables])
        write_table(self.out, rows, replace(self.meta, skipped=tuple(skipped)))
        shutil.rmtree(self.parts)
        return skipped


def _skipped_of(part: pa.Schema) -> list[Skipped]:
    raw = (part.metadata or {}).get(SKIPPED_KEY, b"[]")
    return [Skipped.model_validate(k) for k in json.loads(raw)]
