"""Targets of method.md section 5, and the arm-length / origin finding on the recorded S1 data."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import require_shared
from hypothesis import given, settings
from hypothesis import strategies as st

from planners.targets import arm_length, in_reference, parse_targets, target_position, targets
from toolkit.arm.subject import Subject
from toolkit.errors import PlannerError
from toolkit.protocol import TARGET_TABLE


@settings(max_examples=30, deadline=None)
@given(h=st.floats(1.4, 2.1), sex=st.sampled_from(["male", "female"]))
def test_target_differences_follow_the_table_in_units_of_arm_length_and_height(h, sex):
    s = Subject.from_height(h, sex=sex)
    t = targets(s)
    l = s.upper_arm_length + s.forearm_length + 0.5 * s.hand_length
    for a in TARGET_TABLE:
        for b in TARGET_TABLE:
            d = t[a] - t[b]
            assert d[0] == pytest.approx((TARGET_TABLE[a][0] - TARGET_TABLE[b][0]) * l, abs=1e-12)
            assert d[1] == pytest.approx((TARGET_TABLE[a][1] - TARGET_TABLE[b][1]) * h, abs=1e-12)
            assert d[2] == pytest.approx(TARGET_TABLE[a][2] - TARGET_TABLE[b][2], abs=1e-12)


def test_close_is_to_the_prosthetic_side_and_left_subjects_mirror():
    right = Subject.from_height(1.7)
    left = Subject.from_height(1.7, side="left")
    assert target_position(right, "close")[2] == pytest.approx(0.12)
    assert target_position(right, "mid")[2] == pytest.approx(-0.12)
    for name in TARGET_TABLE:
        assert np.allclose(target_position(left, name), target_position(right, name) * [1, 1, -1])


def test_hip_origin_gives_the_table_literally():
    s = Subject.from_height(1.8)
    p = target_position(s, "far", origin="hip")
    assert np.allclose(p, [1.5 * arm_length(s), 0.65 * 1.8, 0.0])


def test_parse_targets_accepts_lists_and_all_and_rejects_unknown():
    assert parse_targets("all") == ("close", "mid", "far", "high")
    assert parse_targets("far, Close") == ("far", "close")
    with pytest.raises(PlannerError, match="'farther' is not one of"):
        parse_targets("farther")
    with pytest.raises(PlannerError, match="expected one or more"):
        parse_targets("")
    with pytest.raises(PlannerError, match="origin"):
        target_position(Subject.from_height(1.7), "far", origin="feet")
    with pytest.raises(PlannerError, match="'start2'"):
        target_position(Subject.from_height(1.7), "start2")


@pytest.mark.realdata
def test_s1_release_positions_fit_arm_length_l_u_plus_l_l_and_a_midline_origin():
    """Fit x_log = X0 - a_target * l over S1's AB releases (log: subject faces -x): the fitted l
    is l_u + l_l (shoulder to grasp point) within 5 mm, and the other candidate lengths are far
    off; z of Close/Mid is +-0.12 m about Far/High, +z_log being the subject's right."""
    from toolkit.recordings.trial_files import find_trials
    from toolkit.recordings.vrproep import read_trial

    root = require_shared("data", "vrproep")
    subject = Subject.from_vrproep(root / "Raw" / "S1" / "userInfo.json")
    rows, xs, ends = [], [], {}
    files = find_trials(root)
    max_session = max(f.session for f in files if f.subject == "S1" and f.modality == "AB")
    for f in files:
        if f.subject != "S1" or f.modality != "AB" or f.session != max_session:
            continue
        tr = read_trial(f.path)
        end = tr.hand[max(tr.n - 28, 0)]  # the log runs ~0.3 s past the release
        rows.append([1.0, -TARGET_TABLE[tr.target][0]])
        xs.append(end[0])
        ends.setdefault(tr.target, []).append(end)
        # Left-handed log: the right acromion is at larger z than C7.
        assert tr.acromion[0, 2] > tr.c7[0, 2]
    (x0, l_fit), *_ = np.linalg.lstsq(np.array(rows), np.array(xs), rcond=None)
    assert len(xs) >= 8  # two per target at the least, for a meaningful fit
    assert abs(l_fit - arm_length(subject)) < 0.005
    for other in (
        subject.l_u + subject.forearm_length,
        subject.l_u + subject.forearm_length + subject.hand_length,
    ):
        assert abs(l_fit - other) > 0.05
    z = {k: np.mean(v, axis=0)[2] for k, v in ends.items()}
    assert z["close"] - z["far"] == pytest.approx(0.12, abs=0.01)
    assert z["mid"] - z["far"] == pytest.approx(-0.12, abs=0.01)
    assert z["high"] == pytest.approx(z["far"], abs=0.01)


def test_in_reference_matches_the_model_frame_relative_to_the_shoulder():
    from toolkit.arm.model import ArmModel

    model = ArmModel.from_subject()
    rng = np.random.default_rng(0)
    for _ in range(10):
        q = model.random_q(rng)
        assert np.allclose(
            in_reference(model, q, model.hand_position(q)), model.position_in_reference(q, "hand")
        )
    q = model.neutral()
    far = target_position(model.subject, "far")
    assert np.allclose(in_reference(model, q, far), far - model.frame_position(q, "shoulder"))
