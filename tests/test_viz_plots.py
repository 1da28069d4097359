"""Figures: valid PNG files whose plotted arrays are the metrics they claim to show, recomputed
here from the trials' raw arrays."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib import image as mpimg

from tests.conftest import require_shared
from toolkit.analysis import metrics
from toolkit.arm.subject import DEFAULT_SUBJECT
from toolkit.cli import main
from toolkit.errors import OutputExistsError, SynergyInputError
from toolkit.protocol import MODALITIES
from toolkit.recordings.trial import Tracker, Trial
from toolkit.viz import plots

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def assert_png(path):
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 200
    assert np.ptp(img[..., :3]) > 0.5  # something is drawn


def synthetic_trial(rng: np.random.Generator, modality: str, target: str = "far", iteration: int = 0) -> Trial:
    """A reach in the log frame (y up, faces -x): minimum-jerk hand path with a random bow,
    trunk trackers drifting forward, upper-arm angle and elbow angle ramps."""
    n = int(rng.integers(150, 260))
    t = np.arange(n) / 90.0
    s = np.linspace(0, 1, n)
    mj = 10 * s**3 - 15 * s**4 + 6 * s**5
    start, end = np.array([0.45, 1.0, 0.26]), np.array([-0.45, 1.1, 0.2]) + rng.normal(0, 0.01, 3)
    bow = np.sin(np.pi * mj)[:, None] * (np.array([0, 0.08, 0.03]) + rng.normal(0, 0.02, 3))
    hand = start + mj[:, None] * (end - start) + bow
    drift = mj[:, None] * np.array([-0.2, -0.03, 0.0]) * rng.uniform(0.5, 1.5)

    def tracker(p0):
        pos = np.asarray(p0) + drift
        return Tracker(pos, np.zeros((n, 3)), np.zeros((n, 3)))

    ua_angles = np.zeros((n, 3))
    ua_angles[:, 2] = -np.pi / 2 - 1.2 + 1.0 * mj  # q_s = gUA + pi/2
    ua = Tracker(np.array([0.57, 1.15, 0.48]) + drift, ua_angles, np.zeros((n, 3)))
    trackers = {"upper_arm": ua, "acromion": tracker([0.65, 1.36, 0.44]), "c7": tracker([0.77, 1.43, 0.29])}
    elbow = None
    if modality == "AB":
        fa_angles = ua_angles.copy()
        fa_angles[:, 2] += np.pi + np.radians(85) - np.radians(65) * mj
        trackers["forearm"] = Tracker(hand + 0.1, fa_angles, np.zeros((n, 3)))
    else:
        elbow = -(np.radians(90) - np.radians(70) * mj)
    return Trial(modality, target, t, hand, np.zeros((n, 3)), trackers, elbow_angle=elbow,
                 elbow_velocity=None if elbow is None else np.gradient(elbow, t),
                 enable=None if elbow is None else s > 0.2, subject="SX", iteration=iteration)


@pytest.fixture(scope="module")
def synthetic():
    rng = np.random.default_rng(7)
    trials = [synthetic_trial(rng, m, iteration=k) for m in MODALITIES for k in range(6)]
    trials += [synthetic_trial(rng, "TS", target="close")]  # other targets are left out
    return trials


def normalised(trial, n=metrics.N_SAMPLES):
    """Reference: Yang normalisation, then the anti-aliased resampling over time."""
    return metrics.resample(metrics.normalise_path(trial.hand), n, t=trial.t)


def raw_joint(trial, n=metrics.N_SAMPLES):
    """Reference joint path from the raw channels (README conventions)."""
    g_ua = trial.upper_arm.angles[:, 2]
    q_s = np.unwrap((g_ua + np.pi / 2 + np.pi) % (2 * np.pi) - np.pi)
    if trial.elbow_angle is not None:
        q_e = -trial.elbow_angle
    else:
        q_e = np.unwrap((trial.trackers["forearm"].angles[:, 2] - g_ua - np.pi + np.pi) % (2 * np.pi) - np.pi)
    return metrics.resample(np.column_stack([q_s, q_e]), n, t=trial.t)


def check_against_metrics(trials, target, out):
    groups = {m: [tr for tr in trials if tr.modality == m and tr.target == target] for m in MODALITIES}
    groups = {m: g for m, g in groups.items() if g}
    hp = plots.plot_hand_paths(trials, target, out / "paths.png")
    jp = plots.plot_joint_paths(trials, target, out / "joints.png")
    sm = plots.plot_summary(trials, target, out / "summary.png")
    for f in ("paths.png", "joints.png", "summary.png"):
        assert_png(out / f)
    assert list(hp) == list(groups) == list(jp)
    ab_mean = np.mean([normalised(tr) for tr in groups["AB"]], axis=0)
    for m, g in groups.items():
        ref = np.stack([normalised(tr) for tr in g])
        np.testing.assert_allclose(hp[m]["mean"], ref.mean(axis=0), atol=1e-12)
        np.testing.assert_allclose(hp[m]["std"], ref.std(axis=0, ddof=1), atol=1e-12)
        jref = np.stack([raw_joint(tr) for tr in g])
        np.testing.assert_allclose(jp[m]["mean"], jref.mean(axis=0), atol=1e-12)
        np.testing.assert_allclose(sm["completion_time_s"][m], [tr.t[-1] - tr.t[0] for tr in g])
        np.testing.assert_allclose(sm["c7_displacement_m"][m], [np.linalg.norm(tr.c7[-1] - tr.c7[0]) for tr in g])
        np.testing.assert_allclose(sm["hand_sparc"][m],
                                   [metrics.sparc(metrics.speed(tr.hand, tr.t), 90.0) for tr in g], rtol=1e-6)
        # sigma_mu: mean over samples of the RMS distance of the paths from their mean path.
        dist2 = ((ref - ref.mean(axis=0)) ** 2).sum(axis=2)
        assert sm["hand_path_variability"][m] == pytest.approx(np.sqrt(dist2.sum(axis=0) / (len(g) - 1)).mean())
        if m == "AB":
            assert np.isnan(sm["hand_path_difference"][m])
        else:
            expected = np.linalg.norm(ref.mean(axis=0) - ab_mean, axis=1).sum()
            assert sm["hand_path_difference"][m] == pytest.approx(expected)
    # The normalised paths start at the origin and end at (1, 0, 0).
    for d in hp.values():
        np.testing.assert_allclose(d["mean"][[0, -1]], [[0, 0, 0], [1, 0, 0]], atol=1e-9)


def test_figures_of_synthetic_trials_plot_their_metrics(synthetic, tmp_path):
    check_against_metrics(synthetic, "far", tmp_path)


@pytest.fixture(scope="module")
def shared_far():
    """The shared data set's root and its last trials to target far (every log read: once here)."""
    root = require_shared("data", "vrproep")
    return root, plots.last_trials(root, "far")


@pytest.mark.realdata
def test_figures_of_shared_s1_data_plot_their_metrics(shared_far, tmp_path):
    _, trials = shared_far
    assert {tr.modality for tr in trials} == set(MODALITIES)
    # The last 10 of each subject x modality, whatever number of subjects the folder holds.
    for key in {(tr.subject, tr.modality) for tr in trials}:
        assert sum((tr.subject, tr.modality) == key for tr in trials) == 10, key
    check_against_metrics([tr for tr in trials if tr.subject == "S1"], "far", tmp_path)


def test_figures_of_a_simulated_run_plot_their_metrics(tmp_path):
    experiment = pytest.importorskip("planners.experiment")
    trials = experiment.run_experiment(DEFAULT_SUBJECT, targets="far", modalities="all", iterations=3, seed=0)
    assert {tr.modality for tr in trials} == set(MODALITIES)
    check_against_metrics(trials, "far", tmp_path)


def test_cli_plot_writes_the_three_figures_of_a_data_set(shared_far, tmp_path, capsys):
    root, trials = shared_far
    assert main(["plot", str(root), "--target", "far", "-o", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert f"{len(trials)} trials to target far" in out
    for name in ("hand_paths_far.png", "joint_paths_far.png", "summary_far.png"):
        assert_png(tmp_path / name)
    assert main(["plot", str(root), "--target", "far", "-o", str(tmp_path)]) == 2
    assert "exists" in capsys.readouterr().err
    assert main(["plot", str(root), "--target", "far", "--last", "0", "-o", str(tmp_path)]) == 2


def test_plot_trials_writes_three_figures_and_refuses_to_overwrite(synthetic, tmp_path):
    paths = plots.plot_trials(synthetic, "far", tmp_path)
    assert sorted(p.name for p in paths.values()) == ["hand_paths_far.png", "joint_paths_far.png", "summary_far.png"]
    for p in paths.values():
        assert_png(p)
    before = {p: p.stat().st_mtime_ns for p in paths.values()}
    with pytest.raises(OutputExistsError, match="hand_paths_far.png"):
        plots.plot_trials(synthetic, "far", tmp_path)
    assert {p: p.stat().st_mtime_ns for p in paths.values()} == before
    plots.plot_trials(synthetic, "far", tmp_path, force=True)


def test_bad_requests_are_toolkit_errors(synthetic, tmp_path):
    with pytest.raises(SynergyInputError, match="target"):
        plots.plot_hand_paths(synthetic, "nowhere", tmp_path / "x.png")
    with pytest.raises(SynergyInputError, match="none reaches target 'high'"):
        plots.plot_hand_paths(synthetic, "high", tmp_path / "x.png")
    with pytest.raises(SynergyInputError, match="Trial"):
        plots.plot_summary([np.zeros(3)], "far", tmp_path / "x.png")
