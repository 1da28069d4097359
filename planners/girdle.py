"""The shoulder girdle's coupling fitted per subject to the recordings (:mod:`toolkit.arm.girdle`).

What is measured, per recorded prosthetic trial (TS, JS, EP; the reach the virtual users
simulate), first to last sample, in the log's right-handed copy ``L``
(:func:`toolkit.recordings.reconstruct.tracker_rotation`; a left-arm trial mirrored to the right):

- the acromion's displacement relative to C7 *in the trunk's axes*: ``r(k) = R0 Rk^T (a_k - c_k)``
  with ``a``, ``c`` the acromion (``SH``) and C7 (``UB``) trackers and ``Rk`` the C7 tracker's
  rotation, so trunk flexion and rotation drop out (they move both trackers as one body) and what
  remains is the girdle (and the skin over the acromion): ``d = r(end) - r(0)`` (3,) m;
- the upper arm's elevation change: the angle of the acromion-to-upper-arm-tracker vector from
  the trunk's down axis (trunk-fixed axes, as above), end minus start. The model's start posture
  gives the elevation it starts from; the girdle's own elevation is taken out (a fixed point:
  the coupling's input is the glenohumeral elevation, the recording's the arm's from the trunk).

The fit: the two gains of :class:`~toolkit.arm.girdle.GirdleCoupling` (within
:data:`~toolkit.arm.girdle.GAIN_RANGE`) that make the model's acromion displacement (the
subject's model, trunk upright, girdle at the coupled angles of the two elevations) closest to
``d`` over the trials (least squares on its forward and upward components, m; the medial
component, 1-5 cm towards the mid-line as the arm rises, is no rotation at the SC joint: skin and
the scapula gliding over the ribs). A subject whose girdle cannot
be fitted gets the literature coupling, and the fit says so (:attr:`GirdleFit.line`): no trial
with acromion and C7 data, fewer than :data:`MIN_TRIALS` prosthetic trials, or fewer than
:data:`MIN_ELEVATED` trials whose arm rose past the coupling's onset (nothing to fit the gains to).

What the measured travel is, next to the issue's figure: on S1, S2 and S5 (session 3) the
acromion rises 3-6 cm relative to the trunk on Far and High and goes 1-2 cm forwards on Mid; the
world figure ``|acromion travel| - |C7 travel|`` (5-9 cm on Mid, High and Far) is mostly the trunk's
rotation carrying the lateral acromion further than C7, which the trunk joints already model.

For the population model: :func:`population_entry` summarises the subjects' fits (the median
gains of the fitted subjects) as a plain dict under the key :data:`POPULATION_KEY`
(:func:`subset_entry`: the same for some of them);
:func:`population_coupling` reads it back (a subject's own fit, else the median; the literature
coupling, said so, without it).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from planners.population import entry_coupling
from planners.reach import start_posture
from toolkit.arm.girdle import BLEND, GAIN_RANGE, LITERATURE, ONSET, GirdleCoupling, glenohumeral_elevation
from toolkit.arm.model import ArmModel
from toolkit.arm.prosthesis import VRPROEP_ELBOW
from toolkit.arm.subject import Subject
from toolkit.errors import PlannerError
from toolkit.recordings.tracker_geometry import MIRROR, tracker_rotation
from toolkit.recordings.trial import Trial

MODALITIES = ("TS", "JS", "EP")
"""The trials a subject's girdle is fitted from: the prosthetic reaches."""
MIN_TRIALS = 5
"""Fewest usable prosthetic trials for a fit."""
MIN_ELEVATED = 3
"""Fewest of them whose arm rose past the coupling's onset and blend (the gains act only there)."""
POPULATION_KEY = "girdle"
"""Key of :func:`population_entry` in a population model's JSON."""


@dataclass(frozen=True)
class GirdleFit:
    """One subject's girdle: the ``coupling`` (fitted, or the literature's when ``fitted`` is
    False, ``reason`` saying why; for a fit, ``reason`` names the gains that stopped at their
    bounds), the trials used (``n_trials``, ``n_elevated``) and the RMS of the residual of the
    acromion's forward and upward displacement over them with the fit (``rms``) and with the
    girdle fixed (``rms_fixed``), m (NaN without a fit)."""

    subject: str
    coupling: GirdleCoupling
    fitted: bool
    n_trials: int
    n_elevated: int
    rms: float
    rms_fixed: float
    reason: str = ""

    @property
    def line(self) -> str:
        """One line saying what was fitted from what, or which fallback was used and why."""
        c = self.coupling
        if self.fitted:
            return (f"{self.subject}: girdle fitted from {self.n_trials} prosthetic trials ({self.n_elevated} with "
                    f"the arm past {math.degrees(ONSET + BLEND):.0f} deg): protraction {c.protraction:.3f}, "
                    f"elevation {c.elevation:.3f} rad/rad{' (' + self.reason + ')' if self.reason else ''}; "
                    f"acromion-relative-to-C7 residual {100 * self.rms:.1f} cm RMS forwards and up (girdle fixed: "
                    f"{100 * self.rms_fixed:.1f} cm)")
        return f"{self.subject}: girdle not fitted ({self.reason}); fallback: {c.source} coupling"


@dataclass(frozen=True)
class GirdleTravel:
    """What one trial shows of the girdle (module docstring): ``d`` (3,) m, the acromion's
    displacement relative to C7 in the trunk's axes (right-arm convention: x forwards, y up, z
    lateral), and ``rise`` rad, the arm's elevation change from the trunk."""

    d: np.ndarray
    rise: float


def measure(trial: Trial) -> GirdleTravel | None:
    """The trial's acromion displacement relative to C7 in the trunk's axes and the arm's elevation
    change (module docstring); None when the trial lacks finite acromion, C7 or upper-arm data."""
    if not all(k in trial.trackers for k in ("acromion", "c7", "upper_arm")) or trial.n < 2:
        return None
    tr = trial.mirrored() if trial.side == "left" else trial
    ends = [0, tr.n - 1]
    a = np.asarray(tr.acromion, dtype=float)[ends] * MIRROR
    c = np.asarray(tr.c7, dtype=float)[ends] * MIRROR
    u = np.asarray(tr.upper_arm.position, dtype=float)[ends] * MIRROR
    ang = np.asarray(tr.trackers["c7"].angles, dtype=float)[ends]
    if not all(np.all(np.isfinite(x)) for x in (a, c, u, ang)):
        return None
    rot = tracker_rotation(ang)
    back = [rot[0] @ rot[k].T for k in (0, 1)]  # trunk-fixed axes, those of the first sample
    rel = [back[k] @ (a[k] - c[k]) for k in (0, 1)]
    elev = []
    for k in (0, 1):
        arm = back[k] @ (u[k] - a[k])
        n = float(np.linalg.norm(arm))
        if n < 1e-6:
            return None
        elev.append(math.acos(max(-1.0, min(1.0, -arm[1] / n))))
    return GirdleTravel(rel[1] - rel[0], elev[1] - elev[0])


class _Model:
    """The subject's acromion relative to the trunk as a function of the girdle's angles."""

    def __init__(self, subject: Subject) -> None:
        self.arm = ArmModel.from_subject(replace(subject, side="right"), VRPROEP_ELBOW)
        q0 = start_posture(self.arm)
        _, _, ia, i_f = self.arm.girdle_q  # type: ignore[misc]
        self.e0 = glenohumeral_elevation(float(q0[ia]), float(q0[i_f]))[0]
        self.q0 = q0

    def displacement(self, cpl: GirdleCoupling, rises: np.ndarray) -> np.ndarray:
        """Acromion displacements (N, 3) from the start posture's girdle to the coupled girdle at
        the start elevation plus each of ``rises`` (the arm's elevation changes from the trunk)."""
        ip, ie, _, _ = self.arm.girdle_q  # type: ignore[misc]
        q = np.tile(self.q0, (rises.shape[0] + 1, 1))
        for k, rise in enumerate([0.0, *rises.tolist()]):
            e = self.e0 + rise
            for _ in range(4):  # the glenohumeral part of the arm's elevation (a fixed point)
                e = self.e0 + rise - (cpl.angles(e)[1] - cpl.angles(self.e0)[1])
            q[k, ip], q[k, ie] = cpl.angles(e)
        pos = self.arm.placements(q, ("acromion",))["acromion"][0]
        return pos[1:] - pos[0]


def fit_girdle(trials: Iterable[Trial], subject: Subject, modalities: Sequence[str] = MODALITIES) -> GirdleFit:
    """The girdle of ``subject`` fitted to its recorded ``trials`` of ``modalities`` (module
    docstring); the literature coupling, with the reason, when it cannot be fitted."""
    from scipy.optimize import least_squares

    if not isinstance(subject, Subject):
        raise PlannerError(f"subject: expected a toolkit Subject, got {type(subject).__name__}")
    trials = [t for t in trials if isinstance(t, Trial) and t.modality in modalities]
    got = [m for m in (measure(t) for t in trials) if m is not None]
    name = subject.name

    def fallback(reason: str) -> GirdleFit:
        return GirdleFit(name, LITERATURE, False, len(got), 0, math.nan, math.nan, reason)

    if not trials:
        return fallback(f"no {'/'.join(modalities)} trials")
    if not got:
        return fallback(f"none of its {len(trials)} {'/'.join(modalities)} trials has finite acromion, C7 and "
                        f"upper-arm tracker data")
    model = _Model(subject)
    rises = np.array([m.rise for m in got])
    elevated = int(np.count_nonzero(model.e0 + rises > ONSET + BLEND))
    if len(got) < MIN_TRIALS:
        return fallback(f"{len(got)} usable {'/'.join(modalities)} trial(s); a fit needs {MIN_TRIALS}")
    if elevated < MIN_ELEVATED:
        return fallback(f"{elevated} of {len(got)} trials raise the arm past {math.degrees(ONSET + BLEND):.0f} deg; "
                        f"a fit needs {MIN_ELEVATED}")
    d = np.array([m.d for m in got])

    def residual(x: np.ndarray) -> np.ndarray:
        return (model.displacement(GirdleCoupling(float(x[0]), float(x[1]), "fit"), rises) - d)[:, :2].ravel()

    lo, hi = np.array([GAIN_RANGE["protraction"], GAIN_RANGE["elevation"]]).T
    sol = least_squares(residual, x0=[LITERATURE.protraction, LITERATURE.elevation], bounds=(lo, hi), diff_step=1e-3)
    gains = np.clip(sol.x, lo, hi)
    gains = np.where(np.abs(gains - lo) < 1e-4, lo, np.where(np.abs(gains - hi) < 1e-4, hi, gains))
    cpl = GirdleCoupling(float(gains[0]), float(gains[1]),
                         f"fitted to {name}'s {len(got)} prosthetic trials (acromion relative to C7)")
    rms = float(np.sqrt(np.mean(np.sum(residual(gains).reshape(-1, 2) ** 2, axis=1))))
    rms_fixed = float(np.sqrt(np.mean(np.sum(d[:, :2] ** 2, axis=1))))
    bounded = [f"{k} at its bound {v:g}" for k, v in (("protraction", cpl.protraction), ("elevation", cpl.elevation))
               if v in GAIN_RANGE[k]]
    return GirdleFit(name, cpl, True, len(got), elevated, rms, rms_fixed, "; ".join(bounded))


def population_entry(fits: Sequence[GirdleFit]) -> dict:
    """The girdle for a population model's JSON (key :data:`POPULATION_KEY`): the median gains of
    the fitted subjects, each fitted subject's gains (``subjects``), the subjects fitted and those
    that fell back (with their lines)."""
    done = [f for f in fits if f.fitted]
    entry: dict = {"fitted": [f.subject for f in done], "fallbacks": {f.subject: f.line for f in fits if not f.fitted},
                   "subjects": {f.subject: {"protraction": f.coupling.protraction, "elevation": f.coupling.elevation}
                                for f in done}}
    if done:
        entry["protraction"] = float(np.median([f.coupling.protraction for f in done]))
        entry["elevation"] = float(np.median([f.coupling.elevation for f in done]))
    return entry


def subset_entry(entry: Mapping, names: Sequence[str]) -> dict:
    """A :func:`population_entry` restricted to the subjects ``names`` (the median of those of
    them that were fitted; their fallbacks' lines kept): the girdle of a population fitted on
    them only, as leaving one subject out needs."""
    if not entry:
        return {}
    done = [n for n in entry.get("fitted", []) if n in names]
    out: dict = {"fitted": done, "subjects": {n: dict(entry["subjects"][n]) for n in done},
                 "fallbacks": {n: line for n, line in (entry.get("fallbacks") or {}).items() if n in names}}
    if "lines" in entry:
        out["lines"] = {n: line for n, line in entry["lines"].items() if n in names}
    if done:
        for gain in ("protraction", "elevation"):
            out[gain] = float(np.median([entry["subjects"][n][gain] for n in done]))
    return out


def population_coupling(model: Mapping, subject: str | None = None) -> tuple[GirdleCoupling, str]:
    """The coupling of a population model's JSON ``model`` (its :data:`POPULATION_KEY` entry) and a
    line saying where it comes from: ``subject``'s own fit when the entry holds one (a simulation
    of a subject the model was fitted on), else the fitted subjects' median; the literature
    coupling, said so, when the entry is missing or fitted no subject. ``PlannerError`` for an
    entry that is not what :func:`population_entry` writes (:func:`planners.population.entry_coupling`)."""
    entry = model.get(POPULATION_KEY) if isinstance(model, Mapping) else None
    if entry is None:
        return LITERATURE, (f"girdle: the population model has no '{POPULATION_KEY}' entry; fallback: "
                            f"{LITERATURE.source}")
    return entry_coupling(entry, subject)


__all__ = ["MIN_ELEVATED", "MIN_TRIALS", "MODALITIES", "POPULATION_KEY", "GirdleFit", "GirdleTravel", "fit_girdle",
           "measure", "population_coupling", "population_entry", "subset_entry"]
