"""The authors' scripts' forms of the path metrics (``toolkit.analysis.metrics``): the planar hand
path towards the protocol's target, padding of paths of different lengths, the path variability
as the norm of the mean standard deviations and the per-iteration path difference."""

from __future__ import annotations

import numpy as np
import pytest

from toolkit.analysis import metrics
from toolkit.errors import SynergyInputError


def reach(offset, n: int = 120, bow: float = 0.05) -> np.ndarray:
    """A reach in the log world (forward -x, up y, right z) from a start to ``start + offset``
    (forward, up, right; m), bowed upwards on the way."""
    s = np.linspace(0, 1, n)
    u = 10 * s**3 - 15 * s**4 + 6 * s**5
    forward, up, right = offset
    return np.column_stack([-forward * u, up * u + bow * np.sin(np.pi * u), right * u]) + [0.3, 1.0, 0.2]


def test_target_frame_path_puts_a_sagittal_target_on_the_first_axis_and_keeps_the_second_in_metres():
    offset = np.array([0.6, 0.17, 0.0])  # Far of a subject with a 0.6 m arm, 1.7 m tall
    p = reach(offset)
    q = metrics.target_frame_path(p, offset, float(np.hypot(0.6, 0.17)))
    np.testing.assert_allclose(q[0], [0, 0], atol=1e-12)
    np.testing.assert_allclose(q[-1], [1, 0], atol=1e-12)  # the reach ends on the target
    # The second coordinate is the distance (m) from the start-target line, upwards positive.
    mid = len(p) // 2
    d = (p[mid] - p[0]) * [-1, 1, 1]
    normal = np.array([-0.17, 0.6, 0.0]) / np.hypot(0.6, 0.17)
    assert q[mid, 1] == pytest.approx(d @ normal, rel=1e-12) and q[mid, 1] > 0
    # Only the first coordinate is divided by the scale.
    half = metrics.target_frame_path(p, offset, 2 * float(np.hypot(0.6, 0.17)))
    np.testing.assert_allclose(half, q * [0.5, 1.0], atol=1e-12)
    # Without a target, the reach's own end stands in (scaled by its forward-vertical distance).
    np.testing.assert_allclose(metrics.target_frame_path(p), q, atol=1e-12)


def test_target_frame_path_turns_by_the_azimuth_then_by_the_elevation_over_the_forward_component():
    offset = np.array([0.15, 0.17, 0.12])  # Close: up and to the right
    psi, phi = np.arctan2(0.12, 0.15), np.arctan2(0.17, 0.15)  # phi over the forward 0.15, not hypot(.15, .12)
    step = np.array([[0.0, 0.0, 0.0], [-0.03, 0.02, 0.01]])  # one step: 3 cm forward, 2 up, 1 right
    q = metrics.target_frame_path(step + [0.3, 1.0, 0.2], offset, 0.25)
    d = np.array([0.03, 0.02, 0.01])
    along = [np.cos(phi) * np.cos(psi), np.sin(phi), np.cos(phi) * np.sin(psi)]
    across = [-np.sin(phi) * np.cos(psi), np.cos(phi), -np.sin(phi) * np.sin(psi)]
    np.testing.assert_allclose(q[1], [d @ along / 0.25, d @ across], rtol=1e-12)
    # A move straight to the right of the start, perpendicular to the horizontal direction of the
    # target, still counts along the reach: the azimuth turn leaves cos(phi) sin(psi) of it.
    side = metrics.target_frame_path(np.array([[0, 0, 0], [0, 0, 0.1]]), offset, 1.0)
    assert side[1, 0] == pytest.approx(0.1 * np.cos(phi) * np.sin(psi), rel=1e-12)


def test_scripts_target_places_the_protocol_targets_by_arm_length_and_height():
    arm, height = 0.6, 1.7
    offset, scale = metrics.scripts_target("far", arm, height)
    np.testing.assert_allclose(offset, [0.6, 0.17, 0.0])
    assert scale == pytest.approx(np.hypot(0.6, 0.17))
    offset, scale = metrics.scripts_target("close", arm, height)
    np.testing.assert_allclose(offset, [0.15, 0.17, 0.12])
    assert scale == pytest.approx(np.hypot(0.15, 0.17))
    np.testing.assert_allclose(metrics.scripts_target("mid", arm, height)[0], [0.3, 0.17, -0.12])
    offset, scale = metrics.scripts_target("high", arm, height)
    np.testing.assert_allclose(offset, [0.3, 0.595, 0.0])
    assert scale == pytest.approx(0.595)  # the height of the target above the start alone
    with pytest.raises(SynergyInputError, match="target: 'top'"):
        metrics.scripts_target("top", arm, height)
    with pytest.raises(SynergyInputError, match="height: expected a positive length"):
        metrics.scripts_target("far", arm, -1.0)


def test_target_frame_path_refuses_what_it_cannot_normalise():
    with pytest.raises(SynergyInputError, match="coincide"):
        metrics.target_frame_path(np.zeros((10, 3)))
    with pytest.raises(SynergyInputError, match="scale: expected a positive length"):
        metrics.target_frame_path(reach([0.6, 0.1, 0.0]), [0.6, 0.1, 0.0], 0.0)
    with pytest.raises(SynergyInputError, match="offset: expected a 3-D offset"):
        metrics.target_frame_path(reach([0.6, 0.1, 0.0]), [0.6, 0.1], 1.0)
    with pytest.raises(SynergyInputError, match=r"expected \(N, 3\) positions"):
        metrics.target_frame_path(np.zeros((10, 2)))


def test_pad_paths_repeats_each_last_sample_to_the_longest():
    a, b = np.arange(6.0).reshape(3, 2), np.array([[9.0, 8.0]])
    padded = metrics.pad_paths([a, b])
    assert padded.shape == (2, 3, 2)
    np.testing.assert_array_equal(padded[0], a)
    np.testing.assert_array_equal(padded[1], [[9, 8]] * 3)
    with pytest.raises(SynergyInputError, match="coordinates differ"):
        metrics.pad_paths([a, np.ones((2, 3))])


def test_path_variability_xy_is_the_norm_of_the_mean_standard_deviations():
    rng = np.random.default_rng(3)
    paths = [rng.normal(size=(40 + 5 * k, 2)) for k in range(4)]
    padded = metrics.pad_paths(paths)
    sd = padded.std(axis=0, ddof=1)
    expected = np.hypot(sd[:, 0].mean(), sd[:, 1].mean())
    assert metrics.path_variability_xy(paths) == pytest.approx(expected, rel=1e-12)
    # Two paths a constant (dx, dy) apart: sd = |d| / sqrt(2) on each axis at every sample.
    one = rng.normal(size=(30, 2))
    assert metrics.path_variability_xy([one, one + [0.3, 0.4]]) == pytest.approx(0.5 / np.sqrt(2), rel=1e-12)
    assert metrics.path_variability_xy([one, one, one]) == pytest.approx(0.0, abs=1e-15)
    with pytest.raises(SynergyInputError, match="at least 2"):
        metrics.path_variability_xy([one])


def test_path_difference_xy_sums_the_first_coordinate_over_the_second_path_with_the_first_padded_or_cut():
    ab = np.column_stack([np.linspace(0, 1, 5), np.zeros(5)])
    pc = np.column_stack([np.ones(8), np.full(8, 0.5)])
    # AB padded with (1, 0) for samples 5..7: x differences 1, .75, .5, .25, 0, 0, 0, 0; the y
    # differences (0.5 each) do not count: the scripts' norm(sum_x, sum_y) is |sum_x| in MATLAB
    assert metrics.path_difference_xy(ab, pc) == pytest.approx(2.5, rel=1e-12)
    # AB longer than the prosthetic trial: only its first samples count
    assert metrics.path_difference_xy(pc, ab[:3]) == pytest.approx(1 + 0.75 + 0.5, rel=1e-12)
    assert metrics.path_difference_xy(ab, ab) == 0.0
    with pytest.raises(SynergyInputError, match="same d"):
        metrics.path_difference_xy(ab, np.ones((5, 3)))
