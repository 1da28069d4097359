"""Simulated TS/JS/EP users driving the toolkit's online interfaces."""

from __future__ import annotations

import numpy as np
import pytest

from planners.ep_user import ep_reach
from planners.interface_driver import InterfaceDriver
from planners.js_user import js_reach
from planners.reach import geometry
from planners.targets import TARGET_NAMES, target_position
from planners.ts_user import ts_reach
from toolkit.arm.model import ArmModel
from toolkit.arm.prosthesis import PAPER_ELBOW
from toolkit.arm.subject import DEFAULT_SUBJECT, Subject
from toolkit.errors import PlannerError
from toolkit.synergy import interfaces

DT = 1 / 90
USERS = {
    "TS": (ts_reach, interfaces.TaskSpaceSynergy),
    "JS": (js_reach, interfaces.JointSpaceSynergy),
    "EP": (ep_reach, interfaces.EMGProportional),
}


class CountingInterface:
    """Wraps a toolkit interface, records each reference it returns."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.refs: list[float] = []
        self.theta = getattr(inner, "theta", 1.0)

    @property
    def enabled(self):
        return self.inner.enabled

    def reset(self, *a, **k):
        self.refs.clear()
        return self.inner.reset(*a, **k)

    def step(self, m):
        r = self.inner.step(m)
        self.refs.append(r)
        self.last = m
        return r


@pytest.fixture(scope="module")
def model():
    return ArmModel.from_subject(DEFAULT_SUBJECT, PAPER_ELBOW)


def _run(model, modality, name, rng, subject=DEFAULT_SUBJECT):
    fn, cls = USERS[modality]
    iface = CountingInterface(cls(subject, PAPER_ELBOW, DT))
    return fn(model, iface, target_position(subject, name), name, rng), iface


def _line_deviation(model, motion):
    """Max distance (m) of the hand, relative to {R}, from the shoulder->hand line at the press."""
    k_on = motion.switch_on[0]
    h_on = model.position_in_reference(motion.q[k_on - 1], "hand")
    line = h_on / np.linalg.norm(h_on)
    dev = []
    for k in np.flatnonzero(motion.enable):
        h = model.position_in_reference(motion.q[k], "hand")
        dev.append(np.linalg.norm(h - (h @ line) * line))
    return max(dev)


@pytest.mark.parametrize("name", TARGET_NAMES)
def test_ts_hand_stays_within_5mm_of_the_aim_line_and_reaches_within_2cm(model, name):
    target = target_position(DEFAULT_SUBJECT, name)
    for seed in (None, 0, 1):
        m, _ = _run(model, "TS", name, None if seed is None else np.random.default_rng(seed))
        assert m.enable.any() and len(m.switch_on) >= 1
        assert _line_deviation(model, m) < 0.005
        assert np.linalg.norm(model.hand_position(m.q[-1]) - target) < 0.02
        assert all(model.within_limits(q, tol=1e-9) for q in m.q)


@pytest.mark.parametrize("modality", ["TS", "JS", "EP"])
def test_far_needs_trunk_motion_for_every_prosthetic_modality(model, modality):
    target = target_position(DEFAULT_SUBJECT, "far")
    # The arm alone cannot: the target is farther from the standing shoulder than the arm's reach.
    shoulder = model.frame_position(model.neutral(), "shoulder")
    assert np.linalg.norm(target - shoulder) > geometry(model).reach
    m, _ = _run(model, modality, "far", np.random.default_rng(5))
    assert np.linalg.norm(model.hand_position(m.q[-1]) - target) < 0.02
    c7 = np.linalg.norm(model.frame_position(m.q[-1], "c7") - model.frame_position(m.q[0], "c7"))
    assert c7 > 0.1
    assert np.abs(m.q[:, geometry(model).trunk]).max() > np.radians(10)


@pytest.mark.parametrize("modality", ["JS", "EP"])
@pytest.mark.parametrize("name", ["mid", "high"])
def test_js_and_ep_users_reach_within_2cm(model, modality, name):
    m, _ = _run(model, modality, name, np.random.default_rng(11))
    assert np.linalg.norm(model.hand_position(m.q[-1]) - target_position(DEFAULT_SUBJECT, name)) < 0.02
    assert all(model.within_limits(q, tol=1e-9) for q in m.q)


@pytest.mark.parametrize("modality", ["TS", "JS", "EP"])
def test_elbow_is_the_interface_reference_and_moves_only_while_enabled(model, modality):
    m, iface = _run(model, modality, "mid", np.random.default_rng(2))
    q_e = m.q[:, geometry(model).elbow]
    assert len(iface.refs) > 0
    # Every elbow value the motion holds is a reference the interface returned (or the start).
    refs = np.array([q_e[0], *iface.refs])
    assert np.all(np.min(np.abs(q_e[:, None] - refs[None, :]), axis=1) < 1e-12)
    moving = np.abs(np.diff(q_e)) > 1e-12
    enabled = m.enable[1:]
    assert moving.any()
    assert not np.any(moving & ~enabled)


def test_js_elbow_rate_is_minus_theta_times_the_upper_arm_rate_about_the_elbow_axis(model):
    """Independent check: the upper arm's angular velocity relative to the trunk, from Pinocchio
    placements (log of the relative rotation), about the elbow axis."""
    import pinocchio as pin

    m, _ = _run(model, "JS", "mid", None)
    ks = [k for k in range(1, m.q.shape[0] - 1) if m.enable[k] and m.enable[k + 1]]
    assert len(ks) > 20
    errs = []
    for k in ks:
        r0 = (
            model.frame_placement(m.q[k], "shoulder").rotation.T
            @ model.frame_placement(m.q[k], "elbow").rotation
        )
        r1 = (
            model.frame_placement(m.q[k + 1], "shoulder").rotation.T
            @ model.frame_placement(m.q[k + 1], "elbow").rotation
        )
        w = pin.log3(r0.T @ r1) * 90  # upper-arm frame, relative to {R}; elbow axis = z
        qd_e = (m.q[k + 1, geometry(model).elbow] - m.q[k, geometry(model).elbow]) * 90
        errs.append(qd_e + w[2])
    assert np.max(np.abs(errs)) < 0.05  # rad/s: explicit-Euler order, tremor included


def test_ep_emg_is_in_range_and_the_extensor_drives_extension(model):
    m, _ = _run(model, "EP", "far", np.random.default_rng(4))
    assert m.emg.shape == (m.q.shape[0], 2)
    assert m.emg.min() >= 0 and m.emg.max() <= 100
    on = m.enable
    assert m.q[on, geometry(model).elbow][-1] < m.q[0, geometry(model).elbow] - 0.5  # extended by > 0.5 rad
    assert m.emg[on, 1].mean() > m.emg[on, 0].mean() + 20


def test_seeded_users_are_reproducible_and_vary_between_seeds(model):
    a, _ = _run(model, "TS", "high", np.random.default_rng(7))
    b, _ = _run(model, "TS", "high", np.random.default_rng(7))
    c, _ = _run(model, "TS", "high", np.random.default_rng(8))
    assert a.q.shape == b.q.shape and np.array_equal(a.q, b.q)
    assert a.q.shape != c.q.shape or not np.allclose(a.q, c.q)


def test_users_reject_unreachable_targets(model):
    for fn, cls in USERS.values():
        with pytest.raises(PlannerError, match="beyond the arm's reach"):
            fn(model, cls(DEFAULT_SUBJECT, PAPER_ELBOW, DT), np.array([0.0, 3.0, 0.0]), "ceiling")


def test_ts_user_works_for_a_small_female_subject():
    s = Subject.from_height(1.55, sex="female")
    arm = ArmModel.from_subject(s, PAPER_ELBOW)
    for name in TARGET_NAMES:
        m, _ = _run(arm, "TS", name, np.random.default_rng(1), subject=s)
        assert np.linalg.norm(arm.hand_position(m.q[-1]) - target_position(s, name)) < 0.02
        assert _line_deviation(arm, m) < 0.005


@pytest.mark.parametrize("modality", ["JS", "EP"])
def test_js_and_ep_drivers_read_the_arm_only_for_other_interfaces(model, modality):
    # The toolkit's JS and EP interfaces read no angle of the arm: their driver gives q_s = 0 and
    # the users skip arm.update for those samples; any other interface (here a wrapper) gets the
    # sagittal angle in {R} of a current pass. The reach is the same either way.
    fn, cls = USERS[modality]
    target = target_position(DEFAULT_SUBJECT, "far")
    bare = fn(model, cls(DEFAULT_SUBJECT, PAPER_ELBOW, DT), target, "far", np.random.default_rng(3))
    wrapped, _ = _run(model, modality, "far", np.random.default_rng(3))
    assert np.array_equal(bare.q, wrapped.q) and np.array_equal(bare.enable, wrapped.enable)
    q = model.neutral()
    model.update(q)
    assert not InterfaceDriver(model, cls(DEFAULT_SUBJECT, PAPER_ELBOW, DT)).reads_arm
    iface = CountingInterface(cls(DEFAULT_SUBJECT, PAPER_ELBOW, DT))
    drive = InterfaceDriver(model, iface)
    assert drive.reads_arm
    drive.step(q, 0.0, (0.0, 0.0))
    u = model.reference_position("elbow") - model.reference_position("shoulder")
    assert iface.last.q_s == pytest.approx(np.arctan2(u[1], u[0]), abs=1e-12)


def test_gyro_of_a_known_path_equals_the_tracker_reading_sample_by_sample():
    """The JS user's gyro comes for the whole movement at once (_gyro_path); it must be the
    reading tracker_gyro gives after a forward pass at each sample."""
    from planners.interface_driver import tracker_gyro
    from planners.js_user import _gyro_path

    arm = ArmModel.from_subject(DEFAULT_SUBJECT, PAPER_ELBOW)
    rng = np.random.default_rng(2)
    q = np.array([arm.random_q(rng) for _ in range(5)])
    qd = rng.normal(0.0, 1.0, q.shape)
    qd[:, geometry(arm).elbow] = 0.0
    path = _gyro_path(arm, q, qd, arm.supporting_joints("elbow"))
    for k in range(q.shape[0]):
        arm.update(q[k])
        assert path[k] == pytest.approx(tracker_gyro(arm, qd[k]), abs=1e-13)


class RecordingInterface(CountingInterface):
    """Also keeps every measurement the user fed the interface."""

    def __init__(self, inner) -> None:
        super().__init__(inner)
        self.measurements: list = []

    def step(self, m):
        self.measurements.append(m)
        return super().step(m)


def test_calibrated_ts_users_gyro_is_the_tracker_reading_of_the_last_step(model):
    """The calibrated TS user computes the platform's gyro inline, in floats from the Jacobian's
    angular rows (ts_reach); it must be tracker_gyro of the step before each sample: the pass at
    that step's start and its trunk and shoulder velocities (the recorded path's differences)."""
    from planners.interface_driver import tracker_gyro
    from planners.subjects import resolve_model

    iface = RecordingInterface(interfaces.TaskSpaceSynergy(DEFAULT_SUBJECT, PAPER_ELBOW, DT))
    motion = ts_reach(model, iface, target_position(DEFAULT_SUBJECT, "far"), "far", np.random.default_rng(3),
                      user=resolve_model("default").user())
    g = geometry(model)
    k_on = motion.switch_on[0]
    fed = [m.qd_s for m in iface.measurements]
    # fed[0] is the switch-on step (no motion before it), fed[-1] the switch-off press (0).
    assert fed[0] == 0.0 and fed[-1] == 0.0 and len(fed) > 50
    trunk_moved = 0.0
    for k in range(1, len(fed) - 1):
        before, after = motion.q[k_on + k - 2], motion.q[k_on + k - 1]
        qd = (after - before) / DT
        qd[g.elbow] = 0.0  # the interface's own output, not the upper arm's motion
        trunk_moved = max(trunk_moved, float(np.abs(qd[g.trunk]).max()))
        model.update(before)
        assert fed[k] == pytest.approx(tracker_gyro(model, qd), abs=1e-12)
    assert trunk_moved > 0.05  # the far reach leans: the trunk's share of the gyro is exercised
