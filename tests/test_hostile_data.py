"""Hostile but legal data, and inputs checked before the work (issue 25): a 2 pi shoulder offset,
an sEMG sample off its scale, a straight arm, tracker dropouts and impossible jumps, statistics on
copies of one log, cache files of another shape, bad claims values and API arguments."""

from __future__ import annotations

import json
import math
import shutil
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.conftest import DATA, require_shared
from toolkit.analysis.dataset import _cache_file, analyze
from toolkit.analysis.stats import glm_tests
from toolkit.analysis.trial_metrics import trial_metrics
from toolkit.arm.frames import direction_frame, planar_angles
from toolkit.arm.joints import ANGLE_LIMIT
from toolkit.arm.model import ArmModel
from toolkit.arm.prosthesis import PAPER_ELBOW
from toolkit.arm.subject import DEFAULT_SUBJECT
from toolkit.cli import main
from toolkit.errors import (
    CacheWarning,
    DataQualityWarning,
    FrameError,
    LogFormatError,
    SynergyError,
    SynergyInputError,
)
from toolkit.recordings.counterfactual_dataset import run_dataset, trial_result
from toolkit.recordings.replay import agreement, replay
from toolkit.recordings.tracker_quality import MAX_SPEED_M_S, bridged, excluded_samples
from toolkit.recordings.trial import Tracker
from toolkit.recordings.vrproep import read_trial
from toolkit.report.claims import load_claims
from toolkit.synergy.general import GeneralSynergy
from toolkit.synergy.interfaces import Measurement, TaskSpaceSynergy

SMALL = DATA / "vrproep" / "Raw" / "S1"
USER = SMALL / "userInfo.json"
TS_LOG = SMALL / "Data" / "Jac" / "Motion" / "session_3" / "i_1.csv"
EP_LOG = SMALL / "Data" / "EMG" / "Motion" / "session_3" / "i_20.csv"
AB_LOG = SMALL / "Data" / "Able" / "Motion" / "session_3" / "i_19.csv"


def edited(tmp_path: Path, src: Path, edit, subject: str = "S1") -> Path:
    """A copy of log ``src`` in a subject folder under ``tmp_path`` (with its userInfo.json), the
    table changed by ``edit(DataFrame) -> DataFrame``."""
    rel = src.relative_to(SMALL)
    dst = tmp_path / "Raw" / subject / rel
    dst.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(USER, tmp_path / "Raw" / subject / "userInfo.json")
    edit(pd.read_csv(src)).to_csv(dst, index=False, float_format="%.10g")
    return dst


# --- legal data is legal ------------------------------------------------------------------

def test_a_shoulder_angle_two_pi_off_replays_as_the_same_posture(tmp_path):
    shifted = edited(tmp_path, TS_LOG, lambda d: d.assign(gUA=d["gUA"] + 2 * math.pi))
    ref = replay(TS_LOG, USER, "ts")
    again = replay(shifted, USER, "ts")
    on = np.isfinite(ref)
    assert on.sum() > 20 and np.array_equal(on, np.isfinite(again))
    assert np.max(np.abs(ref[on] - again[on])) < 1e-9


def test_one_semg_sample_off_scale_is_flagged_not_fatal(tmp_path):
    k = 100
    bad = edited(tmp_path, EP_LOG, lambda d: d.assign(emgA=d["emgA"].where(d.index != k, 100.5)))
    with pytest.warns(DataQualityWarning, match=rf"i_20.csv: sEMG outside the 0..100 scale at sample {k} "):
        out = replay(bad, USER, "ep")
    top = edited(tmp_path / "top", EP_LOG, lambda d: d.assign(emgA=d["emgA"].where(d.index != k, 100.0)))
    ref = replay(top, USER, "ep")  # the sample at the top of the scale: what the clip makes of 100.5
    on = np.isfinite(ref)
    assert on.sum() > 20 and np.array_equal(ref[on], out[on])


def test_a_replay_refusal_names_the_file_and_the_sample(tmp_path):
    trial = read_trial(TS_LOG)
    k = int(np.flatnonzero(trial.enable)[10])  # an enabled sample
    bad = edited(tmp_path, TS_LOG, lambda d: d.assign(qE=d["qE"].where(d.index != k, 1.0)))  # 57 deg hyperextended
    with pytest.raises(LogFormatError, match=rf"i_1.csv: sample {k}: Measurement.q_e"):
        replay(bad, USER, "ts")


def test_a_best_lag_needs_half_the_enabled_samples():
    trial = read_trial(TS_LOG)
    ref = replay(trial, USER, "ts")
    n = int(np.isfinite(ref).sum())
    assert agreement(ref, trial, max_lag=15).n_lag >= n // 2
    with pytest.raises(SynergyInputError, match=rf"max_lag: {trial.n - 1} samples; at lag \d+ only \d+ of the "
                                                rf"{n} enabled samples are compared.*at least 50%"):
        agreement(ref, trial, max_lag=trial.n - 1)


def test_straight_arm_in_recorded_s5_is_a_flagged_stretch_not_the_end_of_the_run():
    raw = require_shared("data", "vrproep", "Raw", "S5")
    res = trial_result(str(raw / "Data" / "Jac" / "Motion" / "session_3" / "i_7.csv"), str(raw / "userInfo.json"),
                       ("planar", "general"))
    flags = {(r["stretch"], r["synergy"]): r["flag"] for r in res["rows"]}
    straight = [k for k, f in flags.items() if "straight_arm" in f]
    assert {s for s, _ in straight} == {1} and {n for _, n in straight} == {"recorded", "planar", "general"}
    assert all(f == "" for k, f in flags.items() if k[0] == 0)
    for r in res["rows"]:
        assert math.isfinite(r["max_in_plane_m"]) and math.isfinite(r["max_out_of_plane_m"])


# --- dropouts and impossible motion ----------------------------------------------------------

def _hand_dropout(d: pd.DataFrame) -> pd.DataFrame:
    rows = d.index.isin(range(40, 50))
    return d.assign(**{c: d[c].where(~rows, 0.0) for c in ("xHand", "yHand", "zHand")})


@pytest.mark.parametrize(("edit", "kind", "first"), [
    (_hand_dropout, "dropout", 40),
    (lambda d: d.assign(ySH=d["ySH"].where(d.index != 30, 1e300)), "absurd", 30),
    (lambda d: d.assign(yHand=d["yHand"].where(d.index != 60, d["yHand"] + 0.5)), "jump", 60),
])
def test_dropouts_and_jumps_are_excluded_from_the_metrics(tmp_path, edit, kind, first):
    clean, _ = trial_metrics(read_trial(AB_LOG))
    values, _ = trial_metrics(read_trial(edited(tmp_path, AB_LOG, edit)))
    assert values["quality_bits"] > 0 and values["quality_first_sample"] == first
    assert values["peak_hand_speed_m_s"] < 1.2 * clean["peak_hand_speed_m_s"] < MAX_SPEED_M_S
    for m in ("hand_path_length_m", "acromion_displacement_m", "reach_length_m", "c7_displacement_m"):
        assert values[m] == pytest.approx(clean[m], rel=0.05, abs=2e-3), m
    assert clean["quality_bits"] == 0 and math.isnan(clean["quality_first_sample"])


def test_the_trial_table_names_the_flag_and_a_warning_names_file_and_samples(tmp_path):
    root = tmp_path / "ds"
    edited(root, AB_LOG, _hand_dropout)
    edited(root, TS_LOG, lambda d: d)
    with pytest.warns(DataQualityWarning, match=r"i_19.csv: tracker samples excluded.*dropout \(10 samples in 40-49\)"):
        result = analyze(root)
    flags = dict(zip(result.trials["file"].map(lambda f: Path(f).name), result.trials["quality_flag"], strict=True))
    assert flags == {"i_19.csv": "dropout (10 samples in 40-49)", "i_1.csv": ""}


def test_the_counterfactual_never_sees_a_dropout(tmp_path):
    bad = edited(tmp_path, TS_LOG, _hand_dropout)
    cols = {"xUA": 0.0, "yUA": 0.0, "zUA": 0.0}
    worse = edited(tmp_path / "b", TS_LOG, lambda d: d.assign(**{c: d[c].where(~d.index.isin(range(40, 50)), v)
                                                               for c, v in cols.items()}))
    ref = trial_result(str(TS_LOG), str(USER), ("general",))
    for path in (bad, worse):
        with pytest.warns(DataQualityWarning, match="dropout at samples 40-49"):
            res = trial_result(str(path), str(USER), ("general",))
        for a, b in zip(ref["rows"], res["rows"], strict=True):
            assert "tracker_dropout" in b["flag"]
            assert b["max_in_plane_m"] == pytest.approx(a["max_in_plane_m"], abs=0.02)


def test_the_preview_skeleton_never_holds_inf(tmp_path):
    from toolkit.viz.skeleton import trial_skeleton
    path = edited(tmp_path, AB_LOG, lambda d: d.assign(xSH=d["xSH"].where(d.index != 30, 1e300)))
    with pytest.warns(DataQualityWarning, match="acromion: absurd at sample 30"):
        sk = trial_skeleton(read_trial(path), DEFAULT_SUBJECT)
    assert all(np.all(np.isfinite(p)) for p in sk.points.values())


_BASE = read_trial(AB_LOG)
_FINITE = st.floats(min_value=-1e300, max_value=1e300, allow_nan=False, allow_infinity=False)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(start=st.integers(0, _BASE.n - 1), rows=st.lists(st.tuples(_FINITE, _FINITE, _FINITE), min_size=1, max_size=12),
       channel=st.sampled_from(["hand", "c7", "acromion", "upper_arm", "forearm"]))
def test_any_finite_rows_give_finite_metrics_or_a_named_flag(start, rows, channel):
    stop = min(start + len(rows), _BASE.n)
    block = np.array(rows[: stop - start], dtype=float)
    if channel == "hand":
        hand = _BASE.hand.copy()
        hand[start:stop] = block
        trial = dataclasses_replace(_BASE, hand=hand)
    else:
        tk = _BASE.trackers[channel]
        p = tk.position.copy()
        p[start:stop] = block
        trial = dataclasses_replace(_BASE, trackers={**_BASE.trackers,
                                                     channel: Tracker(p, tk.angles, tk.angular_velocity)})
    try:
        values, paths = trial_metrics(trial)
    except SynergyError as exc:
        assert str(_BASE.source) in str(exc)  # a refusal names the file
        return
    optional = {"release_time_s", "quality_first_sample", "quality_last_sample"}
    finite = all(math.isfinite(v) for k, v in values.items() if k not in optional)
    plausible = values["peak_hand_speed_m_s"] <= MAX_SPEED_M_S
    moved = not np.array_equal(block, (_BASE.hand if channel == "hand" else _BASE.trackers[channel].position)
                               [start:stop])
    assert finite and plausible and all(np.all(np.isfinite(a)) for a in vars(paths).values())
    _, quality = bridged(trial)
    assert values["quality_bits"] == quality.bits
    if moved and values["quality_bits"] == 0:  # unflagged: the rows were a credible motion
        assert np.all(np.abs(block) <= 10.0) and not np.any(np.all(block == 0.0, axis=1))


def test_a_repeated_time_stamp_is_no_jump_and_a_fast_step_still_is():
    # The channels found clean at once (every step within the speed bound over its own time step or,
    # failing that, the median step) and the sample-by-sample walk agree.
    t = _BASE.t.copy()
    t[5:] -= t[5] - t[4]  # sample 5 logged at sample 4's time: a step of 0 s
    repeated = dataclasses_replace(_BASE, t=t)
    _, quality = bridged(repeated)
    assert quality.bits == 0 and all(excluded_samples(p, t)[0].size == 0
                                     for p in [repeated.hand, *(tk.position for tk in repeated.trackers.values())])
    hand = _BASE.hand.copy()
    hand[30:] += [0.5, 0.0, 0.0]  # 0.5 m in one step of 1/90 s: 45 m/s
    _, quality = bridged(dataclasses_replace(repeated, hand=hand))
    assert list(quality.samples) == ["hand"] and quality.kinds["hand"] == ("jump",)
    assert np.array_equal(quality.samples["hand"], excluded_samples(hand, t)[0])


def dataclasses_replace(trial, **kw):
    import dataclasses
    return dataclasses.replace(trial, **kw)


# --- statistics that say when they cannot be trusted -----------------------------------------

def test_four_identical_logs_as_four_iterations_are_never_significant(tmp_path):
    root = tmp_path / "ds"
    for subject in ("S1", "S2"):
        for log in (AB_LOG, TS_LOG):
            src = edited(root, log, lambda d: d.assign(loc=2), subject)  # both at the far target
            copies = [src.with_name(f"i_{i}.csv") for i in range(1, 5)]
            for dst in copies:
                if dst != src:
                    shutil.copy(src, dst)
            if src not in copies:
                src.unlink()
    result = analyze(root)
    assert len(result.trials) == 16
    for model in ("trials", "means"):
        stats = glm_tests(result.trials, result.summary, model=model)
        assert not (stats["significant"] == True).any(), model  # noqa: E712 - the column mixes bools and ""
        far = stats[stats["target"] == "far"]
        assert len(far) and (far["test"] == "none").all(), model
        reasons = far["note"].str.contains("zero residual variance|one value per cell|fewer than 2 modalities|"
                                           "cannot log")
        assert reasons.all() and far["note"].str.contains("zero residual variance").any(), model


# --- inputs validated before the work ------------------------------------------------------------

_GOOD = {"claim_id": "X1", "claim": "TS is faster than EP", "metric": "completion_time_s", "targets": ["far"],
         "paper_value": "p < 0.05", "kind": "tukey", "pairs": [["TS", "EP"]], "expect": "lower"}


@pytest.mark.parametrize(("change", "message"), [
    ({"expect": "lesser"}, r"claim X1: expect: 'lesser'; accepted: lower, higher, ns"),
    ({"pairs": [["TS"]]}, r"claim X1: pairs: \[\['TS'\]\]; accepted: a non-empty list of pairs"),
    ({"kind": "reduction", "a": ["TS"], "b": "EP", "value": "20%", "tolerance": 0.1},
     r"claim X1: value: '20%'; accepted: a number \(a fraction: 0.2 for 20 %\)"),
    ({"targets": "far"}, r"claim X1: targets: 'far'; accepted: a non-empty list of close, mid, far, high"),
    ({"metric": "speed"}, r"claim X1: metric: 'speed' is not a column"),
    ({"kind": "lowest", "a": "XX", "among": ["EP", "TS"]}, r"claim X1: a: 'XX'; accepted: one of among"),
    ({"kind": "slope", "modalities": ["TS"], "expect": "down"}, r"claim X1: expect: 'down'; accepted: negative, "),
    ({"kind": "slope", "modalities": [], "expect": "negative"}, r"claim X1: modalities: \[\]; accepted: a non-empty"),
    ({"kind": "joint_range", "metric": "joint_range_deg", "a": "TS", "among": ["EP", "JS"]},
     r"claim X1: a: 'TS'; accepted: one of among"),
    ({"kind": "tukey", "metric": "joint_range_deg"}, r"claim X1: metric: 'joint_range_deg' is not a column"),
    ({"group": "everyone"}, r"claim X1: group: 'everyone'; accepted: population, case"),
    ({"kind": "reduction", "a": ["TS"], "b": "EP", "value": 0.2, "tolerance": 0.1, "baseline": "EP"},
     r"claim X1: baseline: 'EP'; accepted: one of"),
])
def test_a_bad_claim_value_is_one_line_naming_file_claim_and_field(tmp_path, change, message):
    path = tmp_path / "claims.json"
    path.write_text(json.dumps({"claims": [{**_GOOD, **change}]}))
    with pytest.raises(SynergyInputError, match=r"claims.json: " + message):
        load_claims(path)


def test_report_refuses_a_bad_claims_file_before_the_analysis(tmp_path, capsys):
    root = tmp_path / "ds"
    edited(root, AB_LOG, lambda d: d)
    path = tmp_path / "claims.json"
    path.write_text(json.dumps({"claims": [{**_GOOD, "expect": "lesser"}]}))
    assert main(["report", str(root), "-o", str(tmp_path / "rep"), "--claims", str(path)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "claim X1: expect: 'lesser'" in err.splitlines()[-1]
    assert not (tmp_path / "rep" / ".cache").exists()  # no trial was analysed


@pytest.fixture(scope="module")
def synergy():
    arm = ArmModel.from_subject(DEFAULT_SUBJECT, PAPER_ELBOW)
    syn = GeneralSynergy(arm)
    q = arm.neutral()
    q[arm.idx_q("prosthesis")[0]] = 1.5
    syn.engage(q)
    return arm, syn, q


def test_general_synergy_refuses_shoulder_angles_the_ts_interface_refuses(synergy):
    arm, syn, q = synergy
    shoulder = int(arm.idx_q("shoulder")[0])
    u = np.zeros(len(syn.user_joints))
    for angle in (ANGLE_LIMIT + 0.1, 40.0, -90.0):  # beyond one turn: degrees given as radians
        with pytest.raises(SynergyInputError):
            Measurement(q_s=angle)
        bad = q.copy()
        bad[shoulder] = angle
        with pytest.raises(SynergyInputError, match=rf"q: joint {arm.joint_names[shoulder]} at .* outside the "
                                                    r"accepted range \[-6.28319, 6.28319\] rad"):
            syn.step(bad, u)
        with pytest.raises(SynergyInputError, match="outside the accepted range"):
            GeneralSynergy(arm).engage(bad)
    syn.step(q, u)  # the same call within the range: a step


def test_general_synergy_refuses_strings_for_joint_rates(synergy):
    _, syn, q = synergy
    with pytest.raises(SynergyInputError, match=r"qd_u: expected 6 joint velocities \(rad/s\)"):
        syn.step(q, ["0.1"] * 5 + ["fast"])
    with pytest.raises(SynergyInputError, match=r"q: expected \d+ joint angles"):
        syn.step(["a"] * len(q), np.zeros(6))


def test_interfaces_refuse_a_step_without_a_measurement():
    ts = TaskSpaceSynergy(DEFAULT_SUBJECT, PAPER_ELBOW, 1 / 90)
    with pytest.raises(SynergyInputError, match="step: expected a Measurement, got NoneType None"):
        ts.step(None)  # type: ignore[arg-type]


def test_a_zero_length_forearm_gives_no_elbow_angle():
    D = direction_frame([0.5, 0.0, 0.0], [0.2, -0.2, 0.0])
    with pytest.raises(FrameError, match="r_EH: elbow->hand vector has length 0 m"):
        planar_angles(D, [0.2, -0.2, 0.0], [0.0, 0.0, 0.0])
    assert planar_angles(D, [0.2, -0.2, 0.0], [0.3, 0.2, 0.0])[1] > 0


def test_an_analysis_cache_of_another_shape_is_ignored_and_recomputed(tmp_path):
    root = tmp_path / "ds"
    edited(root, AB_LOG, lambda d: d)
    edited(root, TS_LOG, lambda d: d)
    cache = tmp_path / "cache"
    first = analyze(root, cache_dir=cache)
    path = _cache_file(cache)
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["hand"] = arrays["hand"][:, :50]  # another resampling
    np.savez(path, **arrays)
    with pytest.warns(CacheWarning, match=r"trial-metrics-.*npz: not a cache of this analysis \(hand \(2, 50, 3\)"):
        again = analyze(root, cache_dir=cache)
    assert again.cache_hits == 0
    pd.testing.assert_frame_equal(first.trials, again.trials)
    assert analyze(root, cache_dir=cache).cache_hits == 2  # rewritten in the right shape


def test_a_counterfactual_cache_of_another_layout_is_ignored_and_recomputed(tmp_path):
    files = [(str(TS_LOG), str(USER))]
    cache = tmp_path / "cache"
    rows, _, bad = run_dataset(files, ("general",), cache_dir=cache, workers=1)
    assert rows and not bad
    (path,) = cache.glob("counterfactual-*.json")
    data = json.loads(path.read_text())
    key = next(iter(data))
    data[key]["paths"][0]["along"] = data[key]["paths"][0]["along"][:7]
    path.write_text(json.dumps(data))
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        again, _, _ = run_dataset(files, ("general",), cache_dir=cache, workers=1)
    assert any(issubclass(w.category, CacheWarning) and "ignored, recomputed" in str(w.message) for w in seen)
    assert again == rows
