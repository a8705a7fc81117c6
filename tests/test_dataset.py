"""Dataset round trip, atomic writes and clear errors on broken files."""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from trusstouch.cli.main import main
from trusstouch.sim.gripper_description import GripperDescription
from trusstouch.skills.catalogue import Catalogue
from trusstouch.skills.dataset import META_KEY, DatasetError, load_dataset, read_meta
from trusstouch.skills.tactile import SensorLayout


def test_round_trip(small: Path, catalogue: Catalogue, gripper: GripperDescription) -> None:
    ds = load_dataset(small, expected_layout=SensorLayout(gripper.pad_names))
    target = catalogue.target_set(1)
    assert len(ds) == 4 * len(list(target.pairs()))
    assert ds.meta.seed == 7
    assert ds.meta.target_set == "1"
    assert ds.meta.catalogue["sha256"] == catalogue.sha256
    assert ds.meta.gripper["sha256"] == gripper.sha256
    assert ds.meta.settings["jitter"]["lateral_mm"] == 3.0
    assert set(ds.meta.versions) == {"trusstouch", "pybullet", "numpy"}
    assert ds.fsr.shape == (len(ds), gripper.n_fsr)
    assert ds.fsr.dtype == np.int16
    assert ds.features(encoder=True).shape == (len(ds), gripper.n_fsr + 3)
    labels = ds.labels("pair")
    assert len(np.unique(labels)) == len(list(target.pairs()))
    assert set(ds.labels("member")) == {m.id for m in target.members}
    chs = ds.member == "CHS48.3x3.2"
    assert np.all(ds.canonical_aoa_deg[chs] == 0.0)
    assert ds.series is not None
    assert all(s.shape[1] == 2 + gripper.n_fsr for s in ds.series)


def _rewrite(src: Path, dst: Path, edit: object) -> Path:
    table = pq.read_table(src)
    table = edit(table)  # type: ignore[operator]
    pq.write_table(table, dst)
    return dst


def test_missing_and_unreadable_files(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="no such dataset file"):
        load_dataset(tmp_path / "none.parquet")
    junk = tmp_path / "junk.parquet"
    junk.write_bytes(b"PAR1 this is not parquet")
    with pytest.raises(DatasetError, match="not a readable Parquet file"):
        load_dataset(junk)
    plain = tmp_path / "plain.parquet"
    pq.write_table(pa.table({"x": [1, 2]}), plain)
    with pytest.raises(DatasetError, match="without trusstouch metadata"):
        load_dataset(plain)


def test_truncated_file(small: Path, tmp_path: Path) -> None:
    cut = tmp_path / "cut.parquet"
    cut.write_bytes(small.read_bytes()[: small.stat().st_size // 2])
    with pytest.raises(DatasetError, match=r"cut\.parquet"):
        load_dataset(cut)


def test_nan_and_out_of_range_values_are_named(small: Path, tmp_path: Path) -> None:
    def poison(t: pa.Table) -> pa.Table:
        enc = t["stroke_stall_mm"].to_numpy().copy()
        enc[[3, 8]] = np.nan
        fsr = t["fsr_left2"].to_numpy().copy()
        fsr[5] = 2000
        t = t.set_column(
            t.schema.get_field_index("stroke_stall_mm"),
            "stroke_stall_mm",
            pa.array(enc, pa.float32()),
        )
        return t.set_column(
            t.schema.get_field_index("fsr_left2"), "fsr_left2", pa.array(fsr, pa.int16())
        )

    bad = _rewrite(small, tmp_path / "bad.parquet", poison)
    with pytest.raises(DatasetError) as e:
        load_dataset(bad)
    msg = str(e.value)
    assert "stroke_stall_mm is NaN or infinite in 2 rows (3, 8)" in msg
    assert "fsr_left2 outside 0..1023 in 1 rows (5)" in msg


def test_schema_and_layout_problems(small: Path, tmp_path: Path) -> None:
    dropped = _rewrite(small, tmp_path / "drop.parquet", lambda t: t.drop_columns(["fsr_palm0"]))
    with pytest.raises(DatasetError, match="missing column 'fsr_palm0'"):
        load_dataset(dropped)
    other = SensorLayout(tuple(f"s{i}" for i in range(12)))
    with pytest.raises(DatasetError, match="does not match the expected"):
        load_dataset(small, expected_layout=other)
    meta = pq.read_schema(small).metadata
    assert META_KEY in meta
    broken = tmp_path / "meta.parquet"
    t = pq.read_table(small).replace_schema_metadata({META_KEY: b"{not json"})
    pq.write_table(t, broken)
    with pytest.raises(DatasetError, match="malformed trusstouch metadata"):
        read_meta(broken)


def _with_meta(src: Path, dst: Path, edit: Callable[[dict[str, Any]], None]) -> Path:
    table = pq.read_table(src)
    meta = json.loads(table.schema.metadata[META_KEY])
    edit(meta)
    pq.write_table(table.replace_schema_metadata({META_KEY: json.dumps(meta).encode()}), dst)
    return dst


def _swap(t: pa.Table, a: str, b: str) -> pa.Table:
    names = t.column_names
    i, j = names.index(a), names.index(b)
    names[i], names[j] = names[j], names[i]
    return t.select(names)


@pytest.mark.parametrize(
    ("edit", "expected"),
    [
        (
            lambda t: t.append_column("fsr_palm2", t["fsr_palm0"]),
            "unknown column 'fsr_palm2' (not of the sensor layout)",
        ),
        (
            lambda t: _swap(t, "fsr_left0", "fsr_left1"),
            "column 10 is 'fsr_left1', expected 'fsr_left0' (the sensor layout's order)",
        ),
        (lambda t: t.slice(0, 0), "no rows: a dataset holds at least one grasp"),
        (
            lambda t: t.set_column(3, "grasp", pa.array(np.zeros(len(t), np.int32))),
            "(member, aoa_deg, grasp) repeated in ",
        ),
    ],
    ids=["extra-pad", "swapped-pads", "no-rows", "repeated-grasps"],
)
def test_columns_and_rows_must_match_the_metadata(
    small: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], edit: Any, expected: str
) -> None:
    bad = _rewrite(small, tmp_path / "bad.parquet", edit)
    with pytest.raises(DatasetError, match=re.escape(f"{bad}: ")) as e:
        load_dataset(bad)
    assert expected in str(e.value)
    assert main(["dataset", "check", str(bad)]) == 2
    assert main(["train", "--dataset", str(bad), "--out", str(tmp_path / "m.model")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2
    assert all(line.startswith(f"trusstouch: error: {bad}: ") and expected in line for line in err)


@pytest.mark.parametrize(
    ("edit", "expected"),
    [
        (lambda m: m.update(catalogue={}), "catalogue.id: required; "),
        (lambda m: m["gripper"].update(sha256="0"), "gripper.sha256: must be a SHA-256 hash"),
        (lambda m: m.pop("settings"), "settings: required"),
        (lambda m: m.update(settings={}), "settings: must record the simulator's settings"),
        (lambda m: m.update(members=[]), "members: List should have at least 1 item"),
        (lambda m: m.update(grasps_per_aoa=0), "grasps_per_aoa: must be greater than or equal"),
        (lambda m: m["layout"].update(fsr_names=[]), "layout.fsr_names: List should have at"),
        (lambda m: m.update(colour="red"), "colour: unknown key"),
    ],
    ids=[
        *("catalogue", "gripper-hash", "no-settings", "empty-settings"),
        *("members", "grasps", "layout", "unknown"),
    ],
)
def test_stripped_metadata_is_refused(
    small: Path, tmp_path: Path, edit: Callable[[dict[str, Any]], None], expected: str
) -> None:
    bad = _with_meta(small, tmp_path / "meta.parquet", edit)
    with pytest.raises(DatasetError) as e:
        load_dataset(bad)
    assert str(e.value).startswith(f"{bad}: trusstouch metadata: ")
    assert expected in str(e.value)
