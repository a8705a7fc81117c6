"""Policies, recogniser and the recognition study, on a clean synthetic model and on real
simulated data."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from trusstouch.skills.catalogue import aoa_grid
from trusstouch.skills.dataset import Dataset, DatasetMeta, load_dataset
from trusstouch.skills.errors import InputError
from trusstouch.skills.model import (
    OPEN_SET_LLR_CLIP,
    OPEN_SET_PRIOR,
    OpenSet,
    TactileModel,
    fit_open_set,
    replay_evidence,
    train_model,
)
from trusstouch.skills.policies import (
    FixedPolicy,
    InfoGainPolicy,
    ThesisPolicy,
    gaussian_divergence,
    make_policy,
)
from trusstouch.skills.recogniser import Recogniser, RecognitionError
from trusstouch.skills.sensor_model import SensorModel
from trusstouch.skills.tactile import Observation, SensorFault, SensorLayout
from trusstouch.studies.recognition_report import write_recognition_report
from trusstouch.studies.recognition_study import run_recognition_study

AOAS = aoa_grid(30)  # 12 AoAs


def _reading(member: int, aoa_index: int) -> np.ndarray:
    """Member 0 reads only its own AoA; member 1 looks like member 0 at even AoAs (an
    ambiguous single grasp) and is told apart at odd ones."""
    x = np.zeros(14)
    if member == 0 or aoa_index % 2 == 0:
        x[aoa_index] = 800.0
    else:
        x[12] = 800.0
    x[13] = 100.0 * member if aoa_index % 2 else 0.0
    return x


@pytest.fixture(scope="module")
def synthetic() -> TactileModel:
    layout = SensorLayout(tuple(f"s{i}" for i in range(14)), encoder_names=())
    rows = [(m, a) for m in (0, 1) for a in range(len(AOAS)) for _ in range(6)]
    rng = np.random.default_rng(0)
    x = np.array([_reading(m, a) for m, a in rows]) + rng.normal(0, 5, (len(rows), 14))
    member = np.array(["A" if m == 0 else "B" for m, _ in rows])
    aoa = AOAS[[a for _, a in rows]].astype(np.float32)
    meta = DatasetMeta(
        layout,
        "synthetic",
        ("A", "B"),
        30.0,
        6,
        0,
        {"id": "x", "sha256": "0"},
        {"id": "g", "sha256": "1"},
        {},
    )
    ds = Dataset(
        meta,
        np.clip(x, 0, 1023).astype(np.int16),
        np.zeros((len(rows), 0), np.float32),
        member,
        aoa,
        aoa,
        np.zeros(len(rows), np.int32),
        aoa,
    )
    return train_model(ds, n_trees=30, use_encoder=False, seed=0, n_jobs=1)


def _obs(member: int, aoa_index: int) -> Observation:
    return Observation(
        fsr=_reading(member, aoa_index % len(AOAS)).astype(np.int16),
        encoder_mm=np.zeros(0, np.float32),
    )


def test_divergences_are_zero_for_equal_and_grow_with_distance() -> None:
    for kind in ("symmetric_kl", "bhattacharyya", "fisher"):
        same = gaussian_divergence(kind, np.array(1.0), np.array(2.0), np.array(1.0), np.array(2.0))
        near = gaussian_divergence(kind, np.array(0.0), np.array(1.0), np.array(1.0), np.array(1.0))
        far = gaussian_divergence(kind, np.array(0.0), np.array(1.0), np.array(3.0), np.array(1.0))
        assert same == pytest.approx(0.0)
        assert 0 < near < far
    assert gaussian_divergence(
        "fisher", np.array(0.0), np.array(1.0), np.array(2.0), np.array(1.0)
    ) == pytest.approx(2.0)
    with pytest.raises(ValueError, match="divergence"):
        gaussian_divergence("l2", np.array(0.0), np.array(1.0), np.array(0.0), np.array(1.0))


@pytest.mark.parametrize("name", ["info_gain", "thesis", "random", "fixed"])
def test_policies_choose_only_reachable_shifts(synthetic: TactileModel, name: str) -> None:
    sensor = SensorModel.of(synthetic, aoa_step_deg=30.0)
    reachable = [60.0, -120.0, 150.0]
    rec = Recogniser(sensor, make_policy(name), reachable_shifts_deg=reachable, confidence=0.999999)
    for start in range(0, 12, 2):
        rec.start()
        k = start
        while not rec.done:
            rec.observe(_obs(1, k))
            if rec.next_shift_deg is not None:
                assert rec.next_shift_deg in reachable
                k += round(rec.next_shift_deg / 30.0)


def test_with_no_reachable_turn_the_recogniser_grasps_again_in_place(
    synthetic: TactileModel,
) -> None:
    sensor = SensorModel.of(synthetic, aoa_step_deg=30.0)
    rec = Recogniser(sensor, InfoGainPolicy(), reachable_shifts_deg=[], confidence=0.999999)
    rec.start()
    rec.observe(_obs(1, 2))  # A and B read alike here: not yet certain
    assert not rec.done
    assert rec.next_shift_deg == 0.0
    rec.observe(_obs(1, 2))
    assert rec.result.history[-1].shift_deg == 0.0  # the belief was not turned


def test_info_gain_and_thesis_turn_to_where_members_differ(synthetic: TactileModel) -> None:
    sensor = SensorModel.of(synthetic, aoa_step_deg=30.0)
    for policy in (InfoGainPolicy(), ThesisPolicy(tau=0.15)):
        rec = Recogniser(sensor, policy, reachable_shifts_deg=[30.0, 60.0])
        rec.start()
        rec.observe(_obs(1, 2))  # even AoA: A and B read alike
        assert not rec.done
        assert rec.next_shift_deg == 30.0  # an odd AoA tells them apart; +60 would not


def test_recogniser_reaches_the_right_answer(synthetic: TactileModel) -> None:
    sensor = SensorModel.of(synthetic, aoa_step_deg=30.0)
    rec = Recogniser(sensor, InfoGainPolicy(), confidence=0.99, budget=6)
    for member in (0, 1):
        for start in range(12):
            rec.start()
            k = start
            while not rec.done:
                rec.observe(_obs(member, k))
                if not rec.done:
                    k += round((rec.next_shift_deg or 0.0) / 30.0)
            r = rec.result
            assert r.member == "AB"[member]
            assert r.reason == "confident"
            if member == 0:  # B reads alike at all odd AoAs: its AoA is not identifiable
                assert r.aoa_deg == AOAS[k % 12]
                assert r.initial_aoa_deg == AOAS[start]
            assert r.grasps <= 3


def test_recogniser_lifecycle_errors_and_faults(synthetic: TactileModel) -> None:
    sensor = SensorModel.of(synthetic, aoa_step_deg=30.0)
    rec = Recogniser(sensor, FixedPolicy(step_deg=90.0), budget=1)
    with pytest.raises(RecognitionError, match="start"):
        rec.observe(_obs(0, 0))
    rec.start()
    bad = _obs(0, 0)
    fsr = bad.fsr.astype(float)
    fsr[3] = np.nan
    with pytest.raises(SensorFault, match="s3"):
        rec.observe(dataclasses.replace(bad, fsr=fsr))  # type: ignore[arg-type]
    rec.observe(_obs(1, 0))
    assert rec.done
    assert rec.result.reason in ("budget", "confident")
    with pytest.raises(RecognitionError, match="finished"):
        rec.observe(_obs(0, 0))
    with pytest.raises(ValueError, match="multiples"):
        rec.set_reachable([45.0])


def test_fixed_policy_takes_the_nearest_reachable(synthetic: TactileModel) -> None:
    sensor = SensorModel.of(synthetic, aoa_step_deg=30.0)
    b = sensor.new_belief()
    d = FixedPolicy(90.0).choose(
        b, np.zeros(24), sensor, [-90.0, 60.0, 150.0], np.random.default_rng(0)
    )
    assert d.shift_deg == 60.0


def test_recognition_study_end_to_end(small: Path, tmp_path: Path) -> None:
    doc = run_recognition_study(
        small, tmp_path, taus=(0.15,), train_fraction=0.5, workers=2, progress=False, stride=6
    )
    labels = {r["policy"] for r in doc["results"]}
    assert labels == {"info_gain", "thesis (tau=0.15)", "random", "fixed (step_deg=90.0)"}
    assert {r["mode"] for r in doc["results"]} == {"replay", "closed_loop"}
    for r in doc["results"]:
        assert r["episodes"] == 24
        assert 1 <= r["mean_grasps"] <= r["max_grasps"] <= 8
        assert 0 <= r["correct_pair_pct"] <= r["correct_member_pct"] <= 100
    page = write_recognition_report(doc, tmp_path)
    assert "Closed loop, live simulator" in page.read_text()
    again = run_recognition_study(
        small,
        tmp_path / "again",
        taus=(0.15,),
        train_fraction=0.5,
        workers=0,
        progress=False,
        stride=6,
        closed_loop=False,
    )
    replay = [r for r in doc["results"] if r["mode"] == "replay"]
    assert again["results"] == replay  # same seed, same study, whichever way it ran
    assert len(load_dataset(small)) == 576


def test_symmetric_members_count_symmetric_aoas_as_the_same_pose() -> None:
    from trusstouch.skills.catalogue import load_catalogue

    c = load_catalogue()
    assert c.member("IPE80").same_pose(0.0, 180.0)
    assert c.member("SHS50x50x4").same_pose(-80.0, 10.0)
    assert c.member("CHS48.3x3.2").same_pose(30.0, -150.0)
    assert not c.member("L50x50x5").same_pose(0.0, 180.0)
    assert not c.member("IPE80").same_pose(0.0, 90.0)


def test_the_robustness_section_shifts_the_closed_loop_and_leaves_members_out(
    small: Path, tmp_path: Path
) -> None:
    doc = run_recognition_study(
        small,
        tmp_path,
        taus=(),
        train_fraction=0.5,
        workers=0,
        progress=False,
        stride=12,
        conditions=lambda base: base.shifted(jitter=1.5),
        robustness=True,
        train_also=(small,),  # (another dataset of the gripper: here the same one again)
    )
    assert doc["closed_loop_settings"]["jitter"]["lateral_mm"] == 4.5  # 1.5 x 3 mm
    assert [d["grasps"] for d in doc["trained_also_on"]] == [576]
    rob = doc["robustness"]
    names = [r["condition"] for r in rob["results"]]
    assert names == [
        "as trained", "jitter x1.5", "jitter x2", "FSR noise x3", "another part",
        "members left out",
    ]  # fmt: skip
    assert rob["settings"]["jitter x2"]["jitter"]["aoa_deg"] == 2 * 1.5 * 2.0
    assert rob["settings"]["FSR noise x3"]["fsr"]["adc_noise_counts"] == 3 * 0.5
    left_out = rob["results"][-1]
    assert left_out["episodes"] == rob["starts"]
    assert sum(r["episodes"] for r in rob["left_out"]) == rob["starts"]
    assert {r["member"] for r in rob["left_out"]} <= set(load_dataset(small).meta.members)
    assert left_out["correct_member_pct"] == 0.0
    ended = ("confident_wrong_pct", "unknown_pct", "budget_spent_pct")
    assert sum(left_out[k] for k in ended) == pytest.approx(100.0)
    for r in rob["results"][:-1]:
        assert r["episodes"] == rob["starts"]
        assert sum(b["episodes"] for b in r["reliability"]) == r["episodes"]
        assert all(0.0 <= b["observed"] <= 1.0 for b in r["reliability"])
    page = write_recognition_report(doc, tmp_path).read_text()
    assert "Robustness" in page
    assert (tmp_path / "reliability.png").exists()


def test_the_open_set_check_follows_the_models_evidence_floor(small_model: TactileModel) -> None:
    votes = small_model.forest.vote_fractions(small_model.mean[0])  # a typical grasp of class 0
    reasons = {}
    for floor in (None, 0.0):  # log-evidence is never above 0: a floor of 0 refuses all
        rec = Recogniser(  # (a model made before the open-set test: the floor decides)
            SensorModel.of(dataclasses.replace(small_model, evidence_floor=floor, open_set=None)),
            make_policy("fixed", step_deg=90.0),
            budget=2,
        )
        rec.start()
        while not rec.done:
            rec.observe_votes(votes)
        reasons[floor] = rec.result.reason
        assert rec.result.evidence < 0.0
    assert reasons[None] in ("confident", "budget")
    assert reasons[0.0] == "unknown"
    assert small_model.evidence_floor is not None
    assert small_model.evidence_floor < 0.0


def _open_set(llr: float, prior_unknown: float = OPEN_SET_PRIOR) -> OpenSet:
    grid = np.linspace(-20.0, 0.0, 5)
    return OpenSet(grid, np.full(5, llr), np.full(5, llr), prior_unknown)


def test_the_open_set_test_weighs_every_grasp(small_model: TactileModel) -> None:
    """A grasp of class 0 is recognised at once without the test; a test that takes each
    grasp as evidence of an unknown member holds the answer back and, the budget spent,
    says unknown; one that takes it as evidence of a known member stops as before."""
    votes = small_model.forest.vote_fractions(small_model.mean[0])
    out = {}
    for llr in (None, -OPEN_SET_LLR_CLIP, OPEN_SET_LLR_CLIP):
        test = None if llr is None else _open_set(llr)
        sensor = SensorModel.of(dataclasses.replace(small_model, open_set=test))
        rec = Recogniser(sensor, make_policy("fixed", step_deg=90.0), budget=4)
        rec.start()
        while not rec.done:
            rec.observe_votes(votes)
        out[llr] = rec.result
    assert out[None].reason == "confident"
    assert out[None].known == 1.0
    doubted = out[-OPEN_SET_LLR_CLIP]
    assert (doubted.reason, doubted.grasps) == ("unknown", 4)
    odds = np.log(1 / OPEN_SET_PRIOR - 1) - 4 * OPEN_SET_LLR_CLIP
    assert doubted.known == pytest.approx(1 / (1 + np.exp(-odds)))
    assert doubted.confidence == pytest.approx(doubted.history[-1].known * max(
        doubted.history[-1].member_marginal.values()
    ))  # fmt: skip
    trusted = out[OPEN_SET_LLR_CLIP]
    assert trusted.reason == "confident"
    assert trusted.grasps == out[None].grasps
    assert trusted.known > 1 - OPEN_SET_PRIOR
    # A recognition that spends its budget is unknown too when its mean evidence is below
    # the floor, however familiar the test finds it; a confident one is not.
    ends = {}
    for floor, confidence in ((-1e9, 1 - 1e-12), (0.0, 1 - 1e-12), (0.0, 0.99)):
        model = dataclasses.replace(
            small_model, open_set=_open_set(OPEN_SET_LLR_CLIP), evidence_floor=floor
        )
        rec = Recogniser(
            SensorModel.of(model), make_policy("fixed", step_deg=90.0), confidence, budget=8
        )
        rec.start()
        while not rec.done:
            rec.observe_votes(votes)
        ends[floor, confidence] = rec.result.reason
    assert list(ends.values()) == ["budget", "unknown", "confident"]


def test_the_open_set_test_is_fitted_from_held_out_evidence(
    small: Path, small_model: TactileModel
) -> None:
    rng = np.random.default_rng(0)
    known = [list(rng.normal(-3.0, 1.0, 4)) for _ in range(200)]
    unknown = [list(rng.normal(-8.0, 1.0, 4)) for _ in range(200)]
    test = fit_open_set(known, unknown)
    for first in (True, False):
        assert test.log_ratio(-2.0, first) > 1.0
        assert test.log_ratio(-9.0, first) < -1.0
        table = test.llr_first if first else test.llr_later
        assert np.all(np.diff(table) >= 0)
        assert np.abs(table).max() <= OPEN_SET_LLR_CLIP
    with pytest.raises(InputError):
        fit_open_set(known, [[-8.0]])
    # The small set's model (four members) has the test, fitted with a forest without each
    # member in turn: recognitions of its own members' grasps end favouring "known".
    model_test = small_model.open_set
    assert model_test is not None
    ds = load_dataset(small)
    votes = small_model.forest.predict_proba(ds.features(encoder=True))
    recs = replay_evidence(small_model, votes, ds.member, ds.aoa_deg.astype(float), repeats=1)
    sums = [sum(model_test.log_ratio(e, first=i == 0) for i, e in enumerate(r)) for r in recs]
    assert np.mean(np.array(sums) > 0) > 0.9
