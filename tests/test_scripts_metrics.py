"""The authors' scripts' forms of the path metrics (``toolkit.analysis.metrics``): the planar hand
path in the reach's vertical plane, padding of paths of different lengths, the path variability
as the norm of the mean standard deviations and the per-iteration path difference."""

from __future__ import annotations

import numpy as np
import pytest

from toolkit.analysis import metrics
from toolkit.errors import SynergyInputError


def reach(direction_deg: float, n: int = 120, lift: float = 0.2) -> np.ndarray:
    """A curved reach in the log world (y up), horizontally towards ``direction_deg`` in x-z."""
    s = np.linspace(0, 1, n)
    u = 10 * s**3 - 15 * s**4 + 6 * s**5
    a = np.radians(direction_deg)
    horizontal = 0.4 * u + 0.05 * np.sin(np.pi * u)
    return np.column_stack([horizontal * np.cos(a), lift * u + 0.08 * np.sin(np.pi * u), horizontal * np.sin(a)]) + [
        0.3, 1.0, 0.2]


def test_vertical_plane_path_starts_at_the_origin_ends_at_one_and_ignores_the_heading():
    base = metrics.vertical_plane_path(reach(180.0))
    np.testing.assert_allclose(base[0], [0, 0], atol=1e-12)
    np.testing.assert_allclose(base[-1], [1, 0], atol=1e-12)
    for heading in (150.0, 200.0, 90.0):  # the same reach turned about the vertical
        np.testing.assert_allclose(metrics.vertical_plane_path(reach(heading)), base, atol=1e-12)
    mirrored = reach(180.0) * [1, 1, -1]  # the other arm's reach: the same planar path
    np.testing.assert_allclose(metrics.vertical_plane_path(mirrored), base, atol=1e-12)
    # The curve above the start-end line is kept on the positive side of the second axis.
    assert base[len(base) // 2, 1] > 0


def test_vertical_plane_path_of_a_reach_straight_up_uses_the_forward_direction():
    p = np.column_stack([np.zeros(50), np.linspace(0, 0.3, 50), np.zeros(50)])
    p[:, 0] -= 0.02 * np.sin(np.linspace(0, np.pi, 50))  # bowed forwards (-x) on the way up
    q = metrics.vertical_plane_path(p)
    np.testing.assert_allclose(q[-1], [1, 0], atol=1e-12)
    assert np.isfinite(q).all()
    with pytest.raises(SynergyInputError, match="coincide"):
        metrics.vertical_plane_path(np.zeros((10, 3)))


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


def test_path_difference_xy_runs_over_the_second_path_with_the_first_padded_or_cut():
    ab = np.column_stack([np.linspace(0, 1, 5), np.zeros(5)])
    pc = np.column_stack([np.ones(8), np.full(8, 0.5)])
    # AB padded with (1, 0) for samples 5..7: x differences 1, .75, .5, .25, 0, 0, 0, 0; y all 0.5
    assert metrics.path_difference_xy(ab, pc) == pytest.approx(np.hypot(2.5, 4.0), rel=1e-12)
    # AB longer than the prosthetic trial: only its first samples count
    assert metrics.path_difference_xy(pc, ab[:3]) == pytest.approx(np.hypot(1 + 0.75 + 0.5, 1.5), rel=1e-12)
    assert metrics.path_difference_xy(ab, ab) == 0.0
    with pytest.raises(SynergyInputError, match="same d"):
        metrics.path_difference_xy(ab, np.ones((5, 3)))
