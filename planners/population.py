"""The population model of virtual users: the parameters a calibration fits, their units and plausible
ranges, one user's parameters, and the shipped model (``population_model.json``).

What each parameter means, and how it is fitted from recorded logs, is in :mod:`planners.calibrate`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import TypeGuard

import numpy as np

from planners.user_parameters import UserParameters
from toolkit.arm.girdle import GAIN_RANGE, LITERATURE, GirdleCoupling
from toolkit.errors import ModelError, PlannerError
from toolkit.io import json_text
from toolkit.io.atomic import write_atomic
from toolkit.io.json_text import JSONLimitError
from toolkit.protocol import MODALITIES, TARGETS

DT = 1.0 / 90.0
MODEL_VERSION = 1
DEFAULT_MODEL = "population_model.json"
"""File name of the shipped population model in the ``planners`` package data."""

PROSTHETIC = ("TS", "JS", "EP")
USER_GIRDLE = "literature"
"""The shoulder girdle the virtual users take: ``"literature"`` (:data:`toolkit.arm.girdle.LITERATURE`)
or ``"fitted"`` (a subject's own fit, else the fitted subjects' median: :meth:`PopulationModel.girdle_coupling`).
The literature's, because it fits the recordings better (docs/fidelity.md, in-sample on S1-S9, seed 0):
C7 in 14 of 16 cells and acromion displacement in 12 against 11 and 7 with the fits, which are made
to the acromion's travel relative to the trunk, not to its world travel that the cells compare."""

PARAMETERS: dict[str, tuple[str, str]] = {
    "time_a": ("s", "completion-time law t_f = time_a + time_b d: intercept"),
    "time_b": ("s/m", "completion-time law: slope against the Start-target distance d"),
    "timing_sd": ("log s", "within-cell spread of log t_f above the median (trial-to-trial timing)"),
    "timing_sd_low": ("log s", "within-cell spread of log t_f below the median"),
    "c7_a": ("m", "trunk law C7 = c7_a exp(c7_b (r - 1)): C7 displacement at r = 1"),
    "c7_b": ("1", "trunk law: growth rate against r = |target - shoulder| / (l_u + l_l)"),
    "c7_sd": ("log m", "within-cell spread of log C7 displacement above the median, at r = 1"),
    "c7_sd_b": ("log m", "growth of that spread per unit of r"),
    "c7_sd_low": ("log m", "within-cell spread of log C7 displacement below the median, at r = 1"),
    "c7_sd_low_b": ("log m", "growth of that spread per unit of r"),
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
RANGE_QUANTITIES = {"t_f": "s", "c7": "m"}
"""The per-trial quantities whose recorded range per modality and target a model keeps (unit):
completion time and C7 displacement, the two the per-reach draws give (:mod:`planners.behaviour`)."""


class CalibrationError(PlannerError):
    """A data set or model file cannot be calibrated from / read as a population model."""



# --- the model --------------------------------------------------------------------------------


@dataclass
class PopulationModel:
    """Fitted users: per subject the anthropometrics and per-modality parameters
    (:data:`PARAMETERS`, :data:`HINGE_PARAMETERS`), the population statistics over subjects, the
    fallbacks taken, where the data came from and the shoulder girdle's fit (``girdle``: the entry
    of :func:`planners.girdle.population_entry`; empty: the literature coupling)."""

    subjects: dict[str, dict] = field(default_factory=dict)
    population: dict[str, dict] = field(default_factory=dict)
    fallbacks: list[str] = field(default_factory=list)
    source: str = ""
    covariance: dict[str, dict] = field(default_factory=dict)
    girdle: dict = field(default_factory=dict)
    ranges: dict[str, dict[str, dict[str, list[float]]]] = field(default_factory=dict)
    """Per modality, target and quantity (:data:`RANGE_QUANTITIES`): the ``[lowest, highest]``
    value over the fitted subjects' trials (each subject's own under its ``"ranges"``); the
    users' per-reach draws stay within it (:func:`planners.behaviour.bounded_factor`)."""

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
        ranges: dict[str, dict[str, dict[str, list[float]]]] = {}
        for sub in self.subjects.values():
            for m, targets in (sub.get("ranges") or {}).items():
                for t, quantities in targets.items():
                    for q, (lo, hi) in quantities.items():
                        have = ranges.setdefault(m, {}).setdefault(t, {}).setdefault(q, [lo, hi])
                        have[:] = [min(have[0], lo), max(have[1], hi)]
        self.ranges = ranges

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
        return UserParameters(mods, hinge, self.user_girdle(), self.ranges)

    def user_girdle(self, name: str | None = None) -> GirdleCoupling:
        """The girdle coupling a virtual user of this model takes (:data:`USER_GIRDLE`): the
        literature's, or :meth:`girdle_coupling` of ``name``."""
        return self.girdle_coupling(name) if USER_GIRDLE == "fitted" else LITERATURE

    def girdle_coupling(self, name: str | None = None) -> GirdleCoupling:
        """The girdle coupling of subject ``name``'s own fit, else the fitted subjects' median,
        else the literature's (:func:`entry_coupling`; its ``source`` says which)."""
        return entry_coupling(self.girdle, name)[0] if self.girdle else LITERATURE

    def subject_user(self, name: str) -> tuple[UserParameters, list[str]]:
        """The fitted subject ``name``'s own user, and the parameters it lacks (a modality or
        target set it was not recorded in, no replayable hinge: ``"<group>.<name>"``), which are
        the population mean's instead; ``CalibrationError`` for a subject the model does not hold."""
        if name not in self.subjects:
            raise CalibrationError(f"subject: {name!r} is not in the model ({', '.join(self.subjects) or 'none'})")
        own, mean = self.subjects[name], self.user()
        filled: list[str] = []
        mods = {}
        for m, params in mean.modalities.items():
            fitted = own["modalities"].get(m) or {}
            mods[m] = {k: fitted[k] if fitted.get(k) is not None else v for k, v in params.items()}
            filled += [f"{m}.{k}" for k in params if fitted.get(k) is None]
        hinge = {k: own["hinge"][k] if (own["hinge"] or {}).get(k) is not None else v for k, v in mean.hinge.items()}
        filled += [f"hinge.{k}" for k in mean.hinge if (own["hinge"] or {}).get(k) is None]
        return UserParameters(mods, hinge, self.user_girdle(name), self.ranges), filled

    def sample(self, n: int, rng: np.random.Generator, sd_scale: float = 1.0):
        """``n`` users drawn from the population: each parameter independently, normal with the
        population mean and standard deviation (log-normal for the strictly positive ones: the
        hinge, times other than the law coefficients, counts), except each law, drawn jointly from
        its covariance across subjects (completion time: the log-times at :data:`LAW_ANCHORS`;
        trunk: ``(log c7_a, c7_b)``) when the model has it; anthropometrics likewise (height, and segment
        lengths as height ratios). Returns ``[(Subject, UserParameters)]`` named
        ``SIM1..SIMn``; ``CalibrationError`` if a spread is missing (one-subject model without
        a fallback)."""
        from toolkit.arm.subject import Subject

        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise CalibrationError(f"population: expected an integer >= 1, got {n!r}")
        positive = {"timing_sd", "timing_sd_low", "c7_sd", "c7_a", "reaction", "tail", "terminal_scatter",
                    "elbow_speed", "submovements", "peak_ratio",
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
            subj = Subject(height=h, name=f"SIM{i + 1}",
                           upper_arm_length=draw("anthropometry.upper_arm_ratio") * h,
                           forearm_length=draw("anthropometry.forearm_ratio") * h,
                           hand_length=draw("anthropometry.hand_ratio") * h)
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
            out.append((subj, UserParameters(mods, hinge, self.user_girdle(), self.ranges)))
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
            "girdle": self.girdle,
            "ranges": self.ranges,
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
        positive semi-definite 2x2 matrix (:func:`_check_covariance`), a girdle entry that is not
        :func:`planners.girdle.population_entry`'s with gains within
        :data:`toolkit.arm.girdle.GAIN_RANGE` (:func:`_check_girdle`), a recorded range that is not
        ``[lowest, highest]`` within :data:`PLAUSIBLE` (:func:`_check_ranges`), a required parameter
        missing."""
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
                    str(data.get("source", "")), dict(data.get("covariance") or {}),
                    _check_girdle(data.get("girdle"), where), _check_ranges(data.get("ranges"), where))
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


def _is_number(x) -> TypeGuard[int | float]:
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
        lowest = 0.0 if stat == "sd" else -limit
        if not _is_number(value) or not lowest <= value <= limit:
            accepted = f"a finite number in [{lowest:g}, {limit:g}] {unit_text}"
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


def _check_girdle(entry, where: str) -> dict:
    """``entry`` (a model file's ``girdle``; None: none, the literature coupling), or
    ``CalibrationError`` naming the file, field and value unless it is what
    :func:`planners.girdle.population_entry` writes: ``fitted`` a list of subject names, each with
    its gains in ``subjects``, ``protraction`` and ``elevation`` (the median, when any subject was
    fitted) and each subject's gains finite numbers within :data:`~toolkit.arm.girdle.GAIN_RANGE`,
    ``fallbacks`` and ``lines`` (optional) objects of subject -> line."""
    if entry is None:
        return {}
    field_ = f"{where}: girdle"
    if not isinstance(entry, dict):
        raise CalibrationError(f"{field_}: {entry!r}; accepted: an object with 'fitted', 'subjects', 'protraction', "
                               "'elevation', 'fallbacks'")
    fitted, subjects = entry.get("fitted"), entry.get("subjects")
    if not isinstance(fitted, list) or not all(isinstance(n, str) for n in fitted):
        raise CalibrationError(f"{field_}.fitted: {fitted!r}; accepted: a list of subject names")
    if not isinstance(subjects, dict) or sorted(subjects) != sorted(fitted):
        raise CalibrationError(f"{field_}.subjects: {subjects!r}; accepted: an object with the gains of each "
                               f"subject in 'fitted' ({', '.join(fitted) or 'none'})")
    for key in ("fallbacks", "lines"):
        lines = entry.get(key, {})
        if not isinstance(lines, dict) or not all(isinstance(v, str) for v in lines.values()):
            raise CalibrationError(f"{field_}.{key}: {lines!r}; accepted: an object of subject -> line")
    gains = [(f"{field_}.subjects[{n!r}]", g) for n, g in subjects.items()]
    if fitted:
        gains.append((field_, entry))
    for name, g in gains:
        for gain, (lo, hi) in GAIN_RANGE.items():
            value = g.get(gain) if isinstance(g, dict) else None
            if not _is_number(value) or not lo <= value <= hi:
                raise CalibrationError(f"{name}.{gain}: {value!r}; accepted: a gain in [{lo:g}, {hi:g}] rad per rad "
                                       "of glenohumeral elevation")
    return dict(entry)


def _check_ranges(entry, where: str) -> dict:
    """``entry`` (a model file's ``ranges``; None: none), or ``CalibrationError`` naming the file,
    field and value unless it maps modalities to protocol targets to quantities of
    :data:`RANGE_QUANTITIES` to ``[lowest, highest]``: finite, ``0 <= lowest <= highest``, within
    :data:`PLAUSIBLE` for the quantity's unit."""
    if entry is None:
        return {}
    accepted = (f"an object modality ({', '.join(MODALITIES)}) -> target ({', '.join(TARGETS)}) -> quantity "
                f"({', '.join(RANGE_QUANTITIES)}) -> [lowest, highest]")
    if not isinstance(entry, dict):
        raise CalibrationError(f"{where}: ranges: {entry!r}; accepted: {accepted}")
    for m, targets in entry.items():
        if m not in MODALITIES or not isinstance(targets, dict):
            raise CalibrationError(f"{where}: ranges[{m!r}]: {targets!r}; accepted: {accepted}")
        for t, quantities in targets.items():
            if t not in TARGETS or not isinstance(quantities, dict):
                raise CalibrationError(f"{where}: ranges[{m!r}][{t!r}]: {quantities!r}; accepted: {accepted}")
            for q, value in quantities.items():
                unit = RANGE_QUANTITIES.get(q) if isinstance(q, str) else None
                if unit is None:
                    raise CalibrationError(f"{where}: ranges[{m!r}][{t!r}][{q!r}]: not a quantity; accepted: "
                                           f"{', '.join(RANGE_QUANTITIES)}")
                ok = isinstance(value, list) and len(value) == 2 and all(_is_number(v) for v in value)
                if not ok or not 0.0 <= value[0] <= value[1] <= PLAUSIBLE[unit]:
                    raise CalibrationError(f"{where}: ranges[{m!r}][{t!r}][{q!r}]: {value!r}; accepted: "
                                           f"[lowest, highest] with 0 <= lowest <= highest <= "
                                           f"{PLAUSIBLE[unit]:g} {unit}")
    return {m: {t: {q: [float(v) for v in r] for q, r in qs.items()} for t, qs in ts.items()}
            for m, ts in entry.items()}


def entry_coupling(entry, subject: str | None = None) -> tuple[GirdleCoupling, str]:
    """The coupling of a girdle ``entry`` (:func:`planners.girdle.population_entry`) and a line
    saying where it comes from: ``subject``'s own fit when the entry holds one, else the fitted
    subjects' median, else (no subject fitted) the literature's, said so. ``PlannerError`` for an
    entry that is not what ``population_entry`` writes."""
    key = "population model 'girdle'"
    if not isinstance(entry, dict) or not isinstance(entry.get("fitted"), list):
        raise PlannerError(f"{key}: expected an object with a list 'fitted', got {entry!r}")
    if not entry["fitted"]:
        return LITERATURE, f"girdle: no subject's girdle was fitted; fallback: {LITERATURE.source}"
    own = (entry.get("subjects") or {}).get(subject) if subject is not None else None
    try:
        if own is not None:
            cpl = GirdleCoupling(own["protraction"], own["elevation"], f"fitted to {subject}'s recordings")
            return cpl, f"girdle: {cpl.source}"
        cpl = GirdleCoupling(entry["protraction"], entry["elevation"],
                             f"population median of {len(entry['fitted'])} fitted subjects")
    except (KeyError, TypeError) as exc:
        raise PlannerError(f"{key}: missing or malformed {exc}") from None
    except ModelError as exc:  # a gain out of range
        raise PlannerError(f"{key}: {exc}") from None
    return cpl, f"girdle: {cpl.source} ({', '.join(map(str, entry['fitted']))})"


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


def default_model() -> PopulationModel:
    """The shipped population model (fitted on the shared S1-S9 logs; README)."""
    ref = resources.files("planners").joinpath(DEFAULT_MODEL)
    try:
        data = json.loads(ref.read_text())
    except FileNotFoundError:
        raise CalibrationError(f"planners/{DEFAULT_MODEL}: the shipped model is missing from the install") from None
    return PopulationModel.from_dict(data, f"planners/{DEFAULT_MODEL}")
