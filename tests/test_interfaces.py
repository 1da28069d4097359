"""Online interfaces: toggle semantics, TS keeps the hand on the frozen line, saturation and
velocity limits reported, EP pipeline against an independent filter implementation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.signal import lfilter

from toolkit.arm.prosthesis import PAPER_ELBOW, VRPROEP_ELBOW, Prosthesis
from toolkit.arm.subject import Subject
from toolkit.errors import SynergyInputError
from toolkit.synergy.interfaces import (
    ElbowInterface,
    EMGProportional,
    JointSpaceSynergy,
    Measurement,
    TaskSpaceSynergy,
)

S1 = Subject(1.65, 0.28, 0.23, 0.165, name="S1")
DT = 1.0 / 90.0


def _all(dt=DT, prosthesis=VRPROEP_ELBOW):
    return [cls(S1, prosthesis, dt) for cls in (TaskSpaceSynergy, JointSpaceSynergy, EMGProportional)]


def test_all_interfaces_follow_the_protocol():
    for iface in _all():
        assert isinstance(iface, ElbowInterface)
        assert not iface.enabled and iface.reference == pytest.approx(math.pi / 2)


def test_button_toggles_on_rising_edge_only():
    js = JointSpaceSynergy(S1, VRPROEP_ELBOW, DT)
    js.reset(1.0)
    held = Measurement(button=True, qd_s=-0.9)  # shoulder extending: elbow flexes at 0.9 rad/s
    r = js.step(held)  # press: on, and this step already integrates
    assert js.enabled and r == pytest.approx(1.0 + 0.9 * DT)
    for _ in range(5):  # holding the button does not toggle again
        js.step(held)
    assert js.enabled and js.reference == pytest.approx(1.0 + 6 * 0.9 * DT)
    js.step(Measurement(button=False, qd_s=-0.9))
    before = js.reference
    js.step(held)  # second press: off, no update on that step
    assert not js.enabled and js.reference == before
    js.step(Measurement(button=False, qd_s=-0.9))
    assert js.reference == before  # held while off


def test_ts_freezes_alpha_at_switch_on():
    ts = TaskSpaceSynergy(S1, VRPROEP_ELBOW, DT)
    q_s, q_e = -1.2, 1.4
    ts.step(Measurement(button=True, q_s=q_s, q_e=q_e))
    x = S1.l_u * math.cos(q_s) + S1.l_l * math.cos(q_s + q_e)
    y = S1.l_u * math.sin(q_s) + S1.l_l * math.sin(q_s + q_e)
    assert ts.alpha == pytest.approx(math.atan2(y, x), abs=1e-15)
    ts.step(Measurement(button=False, q_s=0.3, q_e=0.5, qd_s=0.1))
    assert ts.alpha == pytest.approx(math.atan2(y, x), abs=1e-15)


def _distance_from_line(q_s, q_e, alpha, l_u, l_l):
    x = l_u * math.cos(q_s) + l_l * math.cos(q_s + q_e)
    y = l_u * math.sin(q_s) + l_l * math.sin(q_s + q_e)
    return -math.sin(alpha) * x + math.cos(alpha) * y, math.cos(alpha) * x + math.sin(alpha) * y


@pytest.mark.parametrize("dt", [1e-3, 1e-4])
def test_ts_keeps_hand_on_the_line_with_first_order_drift(dt):
    ts = TaskSpaceSynergy(S1, PAPER_ELBOW, dt)
    q_s0, q_e = -1.3, 1.6
    ts.reset(q_e)
    drift = []
    n = int(0.8 / dt)
    for k in range(n + 1):
        t = k * dt
        q_s = q_s0 + 0.6 * (1 - math.cos(math.pi * t / 0.8)) / 2  # smooth flexion, 0.6 rad
        qd_s = 0.6 * math.pi / 1.6 * math.sin(math.pi * t / 0.8)
        q_e = ts.step(Measurement(button=(k == 0), q_s=q_s, qd_s=qd_s, q_e=q_e))  # ideal elbow
        assert not ts.limited and not ts.saturated
        d, along = _distance_from_line(q_s, q_e, ts.alpha, S1.l_u, S1.l_l)
        drift.append(abs(d))
    # The hand moved along the line (reach), and stayed within O(dt) of it.
    _, along0 = _distance_from_line(q_s0, 1.6, ts.alpha, S1.l_u, S1.l_l)
    assert along - along0 > 0.1
    assert max(drift) < 0.5 * dt


def test_saturation_is_exact_and_reported():
    js = JointSpaceSynergy(S1, PAPER_ELBOW, DT)
    js.reset(PAPER_ELBOW.elbow_max - 0.01)
    m = Measurement(button=True, qd_s=-2.0)
    js.step(m)
    assert js.saturated and js.reference == PAPER_ELBOW.elbow_max
    m.button = False
    js.step(m)
    assert js.saturated and js.reference == PAPER_ELBOW.elbow_max
    m.qd_s = 2.0
    js.step(m)
    assert not js.saturated and js.reference == pytest.approx(PAPER_ELBOW.elbow_max - 2.0 * DT)


def test_velocity_limit_is_reported_not_silent():
    slow = Prosthesis(elbow_velocity_limit=1.0)
    js = JointSpaceSynergy(S1, slow, DT, theta=1.0)
    js.reset(1.0)
    js.step(Measurement(button=True, qd_s=-5.0))
    assert js.limited and js.reference == pytest.approx(1.0 + 1.0 * DT)
    ts = TaskSpaceSynergy(S1, slow, DT)
    ts.reset(1.0)
    q_s = -0.4
    q_e = math.pi / 2 - q_s + 1e-4  # forearm nearly perpendicular to the line through the hand
    ts.step(Measurement(button=True, q_s=q_s, q_e=1.0))
    ts.alpha = 0.0  # line along x_R: the posture above is near the formula's singularity
    r0 = ts.reference
    ts.step(Measurement(q_s=q_s, q_e=q_e, qd_s=1.0))
    assert ts.limited and abs(ts.reference - r0) == pytest.approx(1.0 * DT)


@settings(max_examples=60, deadline=None)
@given(st.floats(-3.0, 3.0), st.floats(0.2, 2.5))
def test_js_reference_is_theta_times_shoulder_extension_integrated(theta, q0):
    js = JointSpaceSynergy(S1, PAPER_ELBOW, DT, theta=theta)
    q0 = min(max(q0, PAPER_ELBOW.elbow_min), PAPER_ELBOW.elbow_max)
    js.reset(q0)
    rng = np.random.default_rng(5)
    qd = rng.normal(0, 0.3, 50)
    expected = q0
    for k, v in enumerate(qd):
        r = js.step(Measurement(button=(k == 0), qd_s=float(v)))
        expected = min(max(expected - theta * v * DT, PAPER_ELBOW.elbow_min), PAPER_ELBOW.elbow_max)
        assert r == pytest.approx(expected, abs=1e-12)


def _ep_reference_independent(emg_a, emg_b, q0, dt, lo, hi, gain=0.015, fc=3.0, window=15, deadband=20.0):
    a = dt / (1 / (2 * math.pi * fc) + dt)
    y = lfilter([a], [1.0, -(1 - a)], emg_b - emg_a)
    csum = np.cumsum(np.concatenate(([0.0], y)))
    k = np.arange(1, y.size + 1)
    start = np.maximum(0, k - window)
    avg = (csum[k] - csum[start]) / (k - start)
    qd = np.where(np.abs(avg) > deadband, -gain * avg, 0.0)
    ref, out = q0, []
    for v in qd:
        ref = min(max(ref + v * dt, lo), hi)
        out.append(ref)
    return np.array(out), avg


def test_ep_pipeline_matches_independent_filter_implementation():
    rng = np.random.default_rng(9)
    n = 400
    t = np.arange(n) * DT
    emg_a = np.clip(60 * np.sin(2 * math.pi * 0.7 * t) + rng.normal(0, 5, n), 0, 100)
    emg_b = np.clip(60 * np.cos(2 * math.pi * 0.5 * t) + rng.normal(0, 5, n), 0, 100)
    ep = EMGProportional(S1, VRPROEP_ELBOW, DT)
    ep.reset(1.5)
    got = [ep.step(Measurement(button=(k == 0), emg_a=float(emg_a[k]), emg_b=float(emg_b[k]))) for k in range(n)]
    want, _ = _ep_reference_independent(emg_a, emg_b, 1.5, DT, VRPROEP_ELBOW.elbow_min, VRPROEP_ELBOW.elbow_max)
    np.testing.assert_allclose(got, want, atol=1e-12)
    assert np.ptp(want) > 0.3  # the test moved the elbow


def test_ep_dead_band_and_direction():
    ep = EMGProportional(S1, VRPROEP_ELBOW, DT)
    ep.reset(1.5, enabled=True, v0=15.0)
    for _ in range(50):  # |v| <= 20: no motion
        ep.step(Measurement(emg_a=0.0, emg_b=15.0))
    assert ep.reference == 1.5
    ep.reset(1.5, enabled=True, v0=50.0)  # extensor stronger: steady extension at 0.015*50 rad/s
    r = ep.step(Measurement(emg_a=10.0, emg_b=60.0))
    assert r == pytest.approx(1.5 - 0.015 * 50 * DT, abs=1e-12)
    ep.reset(1.5, enabled=True, v0=-50.0)  # flexor stronger: flexion
    assert ep.step(Measurement(emg_a=60.0, emg_b=10.0)) > 1.5


def test_bad_input_raises_synergy_input_error():
    with pytest.raises(SynergyInputError, match="dt"):
        TaskSpaceSynergy(S1, VRPROEP_ELBOW, 0.0)
    with pytest.raises(SynergyInputError, match="subject"):
        JointSpaceSynergy("S1", VRPROEP_ELBOW, DT)
    for iface in _all():
        with pytest.raises(SynergyInputError, match="q_e0"):
            iface.reset(3.0)
        with pytest.raises(SynergyInputError, match="q_e"):
            iface.set_reference(-0.1)
        iface.reset(1.0)
        with pytest.raises(SynergyInputError, match="not finite|non-finite"):
            iface.step(Measurement(button=True, q_s=math.nan, q_e=math.nan, qd_s=math.nan,
                                   emg_a=math.nan, emg_b=math.nan))
    with pytest.raises(SynergyInputError, match="alpha"):
        TaskSpaceSynergy(S1, VRPROEP_ELBOW, DT).reset(1.0, enabled=True)
    with pytest.raises(SynergyInputError, match="window"):
        EMGProportional(S1, VRPROEP_ELBOW, DT, window=0)
