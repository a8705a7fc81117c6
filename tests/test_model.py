"""The tactile model: exact fast votes, safe round trip, clear refusals and errors."""

from __future__ import annotations

import dataclasses
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
from sklearn.ensemble import RandomForestClassifier

from trusstouch.skills.dataset import Dataset, load_dataset
from trusstouch.skills.forest import FlatForest, ForestFormatError
from trusstouch.skills.model import ModelError, TactileModel, train_model
from trusstouch.skills.tactile import Observation, SensorLayout


@pytest.fixture(scope="module")
def ds(small: Path) -> Dataset:
    return load_dataset(small)


@pytest.fixture(scope="module")
def model(ds: Dataset) -> TactileModel:
    return train_model(ds, n_trees=30, seed=1, n_jobs=1)


def test_fast_path_equals_predict_proba_on_every_sample(ds: Dataset) -> None:
    X = ds.features(encoder=True)
    rf = RandomForestClassifier(n_estimators=40, random_state=0, n_jobs=1).fit(X, ds.labels())
    flat = FlatForest.from_sklearn(rf)
    flat.validate(X.shape[1])
    expected = rf.predict_proba(X)
    for i, x in enumerate(X):
        assert np.array_equal(flat.vote_fractions(x), expected[i]), i
    # Unseen inputs too: beyond every threshold, and in between.
    rng = np.random.default_rng(0)
    noise = X + rng.normal(0, 30, X.shape)
    assert np.allclose(flat.predict_proba(noise), rf.predict_proba(noise), atol=1e-15)


def test_model_classes_stats_and_votes(model: TactileModel, ds: Dataset) -> None:
    assert len(model.classes) == len(np.unique(ds.labels()))
    assert set(model.class_member) == set(ds.meta.members)
    i = int(np.flatnonzero(model.classes == "L50x50x5@40")[0])
    assert model.class_aoa_deg[i] == 40.0
    sel = ds.labels() == "L50x50x5@40"
    X = ds.features(encoder=True)
    assert np.allclose(model.mean[i], X[sel].mean(axis=0))
    assert np.all(model.var >= 1.0)
    row = int(np.flatnonzero(sel)[0])
    obs = Observation(fsr=ds.fsr[row], encoder_mm=ds.encoder_mm[row])
    votes = model.vote_fractions(obs)
    assert votes.shape == (len(model.classes),)
    assert votes.sum() == pytest.approx(1.0)


def test_round_trip(model: TactileModel, ds: Dataset, tmp_path: Path) -> None:
    path = model.save(tmp_path / "m.model")
    back = TactileModel.load(path, expected_layout=ds.meta.layout)
    X = ds.features(encoder=True)
    assert np.array_equal(back.forest.predict_proba(X[:50]), model.forest.predict_proba(X[:50]))
    assert np.array_equal(back.classes, model.classes)
    assert np.array_equal(back.var, model.var)
    assert back.training == model.training
    assert back.evidence_floor == model.evidence_floor is not None
    assert model.open_set is not None
    assert back.open_set is not None
    assert np.array_equal(back.open_set.llr_later, model.open_set.llr_later)
    assert np.array_equal(back.open_set.evidence, model.open_set.evidence)
    assert back.open_set.prior_unknown == model.open_set.prior_unknown
    assert back.training["gripper"]["sha256"] == ds.meta.gripper["sha256"]
    # The same seed gives the same file.
    again = train_model(ds, n_trees=30, seed=1, n_jobs=2).save(tmp_path / "again.model")
    assert again.read_bytes() == path.read_bytes()


def test_refuses_other_layouts_and_grippers(
    model: TactileModel, ds: Dataset, tmp_path: Path
) -> None:
    path = model.save(tmp_path / "m.model")
    other = SensorLayout(tuple(f"pad{i}" for i in range(12)))
    with pytest.raises(ModelError, match="sensor layout"):
        TactileModel.load(path, expected_layout=other)
    model.check_compatible(ds.meta)
    foreign = dataclasses.replace(ds.meta, gripper={"id": "gripper7", "sha256": "ab" * 32})
    with pytest.raises(ModelError, match="trained on gripper 'gripper6'"):
        model.check_compatible(foreign)
    with pytest.raises(ModelError, match="sensor layout"):
        model.check_compatible(dataclasses.replace(ds.meta, layout=other))


def test_corrupt_and_missing_files(model: TactileModel, tmp_path: Path) -> None:
    path = model.save(tmp_path / "m.model")
    blob = path.read_bytes()
    with pytest.raises(ModelError, match="no such model file"):
        TactileModel.load(tmp_path / "none.model")
    cut = tmp_path / "cut.model"
    cut.write_bytes(blob[: len(blob) // 2])
    with pytest.raises(ModelError, match="not a readable model file"):
        TactileModel.load(cut)
    with zipfile.ZipFile(path) as z:  # flip a byte inside the forest thresholds' data
        info = z.getinfo("forest_threshold.npy")
    start = info.header_offset + 30 + len(info.filename) + len(info.extra)
    flipped = bytearray(blob)
    flipped[start + info.compress_size // 2] ^= 0xFF
    bad = tmp_path / "flipped.model"
    bad.write_bytes(bytes(flipped))
    with pytest.raises(ModelError):
        TactileModel.load(bad)
    junk = tmp_path / "junk.model"
    junk.write_bytes(b"\x00" * 100)
    with pytest.raises(ModelError, match="not a readable model file"):
        TactileModel.load(junk)


def test_altered_arrays_are_caught(model: TactileModel, tmp_path: Path) -> None:
    path = model.save(tmp_path / "m.model")
    with np.load(path, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    arrays["forest_threshold"] = arrays["forest_threshold"] + 1.0
    forged = tmp_path / "forged.model"
    with open(forged, "wb") as f:
        np.savez(f, **arrays)
    with pytest.raises(ModelError, match="checksums"):
        TactileModel.load(forged)
    header = json.loads(bytes(arrays["header"]).decode())
    header["format"] = "something-else"
    arrays["header"] = np.frombuffer(json.dumps(header).encode(), np.uint8)
    with open(forged, "wb") as f:
        np.savez(f, **arrays)
    with pytest.raises(ModelError, match="not a trusstouch-model/1 file"):
        TactileModel.load(forged)


def _with_header(path: Path, out: Path, change: dict[str, object]) -> Path:
    with np.load(path, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    header = json.loads(bytes(arrays["header"]).decode())
    for k, v in change.items():
        if v is None:
            header.pop(k)
        else:
            header[k] = v
    arrays["header"] = np.frombuffer(json.dumps(header).encode(), np.uint8)
    with open(out, "wb") as f:
        np.savez(f, **arrays)
    return out


def test_models_made_before_the_open_set_test_still_load(
    model: TactileModel, tmp_path: Path
) -> None:
    path = model.save(tmp_path / "m.model")
    old = _with_header(path, tmp_path / "old.model", {"open_set": None})
    back = TactileModel.load(old)
    assert back.open_set is None
    assert back.evidence_floor == model.evidence_floor
    assert model.open_set is not None
    table = model.open_set.as_dict()
    unsorted = dict(table, evidence=table["evidence"][::-1])
    for bad in (unsorted, dict(table, llr_first=table["llr_first"][:-1]), [1, 2]):
        with pytest.raises(ModelError, match="inconsistent model file"):
            TactileModel.load(_with_header(path, tmp_path / "bad.model", {"open_set": bad}))


def test_forest_validation_names_the_defect(model: TactileModel) -> None:
    arrays = model.forest.arrays()
    broken = dict(arrays, left=np.where(arrays["left"] >= 0, 10**9, -1).astype(np.int32))
    with pytest.raises(ForestFormatError, match="child indices out of range"):
        FlatForest.from_arrays(broken, model.forest.n_classes, model.n_features)
    with pytest.raises(ForestFormatError, match="features outside"):
        FlatForest.from_arrays(arrays, model.forest.n_classes, 3)
    with pytest.raises(ForestFormatError, match="missing"):
        FlatForest.from_arrays(
            {k: v for k, v in arrays.items() if k != "value"},
            model.forest.n_classes,
            model.n_features,
        )


def test_nan_frame_is_refused(model: TactileModel, ds: Dataset) -> None:
    fsr = ds.fsr[0].astype(np.float64)
    fsr[2] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        model.vote_fractions(Observation(fsr=fsr, encoder_mm=ds.encoder_mm[0]))  # type: ignore[arg-type]
