"""Tactile datasets: Parquet tables, one row a grasp, with the metadata that makes them
reproducible and comparable (catalogue, gripper, sensor layout, noise settings, seed) and
says where they come from: the simulator, or a real gripper on a rig.

The loader validates the metadata (every key, as written by the collection), the columns
(exactly the sensor layout's, in order), the rows (at least one, each grasp once) and the
values, and names what is wrong; writes are atomic.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Annotated, Any, Literal, get_args

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from numpy.typing import NDArray
from pydantic import AfterValidator, Field, StrictInt, model_validator

from trusstouch.skills.errors import InputError
from trusstouch.skills.files import atomic_path
from trusstouch.skills.schema import Strict, invalid, validate_data
from trusstouch.skills.tactile import Observation, SensorLayout

Format = Literal["trusstouch-dataset/2", "trusstouch-dataset/1"]
FORMAT: str = get_args(Format)[0]
"""What is written. Format 1 (before a dataset said its source) is read as simulated."""
META_KEY = b"trusstouch"
LABEL_SEPARATOR = "@"


class DatasetError(InputError):
    """A dataset file is missing, unreadable, or fails validation; the message says where."""


def _unique(names: list[str]) -> list[str]:
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ValueError(f"{repeated} repeated")
    return names


def _sha256(text: str) -> str:
    if len(text) != 64 or text.strip("0123456789abcdef"):
        raise ValueError(f"must be a SHA-256 hash (64 hex digits), got {text!r}")
    return text


Name = Annotated[str, Field(strict=True, min_length=1)]
Text = Annotated[str, Field(strict=True)]


class SimSource(Strict):
    """A dataset simulated by ``sim collect``: its ``settings`` are the simulator's."""

    kind: Literal["sim"] = "sim"


class RigSource(Strict):
    """A dataset recorded with a real gripper (``rig collect``): which part, on which rig,
    how its AoAs were set, and what the operator noted. Its truth columns are the rig's
    commanded values (``true_aoa_deg`` is the AoA set, the offsets 0) and ``sim_time_s``
    holds each grasp's measured duration."""

    kind: Literal["rig"] = "rig"
    gripper_serial: Text
    rig: Text
    aoa_mode: Literal["turntable", "prompt"]
    driver: Name
    """The gripper driver's robot/gripper name on zenoh."""
    notes: Text = ""
    retries: Annotated[StrictInt, Field(ge=0)]
    """How often a faulty grasp was tried again before it was skipped."""


Source = Annotated[SimSource | RigSource, Field(discriminator="kind")]


class Skipped(Strict):
    """A grasp a collection tried and did not store: its pair, index, tries and the last
    reason (a fault the node reported, readings that failed validation)."""

    member: Name
    aoa_deg: float
    grasp: Annotated[StrictInt, Field(ge=0)]
    attempts: Annotated[StrictInt, Field(ge=1)]
    reason: Text


class _Stamp(Strict):
    """The catalogue or gripper a dataset was made with: its id and its file's hash."""

    id: Name
    sha256: Annotated[str, Field(strict=True), AfterValidator(_sha256)]


class _Layout(Strict):
    fsr_names: Annotated[list[Name], Field(min_length=1), AfterValidator(_unique)]
    encoder_names: Annotated[list[Name], AfterValidator(_unique)]
    adc_max: Annotated[StrictInt, Field(ge=1)]


class _MetaFile(Strict):
    """The ``trusstouch`` metadata as :meth:`DatasetMeta.to_json` writes it: every key is
    required, so metadata stripped of any is refused rather than half-trusted."""

    format: Format
    layout: _Layout
    target_set: Name
    members: Annotated[list[Name], Field(min_length=1), AfterValidator(_unique)]
    aoa_step_deg: Annotated[float, Field(gt=0, le=360)]
    grasps_per_aoa: Annotated[StrictInt, Field(ge=1)]
    seed: Annotated[StrictInt, Field(ge=0)]
    catalogue: _Stamp
    gripper: _Stamp
    settings: dict[str, Any]
    versions: dict[str, str] = Field(default_factory=dict)
    source: Source | None = None
    skipped: list[Skipped] | None = None

    @model_validator(mode="after")
    def _of_its_format(self) -> _MetaFile:
        if self.format == FORMAT and (self.source is None or self.skipped is None):
            raise ValueError(f"{FORMAT} metadata records its source and its skipped grasps")
        if self.format != FORMAT and (self.source is not None or self.skipped is not None):
            raise ValueError(f"{self.format} metadata has no source or skipped grasps")
        if not isinstance(self.source, RigSource) and not self.settings:
            raise invalid(
                type(self).__name__, [(("settings",), "must record the simulator's settings")]
            )
        return self


@dataclass(frozen=True)
class DatasetMeta:
    """What produced a dataset: enough to reproduce it and to refuse mixing it wrongly."""

    layout: SensorLayout
    target_set: str
    members: tuple[str, ...]
    aoa_step_deg: float
    grasps_per_aoa: int
    seed: int
    catalogue: dict[str, str]
    gripper: dict[str, str]
    settings: dict[str, Any]
    versions: dict[str, str] = field(default_factory=dict)
    source: SimSource | RigSource = field(default_factory=SimSource)
    skipped: tuple[Skipped, ...] = ()
    """Grasps tried and not stored (a rig's faults): the dataset lacks their rows."""

    @property
    def simulated(self) -> bool:
        return isinstance(self.source, SimSource)

    def to_json(self) -> str:
        d = {
            "format": FORMAT,
            "layout": self.layout.as_dict(),
            "target_set": self.target_set,
            "members": list(self.members),
            "aoa_step_deg": self.aoa_step_deg,
            "grasps_per_aoa": self.grasps_per_aoa,
            "seed": self.seed,
            "catalogue": self.catalogue,
            "gripper": self.gripper,
            "settings": self.settings,
            "versions": self.versions,
            "source": self.source.model_dump(),
            "skipped": [k.model_dump() for k in self.skipped],
        }
        return json.dumps(d, sort_keys=True)

    @classmethod
    def from_json(cls, text: str, source: str) -> DatasetMeta:
        """The metadata of ``source``; :class:`DatasetError` names every key that is
        missing, unknown or out of bounds."""
        try:
            d = json.loads(text)
        except json.JSONDecodeError as e:
            raise DatasetError(f"{source}: malformed trusstouch metadata (not JSON: {e})") from e
        spec = validate_data(
            _MetaFile, d, f"{source}: trusstouch metadata", lambda p: DatasetError("; ".join(p))
        )
        layout = spec.layout
        return cls(
            layout=SensorLayout(
                tuple(layout.fsr_names), tuple(layout.encoder_names), layout.adc_max
            ),
            target_set=spec.target_set,
            members=tuple(spec.members),
            aoa_step_deg=spec.aoa_step_deg,
            grasps_per_aoa=spec.grasps_per_aoa,
            seed=spec.seed,
            catalogue=spec.catalogue.model_dump(),
            gripper=spec.gripper.model_dump(),
            settings=spec.settings,
            versions=spec.versions,
            source=spec.source or SimSource(),
            skipped=tuple(spec.skipped or ()),
        )

    def same_source(self, other: DatasetMeta) -> bool:
        """Whether two datasets come from the same catalogue, gripper, settings, seed and
        source (the versions and the grasps skipped along the way aside)."""
        a, b = json.loads(self.to_json()), json.loads(other.to_json())
        for d in (a, b):
            d.pop("versions")
            d.pop("skipped")
        return bool(a == b)


def fsr_columns(layout: SensorLayout) -> list[str]:
    return [f"fsr_{n}" for n in layout.fsr_names]


TRUTH_COLUMNS: dict[str, pa.DataType] = {
    "member": pa.string(),
    "aoa_deg": pa.float32(),
    "canonical_aoa_deg": pa.float32(),
    "grasp": pa.int32(),
    "true_aoa_deg": pa.float32(),
    "lateral_mm": pa.float32(),
    "axial_mm": pa.float32(),
    "sim_time_s": pa.float32(),
}


LOAD_COLUMNS: dict[str, pa.DataType] = {
    "load_margin": pa.float32(),
    "load_slip_mm": pa.float32(),
    "load_rotation_deg": pa.float32(),
    "load_pad_drop": pa.float32(),
    "load_pad_shift": pa.float32(),
    "load_stroke_change_mm": pa.float32(),
}
"""A simulated grasp's load test (``sim collect --load-test``): see Observation."""


def schema(layout: SensorLayout, with_series: bool, with_load: bool = False) -> pa.Schema:
    fields = [pa.field(k, t) for k, t in TRUTH_COLUMNS.items()]
    fields += [pa.field(c, pa.int16()) for c in fsr_columns(layout)]
    fields += [pa.field(c, pa.float32()) for c in layout.encoder_names]
    if with_load:
        fields += [pa.field(k, t) for k, t in LOAD_COLUMNS.items()]
    if with_series:
        fields.append(pa.field("series", pa.list_(pa.float32())))
    return pa.schema(fields)


def table_from_observations(
    observations: Sequence[Observation],
    layout: SensorLayout,
    canonical_aoa_deg: Sequence[float],
    grasps: Sequence[int],
    with_series: bool,
    with_load: bool = False,
) -> pa.Table:
    """Rows for simulated grasps (every truth field must be set, and with ``with_load``
    every load test's)."""
    cols: dict[str, Any] = {
        "member": [o.member for o in observations],
        "aoa_deg": [o.aoa_deg for o in observations],
        "canonical_aoa_deg": list(canonical_aoa_deg),
        "grasp": list(grasps),
        "true_aoa_deg": [o.true_aoa_deg for o in observations],
        "lateral_mm": [o.lateral_mm for o in observations],
        "axial_mm": [o.axial_mm for o in observations],
        "sim_time_s": [o.sim_time_s for o in observations],
    }
    fsr = np.array([o.fsr for o in observations], dtype=np.int16).reshape(-1, layout.n_fsr)
    for i, c in enumerate(fsr_columns(layout)):
        cols[c] = fsr[:, i]
    enc = np.array([o.encoder_mm for o in observations], dtype=np.float32)
    for i, c in enumerate(layout.encoder_names):
        cols[c] = enc.reshape(-1, len(layout.encoder_names))[:, i]
    if with_load:
        for name in LOAD_COLUMNS:
            cols[name] = [getattr(o, name) for o in observations]
    if with_series:
        cols["series"] = [
            [] if o.series is None else o.series.ravel().tolist() for o in observations
        ]
    return pa.table(cols, schema=schema(layout, with_series, with_load))


@dataclass(frozen=True)
class LoadTests:
    """The load tests of a dataset's grasps, one value a row (see Observation)."""

    margin: NDArray[np.float32]
    slip_mm: NDArray[np.float32]
    rotation_deg: NDArray[np.float32]
    pad_drop: NDArray[np.float32]
    pad_shift: NDArray[np.float32]
    stroke_change_mm: NDArray[np.float32]

    def subset(self, rows: NDArray[np.bool_] | NDArray[np.intp]) -> LoadTests:
        return LoadTests(*(getattr(self, f.name)[rows] for f in fields(self)))


@dataclass(frozen=True)
class Dataset:
    """A validated dataset in memory: arrays, one row a grasp."""

    meta: DatasetMeta
    fsr: NDArray[np.int16]
    encoder_mm: NDArray[np.float32]
    member: NDArray[np.str_]
    aoa_deg: NDArray[np.float32]
    canonical_aoa_deg: NDArray[np.float32]
    grasp: NDArray[np.int32]
    true_aoa_deg: NDArray[np.float32]
    series: list[NDArray[np.float32]] | None = None
    load: LoadTests | None = None

    def __len__(self) -> int:
        return len(self.member)

    def subset(self, rows: NDArray[np.bool_] | NDArray[np.intp]) -> Dataset:
        """The grasps selected by a boolean mask or an index array."""
        series = (
            None if self.series is None else [self.series[i] for i in np.arange(len(self))[rows]]
        )
        return replace(
            self,
            fsr=self.fsr[rows],
            encoder_mm=self.encoder_mm[rows],
            member=self.member[rows],
            aoa_deg=self.aoa_deg[rows],
            canonical_aoa_deg=self.canonical_aoa_deg[rows],
            grasp=self.grasp[rows],
            true_aoa_deg=self.true_aoa_deg[rows],
            series=series,
            load=None if self.load is None else self.load.subset(rows),
        )

    def features(self, encoder: bool = False) -> NDArray[np.float64]:
        """The classifier's inputs: FSR counts, optionally followed by encoder strokes."""
        x = self.fsr.astype(np.float64)
        return np.hstack([x, self.encoder_mm.astype(np.float64)]) if encoder else x

    def labels(self, kind: str = "pair") -> NDArray[np.str_]:
        """Class labels: ``pair`` (member@AoA), ``canonical`` (member@canonical AoA) or
        ``member``."""
        if kind == "member":
            return self.member
        aoa = self.aoa_deg if kind == "pair" else self.canonical_aoa_deg
        if kind not in ("pair", "canonical"):
            raise ValueError(f"label kind must be pair, canonical or member, got {kind!r}")
        return np.char.add(np.char.add(self.member, LABEL_SEPARATOR), aoa.astype(int).astype(str))


def write_table(path: str | Path, table: pa.Table, meta: DatasetMeta) -> None:
    """Write ``table`` with ``meta`` to ``path`` atomically."""
    table = table.replace_schema_metadata({META_KEY: meta.to_json().encode()})
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, compression="zstd")


def read_meta(path: str | Path) -> DatasetMeta:
    """The metadata of a dataset file, without reading its rows."""
    source = str(path)
    try:
        md = pq.read_schema(path).metadata or {}
    except FileNotFoundError:
        raise DatasetError(f"{source}: no such dataset file") from None
    except (OSError, pa.ArrowException) as e:
        raise DatasetError(f"{source}: not a readable Parquet file ({e})") from e
    if META_KEY not in md:
        raise DatasetError(f"{source}: Parquet file without trusstouch metadata")
    return DatasetMeta.from_json(md[META_KEY].decode(), source)


def column_problems(given: pa.Schema, want: pa.Schema) -> list[str]:
    """How a table's columns differ from ``want``: the columns must be exactly the sensor
    layout's, of their types and in their order (a model's inputs are in that order)."""
    names, expected = given.names, want.names
    problems = [
        f"column {n!r} appears {names.count(n)} times"
        for n in sorted(set(names))
        if names.count(n) > 1
    ]
    problems += [f"missing column {n!r}" for n in expected if n not in names]
    problems += [
        f"unknown column {n!r} (not of the sensor layout)" for n in names if n not in expected
    ]
    if problems:
        return problems
    problems = [
        f"column {f.name!r} is {given.field(f.name).type}, expected {f.type}"
        for f in want
        if not given.field(f.name).type.equals(f.type)
    ]
    i = next((i for i, (a, b) in enumerate(zip(names, expected, strict=True)) if a != b), None)
    if i is not None:
        problems.append(
            f"column {i} is {names[i]!r}, expected {expected[i]!r} (the sensor layout's order)"
        )
    return problems


def load_dataset(path: str | Path, expected_layout: SensorLayout | None = None) -> Dataset:
    """Read and validate a dataset; raise :class:`DatasetError` naming each problem found."""
    source = str(path)
    meta = read_meta(path)
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowException) as e:
        raise DatasetError(f"{source}: cannot read rows ({e})") from e
    layout = meta.layout
    if expected_layout is not None and expected_layout != layout:
        raise DatasetError(
            f"{source}: sensor layout {list(layout.fsr_names)} does not match the expected "
            f"{list(expected_layout.fsr_names)}"
        )
    with_load = "load_margin" in table.column_names
    problems = column_problems(
        table.schema, schema(layout, "series" in table.column_names, with_load)
    )
    if not problems and table.num_rows == 0:
        problems.append("no rows: a dataset holds at least one grasp")
    if problems:
        raise DatasetError(f"{source}: " + "; ".join(problems))
    fsr = np.column_stack([table[c].to_numpy(zero_copy_only=False) for c in fsr_columns(layout)])
    enc = np.column_stack(
        [table[c].to_numpy(zero_copy_only=False) for c in layout.encoder_names]
    ).astype(np.float32)
    measured = [*TRUTH_COLUMNS, *(LOAD_COLUMNS if with_load else ())]
    numeric = {c: table[c].to_numpy(zero_copy_only=False) for c in measured if c != "member"}

    def rows(mask: NDArray[np.bool_]) -> str:
        idx = np.flatnonzero(mask)
        shown = ", ".join(map(str, idx[:5])) + (", ..." if len(idx) > 5 else "")
        return f"{len(idx)} rows ({shown})"

    for name, arr in [*numeric.items(), *zip(layout.encoder_names, enc.T, strict=True)]:
        bad = ~np.isfinite(np.asarray(arr, dtype=np.float64))
        if bad.any():
            problems.append(f"{name} is NaN or infinite in {rows(bad)}")
    for i, c in enumerate(fsr_columns(layout)):
        col = table[c]
        if col.null_count:
            problems.append(f"{c} is null in {col.null_count} rows")
        out = (fsr[:, i] < 0) | (fsr[:, i] > layout.adc_max)
        if out.any():
            problems.append(f"{c} outside 0..{layout.adc_max} in {rows(out)}")
    member = np.asarray(table["member"].to_pylist(), dtype=np.str_)
    unknown = sorted(set(member.tolist()) - set(meta.members))
    if unknown:
        problems.append(
            f"members {unknown} are not in the dataset's target set {list(meta.members)}"
        )
    aoa = numeric["aoa_deg"].astype(np.float64)
    off_grid = np.abs((aoa / meta.aoa_step_deg) - np.round(aoa / meta.aoa_step_deg)) > 1e-3
    if off_grid.any():
        problems.append(f"aoa_deg off the {meta.aoa_step_deg} deg grid in {rows(off_grid)}")
    grasp = numeric["grasp"]
    beyond = (grasp < 0) | (grasp >= meta.grasps_per_aoa)
    if beyond.any():
        problems.append(f"grasp outside 0..{meta.grasps_per_aoa - 1} in {rows(beyond)}")
    keys = np.rec.fromarrays([member, aoa, grasp])
    _, first = np.unique(keys, return_index=True)
    repeated = np.ones(len(keys), dtype=bool)
    repeated[first] = False
    if repeated.any():
        problems.append(f"(member, aoa_deg, grasp) repeated in {rows(repeated)}")
    if problems:
        raise DatasetError(f"{source}: " + "; ".join(problems))
    series = None
    if "series" in table.column_names:
        width = 2 + layout.n_fsr
        series = [
            np.asarray(s, dtype=np.float32).reshape(-1, width) for s in table["series"].to_pylist()
        ]
    return Dataset(
        meta=meta,
        fsr=fsr.astype(np.int16),
        encoder_mm=enc,
        member=member,
        aoa_deg=numeric["aoa_deg"].astype(np.float32),
        canonical_aoa_deg=numeric["canonical_aoa_deg"].astype(np.float32),
        grasp=numeric["grasp"].astype(np.int32),
        true_aoa_deg=numeric["true_aoa_deg"].astype(np.float32),
        series=series,
        load=LoadTests(*(numeric[c].astype(np.float32) for c in LOAD_COLUMNS))
        if with_load
        else None,
    )


def combine(datasets: Sequence[Dataset]) -> Dataset:
    """Several datasets as one (real and simulated grasps trained on together). They must
    share what makes their grasps comparable: the sensor layout, the catalogue, the gripper
    description and the AoA grid; the first one's metadata stands for the rest, with the
    members of all. Closing series are kept only when every dataset has them."""
    if not datasets:
        raise DatasetError("no dataset to combine")
    first = datasets[0].meta
    for ds in datasets[1:]:
        m = ds.meta
        differs = [
            what
            for what, a, b in (
                ("sensor layout", m.layout, first.layout),
                ("catalogue", m.catalogue, first.catalogue),
                ("gripper description", m.gripper, first.gripper),
                ("AoA step", m.aoa_step_deg, first.aoa_step_deg),
            )
            if a != b
        ]
        if differs:
            raise DatasetError(
                f"cannot combine a {m.source.kind} dataset of set {m.target_set} with a "
                f"{first.source.kind} dataset of set {first.target_set}: "
                f"{', '.join(differs)} differ"
            )
    if len(datasets) == 1:
        return datasets[0]
    members = tuple(dict.fromkeys(m for ds in datasets for m in ds.meta.members))
    series = (
        None
        if any(ds.series is None for ds in datasets)
        else [s for ds in datasets for s in ds.series or ()]
    )
    load = (
        None
        if any(ds.load is None for ds in datasets)
        else LoadTests(
            *(
                np.concatenate([getattr(ds.load, f.name) for ds in datasets])
                for f in fields(LoadTests)
            )
        )
    )

    def stacked(name: str) -> Any:
        return np.concatenate([getattr(ds, name) for ds in datasets])

    return Dataset(
        meta=replace(first, members=members),
        fsr=stacked("fsr"),
        encoder_mm=stacked("encoder_mm"),
        member=stacked("member"),
        aoa_deg=stacked("aoa_deg"),
        canonical_aoa_deg=stacked("canonical_aoa_deg"),
        grasp=stacked("grasp"),
        true_aoa_deg=stacked("true_aoa_deg"),
        series=series,
        load=load,
    )
