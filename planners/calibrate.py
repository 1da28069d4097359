"""Virtual users calibrated on recorded people: fit the simulated users' behaviour from VRProEP logs.

What is fitted, per subject and modality (AB, TS, JS, EP), from the last :data:`LAST_TRIALS`
trials per target (the paper's analysis set). Recorded positions are in the log world frame (m);
the *geometry* each law is written against is computed on the subject's own model (standing
frame, :mod:`planners.targets` targets, :func:`planners.reach.start_posture`), so that the same
numbers are available to the simulation for any subject and target:

- ``d``: distance (m) from the hand at Start to the target; ``r``: distance from the shoulder
  joint centre at Start to the target divided by the arm's reach ``l_u + l_l`` (dimensionless).
- **Completion time** ``t_f = time_a + time_b * d`` (s, s/m): least squares over the subject's four
  per-target medians of ``t_f`` (last log time minus first, as the analysis); ``timing_sd`` and
  ``timing_sd_low`` the medians over targets of the within-cell spreads of ``log t_f`` above and
  below the cell's median (:func:`log_spread`, a quartile's distance from the median as a
  normal's s.d.: trial-to-trial timing variability; recorded times are skewed, a few trials much
  slower, none much faster).
- **Trunk participation** ``C7 = c7_a * exp(c7_b * (r - 1))`` (m at ``r = 1``, per unit of ``r``):
  least squares of ``log C7`` over the four per-target means of the C7 tracker displacement
  (first to last sample); ``c7_sd + c7_sd_b (r - 1)`` and ``c7_sd_low + c7_sd_low_b (r - 1)`` the
  within-cell spreads of ``log C7`` above and below the cell's median (C7 floored at 0.1 mm;
  :func:`log_spread`), least squares over the four targets' spreads (on the shared logs 0.3-0.6 on
  Close, Mid and High, 0.1 on Far: the trunk's share is steadier where the arm cannot reach). On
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
- **Recorded ranges** (the subject's ``ranges[modality][target]``): the lowest and highest
  ``t_f`` (s) and C7 displacement (m) of the target's trials, which
  :attr:`PopulationModel.ranges` pools over the subjects and the users' draws stay within.
- **Hinge** (pooled over the subject's TS and JS trials): the logged ``qE`` as a second-order
  follower ``qE'' = wn^2 (ref - qE) - 2 zeta wn qE'`` of the reference that
  :func:`toolkit.recordings.replay.replay` rebuilds from the logged inputs (held while the interface is off),
  integrated by exact zero-order-hold discretisation at ``dt = 1/90 s`` from the logged
  ``qE, qDotE`` at each trial's first switch-on; ``hinge_wn`` (rad/s) and ``hinge_zeta`` by
  least squares on ``qE`` (:func:`fit_hinge`), ``hinge_rms_deg`` the residual and
  ``hinge_delay_s = 2 zeta / wn`` the follower's low-frequency lag. On the shared S1-S3 logs the
  fit is strongly overdamped (zeta of order 50-100, near the fit's bound of 100): the hinge is a
  first-order lag of ``hinge_delay_s`` = 75 ms, which the data determine to +/- 1 ms, while wn and
  zeta separately are poorly determined (only their ratio matters below ~100 rad/s).

Joint angles are not needed by these fits: no law here is written on joint trajectories (the
hinge uses the platform's own inputs, ``gUA``/``aDotUA``/``qE``, through the replay).

The **shoulder girdle** (:func:`planners.girdle.fit_girdle`): per subject, the coupling's two
gains from its prosthetic trials' acromion travel relative to C7, summarised under the model's
``girdle`` (:func:`planners.girdle.population_entry`, each subject's line under ``lines``); a
subject whose girdle cannot be fitted is listed in ``fallbacks`` (its users take the median).

The **population** of a model is, per parameter, the mean, standard deviation (ddof 1), range and
count over the fitted subjects; :meth:`PopulationModel.user` gives the mean user and
:meth:`PopulationModel.sample` draws users (and their anthropometrics) from it. What a data set
cannot support is said, not guessed: without AB trials the AB parameters (and the terminal errors,
whose reference is the AB end point) come from the fallback model; with one subject the spreads
do; both are listed in ``PopulationModel.fallbacks``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from planners.features import trial_features
from planners.hinge import fit_hinge
from planners.population import PROSTHETIC, RANGE_QUANTITIES, REQUIRED, CalibrationError, PopulationModel, default_model
from toolkit.protocol import MODALITIES, TARGETS
from toolkit.recordings.trial import Trial

LAST_TRIALS = 10
"""Trials per subject x modality x target used (the paper's analysis: the last 10)."""
MIN_TARGETS = 3
"""Targets a subject needs in a modality for the laws' slopes (fewer: flat, the mean)."""

# --- geometry ---------------------------------------------------------------------------------


def reach_geometry(subject, target: str) -> tuple[float, float]:
    """``(d, r)`` of the module docstring for ``subject`` and target name ``target``."""
    from planners.reach import start_posture
    from planners.targets import arm_length, target_position
    from toolkit.arm.model import ArmModel
    from toolkit.arm.prosthesis import HUMAN_ELBOW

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


ROBUST_MIN = 4
"""Trials a cell needs for the interquartile spread of :func:`log_spread` (fewer: the s.d.)."""


def log_spread(values: Sequence[float], side: str = "both") -> float:
    """Spread of ``log values`` as a normal's s.d.: the interquartile range / 1.349 (``side``
    ``"both"``), or one quartile's distance from the median / 0.6745 (``"upper"``, ``"lower"``);
    with fewer than :data:`ROBUST_MIN` values the s.d. (ddof 1). A cell's occasional much slower
    trial (a retry) would widen the s.d. of all its simulated reaches, both sides: the simulation
    put 2.7 % of its reaches below the recordings' 1st percentile of completion time."""
    x = np.log(np.asarray(values, dtype=float))
    if x.size < ROBUST_MIN:
        return float(np.std(x, ddof=1))
    q1, q2, q3 = np.percentile(x, [25.0, 50.0, 75.0])
    return float({"both": (q3 - q1) / 1.349, "upper": (q3 - q2) / 0.6745, "lower": (q2 - q1) / 0.6745}[side])


def _line_fit(x: Sequence[float], y: Sequence[float]) -> tuple[float, float]:
    """Least-squares ``y = a + b x``; with fewer than two distinct x, ``b = 0`` and ``a`` the mean."""
    xs, ys = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    ok = np.isfinite(xs) & np.isfinite(ys)
    xs, ys = xs[ok], ys[ok]
    if ys.size == 0:
        return math.nan, math.nan
    if np.unique(np.round(xs, 9)).size < 2:
        return float(ys.mean()), 0.0
    b, a = np.polyfit(xs, ys, 1)
    return float(a), float(b)



# --- fitting ----------------------------------------------------------------------------------


def last_per_cell(files) -> list:
    """The last LAST_TRIALS files per subject x modality x target, by (session, iteration)."""
    from toolkit.recordings.vrproep import iter_trials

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
    """Per-modality parameters (:data:`PARAMETERS`), recorded ranges and the hinge of one subject
    from its trials (any number per modality and target). ``ab_ends[target]`` is the terminal-error reference (log
    world, m); without it the terminal error is left out."""
    feats: dict[tuple[str, str], list[dict]] = {}
    for tr in trials:
        f = trial_features(tr)
        if ab_ends is not None and tr.target in ab_ends:
            f["terminal_error"] = float(np.linalg.norm(tr.hand[-1] - ab_ends[tr.target]))
        feats.setdefault((tr.modality, tr.target), []).append(f)
    mods: dict[str, dict[str, float | None]] = {}
    ranges: dict[str, dict[str, dict[str, list[float]]]] = {}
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
        for key, side in (("timing_sd", "upper"), ("timing_sd_low", "lower")):
            p[key] = float(np.nanmedian([log_spread([f["t_f"] for f in fs], side) if len(fs) > 1 else math.nan
                                         for fs in cells.values()])) if any(len(fs) > 1 for fs in cells.values()) \
                else math.nan
        a, p["c7_b"] = _line_fit(np.asarray(r) - 1.0, log_c7)
        p["c7_a"] = math.exp(a) if math.isfinite(a) else math.nan
        for key, side in (("c7_sd", "upper"), ("c7_sd_low", "lower")):
            spread = [(x - 1.0, log_spread([max(f["c7"], 1e-4) for f in fs], side))
                      for x, fs in zip(r, cells.values(), strict=True) if len(fs) > 1]
            p[key], p[f"{key}_b"] = _line_fit(*zip(*spread, strict=True)) if spread else (math.nan, math.nan)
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
            from toolkit.analysis import metrics
            from toolkit.analysis.trial_metrics import trial_metrics

            var = []
            for t in cells:
                group = [tr for tr in trials if tr.modality == m and tr.target == t]
                if len(group) > 1:
                    var.append(metrics.path_variability(np.stack([trial_metrics(g)[1].hand for g in group])))
            p["path_variability"] = float(np.mean(var)) if var else math.nan
        if not math.isfinite(p["timing_sd"]):
            notes.append(f"{m}: one trial per target; the within-cell spreads timing_sd, c7_sd not fitted")
        mods[m] = {k: (None if not math.isfinite(v) else v) for k, v in p.items()}
        ranges[m] = {t: {q: [float(min(f[q] for f in fs)), float(max(f[q] for f in fs))] for q in RANGE_QUANTITIES}
                     for t, fs in cells.items()}
    hinge: dict[str, float | None] = {}
    try:
        fit = fit_hinge(trials, subject)
        hinge = {"hinge_wn": fit.wn, "hinge_zeta": fit.zeta, "hinge_rms_deg": fit.rms_deg,
                 "hinge_delay_s": fit.delay}
    except CalibrationError:
        hinge = {}
        if any(tr.modality in PROSTHETIC for tr in trials):
            notes.append("hinge: no TS or JS trial with a replayable enabled stretch; not fitted (its users take "
                         "the population's hinge)")
        else:
            notes.append("no TS, JS or EP trials: hinge and prosthetic parameters not fitted (its users take the "
                         "population's)")
    return {
        "anthropometry": {
            "height": subject.height,
            "upper_arm_ratio": subject.upper_arm_length / subject.height,
            "forearm_ratio": subject.forearm_length / subject.height,
            "hand_ratio": subject.hand_length / subject.height,
        },
        "modalities": mods,
        "ranges": ranges,
        "hinge": hinge,
        "n_trials": len(trials),
        "notes": notes,
    }


def calibrate(
    dataset_root: str | Path,
    subjects: Sequence[str] | None = None,
    fallback: PopulationModel | None | str = "default",
    selected: list | None = None,
) -> PopulationModel:
    """Fit a :class:`PopulationModel` on the VRProEP data set at ``dataset_root`` (the last
    :data:`LAST_TRIALS` trials per subject, modality and target; ``subjects`` restricts the
    subject folders; a case-study subject is left out, with a line in ``fallbacks``). What the
    data cannot support (no AB trials, a modality missing, one subject: no spread) is taken from
    ``fallback`` (``"default"``: the shipped model; ``None``: left out, then ``CalibrationError``
    if a required parameter is missing) and listed in ``fallbacks``. ``selected``: the data set's
    :func:`last_per_cell`, if already read (the logs are then not read again).
    ``CalibrationError`` / ``LogFormatError`` name what is wrong."""
    from toolkit.recordings.subject_files import find_user_info, read_subject
    from toolkit.recordings.trial_files import find_trials

    root = Path(dataset_root)
    files: list = find_trials(root)  # a TrialFiles; the subjects filter leaves a plain list
    if subjects is not None:
        wanted = set(subjects)
        unknown = wanted - {f.subject for f in files}
        if unknown:
            raise CalibrationError(f"subjects: {', '.join(sorted(unknown))} not found under {root / 'Raw'}")
        files = [f for f in files if f.subject in wanted]
    # A case study (VRProEP type 0) is not of the population: the published one did his AB trials
    # with the sound, other arm. Left out as the analysis leaves him out of the statistics.
    case_studies = sorted(name for name in {f.subject for f in files}
                          if name and read_subject(find_user_info(root / "Raw" / name)).is_case_study)
    if case_studies and len(case_studies) == len({f.subject for f in files}):
        raise CalibrationError(f"{root}: every selected subject is a case study ({', '.join(case_studies)}: type "
                               "in userInfo.json not 2); the population model is fitted on able-bodied subjects")
    files = [f for f in files if f.subject not in case_studies]
    by_subject: dict[str, list] = {}
    wanted_names = {f.subject for f in files}
    for key, trial in (last_per_cell(files) if selected is None else
                       [(k, t) for k, t in selected if k[0] in wanted_names]):
        by_subject.setdefault(key[0], []).append(trial)
    from planners.girdle import fit_girdle, population_entry

    model = PopulationModel(source=f"{root} (subjects {', '.join(sorted(by_subject))}; last {LAST_TRIALS} "
                                   f"trials per target and modality)")
    model.fallbacks += [f"{name}: case study (type in userInfo.json not 2), left out of the population fit"
                        for name in case_studies]
    girdles = []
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
        girdles.append(fit_girdle(trials, replace(subject, name=name)))
        if not girdles[-1].fitted:
            model.fallbacks.append(girdles[-1].line)
    model._summarise()
    model.girdle = population_entry(girdles)
    model.girdle["lines"] = {f.subject: f.line for f in girdles}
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
