"""Counterfactual replay: what a synergy would have done with a recorded person's motion.

From each switch-on of a recorded TS, JS or EP trial, a synergy is driven with the
*reconstructed* trunk and shoulder motion (:mod:`toolkit.recordings.reconstruct`) and its prosthetic joints
are integrated explicitly at the platform's 90 Hz within the prosthesis limits. The person's
motion is replayed as recorded: this is an **open-loop replay** -- the person would have adapted
to a different elbow -- and every table and figure says so.

Synergies (:data:`SYNERGIES`):

- ``planar``: the platform's closed form as it ran (data README): ``q_s = g + pi/2`` and
  ``qd_s = -aDot`` of the upper-arm tracker (here the tracker as the reconstruction places it,
  :func:`toolkit.recordings.tracker_geometry.tracker_angles` /
  :func:`~toolkit.recordings.tracker_geometry.body_rates`, the rate :data:`RATE_LAG` samples late
  as the platform's was), line angle frozen at switch-on from the planar shoulder -> hand vector,
  the elbow fed back from the hinge (the reference :data:`HINGE_DELAY` samples late), reference
  saturated to the elbow range.
  It measures the upper arm in the world's sagittal plane. A left-arm trial's inputs are mirrored
  as the platform did (``q_s = -(g + pi/2)``, rate ``+aDot``).
- ``general``: :class:`~toolkit.synergy.general.GeneralSynergy`, open loop, line shoulder
  centre -> hand frozen in {R} at switch-on.
- ``closed``: the same with feedback on the perpendicular hand error (:data:`CLOSED_GAIN`).
- ``target``: known-target variant, the line from the hand to the target (world frame).
- ``wrist``: elbow and wrist rotation, secondary objective ``"palm"`` (hand orientation in {R}
  kept at switch-on). The grasp point lies on the wrist axis, so its path is the ``general`` one;
  what changes is the hand orientation (``max_palm_rotation_rad``).

Per enabled stretch and synergy, measured on the grasp point in {R} against the aim line through
the hand at switch-on with direction shoulder centre -> hand (the ``general`` line): the deviation
split into the component in the arm's plane (``y_D`` of :func:`toolkit.arm.frames.direction_frame` at
switch-on) and out of it (``z_D``), max and RMS; travel along the line; the final distance to the
target; time at a limit; and the same numbers for the recorded motion (``synergy = recorded``:
the reconstructed arm with the logged elbow).

A data set's counterfactual runs in :mod:`~toolkit.recordings.counterfactual_dataset`; its tables
and figure are :mod:`~toolkit.recordings.counterfactual_summary`'s.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from toolkit.arm.frames import direction_frame
from toolkit.arm.model import ArmModel
from toolkit.errors import FrameError, ModelError, SynergyInputError
from toolkit.recordings.reconstruct import Reconstruction
from toolkit.recordings.reconstruction_model import PELVIS_JOINTS
from toolkit.recordings.tracker_geometry import TRACKER_FRAMES, body_rates, tracker_angles
from toolkit.synergy.general import GeneralSynergy
from toolkit.synergy.planar import elbow_velocity_scalar

DT = 1.0 / 90.0
"""The platform's physics step, s."""
SYNERGIES = ("planar", "general", "closed", "target", "wrist")
RATE_LAG = 4
"""Samples by which the platform's shoulder rate ``aDotUA`` trails the tracker pose it logged: the
body rate of the logged Unity rotations matches ``aDotUA`` best 3-4 samples earlier (S1, S2, S3),
so ``planar`` reads the reconstructed rate 4 samples back (forward differences: 3.5 samples)."""
HINGE_DELAY = 7
"""Samples by which the platform's elbow hinge (the logged ``qE``) followed its reference (data
README: 70-80 ms). The platform's synergy read the hinge, so ``planar`` feeds back its own
reference that many samples late (before that, the logged hinge)."""
CLOSED_GAIN = 5.0
"""Feedback gain of ``closed`` (1/s): a perpendicular error decays with a 0.2 s time constant."""
ROW_COLUMNS = (
    "subject", "modality", "target", "session", "iteration", "stretch", "synergy",
    "max_in_plane_m", "max_out_of_plane_m", "rms_in_plane_m", "final_target_distance_m",
    "hand_residual_median_m", "rms_out_of_plane_m", "travel_m", "time_at_limit_s", "duration_s",
    "max_palm_rotation_rad", "start", "stop", "worst_tracker", "worst_tracker_median_m",
    "min_clearance_m", "hand_enters_body", "flag",
)
"""Columns of :meth:`Counterfactual.rows` (``stretches.csv``); the first twelve are stable.
``flag``: empty, or the states of :data:`FLAGS` that qualify the row (``;``-separated)."""
FLAGS = {
    "one_sample": "the enabled stretch is one sample long: nothing to integrate, the elbow holds its "
                  "switch-on angle",
    "straight_arm": "straight arm at switch-on (r_SE parallel to the reach line): the in-plane/out-of-plane "
                    "split is about the elbow axis, the limit of the arm's plane as the elbow straightens",
}
"""Flagged states of a stretch (``flag`` column): the stretch is replayed and its row says why its
numbers are special, rather than the run ending. A data set's run
(:func:`~toolkit.recordings.counterfactual_dataset.trial_result`) adds ``tracker_<kind>`` when
tracker samples were excluded and bridged (:mod:`toolkit.recordings.tracker_quality`)."""
STRAIGHT_PROBE = 0.05
"""Elbow flexion (rad) by which :meth:`_Context.line` bends a straight arm to find the plane's
limit (the elbow axis); the shoulder -> elbow vector does not depend on it."""


class CounterfactualError(SynergyInputError):
    """A trial cannot be replayed counterfactually (AB trial, unknown synergy, ...)."""


@dataclass
class StretchPath:
    """One synergy (or ``recorded``) over one enabled stretch ``[start, stop)`` of the trial.

    ``q_p`` (n, n_p) prosthetic angles (rad; elbow flexion first, then the wrist); ``hand`` (n, 3)
    grasp point in {R}, m; ``along`` (n,) travel along the line, ``in_plane``/``out_of_plane`` (n,)
    signed deviation, m; ``at_limit`` (n,) bool; ``palm`` (n,) hand rotation from switch-on in {R}, rad;
    ``min_clearance`` (m) the smallest distance of the prosthesis from the rest of the body over the
    stretch and ``hand_enters_body`` (``ArmModel.min_clearance``; NaN/False without geometry);
    ``flags``: keys of :data:`FLAGS` that apply to the stretch.
    """

    synergy: str
    start: int
    stop: int
    q_p: np.ndarray
    hand: np.ndarray
    along: np.ndarray
    in_plane: np.ndarray
    out_of_plane: np.ndarray
    at_limit: np.ndarray
    palm: np.ndarray
    target_distance: float
    min_clearance: float = math.nan
    hand_enters_body: bool = False
    flags: tuple[str, ...] = ()

    def metrics(self) -> dict[str, float]:
        return {
            "max_in_plane_m": float(np.max(np.abs(self.in_plane))),
            "max_out_of_plane_m": float(np.max(np.abs(self.out_of_plane))),
            "rms_in_plane_m": float(np.sqrt(np.mean(self.in_plane ** 2))),
            "rms_out_of_plane_m": float(np.sqrt(np.mean(self.out_of_plane ** 2))),
            "travel_m": float(self.along[-1] - self.along[0]),
            "final_target_distance_m": self.target_distance,
            "time_at_limit_s": float(np.count_nonzero(self.at_limit) * DT),
            "duration_s": float((self.stop - self.start) * DT),
            "max_palm_rotation_rad": float(np.max(self.palm)),
            "min_clearance_m": self.min_clearance,
            "hand_enters_body": float(self.hand_enters_body),
        }


@dataclass
class Counterfactual:
    """Result of :func:`counterfactual` for one trial: ``paths[(stretch, synergy)]``; ``skipped``
    lists stretches that cannot be replayed, with the reason."""

    reconstruction: Reconstruction
    paths: dict[tuple[int, str], StretchPath]
    stretches: list[tuple[int, int]]
    skipped: list[tuple[int, str]] = field(default_factory=list)

    def rows(self) -> list[dict]:
        tr = self.reconstruction.trial
        hand_res = float(np.median(self.reconstruction.hand_residual))
        worst, worst_m = self.reconstruction.worst_tracker()
        out = []
        for (i, name), p in self.paths.items():
            out.append({"subject": tr.subject, "modality": tr.modality, "target": tr.target,
                        "session": tr.session, "iteration": tr.iteration, "stretch": i, "synergy": name,
                        **p.metrics(), "hand_residual_median_m": hand_res, "start": p.start, "stop": p.stop,
                        "worst_tracker": worst, "worst_tracker_median_m": worst_m, "flag": ";".join(p.flags)})
        return [{c: r[c] for c in ROW_COLUMNS} for r in out]


def enabled_stretches(trial) -> tuple[list[tuple[int, int]], list[tuple[int, str]]]:
    """Enabled stretches ``[start, stop)`` of the interface's own state (``enable`` advanced by one
    sample, as :mod:`toolkit.recordings.replay`), and the ones that cannot be replayed with the reason.

    A TS trial that starts enabled had its line frozen before the log: that stretch is left out
    (listed). JS and EP interfaces have no line: a stretch that starts at the first sample (EP is
    on all the time on the platform) is replayed with the synergies switched on there."""
    en = np.asarray(trial.enable, dtype=bool)
    state = np.empty_like(en)
    state[:-1] = en[1:]
    state[-1:] = en[-1:]
    edges = np.flatnonzero(np.diff(np.concatenate([[False], state, [False]]).astype(int)))
    spans = [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]
    skipped = []
    if spans and spans[0][0] == 0 and trial.modality == "TS":
        skipped.append((0, "the TS interface was on at the first sample: its line was frozen before the log"))
        spans = spans[1:]
    return spans, skipped


@functools.lru_cache(maxsize=16)
def _subject_model(subject, prosthesis) -> ArmModel:
    """``ArmModel.from_subject``, built once per subject and prosthesis (URDF text and parsing cost
    more than a trial's replay)."""
    return ArmModel.from_subject(subject, prosthesis)


def _wrist_model(arm: ArmModel) -> ArmModel:
    s, p = arm.subject, arm.prosthesis
    if s is None or p is None:
        raise CounterfactualError("synergy 'wrist': needs a model built from a subject (ArmModel.from_subject)")
    from dataclasses import replace
    return _subject_model(s, replace(p, wrist=True, name=p.name + "+wrist"))


def counterfactual(rec: Reconstruction, synergies: Sequence[str] = ("planar", "general"),
                   target=None, gain: float = CLOSED_GAIN, rate_lag: int = RATE_LAG,
                   hinge_delay: int = HINGE_DELAY) -> Counterfactual:
    """Counterfactual replay of ``rec``'s trial (module docstring). ``target`` (3,): the target in
    the model's world ``W`` (m), needed by the ``target`` synergy and for the final target
    distance (NaN without it). ``rate_lag``: samples by which ``planar`` reads the shoulder rate
    late (:data:`RATE_LAG`, the platform's; 0 for simulated trials); ``hinge_delay``: samples by
    which ``planar``'s elbow feedback trails its reference (:data:`HINGE_DELAY`; 0: none).

    ``CounterfactualError`` for an AB trial, a trial without ``enable``/``qE`` or an unknown
    synergy. An enabled stretch of one sample and a straight arm at switch-on are replayed and
    flagged (:data:`FLAGS`, ``StretchPath.flags``).
    """
    tr = rec.trial
    where = str(tr.source) if tr.source is not None else f"trial {tr.modality}/{tr.target} i_{tr.iteration}"
    if isinstance(synergies, str):
        synergies = [s.strip() for s in synergies.split(",") if s.strip()]
    synergies = list(dict.fromkeys(synergies))
    for s in synergies:
        if s not in SYNERGIES:
            raise CounterfactualError(f"synergy: {s!r} is not one of {', '.join(SYNERGIES)}")
    if not synergies:
        raise CounterfactualError(f"synergy: none given; accepted: {', '.join(SYNERGIES)}")
    if tr.modality == "AB" or tr.enable is None or tr.elbow_angle is None:
        raise CounterfactualError(f"{where}: the {tr.modality} trial has no prosthetic interface (no enable/qE); "
                                  "a counterfactual needs a TS, JS or EP trial")
    if target is not None:
        target = np.asarray(target, dtype=float)
        if target.shape != (3,) or not np.all(np.isfinite(target)):
            raise CounterfactualError(f"target: expected 3 finite numbers (m, model world), got {target!r}")
    if "target" in synergies and target is None:
        raise CounterfactualError("synergy 'target': needs the target position (target=...)")
    spans, skipped = enabled_stretches(tr)
    arm = rec.model
    for field_, v in (("rate_lag", rate_lag), ("hinge_delay", hinge_delay)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise CounterfactualError(f"{field_}: expected an integer >= 0 (samples), got {v!r}")
    ctx = _Context(rec, target, int(rate_lag), int(hinge_delay))
    paths: dict[tuple[int, str], StretchPath] = {}
    sims = {name: _make(name, arm, gain) for name in synergies}
    for i, (a, b) in enumerate(spans):
        line, straight = ctx.line(a)
        flags = (("one_sample",) if b - a == 1 else ()) + (("straight_arm",) if straight else ())
        paths[(i, "recorded")] = ctx.path("recorded", a, b, rec.q[a:b, ctx.elbow][:, None], line,
                                          np.zeros(b - a, dtype=bool), flags)
        for name, sim in sims.items():
            try:
                q_p, at_limit = sim(ctx, a, b)
            except SynergyInputError as exc:
                raise CounterfactualError(f"{where}: stretch {i} (samples {a}..{b - 1}), synergy {name!r}: "
                                          f"{exc}") from None
            paths[(i, name)] = ctx.path(name, a, b, q_p, line, at_limit, flags)
    return Counterfactual(rec, paths, spans, skipped)


class _Context:
    """Per-trial kinematics shared by the synergies: {R} placements, tracker angles, limits."""

    _wrist_arm: ArmModel  # the wrist synergy's model, set by its run (_make) before its paths are measured

    def __init__(self, rec: Reconstruction, target, rate_lag: int = RATE_LAG, hinge_delay: int = HINGE_DELAY):
        self.rec = rec
        self.rate_lag = rate_lag
        self.hinge_delay = hinge_delay
        arm = rec.model
        self.arm = arm
        self.model, self.data = arm.model, arm.data
        self.elbow = int(arm.idx_q("prosthesis")[0])
        self.rid, self.hid = arm.frame_id("shoulder"), arm.frame_id("hand")
        self.eid = arm.frame_id("elbow")
        self.oid = arm.frame_id(arm.joint_names[int(arm.idx_q("shoulder")[0])])
        self.target = target
        self.lo, self.hi = float(arm.lower[self.elbow]), float(arm.upper[self.elbow])
        self.vmax = float(arm.velocity_limit[self.elbow])
        self._ua = None
        # The reconstruction's pelvis translation moves {R} and the hand together: placements
        # relative to {R} come from the revolute-only twin, evaluated for a whole stretch at once
        # (ArmModel.placements); world positions add the translation back.
        pelvis = [n for n in arm.joint_names if n in PELVIS_JOINTS]
        if pelvis and arm.subject is not None and arm.prosthesis is not None:
            self.twin = _subject_model(arm.subject, arm.prosthesis)
        else:
            self.twin = arm
        self.twin_cols = [arm.joint_names.index(n) for n in self.twin.joint_names]
        self.pelvis = (rec.q[:, [arm.joint_names.index(n) for n in PELVIS_JOINTS]]
                       if self.twin is not arm else np.zeros((rec.n, 3)))

    def start_elbow(self, a: int) -> float:
        """The elbow at switch-on: the reconstructed (logged) one, within the range (the hinge
        overshoots it by < 0.2 deg), as :mod:`toolkit.recordings.replay` starts its reference."""
        return min(max(float(self.rec.q[a, self.elbow]), self.lo), self.hi)

    def ua_inputs(self):
        """Platform inputs ``q_s = g + pi/2`` and ``qd_s = -aDot`` of the reconstructed upper-arm tracker."""
        if self._ua is None:
            fr = TRACKER_FRAMES["upper_arm"]
            R = self.twin.placements(self.rec.q[:, self.twin_cols], (fr,))[fr][1] @ \
                self.rec.offsets["upper_arm"].rotation
            like = self.rec.trial.trackers["upper_arm"].angles
            g = tracker_angles(R, like=like)[:, 2]
            rate = -body_rates(R, DT)[:, 0]
            lagged = np.empty_like(rate)
            L = self.rate_lag
            lagged[L:] = rate[: rate.shape[0] - L]
            lagged[:L] = rate[0]
            if self.rec.trial.side == "left":  # the platform mirrored a left arm's inputs (data README)
                self._ua = (-(g + 0.5 * math.pi), -lagged)
            else:
                self._ua = (g + 0.5 * math.pi, lagged)
        return self._ua

    def _points(self, q: np.ndarray):
        pin.framesForwardKinematics(self.model, self.data, q)
        oR = self.data.oMf[self.rid]
        return (oR, oR.actInv(self.data.oMf[self.hid].translation), oR.actInv(self.data.oMf[self.oid].translation),
                oR.actInv(self.data.oMf[self.eid].translation))

    def line(self, a: int):
        """Aim line at switch-on ``a`` in {R}: ``((p0, D, R0), straight)`` with point p0, the direction
        frame D (rows d, in-plane y_D, plane normal z_D) and the hand rotation R0. A straight arm
        (``straight``) has no plane: z_D is then its limit as the elbow straightens, the normal of the
        plane of the arm bent by :data:`STRAIGHT_PROBE` towards flexion (the elbow axis)."""
        q = self.rec.q[a].copy()
        q[self.elbow] = self.start_elbow(a)
        oR, p_h, p_s, p_e = self._points(q)
        R0 = oR.rotation.T @ self.data.oMf[self.hid].rotation
        try:
            return (p_h, direction_frame(p_h - p_s, p_e - p_s), R0), False
        except FrameError as exc:
            if "straight arm" not in str(exc):
                raise
        bent = q.copy()
        toward = self.hi if self.hi - q[self.elbow] >= q[self.elbow] - self.lo else self.lo
        bent[self.elbow] += math.copysign(STRAIGHT_PROBE, toward - q[self.elbow])
        _, p_hb, _, _ = self._points(bent)
        z = direction_frame(p_hb - p_s, p_e - p_s)[2]
        x = (p_h - p_s) / np.linalg.norm(p_h - p_s)
        z = z - x * float(z @ x)
        z /= np.linalg.norm(z)
        return (p_h, np.vstack((x, np.cross(z, x), z)), R0), True

    def path(self, name, a, b, q_p, line, at_limit, flags: tuple[str, ...] = ()) -> StretchPath:
        p0, D, R0 = line
        arm = self.twin if q_p.shape[1] == 1 else self._wrist_arm
        q_full = self._full(arm, a, b)
        q_full[:, arm.idx_q("prosthesis")] = q_p
        placed = arm.placements(q_full, ("shoulder", "hand"))
        (o_R, R_R), (p_w, R_w) = placed["shoulder"], placed["hand"]
        hand = np.einsum("nji,nj->ni", R_R, p_w - o_R)  # R_R^T (p - o), in {R}
        rel = np.einsum("nji,njk->nik", R_R, R_w) @ R0.T  # hand rotation in {R} against switch-on
        palm = np.arccos(np.clip((np.trace(rel, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0))
        e = (hand - p0) @ D.T
        dist = math.nan
        if self.target is not None:
            dist = float(np.linalg.norm(p_w[-1] + self.pelvis[b - 1] - self.target))
        clear, inside = _clearance(arm, q_full)
        return StretchPath(name, a, b, np.asarray(q_p, dtype=float), hand, e[:, 0], e[:, 1], e[:, 2],
                           np.asarray(at_limit, dtype=bool), palm, dist, clear, inside, flags)

    def _full(self, arm: ArmModel, a: int, b: int) -> np.ndarray:
        if arm is self.arm:
            return self.rec.q[a:b].copy()
        q = np.zeros((b - a, arm.nq))
        src = {n: i for i, n in enumerate(self.arm.joint_names)}
        for i, n in enumerate(arm.joint_names):
            if n in src:
                q[:, i] = self.rec.q[a:b, src[n]]
        return q


def _clearance(arm: ArmModel, q: np.ndarray) -> tuple[float, bool]:
    """Smallest prosthesis-to-body clearance (m) over ``q`` and whether the hand entered the body;
    NaN and False for a model without collision geometry on both sides."""
    try:
        _, c = arm.min_clearance(q)
    except ModelError:
        return math.nan, False
    return c.distance, c.hand_enters_body


def _make(name: str, arm: ArmModel, gain: float):
    if name == "planar":
        return _planar
    if name == "wrist":
        wrist = _wrist_model(arm)
        syn = GeneralSynergy(wrist, dt=DT, secondary="palm")

        def run(ctx, a, b):
            ctx._wrist_arm = wrist
            return _general(ctx, a, b, syn, wrist)
        return run
    # No damping: the closed form has none, and the velocity bounds keep the command finite.
    syn = GeneralSynergy(arm, dt=DT, damping=0.0, gain=gain if name == "closed" else 0.0)
    use_target = name == "target"
    return lambda ctx, a, b: _general(ctx, a, b, syn, arm, use_target)


def _planar(ctx: _Context, a: int, b: int):
    q_s, qd_s = ctx.ua_inputs()
    s = ctx.rec.model.subject
    if s is None:
        raise CounterfactualError("synergy 'planar': needs a model built from a subject (its upper arm and "
                                  "forearm lengths; ArmModel.from_subject)")
    l_u, l_l = s.l_u, s.l_l
    n = b - a
    q_e = np.empty(n)
    lim = np.zeros(n, dtype=bool)
    r = ctx.start_elbow(a)
    x = l_u * math.cos(q_s[a]) + l_l * math.cos(q_s[a] + r)
    y = l_u * math.sin(q_s[a]) + l_l * math.sin(q_s[a] + r)
    alpha = math.atan2(y, x)
    lo, hi, vmax = ctx.lo, ctx.hi, ctx.vmax
    hinge = ctx.rec.q[:, ctx.elbow]  # the logged hinge, before the delayed reference takes over
    L = ctx.hinge_delay
    for j in range(n):
        q_e[j] = r
        k = a + j
        fb = r if L == 0 else (q_e[j - L] if j >= L else hinge[k])
        v, limited = elbow_velocity_scalar(q_s[k] - alpha, fb, qd_s[k], l_u, l_l, vmax)
        r2 = r + v * DT
        sat = r2 < lo or r2 > hi
        r = min(max(r2, lo), hi)
        lim[j] = limited or sat
    return q_e[:, None], lim


def _general(ctx: _Context, a: int, b: int, syn: GeneralSynergy, arm: ArmModel, use_target: bool = False):
    q = ctx._full(arm, a, b)  # a copy: each row takes the simulated prosthetic angles before its step
    p_idx = arm.idx_q("prosthesis")
    n = b - a
    lim = np.zeros(n, dtype=bool)
    cur = np.zeros(len(p_idx))
    cur[0] = ctx.start_elbow(a)
    if len(p_idx) > 1:
        cur[1:] = np.minimum(np.maximum(0.0, arm.lower[p_idx[1:]]), arm.upper[p_idx[1:]])
    q[0, p_idx] = cur
    if use_target:
        syn.engage(q[0], target=ctx.target, target_frame="world")
    else:
        syn.engage(q[0])
    u = syn.u_idx
    lo, hi, _ = syn.limits
    qd_u = (q[1:, u] - q[:-1, u]) * (1.0 / DT)  # forward differences: the motion over each step
    step_fn = syn.step
    if len(p_idx) == 1:  # the elbow alone, in floats (the same arithmetic as the arrays below)
        i, c, lo0, hi0 = int(p_idx[0]), float(cur[0]), float(lo[0]), float(hi[0])
        path, flags = [c], []
        for j in range(n - 1):
            q[j, i] = c
            step = step_fn(q[j], qd_u[j])
            c = min(max(c + step.qd_p.item() * DT, lo0), hi0)
            path.append(c)
            flags.append(step.at_limit)
        lim[: n - 1] = flags
        return np.array(path)[:, None], lim
    q_p = np.empty((n, len(p_idx)))
    for j in range(n):
        q_p[j] = cur
        if j == n - 1:
            break
        q[j, p_idx] = cur
        step = step_fn(q[j], qd_u[j])
        cur = np.minimum(np.maximum(cur + step.qd_p * DT, lo), hi)
        lim[j] = step.at_limit
    return q_p, lim
