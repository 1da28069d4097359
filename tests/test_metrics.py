"""Motion metrics: reference values, closed forms and invariances."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from toolkit.analysis import metrics
from toolkit.errors import SynergyInputError


def min_jerk_speed(duration: float, fs: float = 100.0) -> np.ndarray:
    tau = np.linspace(0.0, 1.0, int(round(duration * fs)) + 1)
    return 30.0 * tau**2 * (1.0 - tau) ** 2 / duration


def curved_reach(t: np.ndarray, duration: float) -> np.ndarray:
    """A smooth 3-D reach: min-jerk progress along x with a bump in y and a smaller one in z."""
    s = np.clip(t / duration, 0.0, 1.0)
    u = 10 * s**3 - 15 * s**4 + 6 * s**5
    return np.column_stack([0.5 * u, 0.1 * np.sin(np.pi * u), 0.03 * np.sin(2 * np.pi * u)])


# --- SPARC ---------------------------------------------------------------------------------

def test_sparc_reproduces_the_authors_gaussian_reference_value():
    # The authors' Python test: t = np.arange(-1, 1, 0.01) (200 samples), fs = 100 Hz.
    t = np.arange(-1.0, 1.0, 0.01)
    assert metrics.sparc(np.exp(-5 * t**2), fs=100.0) == pytest.approx(-1.41403, abs=1e-5)


def test_sparc_of_minimum_jerk_speed_is_about_minus_1_40_for_any_duration():
    values = [metrics.sparc(min_jerk_speed(d), fs=100.0) for d in (0.5, 1.0, 2.0, 4.0)]
    assert values[0] == pytest.approx(-1.40, abs=0.01)
    assert max(values) - min(values) < 1e-3


def test_sparc_two_separated_submovements_are_less_smooth_than_one():
    one = min_jerk_speed(1.0)
    two = np.concatenate([one, np.zeros(50), one])
    assert metrics.sparc(two, fs=100.0) < metrics.sparc(one, fs=100.0) - 0.5


def test_sparc_more_submovement_overlap_is_smoother():
    one = min_jerk_speed(1.0)
    values = []
    for gap in (80, 40, 0):  # samples between the two peaks' starts beyond full overlap
        v = np.zeros(len(one) + gap + 20)
        v[: len(one)] += one
        v[gap + 20 : gap + 20 + len(one)] += one
        values.append(metrics.sparc(v, fs=100.0))
    assert values[0] < values[1] < values[2]


@pytest.mark.parametrize("bad", [np.zeros(50), np.array([1.0, np.nan, 2.0]), np.ones((3, 2))])
def test_sparc_rejects_still_non_finite_or_multidimensional_speed(bad):
    with pytest.raises(SynergyInputError, match="speed"):
        metrics.sparc(bad, fs=100.0)


def test_sparc_rejects_non_positive_sampling_rate():
    with pytest.raises(SynergyInputError, match="fs"):
        metrics.sparc(np.ones(10), fs=0.0)


# --- velocity ------------------------------------------------------------------------------

def test_velocity_of_constant_velocity_motion_is_that_velocity_not_the_matlab_precedence_bug():
    t = np.arange(0, 2, 1 / 90)
    v = np.array([0.3, -0.1, 0.05])
    p = np.array([1.0, 1.2, 0.4]) + np.outer(t, v)
    np.testing.assert_allclose(metrics.velocity(p, t), np.tile(v, (len(t), 1)), atol=1e-12)
    # The scripts' x(k) - x(k-1)/dt would give about -90 * x: far from v.
    buggy = p[1:] - p[:-1] / (1 / 90)
    assert np.abs(buggy - v).max() > 10


def test_speed_matches_analytic_derivative_of_a_circle():
    t = np.linspace(0, 1, 1001)
    w, r = 2 * np.pi, 0.2
    p = np.column_stack([r * np.cos(w * t), r * np.sin(w * t), np.zeros_like(t)])
    np.testing.assert_allclose(metrics.speed(p, t)[1:-1], r * w, rtol=1e-4)


def test_velocity_rejects_non_increasing_time():
    with pytest.raises(SynergyInputError, match="t: must be strictly increasing"):
        metrics.velocity(np.zeros((3, 3)), [0.0, 0.1, 0.1])


# --- normalisation -------------------------------------------------------------------------

def test_normalised_path_starts_at_origin_and_ends_at_unit_x():
    t = np.linspace(0, 1, 120)
    n = metrics.normalise_path(curved_reach(t, 1.0) + [0.4, 1.0, 0.2])
    np.testing.assert_allclose(n[0], 0, atol=1e-12)
    np.testing.assert_allclose(n[-1], [1, 0, 0], atol=1e-12)


def test_planar_path_lies_in_the_first_two_axes_with_positive_upward_deviation():
    t = np.linspace(0, 1, 150)
    s = t**2 * (3 - 2 * t)
    # Reach forward (-x in the log frame) arching upwards (+y): a vertical plane.
    p = np.column_stack([-0.6 * s, 0.15 * np.sin(np.pi * s), np.zeros_like(s)])
    n = metrics.normalise_path(p)
    np.testing.assert_allclose(n[:, 2], 0, atol=1e-12)
    np.testing.assert_allclose(n[:, 1], 0.15 / 0.6 * np.sin(np.pi * s), atol=1e-12)
    np.testing.assert_allclose(n[:, 0], s, atol=1e-12)


quaternions = st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(
    lambda q: sum(x * x for x in q) > 0.05
)


@settings(max_examples=60, deadline=None)
@given(q=quaternions, shift=st.lists(st.floats(-3, 3), min_size=3, max_size=3),
       scale=st.floats(0.05, 20.0))
def test_normalisation_is_invariant_to_translation_rotation_and_scale(q, shift, scale):
    t = np.linspace(0, 1, 97)
    p = curved_reach(t, 1.0)
    rot = Rotation.from_quat(q)
    moved = scale * rot.apply(p) + np.array(shift)
    up = rot.apply(metrics.UP)  # the vertical moves with the data
    np.testing.assert_allclose(metrics.normalise_path(moved, up=up), metrics.normalise_path(p), atol=1e-8)


@settings(max_examples=30, deadline=None)
@given(yaw=st.floats(-math.pi, math.pi), scale=st.floats(0.1, 10.0))
def test_normalisation_is_invariant_to_rotation_about_the_vertical_with_the_default_up(yaw, scale):
    t = np.linspace(0, 1, 80)
    p = curved_reach(t, 1.0)
    moved = scale * Rotation.from_rotvec([0, yaw, 0]).apply(p)
    np.testing.assert_allclose(metrics.normalise_path(moved), metrics.normalise_path(p), atol=1e-8)


@settings(max_examples=30, deadline=None)
@given(angle=st.floats(-math.pi, math.pi), scale=st.floats(0.1, 10.0),
       shift=st.lists(st.floats(-2, 2), min_size=2, max_size=2))
def test_2d_normalisation_is_invariant_to_planar_rotation_translation_and_scale(angle, scale, shift):
    t = np.linspace(0, 1, 60)
    p = curved_reach(t, 1.0)[:, :2]
    c, s = math.cos(angle), math.sin(angle)
    moved = scale * p @ np.array([[c, s], [-s, c]]) + shift
    np.testing.assert_allclose(metrics.normalise_path(moved), metrics.normalise_path(p), atol=1e-9)
    np.testing.assert_allclose(metrics.normalise_path(p)[-1], [1, 0], atol=1e-12)


def test_normalisation_to_a_given_end_point_puts_that_point_at_unit_x():
    t = np.linspace(0, 1, 50)
    p = curved_reach(t, 1.0)
    target = np.array([0.55, 0.02, -0.01])
    origin, rot, length = metrics.reach_frame(p, end=target)
    np.testing.assert_allclose((target - origin) @ rot.T / length, [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(rot) == pytest.approx(1.0)
    with pytest.raises(SynergyInputError, match="end"):
        metrics.normalise_path(p, end=[1.0, 0.0])


def test_normalisation_of_a_path_that_returns_to_its_start_is_an_error():
    p = np.array([[0, 0, 0], [0.1, 0.1, 0], [0, 0, 0.0]])
    with pytest.raises(SynergyInputError, match="start and end"):
        metrics.normalise_path(p)


# --- resampling ----------------------------------------------------------------------------

@settings(max_examples=25, deadline=None)
@given(fs=st.floats(45.0, 250.0), duration=st.floats(0.8, 6.0))
def test_resampled_path_does_not_depend_on_the_sampling_rate(fs, duration):
    t = np.arange(0.0, duration + 1e-12, 1.0 / fs)
    t = t * (duration / t[-1])  # span exactly [0, duration]
    out = metrics.resample(curved_reach(t, duration), 200, t=t)
    exact = curved_reach(np.linspace(0, duration, 200), duration)
    # Linear interpolation error of the coarsest input (37 samples at 45 Hz) is 3e-4 m.
    assert np.abs(out - exact).max() < 5e-4  # 0.1 % of the 0.5 m reach


def test_resampling_keeps_the_ends_exactly_and_a_straight_line_unchanged():
    t = np.linspace(0, 3, 271)
    line = np.column_stack([2 * t + 1, -t, 0.5 * t])
    out = metrics.resample(line, 200, t=t)
    np.testing.assert_allclose(out, np.column_stack([2 * (s := np.linspace(0, 3, 200)) + 1, -s, 0.5 * s]),
                               atol=1e-12)
    noisy = line + np.random.default_rng(3).normal(0, 0.01, line.shape)
    out = metrics.resample(noisy, 200)
    np.testing.assert_allclose(out[[0, -1]], noisy[[0, -1]], atol=1e-12)


def test_antialias_filter_removes_content_above_the_output_nyquist():
    m, n = 1000, 200
    k = np.arange(m)
    r = (m - 1) / (n - 1)
    slow = np.sin(2 * np.pi * k / m)  # one cycle over the path
    fast = 0.5 * np.sin(2 * np.pi * (1.6 / (2 * r)) * k)  # 1.6 x the output Nyquist: would alias
    out = metrics.resample(slow + fast, n)
    expected = np.sin(2 * np.pi * np.linspace(0, m - 1, n) / m)
    inner = slice(3, -3)  # the end samples are kept exactly, by design
    assert np.abs(out - expected)[inner].max() < 0.01
    plain = np.interp(np.linspace(0, m - 1, n), k, slow + fast)  # no filter: the alias survives
    assert np.abs(plain - expected)[inner].max() > 0.2


def test_antialias_taps_follow_matlab_resample_design():
    taps = metrics.antialias_taps(995, 200)
    r = 994 / 199
    assert len(taps) == 2 * math.ceil(5 * r) + 1
    assert taps.sum() == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(taps, taps[::-1], atol=0)  # linear phase: zero delay when centred


def test_resampling_non_uniform_times_uses_time_not_sample_index():
    t = np.sort(np.r_[0.0, np.random.default_rng(1).uniform(0, 1, 150), 1.0])
    x = 3 * t + 2  # linear in time
    np.testing.assert_allclose(metrics.resample(x, 50, t=t), 3 * np.linspace(0, 1, 50) + 2, atol=1e-9)


def test_upsampling_is_linear_interpolation():
    x = np.array([0.0, 1.0, 0.0])
    np.testing.assert_allclose(metrics.resample(x, 5), [0, 0.5, 1, 0.5, 0])


# --- variability, difference, displacement -------------------------------------------------

def test_path_variability_of_identical_paths_is_zero_and_of_offset_pair_is_closed_form():
    base = curved_reach(np.linspace(0, 1, 200), 1.0)
    assert metrics.path_variability(np.stack([base, base, base])) == pytest.approx(0, abs=1e-15)
    c = np.array([0.03, -0.04, 0.0])  # |c| = 0.05
    pair = np.stack([base + c, base - c])
    # per sample: sqrt(sum_i ((c_i)^2 + (c_i)^2) / (2 - 1)) = sqrt(2) |c|
    assert metrics.path_variability(pair) == pytest.approx(math.sqrt(2) * 0.05, rel=1e-12)


def test_path_variability_is_rotation_invariant():
    rng = np.random.default_rng(7)
    paths = rng.normal(size=(10, 200, 3))
    rotated = Rotation.from_rotvec([0.3, -1.1, 0.7]).apply(paths.reshape(-1, 3)).reshape(paths.shape)
    assert metrics.path_variability(rotated) == pytest.approx(metrics.path_variability(paths), rel=1e-12)


def test_path_difference_uses_each_paths_own_z_component():
    n = 200
    a = np.zeros((n, 3))
    b = np.zeros((n, 3))
    a[:, 0] = b[:, 0] = np.linspace(0, 1, n)  # same x, would mask the scripts' z bug
    b[:, 2] = 0.01
    assert metrics.path_difference(a, b) == pytest.approx(n * 0.01, rel=1e-12)
    # the scripts' z term, z_pc - x_ab, would have given a large value instead
    buggy = np.sqrt((a[:, 0] - b[:, 0]) ** 2 + (b[:, 2] - a[:, 0]) ** 2).sum()
    assert buggy > 10 * metrics.path_difference(a, b)


def test_path_difference_rejects_unequal_sampling():
    with pytest.raises(SynergyInputError, match="resample"):
        metrics.path_difference(np.zeros((200, 3)), np.zeros((199, 3)))


def test_displacement_is_distance_between_first_and_last_position():
    p = np.array([[0.1, 1.2, 0.3], [0.5, 0.5, 0.5], [0.1 + 0.03, 1.2 - 0.04, 0.3]])
    assert metrics.displacement(p) == pytest.approx(0.05, rel=1e-12)


def test_completion_time_is_last_log_time():
    assert metrics.completion_time([0.0, 0.5, 1.75]) == 1.75


def test_wrap_angle_maps_unwrapped_tracker_angles_into_minus_pi_pi():
    np.testing.assert_allclose(metrics.wrap_angle([math.radians(268.73), 0.1, -4.0]),
                               [math.radians(268.73 - 360), 0.1, -4.0 + 2 * math.pi])


# --- release -------------------------------------------------------------------------------

def test_release_is_found_where_the_hand_stops_near_its_final_position():
    fs = 90.0
    rng = np.random.default_rng(11)
    t_move = np.arange(0, 1.2, 1 / fs)
    hold = 27  # about 0.3 s logged after the release
    t = np.arange(len(t_move) + hold) / fs
    p = curved_reach(np.minimum(t, 1.2), 1.2)
    p[len(t_move):] += rng.normal(0, 1e-5, (hold, 3))  # tracker jitter at rest
    k = metrics.release_index(p, t)
    assert k is not None
    # The min-jerk speed falls below 3 cm/s shortly before the end of the movement.
    tail = t[-1] - t[k]
    assert 0.3 <= tail <= 0.45


def test_release_is_none_when_the_hand_never_stops():
    t = np.arange(0, 1, 1 / 90)
    p = np.column_stack([0.5 * t, np.zeros_like(t), np.zeros_like(t)])  # 0.5 m/s throughout
    assert metrics.release_index(p, t) is None


@pytest.mark.parametrize("n_in", [201, 300, 451, 999, 2500])
def test_antialias_taps_are_scipy_firwin_kaiser_design(n_in):
    from scipy import signal

    r = (n_in - 1) / (metrics.N_SAMPLES - 1)
    half = math.ceil(metrics.FILTER_HALF_LENGTH * r)
    expected = signal.firwin(2 * half + 1, 1.0 / r, window=("kaiser", metrics.KAISER_BETA))
    np.testing.assert_allclose(metrics.antialias_taps(n_in, metrics.N_SAMPLES), expected, rtol=0, atol=1e-15)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_velocity_equals_numpy_gradient_on_uneven_times(seed):
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.005, 0.02, 50))
    p = rng.normal(size=(50, 3))
    np.testing.assert_allclose(metrics.velocity(p, t), np.gradient(p, t, axis=0), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(metrics.velocity(p[:, 0], t), np.gradient(p[:, 0], t), rtol=1e-12, atol=1e-12)


# --- batched forms: the same floats as one by one -------------------------------------------

def test_sparcs_of_rows_are_sparc_of_each_row_to_the_bit():
    rng = np.random.default_rng(4)
    speeds = np.abs(rng.normal(size=(4, 237))) + min_jerk_speed(2.36)[None, :237]
    assert metrics.sparcs(speeds, fs=90.0) == [metrics.sparc(v, fs=90.0) for v in speeds]
    # A band of one bin (fc below the bin spacing, 1/1024 Hz here) has an arc of 0, as sparc says of it.
    flat = np.ones((1, 64))
    assert metrics.sparcs(flat, fs=1.0, fc=1e-4) == [metrics.sparc(flat[0], fs=1.0, fc=1e-4)] == [0.0]


@pytest.mark.parametrize(("bad", "match"), [(np.ones(10), "speeds"), (np.ones((2, 1)), "2 samples"),
                                            (np.vstack([np.ones(20), np.zeros(20)]), "speeds row 1: all zero")])
def test_sparcs_refuses_what_is_not_rows_of_moving_speeds(bad, match):
    with pytest.raises(SynergyInputError, match=match):
        metrics.sparcs(bad, fs=90.0)


@pytest.mark.parametrize("d", [1, 2, 3, 7])
def test_row_norms_are_numpys_norms_to_the_bit(d):
    x = np.random.default_rng(d).normal(size=(5000, d)) * np.logspace(-3, 3, 5000)[:, None]
    assert np.array_equal(metrics.row_norms(x), np.linalg.norm(x, axis=1))
    with pytest.raises(SynergyInputError, match="1 <= d < 8"):
        metrics.row_norms(np.ones((3, 8)))
