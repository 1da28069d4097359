"""Virtual users calibrated on recorded people: fit the simulated users' behaviour from VRProEP logs.

What is fitted, per subject and modality (AB, TS, JS, EP), from the last :data:`LAST_TRIALS`
trials per target (the paper's analysis set). Recorded positions are in the log world frame (m);
the *geometry* each law is written against is computed on the subject's own model (standing
frame, :mod:`planners.targets` targets, :func:`planners.reach.start_posture`), so that the same
numbers are available to the simulation for any subject and target:

- ``d``: distance (m) from the hand at Start to the target; ``r``: distance from the shoulder
  joint centre at Start to the target divided by the arm's reach ``l_u + l_l`` (dimensionless).
- **Completion time** ``t_f = time_a + time_b * d`` (s, s/m): least squares over the subject's four
  per-target medians of ``t_f`` (last log time minus first, as the analysis); ``timing_sd`` the
  within-cell standard deviation of ``log t_f`` (trial-to-trial timing variability).
- **Trunk participation** ``C7 = c7_a * exp(c7_b * (r - 1))`` (m at ``r = 1``, per unit of ``r``):
  least squares of ``log C7`` over the four per-target means of the C7 tracker displacement
  (first to last sample); ``c7_sd`` the within-cell s.d. of ``log C7`` (C7 floored at 0.1 mm). On
  the shared logs ``log C7`` is close to linear in ``r`` from Close (r = 0.66) to Far (1.37);
  a straight line in ``C7`` itself went negative at Close.
- **Reaction** (s): time from the log's start (grasp) to the movement onset, the first sample
  after the slowest one of the first :data:`GRASP_WINDOW` s at which the hand speed (5-sample
  smoothed positions) exceeds :data:`ONSET_SHARE` of its peak. The logged hand jumps in the first
  samples after the grasp; speed figures ignore what comes before that slowest sample.
- **Switch-on delay** ``on_share`` (prosthetic modalities): the median of ``t_on / t_f``, ``t_on``
  the first sample at which the interface's own state (``enable`` advanced by one sample, as the
  platform logged it) is on; trials that start enabled are left out (EP users kept the
  interface on all along: ``starts_on``, the share of such trials). ``tail`` (s): median time from the last
  switch-off to the end of the log (the corrective phase with the elbow fixed, plus the ~0.3 s
  the platform logged after release); ``stretches``: median number of enabled stretches.
- **Speed profile**: ``submovements``, the median number of peaks of the smoothed hand speed with
  a prominence over :data:`PEAK_PROMINENCE` of the peak; ``peak_ratio``, the median of peak
  speed x ``t_f`` / path length (1.875 for a minimum-jerk profile).
- **Path**: ``curvature``, the median of the largest distance of the hand path from its start-end
  chord divided by the chord's length; ``path_variability``, the mean over targets of the
  analysis' normalised-path variability (``metrics.path_variability``).
- **Terminal accuracy**: ``terminal_error`` (m), the mean of the analysis' terminal error (final
  hand position against the median end of the subject's AB trials at the target);
  ``terminal_scatter`` (m), the RMS distance of the final hand positions from their own mean per
  target (on the shared logs the prosthetic end points sit a systematic 3-7 cm from the AB ones,
  with a scatter of 1-3 cm about their own mean);
  ``correction`` (s): median time from the hand first coming within :data:`CORRECTION_RADIUS` of
  its final position to the end of the log.
- **Elbow speed** ``elbow_speed`` (rad/s, prosthetic modalities): the median over trials of the
  peak logged hinge speed ``|qDotE|``.
- **Hinge** (pooled over the subject's TS and JS trials): the logged ``qE`` as a second-order
  follower ``qE'' = wn^2 (ref - qE) - 2 zeta wn qE'`` of the reference that
  :func:`toolkit.replay.replay` rebuilds from the logged inputs (held while the interface is off),
  integrated by exact zero-order-hold discretisation at ``dt = 1/90 s`` from the logged
  ``qE, qDotE`` at each trial's first switch-on; ``hinge_wn`` (rad/s) and ``hinge_zeta`` by
  least squares on ``qE`` (:func:`fit_hinge`), ``hinge_rms_deg`` the residual and
  ``hinge_delay_s = 2 zeta / wn`` the follower's low-frequency lag. On the shared S1-S3 logs the
  fit is strongly overdamped (zeta of order 50-100, near the fit's bound of 100): the hinge is a
  first-order lag of ``hinge_delay_s`` = 75 ms, which the data determine to +/- 1 ms, while wn and
  zeta separately are poorly determined (only their ratio matters below ~100 rad/s).

Joint angles are not needed by these fits: no law here is written on joint trajectories (the
hinge uses the platform's own inputs, ``gUA``/``aDotUA``/``qE``, through the replay).

The **population** of a model is, per parameter, the mean, standard deviation (ddof 1), range and
count over the fitted subjects; :meth:`PopulationModel.user` gives the mean user and
:meth:`PopulationModel.sample` draws users (and their anthropometrics) from it. What a data set
cannot support is said, not guessed: without AB trials the AB parameters (and the terminal errors,
whose reference is the AB end point) come from the fallback model; with one subject the spreads
do; both are listed in ``PopulationModel.fallbacks``.
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from toolkit.errors import LogFormatError, PlannerError, SynergyError
from toolkit.io import json_text
from toolkit.io.atomic import write_atomic
from toolkit.io.json_text import JSONLimitError
from toolkit.trial import MODALITIES, TARGETS, Trial

LAST_TRIALS = 10
"""Trials per subject x modality x target used (the paper's analysis: the last 10)."""
ONSET_SHARE = 0.1
"""Share of the peak hand speed that marks the movement onset (reaction time)."""
PEAK_PROMINENCE = 0.15
"""Prominence (share of the peak speed) of a hand-speed peak counted as a sub-movement."""
GRASP_WINDOW = 0.5
"""Window (s) after the grasp searched for the hand's rest before the movement."""
CORRECTION_RADIUS = 0.03
"""Distance (m) from the final hand position that starts the corrective phase."""
MIN_TARGETS = 3
"""Targets a subject needs in a modality for the laws' slopes (fewer: flat, the mean)."""
DT = 1.0 / 90.0
MODEL_VERSION = 1
DEFAULT_MODEL = "population_model.json"
"""File name of the shipped population model in the ``planners`` package data."""

PROSTHETIC = ("TS", "JS", "EP")

PARAMETERS: dict[str, tuple[str, str]] = {
    "time_a": ("s", "completion-time law t_f = time_a + time_b d: intercept"),
    "time_b": ("s/m", "completion-time law: slope against the Start-target distance d"),
    "timing_sd": ("log s", "within-cell s.d. of log t_f (trial-to-trial timing)"),
    "c7_a": ("m", "trunk law C7 = c7_a exp(c7_b (r - 1)): C7 displacement at r = 1"),
    "c7_b": ("1", "trunk law: growth rate against r = |target - shoulder| / (l_u + l_l)"),
    "c7_sd": ("log m", "within-cell s.d. of log C7 displacement"),
    "reaction": ("s", "grasp to hand-speed onset (10 % of peak)"),
    "on_share": ("1", "switch-on delay t_on as a share of t_f (median over trials)"),
    "tail": ("s", "last switch-off to end of log (corrective phase + logged hold)"),
    "stretches": ("count", "enabled stretches per trial"),
    "starts_on": ("1", "share of trials whose log starts with the interface already on"),
    "submovements": ("count", "hand-speed peaks with prominence > 15 % of the peak"),
    "peak_ratio": ("1", "peak speed x t_f / path length (minimum jerk: 1.875)"),
    "curvature": ("1", "largest distance of the hand path from its chord / chord length"),
    "path_variability": ("1", "normalised hand-path variability (metrics.path_variability)"),
    "terminal_error": ("m", "final hand position to the median AB end point"),
    "terminal_scatter": ("m", "RMS distance of the final hand positions from their own mean, per target"),
    "correction": ("s", "hand within 3 cm of its final position to end of log"),
    "elbow_speed": ("rad/s", "peak logged hinge speed |qDotE| per trial (prosthetic modalities)"),
}
"""Per-modality parameters: unit and definition (module docstring)."""
HINGE_PARAMETERS: dict[str, tuple[str, str]] = {
    "hinge_wn": ("rad/s", "natural frequency of the second-order hinge follower"),
    "hinge_zeta": ("1", "damping ratio of the hinge follower"),
    "hinge_rms_deg": ("deg", "RMS of logged qE against the fitted follower"),
    "hinge_delay_s": ("s", "follower's low-frequency lag 2 zeta / wn"),
}
ANTHROPOMETRY = ("height", "upper_arm_ratio", "forearm_ratio", "hand_ratio")
"""Anthropometric figures per subject: height (m) and segment lengths / height."""


class CalibrationError(PlannerError):
    """A data set or model file cannot be calibrated from / read as a population model."""


# --- per-trial features ---------------------------------------------------------------------


def _smoothed_speed(hand: np.ndarray, t: np.ndarray) -> np.ndarray:
    k = np.ones(5) / 5.0
    if hand.shape[0] > 5:
        pad = np.pad(hand, ((2, 2), (0, 0)), mode="edge")
        hand = np.stack([np.convolve(pad[:, i], k, mode="valid") for i in range(3)], axis=1)
    v = np.gradient(hand, t, axis=0)
    return np.linalg.norm(v, axis=1)


def _interface_state(trial: Trial) -> np.ndarray:
    en = np.asarray(trial.enable, dtype=bool)
    return np.concatenate([en[1:], en[-1:]])


def trial_features(trial: Trial) -> dict[str, float]:
    """Per-trial figures of the module docstring (NaN where one does not apply)."""
    from scipy.signal import find_peaks

    t = np.asarray(trial.t, dtype=float)
    hand = np.asarray(trial.hand, dtype=float)
    if trial.n < 10:
        raise LogFormatError(f"{trial.source}: {trial.n} samples; calibration needs at least 10")
    speed = _smoothed_speed(hand, t)
    # The logged hand jumps in the first samples after the grasp (the object snaps to the hand):
    # speed figures start at the slowest sample of the first GRASP_WINDOW s.
    k0 = int(np.argmin(speed[: max(int(GRASP_WINDOW / max(t[1] - t[0], 1e-9)), 1)]))
    speed = speed.copy()
    speed[:k0] = speed[k0]
    peak = float(speed.max())
    t_f = float(t[-1] - t[0])
    chord = hand[-1] - hand[0]
    length = float(np.linalg.norm(chord))
    path_len = float(np.linalg.norm(np.diff(hand, axis=0), axis=1).sum())
    out = {
        "t_f": t_f,
        "c7": float(np.linalg.norm(trial.c7[-1] - trial.c7[0])),
        "reaction": float(t[k0 + int(np.argmax(speed[k0:] > ONSET_SHARE * peak))] - t[0]) if peak > 0 else math.nan,
        "submovements": float(len(find_peaks(speed, prominence=PEAK_PROMINENCE * peak)[0])) if peak > 0 else 0.0,
        "peak_ratio": peak * t_f / path_len if path_len > 0 else math.nan,
        "t_on": math.nan,
        "elbow_speed": (float(np.max(np.abs(trial.elbow_velocity))) if trial.elbow_velocity is not None
                        and trial.n else math.nan),
        "tail": math.nan,
        "stretches": math.nan,
        "starts_on": math.nan,
    }
    if length > 1e-3:
        u = chord / length
        rel = hand - hand[0]
        perp = rel - np.outer(rel @ u, u)
        out["curvature"] = float(np.linalg.norm(perp, axis=1).max() / length)
    else:
        out["curvature"] = math.nan
    near = np.linalg.norm(hand - hand[-1], axis=1) < CORRECTION_RADIUS
    out["correction"] = float(t[-1] - t[int(np.argmax(near))])
    if trial.enable is not None:
        state = _interface_state(trial)
        rises = np.flatnonzero(state[1:] & ~state[:-1]) + 1
        falls = np.flatnonzero(~state[1:] & state[:-1]) + 1
        out["stretches"] = float(rises.size + (1 if state[0] else 0))
        out["starts_on"] = float(state[0])
        if not state[0] and rises.size:
            out["t_on"] = float(t[rises[0]] - t[0])
        if falls.size and not state[-1]:
            out["tail"] = float(t[-1] - t[falls[-1]])
        elif not state.any():
            out["tail"] = math.nan
        else:
            out["tail"] = 0.0 if state[-1] else math.nan
    return out


# --- hinge ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class HingeFit:
    """Second-order follower of the elbow reference fitted to the logged hinge."""

    wn: float
    zeta: float
    rms_deg: float
    n: int

    @property
    def delay(self) -> float:
        return 2.0 * self.zeta / self.wn


@functools.lru_cache(maxsize=256)
def follower_matrices(wn: float, zeta: float, dt: float = DT) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation ``x+ = A x + B ref`` of the follower, state (angle,
    rate): ``x'' = wn^2 (ref - x) - 2 zeta wn x'``."""
    from scipy.linalg import expm

    m = np.zeros((3, 3))
    m[0, 1] = 1.0
    m[1, 0] = -wn * wn
    m[1, 1] = -2.0 * zeta * wn
    m[1, 2] = wn * wn
    e = expm(m * dt)
    a, b = e[:2, :2].copy(), e[:2, 2].copy()
    a.flags.writeable = b.flags.writeable = False  # cached: shared by every caller
    return a, b


def _hinge_segments(trials: Sequence[Trial], subject) -> list[tuple[np.ndarray, np.ndarray, float, float]]:
    """(reference held while off, logged qE, qE0, qDotE0) from each trial's first replayed
    switch-on to its end; log sign (negative = flexion), rad."""
    from toolkit.replay import replay

    iface = {"TS": "ts", "JS": "js"}
    out = []
    for tr in trials:
        if tr.modality not in iface or tr.elbow_angle is None:
            continue
        try:
            ref = replay(tr, subject, iface[tr.modality])
        except SynergyError:
            continue
        ok = np.isfinite(ref)
        if ok.sum() < 10:
            continue
        k0 = int(np.argmax(ok))
        ref = ref[k0:].copy()
        for k in range(1, ref.shape[0]):  # the reference holds while the interface is off
            if not np.isfinite(ref[k]):
                ref[k] = ref[k - 1]
        qe = np.asarray(tr.elbow_angle, dtype=float)[k0:]
        qd = np.asarray(tr.elbow_velocity, dtype=float)[k0:] if tr.elbow_velocity is not None else None
        out.append((ref, qe, float(qe[0]), float(qd[0]) if qd is not None else 0.0))
    return out


def _follow(segments, wn: float, zeta: float) -> np.ndarray:
    """Residuals (rad) of the follower against the logged qE, all segments at once."""
    a, b = follower_matrices(wn, zeta)
    n = max(s[0].shape[0] for s in segments)
    ref = np.zeros((len(segments), n))
    log = np.full((len(segments), n), np.nan)
    for i, (r, q, _, _) in enumerate(segments):
        ref[i, : r.shape[0]] = r
        ref[i, r.shape[0]:] = r[-1]
        log[i, : q.shape[0]] = q
    x = np.array([[s[2] for s in segments], [s[3] for s in segments]])
    pred = np.empty_like(ref)
    for k in range(n):
        pred[:, k] = x[0]
        x = a @ x + np.outer(b, ref[:, k])
    e = (pred - log)[:, 1:]
    return e[np.isfinite(e)]


def fit_hinge(trials: Sequence[Trial], subject) -> HingeFit:
    """Least-squares hinge follower (module docstring) over the TS and JS ``trials`` of one
    ``subject`` (EP is left out: its replayed reference itself differs from the platform's by
    about 2 deg RMS, more than the hinge's dynamics explain); ``CalibrationError`` when none can
    be replayed."""

    segments = _hinge_segments(trials, subject)
    if not segments:
        raise CalibrationError("hinge: no TS or JS trial with a replayable enabled stretch")
    return fit_follower(segments)


def fit_follower(segments) -> HingeFit:
    """Least-squares ``(wn, zeta)`` of the follower for ``segments`` of ``(reference (n,),
    logged angle (n,), initial angle, initial rate)`` (rad, rad/s), all sampled at ``DT``; the
    residual is taken from the second sample on."""
    from scipy.optimize import least_squares

    res = least_squares(
        lambda p: _follow(segments, math.exp(p[0]), math.exp(p[1])),
        x0=[math.log(25.0), 0.0],
        bounds=([math.log(1.0), math.log(0.05)], [math.log(5000.0), math.log(100.0)]),
        x_scale=[0.3, 0.3],
    )
    wn, zeta = math.exp(res.x[0]), math.exp(res.x[1])
    e = _follow(segments, wn, zeta)
    return HingeFit(wn, zeta, math.degrees(math.sqrt(float(np.mean(e * e)))), int(e.size))


# --- geometry ---------------------------------------------------------------------------------


def reach_geometry(subject, target: str) -> tuple[float, float]:
    """``(d, r)`` of the module docstring for ``subject`` and target name ``target``."""
    from planners.reach import HUMAN_ELBOW, start_posture
    from planners.targets import arm_length, target_position
    from toolkit.model import ArmModel

    key = (subject.height, subject.upper_arm_length, subject.forearm_length, subject.hand_length, subject.side, target)
    if key not in _GEOMETRY:
        model = ArmModel.from_subject(subject, HUMAN_ELBOW)
        q0 = start_posture(model)
        p = target_position(subject, target)
        hand = model.hand_position(q0)
        shoulder = model.frame_placement(q0, "shoulder").translation
        _GEOMETRY[key] = (float(np.linalg.norm(p - hand)), float(np.linalg.norm(p - shoulder)) / arm_length(subject))
    return _GEOMETRY[key]


_GEOMETRY: dict[tuple, tuple[float, float]] = {}


def _line_fit(x: Sequence[float], y: Sequence[float]) -> tuple[float, float]:
    """Least-squares ``y = a + b x``; with fewer than two distinct x, ``b = 0`` and ``a`` the mean."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if y.size == 0:
        return math.nan, math.nan
    if np.unique(np.round(x, 9)).size < 2:
        return float(y.mean()), 0.0
    b, a = np.polyfit(x, y, 1)
    return float(a), float(b)


# --- the model --------------------------------------------------------------------------------


@dataclass
class PopulationModel:
    """Fitted users: per subject the anthropometrics and per-modality parameters
    (:data:`PARAMETERS`, :data:`HINGE_PARAMETERS`), the population statistics over subjects, the
    fallbacks taken and where the data came from."""

    subjects: dict[str, dict] = field(default_factory=dict)
    population: dict[str, dict] = field(default_factory=dict)
    fallbacks: list[str] = field(default_factory=list)
    source: str = ""
    covariance: dict[str, list] = field(default_factory=dict)

    # -- statistics --

    def _values(self, modality: str | None, name: str) -> list[float]:
        out = []
        for s in self.subjects.values():
            v = s["hinge"].get(name) if modality is None else s["modalities"].get(modality, {}).get(name)
            if v is not None and math.isfinite(v):
                out.append(float(v))
        return out

    def _summarise(self) -> None:
        pop: dict[str, dict] = {}

        def stats(vals: list[float], unit: str, what: str) -> dict:
            a = np.asarray(vals, dtype=float)
            return {
                "mean": float(a.mean()) if a.size else None,
                "sd": float(a.std(ddof=1)) if a.size > 1 else None,
                "min": float(a.min()) if a.size else None,
                "max": float(a.max()) if a.size else None,
                "n": int(a.size),
                "unit": unit,
                "definition": what,
            }

        for m in MODALITIES:
            for name, (unit, what) in PARAMETERS.items():
                vals = self._values(m, name)
                if vals:
                    pop[f"{m}.{name}"] = stats(vals, unit, what)
        for name, (unit, what) in HINGE_PARAMETERS.items():
            vals = self._values(None, name)
            if vals:
                pop[f"hinge.{name}"] = stats(vals, unit, what)
        for name in ANTHROPOMETRY:
            vals = [float(s["anthropometry"][name]) for s in self.subjects.values()]
            pop[f"anthropometry.{name}"] = stats(vals, "m" if name == "height" else "1", "subject measurement")
        self.population = pop
        # Law coefficients are strongly correlated across subjects (a slow start, a flat slope):
        # keep their covariance so that sampled users draw them jointly.
        cov: dict[str, dict] = {}
        for m in MODALITIES:
            for law in ("time", "c7"):
                pairs = [v for v in (_law_coordinates(sub["modalities"].get(m, {}), law)
                                     for sub in self.subjects.values()) if v is not None]
                if len(pairs) >= 2:
                    arr = np.asarray(pairs)
                    cov[f"{m}.{law}"] = {"mean": arr.mean(axis=0).tolist(),
                                         "cov": np.cov(arr.T, ddof=1).tolist()}
        self.covariance = cov

    # -- users --

    def parameter(self, key: str) -> float:
        """Population mean of ``"<modality>.<name>"``, ``"hinge.<name>"`` or
        ``"anthropometry.<name>"``; ``CalibrationError`` if the model has no value for it."""
        entry = self.population.get(key)
        if entry is None or entry.get("mean") is None:
            known = ", ".join(sorted(self.population))
            raise CalibrationError(f"model: no value for parameter {key!r} (fitted: {known})")
        return float(entry["mean"])

    def user(self) -> UserParameters:
        """The population-mean user."""
        mods = {}
        for m in MODALITIES:
            mods[m] = {n: self.population[f"{m}.{n}"]["mean"] for n in PARAMETERS if f"{m}.{n}" in self.population}
        hinge = {n: self.population[f"hinge.{n}"]["mean"] for n in HINGE_PARAMETERS if f"hinge.{n}" in self.population}
        return UserParameters(mods, hinge)

    def sample(self, n: int, rng: np.random.Generator, sd_scale: float = 1.0):
        """``n`` users drawn from the population: each parameter independently, normal with the
        population mean and standard deviation (log-normal for the strictly positive ones: the
        hinge, times other than the law coefficients, counts), except each law, drawn jointly from
        its covariance across subjects (completion time: the log-times at :data:`LAW_ANCHORS`;
        trunk: ``(log c7_a, c7_b)``) when the model has it; anthropometrics likewise (height, and segment
        lengths as height ratios). Returns ``[(Subject, UserParameters)]`` named
        ``SIM1..SIMn``; ``CalibrationError`` if a spread is missing (one-subject model without
        a fallback)."""
        from toolkit.subject import Subject

        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise CalibrationError(f"population: expected an integer >= 1, got {n!r}")
        positive = {"timing_sd", "c7_sd", "c7_a", "reaction", "tail", "terminal_scatter", "elbow_speed",
                    "submovements", "peak_ratio",
                    "curvature", "path_variability", "terminal_error", "correction",
                    "hinge_wn", "hinge_zeta", "hinge_rms_deg", "hinge_delay_s"}

        def draw(key: str) -> float:
            e = self.population[key]
            if e.get("sd") is None:
                raise CalibrationError(f"model: parameter {key!r} has no spread (fitted on {e.get('n', '?')} "
                                       "subject(s)); cannot sample a population from it")
            mean, sd = float(e["mean"]), float(e["sd"]) * sd_scale
            name = key.split(".", 1)[1]
            if name in positive and mean > 0:
                s = math.sqrt(math.log(1.0 + (sd / mean) ** 2))
                return float(mean * math.exp(rng.normal(-0.5 * s * s, s)))
            return float(rng.normal(mean, sd))

        out = []
        for i in range(int(n)):
            h = draw("anthropometry.height")
            lengths = {f"{k}_length": draw(f"anthropometry.{k}_ratio") * h for k in ("upper_arm", "forearm", "hand")}
            subj = Subject(height=h, name=f"SIM{i + 1}", **lengths)
            mods = {m: {p: draw(f"{m}.{p}") for p in PARAMETERS if f"{m}.{p}" in self.population}
                    for m in MODALITIES}
            for m in MODALITIES:  # the laws jointly, where the model knows their covariance
                for law in ("time", "c7"):
                    c = self.covariance.get(f"{m}.{law}")
                    if c is not None and m in mods:
                        x = rng.multivariate_normal(c["mean"], np.asarray(c["cov"]) * sd_scale**2, method="eigh")
                        mods[m].update(_law_coefficients(x, law))
            # The lag 2 zeta / wn is what the data pin down (module docstring): draw it and zeta,
            # and derive wn, so that a drawn hinge keeps a plausible lag.
            hinge = {p: draw(f"hinge.{p}") for p in ("hinge_delay_s", "hinge_zeta", "hinge_rms_deg")}
            hinge["hinge_wn"] = 2.0 * hinge["hinge_zeta"] / hinge["hinge_delay_s"]
            out.append((subj, UserParameters(mods, hinge)))
        return out

    # -- files --

    def to_dict(self) -> dict:
        return {
            "format": "synergy-toolkit population model",
            "version": MODEL_VERSION,
            "source": self.source,
            "fallbacks": list(self.fallbacks),
            "covariance": self.covariance,
            "population": self.population,
            "subjects": self.subjects,
        }

    def save(self, path: str | Path, force: bool = False) -> Path:
        """Write the model as JSON (atomically; ``OutputExistsError`` unless ``force``)."""
        text = json.dumps(self.to_dict(), indent=1, sort_keys=False, allow_nan=False) + "\n"
        return write_atomic(Path(path), text.encode(), force=force)

    @classmethod
    def from_dict(cls, data, where: str = "model") -> PopulationModel:
        """The model of a :meth:`to_dict` dictionary; ``CalibrationError`` naming ``where``, the
        field and the value on any defect: wrong format or version, an unknown parameter or law,
        a population entry out of range (:func:`_check_entry`: finite, within :data:`PLAUSIBLE`,
        ``sd >= 0``, ``min <= mean <= max``), a covariance that is not a plausible symmetric
        positive semi-definite 2x2 matrix (:func:`_check_covariance`), a required parameter missing."""
        if not isinstance(data, dict) or data.get("format") != "synergy-toolkit population model":
            raise CalibrationError(f"{where}: not a synergy-toolkit population model (field 'format')")
        if data.get("version") != MODEL_VERSION:
            raise CalibrationError(
                f"{where}: version {data.get('version')!r}; this toolkit reads version {MODEL_VERSION}"
            )
        for key in ("population", "subjects"):
            if not isinstance(data.get(key), dict):
                raise CalibrationError(f"{where}: field {key!r} must be an object")
        model = cls(dict(data["subjects"]), dict(data["population"]), list(data.get("fallbacks", [])),
                    str(data.get("source", "")), dict(data.get("covariance") or {}))
        for key, c in model.covariance.items():
            _check_covariance(key, c, where)
        for key, e in model.population.items():
            _check_entry(key, e, where)
        missing = [k for k in REQUIRED if k not in model.population]
        if missing:
            raise CalibrationError(f"{where}: missing parameters {', '.join(missing)}")
        return model

    @classmethod
    def load(cls, path: str | Path) -> PopulationModel:
        """Read a model JSON; ``CalibrationError`` naming the file on any defect."""
        path = Path(path)
        try:
            data = json_text.loads(path.read_text())
        except FileNotFoundError:
            raise CalibrationError(f"{path}: model file not found") from None
        except JSONLimitError as exc:
            raise CalibrationError(f"{path}: {exc}") from None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise CalibrationError(f"{path}: not a readable JSON model ({exc})") from None
        return cls.from_dict(data, str(path))


PLAUSIBLE: dict[str, float] = {"s": 60.0, "s/m": 100.0, "log s": 2.0, "m": 3.0, "log m": 2.0, "1": 200.0,
                                "count": 100.0, "rad/s": 10000.0, "deg": 180.0}
"""Largest magnitude a model file may give a parameter's mean, s.d., min or max, per unit: a reach
of a minute, 100 s per metre, a log-normal s.d. of 2 (a factor e^2), 3 m, 200 for a ratio, a
growth rate or a damping (the hinge fit's bounds are a damping of 100 and 5000 rad/s), 100
counts, 180 deg. Beyond them the simulation would build astronomically long reaches or overflow."""


def parameter_unit(key: str) -> str | None:
    """The unit of a population key (``"<modality>.<name>"``, ``"hinge.<name>"``,
    ``"anthropometry.<name>"``); None if the toolkit has no such parameter."""
    group, _, name = key.partition(".")
    if group in MODALITIES and name in PARAMETERS:
        return PARAMETERS[name][0]
    if group == "hinge" and name in HINGE_PARAMETERS:
        return HINGE_PARAMETERS[name][0]
    if group == "anthropometry" and name in ANTHROPOMETRY:
        return "m" if name == "height" else "1"
    return None


def _is_number(x) -> bool:
    """A JSON number (not a boolean) that is finite as a float (a 400-digit integer is not)."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return False
    try:
        return math.isfinite(float(x))
    except OverflowError:
        return False


def _check_entry(key, e, where: str) -> None:
    """``CalibrationError`` naming the file, parameter and value unless ``e`` is a population entry
    of a known parameter: finite ``mean``, ``sd`` (or null: no spread), ``min`` and ``max`` (or
    null) within :data:`PLAUSIBLE` for its unit, ``sd >= 0``, ``min <= mean <= max``, ``n`` (when
    given) an integer >= 1."""
    unit = parameter_unit(key) if isinstance(key, str) else None
    if unit is None:
        group, _, name = key.partition(".") if isinstance(key, str) else ("", "", "")
        names = {**dict.fromkeys(MODALITIES, PARAMETERS), "hinge": HINGE_PARAMETERS, "anthropometry": ANTHROPOMETRY}
        accepted = (f"{group}.<name>, name one of {', '.join(names[group])}" if group in names else
                    f"<group>.<name>, group one of {', '.join(names)}")
        raise CalibrationError(f"{where}: population[{key!r}]: not a parameter of this toolkit; accepted: {accepted}")
    if not isinstance(e, dict):
        raise CalibrationError(f"{where}: population[{key!r}]: {e!r}; accepted: an object with mean, sd, min, max, n")
    limit = PLAUSIBLE[unit]
    unit_text = "(dimensionless)" if unit == "1" else unit
    for stat in ("mean", "sd", "min", "max"):
        value = e.get(stat)
        if value is None and stat != "mean":
            continue
        low = 0.0 if stat == "sd" else -limit
        if not _is_number(value) or not low <= value <= limit:
            accepted = f"a finite number in [{low:g}, {limit:g}] {unit_text}"
            accepted = {"mean": accepted, "sd": f"null (no spread) or {accepted}"}.get(stat, f"null or {accepted}")
            raise CalibrationError(f"{where}: population[{key!r}].{stat}: {value!r}; accepted: {accepted}")
    mean, low, high = e["mean"], e.get("min"), e.get("max")
    slack = 1e-9 * max(1.0, abs(mean))
    if (low is not None and mean < low - slack) or (high is not None and mean > high + slack):
        raise CalibrationError(f"{where}: population[{key!r}]: mean {mean!r} outside its range [min {low!r}, "
                               f"max {high!r}]; accepted: min <= mean <= max")
    n = e.get("n")
    if n is not None and (isinstance(n, bool) or not isinstance(n, int) or n < 1):
        raise CalibrationError(f"{where}: population[{key!r}].n: {n!r}; accepted: an integer >= 1 (subjects fitted)")


LOG_TIME = (math.log(0.01), math.log(PLAUSIBLE["s"]))
"""Range of a completion-time law's log-times (log s) in a model's covariance: 10 ms to a minute."""


def _check_covariance(key, c, where: str) -> None:
    """``CalibrationError`` unless ``c`` is the covariance of a known law (``"<modality>.time"``,
    ``"<modality>.c7"``): a finite ``mean`` (2) in the coordinates of :func:`_law_coordinates`,
    within :data:`PLAUSIBLE` (log-times within :data:`LOG_TIME`, ``log c7_a`` at most log 3 m),
    and a symmetric positive semi-definite ``cov`` (2x2) whose coordinates vary by an s.d. within
    :data:`PLAUSIBLE` (2 for the log coordinates, 200 for ``c7_b``)."""
    group, _, law = key.partition(".") if isinstance(key, str) else ("", "", "")
    if group not in MODALITIES or law not in ("time", "c7"):
        raise CalibrationError(f"{where}: covariance[{key!r}]: not a law of this toolkit; accepted: "
                               f"<{'|'.join(MODALITIES)}>.<time|c7>")
    try:
        mean, cov = np.asarray(c["mean"], dtype=float), np.asarray(c["cov"], dtype=float)
    except (TypeError, KeyError, ValueError, OverflowError):
        mean = cov = np.zeros(0)
    finite = bool(np.all(np.isfinite(mean)) and np.all(np.isfinite(cov)))
    if mean.shape != (2,) or cov.shape != (2, 2) or not finite:
        raise CalibrationError(f"{where}: covariance[{key!r}] must hold a finite 'mean' (2) and 'cov' (2x2)")
    if law == "time":
        lows, highs, names = (LOG_TIME[0],) * 2, (LOG_TIME[1],) * 2, ("log t_f(d1) (log s)", "log t_f(d2) (log s)")
        sds = (PLAUSIBLE["log s"],) * 2
    else:
        names = ("log c7_a (log m)", "c7_b")
        lows, highs = (math.log(1e-6), -PLAUSIBLE["1"]), (math.log(PLAUSIBLE["m"]), PLAUSIBLE["1"])
        sds = (PLAUSIBLE["log m"], PLAUSIBLE["1"])
    for i in range(2):
        if not lows[i] <= mean[i] <= highs[i]:
            raise CalibrationError(f"{where}: covariance[{key!r}].mean[{i}] ({names[i]}): {float(mean[i])!r}; "
                                   f"accepted: [{lows[i]:.3g}, {highs[i]:.3g}]")
        if not cov[i, i] <= sds[i] ** 2:
            raise CalibrationError(f"{where}: covariance[{key!r}].cov[{i}][{i}] ({names[i]}): {float(cov[i, i])!r}; "
                                   f"accepted: a variance of at most {sds[i] ** 2:g}")
    scale = float(np.abs(cov).max())
    if abs(cov[0, 1] - cov[1, 0]) > 1e-9 * scale or float(np.linalg.eigvalsh(cov).min()) < -1e-9 * scale:
        raise CalibrationError(f"{where}: covariance[{key!r}].cov: {cov.tolist()!r}; accepted: a symmetric positive "
                               "semi-definite 2x2 matrix")


LAW_ANCHORS = (0.15, 0.5)
"""Start-target distances (m) at which a sampled user's completion-time law is drawn (about Close
and Far): the log-times there, jointly normal, give a law that stays positive between them."""


def _law_coordinates(p: dict, law: str) -> tuple[float, float] | None:
    """The coordinates a law is sampled in: ``(log t_f(d1), log t_f(d2))`` at :data:`LAW_ANCHORS`
    (time), ``(log c7_a, c7_b)`` (trunk); None if the law is missing or not positive there."""
    if law == "time":
        a, b = p.get("time_a"), p.get("time_b")
        if a is None or b is None:
            return None
        t = [a + b * d for d in LAW_ANCHORS]
        return (math.log(t[0]), math.log(t[1])) if min(t) > 0 else None
    a, b = p.get("c7_a"), p.get("c7_b")
    return (math.log(a), b) if a is not None and b is not None and a > 0 else None


def _law_coefficients(x, law: str) -> dict[str, float]:
    """Inverse of :func:`_law_coordinates`."""
    if law == "time":
        t1, t2 = math.exp(x[0]), math.exp(x[1])
        b = (t2 - t1) / (LAW_ANCHORS[1] - LAW_ANCHORS[0])
        return {"time_a": t1 - b * LAW_ANCHORS[0], "time_b": b}
    return {"c7_a": math.exp(x[0]), "c7_b": float(x[1])}


REQUIRED = tuple(f"{m}.{p}" for m in MODALITIES for p in ("time_a", "time_b", "c7_a", "c7_b", "reaction")) + tuple(
    f"{m}.{p}" for m in ("TS", "JS") for p in ("on_share", "tail")
) + ("hinge.hinge_wn", "hinge.hinge_zeta", "hinge.hinge_delay_s", "hinge.hinge_rms_deg")
"""Parameters every model must hold (the simulated users read them)."""


@dataclass
class UserParameters:
    """One virtual user's behaviour: ``modalities[m][name]`` (:data:`PARAMETERS`) and ``hinge``."""

    modalities: dict[str, dict[str, float]]
    hinge: dict[str, float]

    def get(self, modality: str, name: str) -> float:
        return float(self.modalities[modality][name])

    def completion_time(self, modality: str, d: float) -> float:
        m = self.modalities[modality]
        return float(m["time_a"] + m["time_b"] * d)

    def c7(self, modality: str, r: float) -> float:
        m = self.modalities[modality]
        return float(m["c7_a"] * math.exp(m["c7_b"] * (r - 1.0)))




def default_model() -> PopulationModel:
    """The shipped population model (fitted on the shared S1-S3 logs; README)."""
    ref = resources.files("planners").joinpath(DEFAULT_MODEL)
    try:
        data = json.loads(ref.read_text())
    except FileNotFoundError:
        raise CalibrationError(f"planners/{DEFAULT_MODEL}: the shipped model is missing from the install") from None
    return PopulationModel.from_dict(data, f"planners/{DEFAULT_MODEL}")


# --- fitting ----------------------------------------------------------------------------------


def _last_per_cell(files) -> list:
    """The last LAST_TRIALS files per subject x modality x target, by (session, iteration)."""
    from toolkit.io.vrproep import iter_trials

    groups: dict[tuple, list] = {}
    files = list(files)
    for f, trial in zip(files, iter_trials(f.path for f in files), strict=True):
        groups.setdefault((f.subject, f.modality, trial.target), []).append((f.session, f.iteration, trial))
    out = []
    for key in sorted(groups):
        rows = sorted(groups[key], key=lambda r: (r[0], r[1]))[-LAST_TRIALS:]
        out += [(key, r[2]) for r in rows]
    return out


def fit_subject(subject, trials: Sequence[Trial], ab_ends: dict[str, np.ndarray] | None = None) -> dict:
    """Per-modality parameters (:data:`PARAMETERS`) and the hinge of one subject from its trials
    (any number per modality and target). ``ab_ends[target]`` is the terminal-error reference (log
    world, m); without it the terminal error is left out."""
    feats: dict[tuple[str, str], list[dict]] = {}
    for tr in trials:
        f = trial_features(tr)
        if ab_ends is not None and tr.target in ab_ends:
            f["terminal_error"] = float(np.linalg.norm(tr.hand[-1] - ab_ends[tr.target]))
        feats.setdefault((tr.modality, tr.target), []).append(f)
    mods: dict[str, dict[str, float]] = {}
    notes: list[str] = []
    for m in MODALITIES:
        cells = {t: feats[(m, t)] for t in TARGETS if (m, t) in feats}
        if not cells:
            continue
        geo = {t: reach_geometry(subject, t) for t in cells}

        def med(name: str, cells=cells) -> float:
            v = [f[name] for fs in cells.values() for f in fs if name in f and math.isfinite(f[name])]
            return float(np.median(v)) if v else math.nan

        d = [geo[t][0] for t in cells]
        r = [geo[t][1] for t in cells]
        tf = [float(np.median([f["t_f"] for f in fs])) for fs in cells.values()]
        c7 = [float(np.mean([f["c7"] for f in fs])) for fs in cells.values()]
        log_c7 = [math.log(c) if c > 0 else math.nan for c in c7]
        p: dict[str, float] = {}
        if len(cells) < MIN_TARGETS:  # a slope through two targets is no law: the mean, flat
            d = [0.0] * len(d)
            r = [1.0] * len(r)
            notes.append(f"{m}: {len(cells)} target(s); the laws' slopes need {MIN_TARGETS}, set to 0")
        p["time_a"], p["time_b"] = _line_fit(d, tf)
        p["timing_sd"] = float(np.nanmedian([np.std(np.log([f["t_f"] for f in fs]), ddof=1) if len(fs) > 1
                                             else math.nan for fs in cells.values()])) if any(
            len(fs) > 1 for fs in cells.values()) else math.nan
        a, p["c7_b"] = _line_fit(np.asarray(r) - 1.0, log_c7)
        p["c7_a"] = math.exp(a) if math.isfinite(a) else math.nan
        sds = [np.std(np.log([max(f["c7"], 1e-4) for f in fs]), ddof=1) for fs in cells.values() if len(fs) > 1]
        p["c7_sd"] = float(np.median(sds)) if sds else math.nan
        for name in ("reaction", "submovements", "peak_ratio", "curvature", "correction", "elbow_speed"):
            p[name] = med(name)
        errs = [f["terminal_error"] for fs in cells.values() for f in fs if "terminal_error" in f]
        p["terminal_error"] = float(np.mean(errs)) if errs else math.nan
        ends = {t: np.array([tr.hand[-1] for tr in trials if tr.modality == m and tr.target == t]) for t in cells}
        sq = [float(((e - e.mean(axis=0)) ** 2).sum(axis=1).mean()) for e in ends.values() if e.shape[0] > 1]
        p["terminal_scatter"] = math.sqrt(float(np.mean(sq))) if sq else math.nan
        if m in PROSTHETIC:
            shares = [f["t_on"] / f["t_f"] for fs in cells.values() for f in fs if math.isfinite(f["t_on"])]
            p["on_share"] = float(np.median(shares)) if shares else math.nan
            p["tail"] = med("tail")
            p["stretches"] = med("stretches")
            starts = [f["starts_on"] for fs in cells.values() for f in fs]
            p["starts_on"] = float(np.mean(starts))
        if len(cells) >= 1:
            from toolkit import metrics
            from toolkit.analysis import trial_metrics

            var = []
            for t in cells:
                group = [tr for tr in trials if tr.modality == m and tr.target == t]
                if len(group) > 1:
                    var.append(metrics.path_variability(np.stack([trial_metrics(g)[1].hand for g in group])))
            p["path_variability"] = float(np.mean(var)) if var else math.nan
        mods[m] = {k: (None if not math.isfinite(v) else v) for k, v in p.items()}
    hinge: dict[str, float | None] = {}
    try:
        fit = fit_hinge(trials, subject)
        hinge = {"hinge_wn": fit.wn, "hinge_zeta": fit.zeta, "hinge_rms_deg": fit.rms_deg,
                 "hinge_delay_s": fit.delay}
    except CalibrationError:
        hinge = {}
    return {
        "anthropometry": {
            "height": subject.height,
            "upper_arm_ratio": subject.upper_arm_length / subject.height,
            "forearm_ratio": subject.forearm_length / subject.height,
            "hand_ratio": subject.hand_length / subject.height,
        },
        "modalities": mods,
        "hinge": hinge,
        "n_trials": len(trials),
        "notes": notes,
    }


def calibrate(
    dataset_root: str | Path,
    subjects: Sequence[str] | None = None,
    fallback: PopulationModel | None | str = "default",
) -> PopulationModel:
    """Fit a :class:`PopulationModel` on the VRProEP data set at ``dataset_root`` (the last
    :data:`LAST_TRIALS` trials per subject, modality and target; ``subjects`` restricts the
    subject folders). What the data cannot support (no AB trials, a modality missing, one
    subject: no spread) is taken from ``fallback`` (``"default"``: the shipped model; ``None``:
    left out, then ``CalibrationError`` if a required parameter is missing) and listed in
    ``fallbacks``. ``CalibrationError`` / ``LogFormatError`` name what is wrong."""
    from toolkit.io.vrproep import find_trials, find_user_info, read_subject

    root = Path(dataset_root)
    files = find_trials(root)
    if subjects is not None:
        wanted = set(subjects)
        unknown = wanted - {f.subject for f in files}
        if unknown:
            raise CalibrationError(f"subjects: {', '.join(sorted(unknown))} not found under {root / 'Raw'}")
        files = [f for f in files if f.subject in wanted]
    by_subject: dict[str, list] = {}
    for key, trial in _last_per_cell(files):
        by_subject.setdefault(key[0], []).append(trial)
    model = PopulationModel(source=f"{root} (subjects {', '.join(sorted(by_subject))}; last {LAST_TRIALS} "
                                   f"trials per target and modality)")
    for name, trials in by_subject.items():
        if not name:
            raise CalibrationError(f"{root}: trial logs outside a Raw/<Subject>/ folder; cannot tell the subject")
        subject = read_subject(find_user_info(root / "Raw" / name))
        ab = [t for t in trials if t.modality == "AB"]
        ends = {t: np.median([a.hand[-1] for a in ab if a.target == t], axis=0)
                for t in TARGETS if any(a.target == t for a in ab)}
        if subject.side == "left":
            model.fallbacks.append(f"{name}: left-side subject; its trials are fitted as recorded (no mirroring)")
        model.subjects[name] = fit_subject(subject, trials, ends or None)
        model.fallbacks += [f"{name} {note}" for note in model.subjects[name]["notes"]]
    model._summarise()
    _apply_fallbacks(model, fallback)
    return model


def _apply_fallbacks(model: PopulationModel, fallback) -> None:
    if isinstance(fallback, str) and fallback == "default":
        try:
            fallback = default_model()
        except CalibrationError:
            fallback = None
    n = len(model.subjects)
    keys = list(REQUIRED)
    if fallback is not None:
        keys = list(dict.fromkeys(keys + list(fallback.population)))
    taken: dict[str, list[str]] = {}
    spreads: list[str] = []
    for key in keys:
        e = model.population.get(key)
        if e is None or e.get("mean") is None:
            if fallback is None or key not in fallback.population:
                continue
            model.population[key] = dict(fallback.population[key], fallback=True)
            taken.setdefault(key.split(".", 1)[0], []).append(key)
        elif e.get("sd") is None and fallback is not None and key in fallback.population \
                and fallback.population[key].get("sd") is not None:
            e["sd"] = fallback.population[key]["sd"]
            e["sd_fallback"] = True
            spreads.append(key)
    present = {m for s in model.subjects.values() for m in s["modalities"]}
    for group, names in taken.items():
        if group == "hinge":
            why = "no TS or JS trial with a replayable enabled stretch"
        elif group not in present:
            why = f"no {group} trials"
        elif all(k.endswith(".terminal_error") for k in names):
            why = "terminal errors are measured from the AB end points, and there are no AB trials"
        else:
            why = (f"not measurable in these {group} trials (within-target spreads need 2 or more trials per "
                   "target, terminal errors the AB end points)")
        model.fallbacks.append(f"{group}: {why}; {', '.join(names)} taken from the fallback model")
    if spreads:
        model.fallbacks.append(f"spread not estimable from {n} subject(s): the s.d. of {len(spreads)} parameters "
                               f"({', '.join(spreads[:3])}, ...) taken from the fallback model")
    missing = [k for k in REQUIRED if k not in model.population or model.population[k].get("mean") is None]
    if missing:
        raise CalibrationError(f"calibration: cannot fit {', '.join(missing)} from this data set and no fallback model "
                               "is available")


# --- validation -------------------------------------------------------------------------------


TIME_TOLERANCE = 0.2
"""Leave-one-out criterion: predicted completion time within 20 % of the recorded one."""
C7_TOLERANCE = (0.015, 0.3)
"""Leave-one-out criterion: predicted C7 displacement within max(1.5 cm, 30 %) of the recorded."""


def submodel(model: PopulationModel, names: Sequence[str]) -> PopulationModel:
    """The population of ``model`` restricted to the subjects ``names`` (statistics recomputed)."""
    missing = [n for n in names if n not in model.subjects]
    if missing:
        raise CalibrationError(f"subjects: {', '.join(missing)} not in the model ({', '.join(model.subjects)})")
    sub = PopulationModel({n: model.subjects[n] for n in names}, source=f"{model.source}; subjects {', '.join(names)}")
    sub._summarise()
    return sub


def leave_one_out(dataset_root: str | Path, iterations: int = 10, seed: int = 0, model: PopulationModel | None = None,
                  processes: int = 1, idealised: bool = False):
    """Leave-one-subject-out validation: for each subject of the data set, a population fitted on
    the others predicts its 16 cells (modality x target) by simulating it (its own
    ``userInfo.json``, the population-mean user, ``iterations`` reaches per cell, the platform's
    elbow ``VRPROEP_ELBOW``); compared with its recorded cells (median completion time, mean C7
    displacement of the last 10 trials, as :func:`toolkit.analysis.analyze`). Returns a
    ``pandas.DataFrame``, one row per subject x modality x target: recorded and predicted values,
    relative errors and whether each meets :data:`TIME_TOLERANCE` / :data:`C7_TOLERANCE`.
    ``model``: the full fit, if already computed (``calibrate(dataset_root, fallback=None)``).
    ``idealised``: predict with the uncalibrated users instead (the baseline calibration has to
    beat)."""
    import pandas as pd

    from planners.experiment import run_experiment
    from toolkit import metrics
    from toolkit.io.vrproep import find_user_info, read_subject
    from toolkit.prosthesis import VRPROEP_ELBOW

    root = Path(dataset_root)
    full = model if model is not None else calibrate(root, fallback=None)
    names = list(full.subjects)
    if len(names) < 2:
        raise CalibrationError(f"leave-one-out: needs at least 2 subjects, {root} has {len(names)}")
    recorded = _recorded_cells(root)
    rows = []
    for held in names:
        sub = submodel(full, [n for n in names if n != held])
        subject = read_subject(find_user_info(root / "Raw" / held))
        trials = run_experiment([subject], "all", "all", iterations, seed=seed, prosthesis=VRPROEP_ELBOW,
                                model=None if idealised else sub, processes=processes)
        for m in MODALITIES:
            for t in TARGETS:
                group = [tr for tr in trials if tr.modality == m and tr.target == t]
                rec = recorded.get((held, m, t))
                if rec is None or not group:
                    continue
                tf = float(np.median([metrics.completion_time(tr.t) for tr in group]))
                c7 = float(np.mean([metrics.displacement(tr.c7) for tr in group]))
                rows.append({"subject": held, "modality": m, "target": t,
                             "t_f_recorded": rec[0], "t_f_predicted": tf, "t_f_error": tf / rec[0] - 1.0,
                             "c7_recorded": rec[1], "c7_predicted": c7, "c7_error_m": c7 - rec[1]})
    out = pd.DataFrame(rows)
    out["t_f_ok"] = out["t_f_error"].abs() <= TIME_TOLERANCE
    out["c7_ok"] = out["c7_error_m"].abs() <= np.maximum(C7_TOLERANCE[0], C7_TOLERANCE[1] * out["c7_recorded"])
    return out


def _recorded_cells(root: Path) -> dict[tuple[str, str, str], tuple[float, float]]:
    """(subject, modality, target) -> (median t_f, mean C7) of the last LAST_TRIALS trials."""
    from toolkit.io.vrproep import find_trials

    groups: dict[tuple, list] = {}
    for key, trial in _last_per_cell(find_trials(root)):
        groups.setdefault(key, []).append(trial)
    return {k: (float(np.median([t.t[-1] - t.t[0] for t in v])),
                float(np.mean([np.linalg.norm(t.c7[-1] - t.c7[0]) for t in v]))) for k, v in groups.items()}


def ordering_agreement(table) -> dict[str, float]:
    """Share of (subject, target) pairs whose modality ordering by completion time, and by C7,
    is the same in the prediction as in the recording (from a :func:`leave_one_out` table)."""
    out = {}
    for col in ("t_f", "c7"):
        same = []
        for _, g in table.groupby(["subject", "target"]):
            rec = list(g.sort_values(f"{col}_recorded")["modality"])
            pred = list(g.sort_values(f"{col}_predicted")["modality"])
            same.append(rec == pred)
        out[col] = float(np.mean(same)) if same else math.nan
    return out


__all__ = [
    "CalibrationError",
    "HingeFit",
    "PopulationModel",
    "UserParameters",
    "calibrate",
    "default_model",
    "fit_hinge",
    "fit_subject",
    "leave_one_out",
    "ordering_agreement",
    "submodel",
    "reach_geometry",
    "trial_features",
]
