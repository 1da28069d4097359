"""General task-space synergy on any :class:`~toolkit.arm.model.ArmModel` (frame Jacobians).

Joints are split into measured user joints ``u`` (default: the ``trunk`` and ``shoulder``
groups) and commanded prosthetic joints ``p`` (default: the ``prosthesis`` group). With
``J_u``, ``J_p`` the translational Jacobians of the hand relative to {R} (the trunk-attached
``shoulder`` frame) in {R} axes, ``P = I - d d^T`` the projector perpendicular to the unit reach
direction ``d`` (in {R}) and ``v_ref`` the commanded perpendicular hand velocity (zero open
loop, ``-gain * e_perp`` closed loop), each step solves exactly

    min_qd_p |P (J_u qd_u + J_p qd_p) - v_ref|^2 + damping |qd_p|^2
    s.t. max(-v_max, (q_min - q_p)/dt) <= qd_p <= min(v_max, (q_max - q_p)/dt)

so neither the velocity limits nor the position limits over one step (``q_p + qd_p dt``) are
ever exceeded: at a limit the hand leaves the line instead, and the step reports the active
bounds. Trunk columns are zero in {R} by construction, so trunk motion moves the line with the
body, as in the paper.

With a redundant prosthesis (more prosthetic joints than the rank of ``P J_p``) an optional
secondary objective is solved afterwards over the set of prosthetic velocities that give the
same perpendicular hand velocity (the null space of ``P J_p``, intersected with the bounds):
``"neutral"`` drives each prosthetic joint towards its neutral angle, ``"palm"`` keeps the hand
orientation relative to {R} at its switch-on value.

The bounded least squares is solved exactly: for one prosthetic joint the clip of the
unconstrained minimiser is the exact solution of the 1-D convex problem; for 2-3 joints an
active-set enumeration finds the unique KKT point (the problem is strictly convex).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from toolkit.arm.model import ArmModel
from toolkit.errors import FrameError, ModelError, SynergyInputError

SECONDARY = (None, "neutral", "palm")
LIMIT_KINDS = ("lower", "upper", "velocity_min", "velocity_max")
TARGET_FRAMES = ("shoulder", "world")
MAX_PROSTHETIC_JOINTS = 3
# Floor on the damping (m^2) so that damping=0 still gives a strictly convex problem; it changes
# the solution by a relative 1e-15 / |P J_p|^2, far below any tolerance used here.
DAMPING_FLOOR = 1e-15
RANK_TOL = 1e-10  # m/rad: singular values of P J_p below this span its null space
LIMIT_TOL = 1e-9  # rad: a measured prosthetic angle may sit this far outside its range
_MIN_NORM = 1e-9  # m: shorter direction vectors are "zero length"
# Components of the unit null direction below this are rounding (e.g. 1e-16 of the elbow in the
# wrist axis): they do not bound the null-space step, so a joint at its limit does not block the
# others; the final clip to the bounds removes what they would add (< 1e-11 rad/s).
_NULL_TOL = 1e-12
_F64 = np.dtype(np.float64)
_NO_ERROR = (0.0, 0.0, 0.0)  # the error term's scalars when there is none
_ZERO3 = np.zeros(3)
_ZERO3.flags.writeable = False
_new_step = tuple.__new__  # SynergyStep from a tuple, without the NamedTuple's keyword handling


class SynergyStep(NamedTuple):
    """Result of one :meth:`GeneralSynergy.step`.

    ``qd_p``: prosthetic joint velocities (rad/s), in ``GeneralSynergy.prosthetic_joints`` order.
    ``at_limit``: whether a bound changed the solution (then the hand leaves the line).
    ``active``: the binding bounds as ``(joint, kind)``, kind one of :data:`LIMIT_KINDS`
    (``lower``/``upper``: position limit reached within this step; ``velocity_min``/``velocity_max``).
    ``v_perp``: predicted perpendicular hand velocity ``P (J_u qd_u + J_p qd_p)`` in {R}, m/s.
    ``e_perp``: perpendicular hand position error from the line in {R}, m (zero for a target line).
    ``d``: the unit reach direction used, in {R}.
    ``e_perp`` and ``d`` may be read-only arrays shared between steps (a zero error, the engaged line).
    """

    qd_p: np.ndarray
    at_limit: bool
    active: tuple[tuple[str, str], ...]
    v_perp: np.ndarray
    e_perp: np.ndarray
    d: np.ndarray


def _unit(v: np.ndarray, what: str) -> np.ndarray:
    n = float(np.linalg.norm(v))
    if not n > _MIN_NORM:
        raise FrameError(f"{what}: zero-length direction (|v| = {n:.3g} m); a reach line needs two distinct "
                         f"points or a non-zero direction vector")
    return v / n


def _in_reference(target: np.ndarray, frame: str, rt: np.ndarray, p_r: np.ndarray) -> np.ndarray:
    """``target`` (given in ``frame``, one of :data:`TARGET_FRAMES`) in {R}: ``R^T (t - p_R)`` for a
    world target, as given for one in {R} (it moves with the trunk)."""
    return rt @ (target - p_r) if frame == "world" else target


def _vector3(value, field: str) -> np.ndarray:
    v = np.asarray(value, dtype=float)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise SynergyInputError(f"{field}: expected 3 finite numbers, got {value!r}")
    return v


def solve_qp(H: np.ndarray, f: np.ndarray, G: np.ndarray, h: np.ndarray,
             tol: float = 1e-12) -> tuple[np.ndarray, tuple[int, ...]]:
    """Exact minimiser of ``0.5 x^T H x - f^T x`` subject to ``G x <= h`` (H positive definite).

    Enumerates active sets by increasing size and returns the first KKT point (feasible, with
    non-negative multipliers), which is the unique optimum of this strictly convex problem,
    and the indices of its active rows. Meant for a handful of variables and rows.
    """
    n = H.shape[0]
    x = np.linalg.solve(H, f)
    scale = tol * (1.0 + float(np.max(np.abs(h), initial=0.0)))
    if np.all(G @ x <= h + scale):
        return x, ()
    m = G.shape[0]
    kkt = np.zeros((n + n, n + n))
    rhs = np.zeros(n + n)
    for k in range(1, n + 1):
        for rows in itertools.combinations(range(m), k):
            g_s = G[list(rows)]
            K = kkt[: n + k, : n + k]
            K[:n, :n] = H
            K[:n, n:] = g_s.T
            K[n:, :n] = g_s
            K[n:, n:] = 0.0
            r = rhs[: n + k]
            r[:n] = f
            r[n:] = h[list(rows)]
            try:
                sol = np.linalg.solve(K, r)
            except np.linalg.LinAlgError:
                continue  # dependent rows (e.g. both bounds of one variable)
            x, lam = sol[:n], sol[n:]
            if np.all(lam >= -scale) and np.all(G @ x <= h + scale):
                return x, rows
    raise SynergyInputError("bounds: the prosthetic velocity bounds are empty (lower above upper)")


def _box2(h00: float, h01: float, h11: float, f0: float, f1: float, lo0: float, lo1: float, hi0: float,
          hi1: float, tol: float = 1e-12) -> tuple[float, float, tuple[int, ...]]:
    """Exact minimiser of ``0.5 x^T H x - f^T x`` over the box ``lo <= x <= hi`` for two variables
    (H positive definite), in scalar arithmetic, with the active rows numbered as in
    :func:`solve_qp` on ``[I; -I] x <= [hi; -lo]``: the unconstrained minimiser if it is in the
    box (same tolerance), else the best of the four edge minimisers (each the clip of the 1-D
    minimiser along its edge, so corners are included): the minimum of a strictly convex
    function over the box lies on its boundary when not inside."""
    det = h00 * h11 - h01 * h01
    x0, x1 = (h11 * f0 - h01 * f1) / det, (h00 * f1 - h01 * f0) / det
    scale = tol * (1.0 + max(abs(hi0), abs(hi1), abs(lo0), abs(lo1)))
    if x0 <= hi0 + scale and x0 >= lo0 - scale and x1 <= hi1 + scale and x1 >= lo1 - scale:
        return x0, x1, ()
    if hi0 < lo0 or hi1 < lo1:
        raise SynergyInputError("bounds: the prosthetic velocity bounds are empty (lower above upper)")
    best = None
    for fixed, value, row in ((0, hi0, 0), (0, lo0, 2), (1, hi1, 1), (1, lo1, 3)):
        if fixed == 0:
            y0 = value
            free = (f1 - h01 * y0) / h11
            y1 = hi1 if free > hi1 else (lo1 if free < lo1 else free)
            rows = (row,) + ((1,) if free > hi1 else ((3,) if free < lo1 else ()))
        else:
            y1 = value
            free = (f0 - h01 * y1) / h00
            y0 = hi0 if free > hi0 else (lo0 if free < lo0 else free)
            rows = ((0,) if free > hi0 else ((2,) if free < lo0 else ())) + (row,)
        cost = 0.5 * (h00 * y0 * y0 + 2.0 * h01 * y0 * y1 + h11 * y1 * y1) - f0 * y0 - f1 * y1
        if best is None or cost < best[0]:
            best = (cost, y0, y1, tuple(sorted(rows)))
    return best[1], best[2], best[3]


def _along_null_line(t: float, g0: float, g1: float, x0: float, x1: float,
                     lo0: float, hi0: float, lo1: float, hi1: float) -> tuple[float, float]:
    """Move ``(x0, x1)`` by ``t`` along the null line ``g`` of a two-joint step, ``t`` first limited to
    the stretch of the line inside the velocity bounds (scalars, for the per-sample step)."""
    t_lo, t_hi = -math.inf, math.inf
    for gi, xi, li, hi_i in ((g0, x0, lo0, hi0), (g1, x1, lo1, hi1)):
        if gi > _NULL_TOL:
            t_lo, t_hi = max(t_lo, (li - xi) / gi), min(t_hi, (hi_i - xi) / gi)
        elif gi < -_NULL_TOL:
            t_lo, t_hi = max(t_lo, (hi_i - xi) / gi), min(t_hi, (li - xi) / gi)
    t = min(max(t, t_lo), t_hi)
    return min(max(x0 + g0 * t, lo0), hi0), min(max(x1 + g1 * t, lo1), hi1)


def _null2(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float) -> tuple[float, ...] | None:
    """Null space of the 3x2 matrix with columns a, b (see :func:`null_space`): ``()`` for rank 2,
    the unit vector ``(g0, g1)`` for rank 1, ``None`` for rank 0 (left to the SVD)."""
    g00, g01, g11 = a0 * a0 + a1 * a1 + a2 * a2, a0 * b0 + a1 * b1 + a2 * b2, b0 * b0 + b1 * b1 + b2 * b2
    lam_max = 0.5 * (g00 + g11) + math.sqrt(0.25 * (g00 - g11) ** 2 + g01 * g01)
    s_max = math.sqrt(lam_max)
    if not s_max > RANK_TOL:
        return None
    cx, cy, cz = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
    if math.sqrt(cx * cx + cy * cy + cz * cz) / s_max > RANK_TOL:
        return ()
    u0, u1 = g01, lam_max - g00  # eigenvector of lam_max: two forms, take the longer
    w0, w1 = lam_max - g11, g01
    if w0 * w0 + w1 * w1 > u0 * u0 + u1 * u1:
        u0, u1 = w0, w1
    n = math.sqrt(u0 * u0 + u1 * u1)
    return -u1 / n, u0 / n


def null_space(A: np.ndarray) -> np.ndarray:
    """Orthonormal basis (n, k) of the null space of ``A`` (3, n): right singular vectors of
    singular values <= :data:`RANK_TOL`. For n = 2 in closed form: the larger singular value
    from the 2x2 Gram matrix, the smaller as ``|a_0 x a_1| / s_max`` (no cancellation), its
    vector orthogonal to the larger one's; otherwise by SVD."""
    if A.shape[1] == 2:
        (a0, b0), (a1, b1), (a2, b2) = A.tolist()
        g = _null2(a0, a1, a2, b0, b1, b2)
        if g is not None:
            return np.array(g).reshape(2, -1)
    _, s, vt = np.linalg.svd(A)
    rank = int(np.sum(s > RANK_TOL))
    return vt[rank:].T


def box_least_squares(A: np.ndarray, b: np.ndarray, damping: float, lo: np.ndarray,
                      hi: np.ndarray) -> tuple[np.ndarray, tuple[int, ...]]:
    """Exact ``argmin |A x - b|^2 + damping |x|^2`` subject to ``lo <= x <= hi``.

    Returns ``x`` and the active bounds as indices: ``i`` for ``x_i = hi_i``, ``n + i`` for
    ``x_i = lo_i``. For one variable this is the clip of the unconstrained minimiser (exact for
    a 1-D convex quadratic).
    """
    n = A.shape[1]
    lam = max(float(damping), DAMPING_FLOOR)
    if n == 2:
        (g00, g01), (_, g11) = A.T.dot(A).tolist()
        f0, f1 = A.T.dot(b).tolist()
        (lo0, lo1), (hi0, hi1) = lo.tolist(), hi.tolist()
        x0, x1, rows = _box2(g00 + lam, g01, g11 + lam, f0, f1, lo0, lo1, hi0, hi1)
        return np.array((x0, x1)), rows
    H = A.T @ A + lam * np.eye(n)
    f = A.T @ b
    if n == 1:
        x = float(f[0] / H[0, 0])
        if x > hi[0]:
            return np.array([hi[0]]), (0,)
        if x < lo[0]:
            return np.array([lo[0]]), (1,)
        return np.array([x]), ()
    G = np.vstack([np.eye(n), -np.eye(n)])
    return solve_qp(H, f, G, np.concatenate([hi, -lo]))


class GeneralSynergy:
    """Task-space synergy on ``arm_model``: prosthetic velocities that keep the hand on a line.

    Parameters: ``user_joints`` / ``prosthetic_joints``: joint names (default: trunk + shoulder
    groups / prosthesis group; kept in q order); ``hand_frame``: frame name or role of the
    controlled point; ``origin_frame``: frame whose origin is the shoulder joint centre, used
    for the default reach direction shoulder -> hand (default: the frame of the first shoulder
    joint, which is the {R} origin on the toolkit's URDF); ``damping`` (m^2, >= 0);
    ``dt`` (s, the control period of the position-limit bound); ``gain`` (1/s, feedback on the
    perpendicular position error; 0 = open loop, the paper's synergy); ``secondary``: ``None``,
    ``"neutral"`` or ``"palm"`` (redundant prostheses only, see the module docstring) with
    ``secondary_gain`` (1/s) and ``neutral`` (prosthetic angles, rad; default
    ``arm_model.neutral()``).

    Call :meth:`engage` at switch-on, then :meth:`step` every control period.
    """

    def __init__(self, arm_model: ArmModel, user_joints: Sequence[str] | None = None,
                 prosthetic_joints: Sequence[str] | None = None, hand_frame: str = "hand",
                 origin_frame: str | None = None, damping: float = 1e-6, dt: float = 1.0 / 90.0,
                 gain: float = 0.0, secondary: str | None = None, secondary_gain: float = 2.0,
                 neutral: Sequence[float] | None = None) -> None:
        if not isinstance(arm_model, ArmModel):
            raise ModelError(f"arm_model: expected a toolkit ArmModel, got {type(arm_model).__name__}")
        self.arm_model = arm_model
        if user_joints is None:
            user_joints = [*arm_model.groups["trunk"], *arm_model.groups["shoulder"]]
        if prosthetic_joints is None:
            prosthetic_joints = arm_model.groups["prosthesis"]
        for field, names in (("user_joints", user_joints), ("prosthetic_joints", prosthetic_joints)):
            if isinstance(names, str) or not all(isinstance(n, str) for n in names):
                raise ModelError(f"{field}: expected a list of joint names, got {names!r}")
        self.u_idx = arm_model.idx_q(list(user_joints))  # raises ModelError on unknown names
        self.p_idx = arm_model.idx_q(list(prosthetic_joints))
        if len(self.p_idx) == 0 or len(self.p_idx) > MAX_PROSTHETIC_JOINTS:
            raise ModelError(f"prosthetic_joints: {len(self.p_idx)} joints given; accepted: 1 to "
                             f"{MAX_PROSTHETIC_JOINTS}")
        overlap = set(user_joints) & set(prosthetic_joints)
        if overlap:
            raise ModelError(f"joints {sorted(overlap)} are both user and prosthetic joints")
        names = arm_model.joint_names
        self.user_joints = [names[i] for i in self.u_idx]
        self.prosthetic_joints = [names[i] for i in self.p_idx]
        self._hid = arm_model.frame_id(hand_frame)
        self._rid = arm_model.frame_id("shoulder")
        if origin_frame is None:
            first_shoulder = arm_model.idx_q(arm_model.groups["shoulder"])[0]
            origin_frame = names[first_shoulder]  # Pinocchio names each joint's frame after it
        self._oid = arm_model.frame_id(origin_frame)
        hand_support = arm_model.supporting_joints(hand_frame)
        r_support = set(arm_model.supporting_joints("shoulder").tolist())
        if not r_support <= set(hand_support.tolist()):
            raise ModelError(f"frame {arm_model.frame_names['shoulder']!r} ({{R}}) is not on the kinematic chain "
                             f"of hand frame {hand_frame!r}")
        # Joints supporting {R} move {R} and the hand rigidly together: their columns relative to
        # {R} are zero. Every other joint leaves {R} still, so its column is R^T times the
        # world-aligned hand column. Columns of joints off the hand's chain are zero as well.
        self._u_live = np.array([k for k, i in enumerate(self.u_idx) if i not in r_support], dtype=int)

        self.damping = self._positive("damping", damping, allow_zero=True)
        self.dt = self._positive("dt", dt)
        self.gain = self._positive("gain", gain, allow_zero=True)
        self.secondary_gain = self._positive("secondary_gain", secondary_gain, allow_zero=True)
        if secondary not in SECONDARY:
            raise SynergyInputError(f"secondary: {secondary!r} is not one of {', '.join(map(repr, SECONDARY))}")
        self.secondary = secondary
        n_p = len(self.p_idx)
        if secondary is not None and n_p < 2:
            raise SynergyInputError(f"secondary: {secondary!r} needs a redundant prosthesis (2 or more prosthetic "
                                    f"joints), got {', '.join(self.prosthetic_joints)}")
        q_neutral = arm_model.neutral()[self.p_idx] if neutral is None else np.asarray(neutral, dtype=float)
        if q_neutral.shape != (n_p,) or not np.all(np.isfinite(q_neutral)):
            raise SynergyInputError(f"neutral: expected {n_p} finite angles (rad), got {neutral!r}")
        self.neutral = q_neutral
        self._lower = arm_model.lower[self.p_idx].copy()
        self._upper = arm_model.upper[self.p_idx].copy()
        self._vmax = arm_model.velocity_limit[self.p_idx].copy()
        # Selector S (nv, n_u + n_p): Jh[:3] @ S = [J_u | J_p] in world axes, with the columns of
        # the joints that support {R} (trunk) left at zero.
        n_u = len(self.u_idx)
        self._S = np.zeros((arm_model.nv, n_u + n_p))
        self._S[self.u_idx[self._u_live], self._u_live] = 1.0
        self._S[self.p_idx, n_u + np.arange(n_p)] = 1.0
        self._u_cols = self.u_idx[self._u_live]
        self._n_p = n_p
        self._nq = arm_model.nq
        self._nu = len(self.u_idx)
        self._arm = arm_model
        self._K = float(self.gain)
        self._lam = max(self.damping, DAMPING_FLOOR)
        self._inv_dt = 1.0 / self.dt
        # scalar copies for the one-joint hot path
        self._p0 = int(self.p_idx[0])
        self._pname = self.prosthetic_joints[0]
        self._lower1, self._upper1 = float(self._lower[0]), float(self._upper[0])
        self._vmax1 = float(self._vmax[0])
        self._d3 = self._p03 = (0.0, 0.0, 0.0)
        self._bind()
        self.d: np.ndarray | None = None
        self.p0: np.ndarray | None = None
        self._target: np.ndarray | None = None
        self._target_frame = "shoulder"
        self._R0: np.ndarray | None = None

    # The per-sample pass and views into its data: made anew after unpickling (a pickled view
    # would come back as a detached copy that no pass updates).
    _BOUND = ("_rel", "_Mt", "_u_slices", "_S_u", "_c1")

    def _bind(self) -> None:
        # Steps for 1-2 prosthetic joints: the hand relative to {R} from the joints between them
        # alone (ArmModel.relative_pass), already in {R} axes. Mt's columns (chain rows): the
        # joint-velocity vector of the user joints (column 0), a unit vector per prosthetic joint.
        rel = self._arm.relative_pass(self._hid, self._rid)
        row = {int(i): r for r, i in enumerate(rel.idx)}
        n_u, n_p = self._nu, self._n_p
        users = [(row[int(self.u_idx[k])], int(k)) for k in self._u_live if int(self.u_idx[k]) in row]
        self._S_u = np.zeros((len(rel.idx), n_u))
        for r, k in users:
            self._S_u[r, k] = 1.0
        self._Mt = np.zeros((len(rel.idx), 1 + n_p))
        for c, i in enumerate(self.p_idx.tolist()):
            if i in row:  # a prosthetic joint off the hand's chain has a zero column
                self._Mt[row[i], 1 + c] = 1.0
        rows, ks = [r for r, _ in users], [k for _, k in users]
        contiguous = len(users) > 0 and np.all(np.diff(rows) == 1) and np.all(np.diff(ks) == 1)
        self._u_slices = (slice(rows[0], rows[-1] + 1), slice(ks[0], ks[-1] + 1)) if contiguous else None
        self._rel = rel
        # Constants of the one-joint hot path, one attribute lookup.
        mt_u, u_src = (self._Mt[self._u_slices[0], 0], self._u_slices[1]) if self._u_slices else (None, None)
        # The common shoulder (three user joints in a row, then the prosthetic joint on the chain):
        # the hand velocity in scalars from the Jacobian's rows, cheaper than filling Mt and a product.
        p_row = row.get(self._p0)
        three = None
        if self._u_slices is not None and len(rows) == 3 and p_row is not None:
            three = (*range(rows[0], rows[0] + 3), *range(ks[0], ks[0] + 3), p_row)
        self._c1 = (rel.run, rel.columns, three, self._Mt, mt_u, u_src,
                    rel.position, (self._nq,), (self._nu,), self._p0, self._lower1 - LIMIT_TOL,
                    self._upper1 + LIMIT_TOL, self._lower1, self._upper1, -self._vmax1, self._vmax1,
                    self._inv_dt, self._lam)

    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k not in self._BOUND}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._bind()

    @property
    def limits(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Prosthetic joint ``(lower, upper, velocity_limit)`` (rad, rad, rad/s), joint order."""
        return self._lower.copy(), self._upper.copy(), self._vmax.copy()

    @staticmethod
    def _positive(field: str, value, allow_zero: bool = False) -> float:
        try:
            x = float(value)
        except (TypeError, ValueError):
            raise SynergyInputError(f"{field}: expected a number, got {value!r}") from None
        if not math.isfinite(x) or x < 0 or (x == 0 and not allow_zero):
            accepted = ">= 0" if allow_zero else "> 0"
            raise SynergyInputError(f"{field}: {value!r} is not accepted; expected a finite number {accepted}")
        return x

    # --- kinematics relative to {R} -----------------------------------------------------------
    def _kinematics(self, q: np.ndarray):
        """One pass of the model for ``q``; hand Jacobian (6, nv) world-aligned, R^T of {R}, hand
        position in {R} and the world position of {R}'s origin."""
        arm = self._arm
        arm.update(q)
        rt = arm.rotation(self._rid).T
        p_r = arm.position(self._rid)
        return arm.jacobian(self._hid), rt, rt @ (arm.position(self._hid) - p_r), p_r

    def hand_in_reference(self, q) -> np.ndarray:
        """Hand position (3,) relative to {R}, in {R} axes, m."""
        return self._kinematics(self.arm_model.check_q(q))[2]

    def jacobians(self, q) -> tuple[np.ndarray, np.ndarray]:
        """``(J_u, J_p)``: translational hand Jacobians relative to {R} in {R} axes, (3, n_u) and
        (3, n_p), m/rad (the first three rows of ``ArmModel.frame_jacobian(q, hand, "shoulder")``)."""
        jh, rt, _, _ = self._kinematics(self.arm_model.check_q(q))
        j_u = np.zeros((3, self._nu))
        j_u[:, self._u_live] = rt @ jh[:3, self._u_cols]
        return j_u, rt @ jh[:3, self.p_idx]

    # --- line ---------------------------------------------------------------------------------
    def engage(self, q, direction=None, target=None, target_frame: str = "shoulder") -> np.ndarray:
        """Switch on at configuration ``q``: fix the line through the hand, and return ``d``.

        ``direction`` (3,) in {R}: the reach direction (default: shoulder centre -> hand).
        ``target`` (3,): known-target variant, the line runs from the hand to ``target`` and
        ``d`` is recomputed from the current hand at every step; ``target_frame`` says whether
        ``target`` is given in {R} (``"shoulder"``, moves with the trunk) or in the world.
        """
        q = self.arm_model.check_q(q)
        if direction is not None and target is not None:
            raise SynergyInputError("engage: give either direction or target, not both")
        if target_frame not in TARGET_FRAMES:
            raise SynergyInputError(f"target_frame: {target_frame!r} is not one of {', '.join(TARGET_FRAMES)}")
        _, rt, p_h, p_r = self._kinematics(q)
        new_target = None
        if target is not None:
            new_target = _vector3(target, "target")
            d = _unit(_in_reference(new_target, target_frame, rt, p_r) - p_h, "target - hand")
        elif direction is not None:
            d = _unit(_vector3(direction, "direction"), "direction")
        else:
            p_o = rt @ (self._arm.position(self._oid) - p_r)
            d = _unit(p_h - p_o, "shoulder -> hand")
        # Every check passed: a refused engage leaves the previous line in force.
        self._target = new_target
        if new_target is not None:
            self._t3 = tuple(new_target.tolist())
            self._target_frame = target_frame
        self.d, self.p0 = d, p_h.copy()
        self._d3, self._p03 = tuple(d.tolist()), tuple(p_h.tolist())
        self._d_out = d.copy()
        self._d_out.flags.writeable = False
        if self.secondary == "palm":
            self._R0 = rt @ self._arm.rotation(self._hid)
        return d.copy()

    def perpendicular_error(self, q) -> np.ndarray:
        """Hand offset from the line ``p0 + s d``, perpendicular to ``d``, in {R}, m."""
        self._require_engaged()
        p_h = self.hand_in_reference(q)
        e = p_h - self.p0
        return e - self.d * float(self.d @ e)

    def _require_engaged(self) -> None:
        if self.d is None:
            raise SynergyInputError("step: the synergy is not engaged; call engage(q) at switch-on first")

    # --- step ---------------------------------------------------------------------------------
    def _check(self, q, qd_u) -> tuple[np.ndarray, np.ndarray]:
        if type(q) is not np.ndarray or q.dtype is not _F64:
            q = np.asarray(q, dtype=float)
        if type(qd_u) is not np.ndarray or qd_u.dtype is not _F64:
            qd_u = np.asarray(qd_u, dtype=float)
        # A NaN or inf anywhere makes the sum non-finite (cheaper than np.isfinite on tiny arrays).
        if (q.shape != (self._nq,) or qd_u.shape != (self._nu,)
                or not math.isfinite(sum(q.tolist()) + sum(qd_u.tolist()))):
            self.arm_model.check_q(q)
            if qd_u.shape != (self._nu,):
                raise SynergyInputError(f"qd_u: expected shape ({self._nu},) for user joints "
                                        f"{', '.join(self.user_joints)}, got {qd_u.shape}")
            bad = [self.user_joints[i] for i in np.flatnonzero(~np.isfinite(qd_u))]
            if bad:
                raise SynergyInputError(f"qd_u: non-finite velocity for joint(s) {', '.join(bad)}")
            if not math.isfinite(sum(q.tolist()) + sum(qd_u.tolist())):
                raise SynergyInputError("q, qd_u: values too large to be angles (rad) / velocities (rad/s)")
        return q, qd_u

    def _bounds(self, q_p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        out = (q_p < self._lower - LIMIT_TOL) | (q_p > self._upper + LIMIT_TOL)
        if np.any(out):
            i = int(np.flatnonzero(out)[0])
            raise SynergyInputError(f"q: prosthetic joint {self.prosthetic_joints[i]!r} at {q_p[i]:.6g} rad is "
                                    f"outside its range [{self._lower[i]:.6g}, {self._upper[i]:.6g}] rad")
        lo_pos = (self._lower - q_p) * self._inv_dt
        hi_pos = (self._upper - q_p) * self._inv_dt
        lo = np.maximum(-self._vmax, lo_pos)
        # hi < lo only for a joint up to LIMIT_TOL beyond its upper limit with v_max dt < LIMIT_TOL:
        # then it returns at the velocity limit.
        hi = np.maximum(np.minimum(self._vmax, hi_pos), lo)
        return lo, hi, lo_pos, hi_pos

    def step(self, q, qd_u) -> SynergyStep:
        """Prosthetic velocities for measured configuration ``q`` (nq,) and user joint
        velocities ``qd_u`` (rad/s, in ``user_joints`` order). See the module docstring.

        For 1-2 prosthetic joints the kinematics are the hand relative to {R} alone
        (:meth:`ArmModel.relative_pass`, its own data), and ``arm_model.data`` is left as it was,
        except with a target given in the world, whose {R} placement takes a full
        :meth:`ArmModel.update` at ``q``; for 3 prosthetic joints the step makes that update."""
        # One prosthetic joint (the hot path) in scalar arithmetic: the clip of the unconstrained
        # minimiser is the exact bounded solution in 1-D. Its kinematics are the hand Jacobian
        # relative to {R} from the chain between them, already in {R} axes.
        if self._n_p != 1:
            return self._step_many(q, qd_u)
        if self.d is None:
            self._require_engaged()
        (run, chain, three, Mt, mt_u, u_src, hand, q_shape, u_shape, i_p, lower_ok, upper_ok, lower1, upper1, vmin1,
         vmax1, inv_dt, lam) = self._c1
        if type(q) is not np.ndarray or q.dtype is not _F64 or type(qd_u) is not np.ndarray \
                or qd_u.dtype is not _F64:
            q, qd_u = self._check(q, qd_u)
        ql, ul = q.tolist(), qd_u.tolist()
        # A NaN or inf anywhere makes the sum non-finite (cheaper than np.isfinite on tiny arrays).
        if q.shape != q_shape or qd_u.shape != u_shape or not math.isfinite(sum(ql, sum(ul))):
            q, qd_u = self._check(q, qd_u)  # raises, naming the field
        qp = ql[i_p]
        if not lower_ok <= qp <= upper_ok:  # LIMIT_TOL outside the range at most
            self._bounds(q[self.p_idx])  # raises, naming the joint
        jr = run(q[chain])  # the hand relative to {R}, in {R} axes
        # the hand velocity v from qd_u and the prosthetic joint's column a
        if three is not None:
            r0, r1, r2, k0, k1, k2, rp = three
            jx, jy, jz = jr[:3].tolist()
            w0, w1, w2 = ul[k0], ul[k1], ul[k2]
            vx = jx[r0] * w0 + jx[r1] * w1 + jx[r2] * w2
            vy = jy[r0] * w0 + jy[r1] * w1 + jy[r2] * w2
            vz = jz[r0] * w0 + jz[r1] * w1 + jz[r2] * w2
            ax, ay, az = jx[rp], jy[rp], jz[rp]
        else:
            if mt_u is not None:  # joint-velocity vector of the user part (trunk columns zero)
                mt_u[...] = qd_u[u_src]
            else:
                Mt[:, 0] = self._S_u.dot(qd_u)
            (vx, ax), (vy, ay), (vz, az), _, _, _ = jr.dot(Mt).tolist()  # rows 3:6 angular, unused
        K = self._K
        target = self._target
        if target is not None:
            (dx, dy, dz), (ex, ey, ez) = self._line_and_error(q)
        else:
            dx, dy, dz = self._d3
            if K:  # the error from the line through p0, as _line_and_error
                hx, hy, hz = hand.tolist()
                px, py, pz = self._p03
                ex, ey, ez = hx - px, hy - py, hz - pz
                de = dx * ex + dy * ey + dz * ez
                ex, ey, ez = ex - dx * de, ey - dy * de, ez - dz * de
        dv = dx * vx + dy * vy + dz * vz
        da = dx * ax + dy * ay + dz * az
        pvx, pvy, pvz = vx - dx * dv, vy - dy * dv, vz - dz * dv
        pax, pay, paz = ax - dx * da, ay - dy * da, az - dz * da
        if K:
            x = -(pax * (pvx + K * ex) + pay * (pvy + K * ey) + paz * (pvz + K * ez)) / (
                pax * pax + pay * pay + paz * paz + lam)
        else:
            x = -(pax * pvx + pay * pvy + paz * pvz) / (pax * pax + pay * pay + paz * paz + lam)
        lo_pos = (lower1 - qp) * inv_dt
        hi_pos = (upper1 - qp) * inv_dt
        lo = lo_pos if lo_pos > vmin1 else vmin1
        hi = hi_pos if hi_pos < vmax1 else vmax1
        if hi < lo:  # as in _bounds
            hi = lo
        if x > hi:
            x = hi
            active: tuple[tuple[str, str], ...] = ((self._pname, "upper" if hi >= hi_pos else "velocity_max"),)
            limited = True
        elif x < lo:
            x = lo
            active = ((self._pname, "lower" if lo <= lo_pos else "velocity_min"),)
            limited = True
        else:
            active = ()
            limited = False
        # One array per field: cheaper than one array and its slices.
        v_perp = np.array((pax * x + pvx, pay * x + pvy, paz * x + pvz))
        if target is None:  # d is the engaged line: a shared read-only array, as e_perp open loop
            return _new_step(SynergyStep, (np.array((x,)), limited, active, v_perp,
                                           np.array((ex, ey, ez)) if K else _ZERO3, self._d_out))
        return _new_step(SynergyStep, (np.array((x,)), limited, active, v_perp, _ZERO3, np.array((dx, dy, dz))))

    def _step_many(self, q: np.ndarray, qd_u: np.ndarray) -> SynergyStep:
        """``step`` for 2-3 prosthetic joints."""
        if self.d is None:
            self._require_engaged()
        q, qd_u = self._check(q, qd_u)
        if self._n_p == 2:
            return self._step_two(q, qd_u)
        jh, rt, p_h, p_r = self._kinematics(q)
        W = rt @ (jh[:3] @ self._S)  # (3, n_u + n_p) in {R}
        v_u, A = W[:, : self._nu] @ qd_u, W[:, self._nu:]
        if self._target is not None:
            d = _unit(_in_reference(self._target, self._target_frame, rt, p_r) - p_h, "target - hand")
            e = np.zeros(3)
        else:
            d = self.d
            e = p_h - self.p0
            e -= d * float(d @ e)
        PA = A - np.outer(d, d @ A)
        pv = v_u - d * float(d @ v_u)
        lo, hi, lo_pos, hi_pos = self._bounds(q[self.p_idx])
        x, rows = box_least_squares(PA, -pv - self._K * e, self._lam, lo, hi)
        active = self._describe(rows, lo, hi, lo_pos, hi_pos)
        if self.secondary is not None:
            x = self._secondary(q, x, PA, jh, rt, qd_u, lo, hi)
        return SynergyStep(x, bool(active), active, PA @ x + pv, e, d.copy())

    def _line_and_error(self, q: np.ndarray) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """Unit line direction ``d`` and the hand's error ``e`` perpendicular to it, both in {R} axes
        (scalars for the per-sample steps, after the relative pass at ``q``): towards the target
        with no error term for a known target; else the frozen line, with the error from the line
        through ``p0`` when closed loop."""
        hx, hy, hz = self._rel.position.tolist()  # the hand in {R}
        if self._target is not None:
            if self._target_frame == "world":  # R^T (t - p_R): the world target seen from {R}
                arm = self._arm
                arm.update(q)
                tx, ty, tz = arm.rotation(self._rid).T.dot(self._target - arm.position(self._rid)).tolist()
            else:
                tx, ty, tz = self._t3
            tx, ty, tz = tx - hx, ty - hy, tz - hz
            n = math.sqrt(tx * tx + ty * ty + tz * tz)
            if not n > _MIN_NORM:
                _unit(np.zeros(3), "target - hand")
            return (tx / n, ty / n, tz / n), _NO_ERROR
        dx, dy, dz = self._d3
        px, py, pz = self._p03
        ex, ey, ez = hx - px, hy - py, hz - pz
        de = dx * ex + dy * ey + dz * ez
        return self._d3, (ex - dx * de, ey - dy * de, ez - dz * de)

    def _step_two(self, q: np.ndarray, qd_u: np.ndarray) -> SynergyStep:
        """``step`` for two prosthetic joints in scalar arithmetic: the same problem,
        :func:`_box2` for the bounded least squares and :func:`_null2` for the null space of
        ``P J_p``, the secondary objective on the null line (as :meth:`_secondary`)."""
        rel = self._rel
        jr = rel.run(q[rel.columns])  # as the one-joint step
        Mt = self._Mt
        if self._u_slices is not None:
            Mt[self._u_slices[0], 0] = qd_u[self._u_slices[1]]
        else:
            Mt[:, 0] = self._S_u.dot(qd_u)
        # columns in {R}: hand velocity from qd_u, prosthetic joint 1, prosthetic joint 2; rows
        # 3:6 the same for the hand's angular velocity (the "palm" objective)
        (vx, ax, bx_), (vy, ay, by_), (vz, az, bz_), *angular = jr.dot(Mt).tolist()
        (dx, dy, dz), (ex, ey, ez) = self._line_and_error(q) if self._target is not None or self._K \
            else (self._d3, _NO_ERROR)
        dv, da, db = dx * vx + dy * vy + dz * vz, dx * ax + dy * ay + dz * az, dx * bx_ + dy * by_ + dz * bz_
        pvx, pvy, pvz = vx - dx * dv, vy - dy * dv, vz - dz * dv
        pax, pay, paz = ax - dx * da, ay - dy * da, az - dz * da
        pbx, pby, pbz = bx_ - dx * db, by_ - dy * db, bz_ - dz * db
        K = self._K
        cx, cy, cz = -pvx - K * ex, -pvy - K * ey, -pvz - K * ez
        (q0, q1), (l0, l1), (u0, u1), (m0, m1) = (q[self.p_idx].tolist(), self._lower.tolist(),
                                                  self._upper.tolist(), self._vmax.tolist())
        if not (l0 - LIMIT_TOL <= q0 <= u0 + LIMIT_TOL and l1 - LIMIT_TOL <= q1 <= u1 + LIMIT_TOL):
            self._bounds(q[self.p_idx])  # raises, naming the joint
        inv_dt = self._inv_dt
        lo_pos0, lo_pos1 = (l0 - q0) * inv_dt, (l1 - q1) * inv_dt
        hi_pos0, hi_pos1 = (u0 - q0) * inv_dt, (u1 - q1) * inv_dt
        lo0, lo1 = max(-m0, lo_pos0), max(-m1, lo_pos1)
        hi0, hi1 = max(min(m0, hi_pos0), lo0), max(min(m1, hi_pos1), lo1)  # as in _bounds
        lam = self._lam
        x0, x1, rows = _box2(pax * pax + pay * pay + paz * paz + lam, pax * pbx + pay * pby + paz * pbz,
                             pbx * pbx + pby * pby + pbz * pbz + lam, pax * cx + pay * cy + paz * cz,
                             pbx * cx + pby * cy + pbz * cz, lo0, lo1, hi0, hi1)
        kinds = []
        for row in rows:  # as _describe
            i = row % 2
            if row < 2:
                kinds.append((self.prosthetic_joints[i], "upper" if (hi0, hi1)[i] >= (hi_pos0, hi_pos1)[i]
                              else "velocity_max"))
            else:
                kinds.append((self.prosthetic_joints[i], "lower" if (lo0, lo1)[i] <= (lo_pos0, lo_pos1)[i]
                              else "velocity_min"))
        active = tuple(kinds)
        if self.secondary is not None:
            g = _null2(pax, pay, paz, pbx, pby, pbz)
            if g is None:  # P J_p = 0: a 2-D null space, the general solver
                jh, rt, _, _ = self._kinematics(q)
                x = self._secondary(q, np.array((x0, x1)), np.array(((pax, pbx), (pay, pby), (paz, pbz))), jh,
                                    rt, qd_u, np.array((lo0, lo1)), np.array((hi0, hi1)))
                x0, x1 = x.tolist()
            elif g and self.secondary == "palm":
                # hand angular velocity in {R}: from qd_u (w) and per prosthetic joint (columns of B)
                (wx, Bx0, Bx1), (wy, By0, By1), (wz, Bz0, Bz1) = angular
                ex_, ey_, ez_ = pin.log3(rel.rotation.dot(self._R0.T)).tolist()
                gain = self.secondary_gain
                g0, g1 = g
                mx, my, mz = Bx0 * g0 + Bx1 * g1, By0 * g0 + By1 * g1, Bz0 * g0 + Bz1 * g1
                rx = -wx - gain * ex_ - (Bx0 * x0 + Bx1 * x1)
                ry = -wy - gain * ey_ - (By0 * x0 + By1 * x1)
                rz = -wz - gain * ez_ - (Bz0 * x0 + Bz1 * x1)
                t = (mx * rx + my * ry + mz * rz) / (mx * mx + my * my + mz * mz + lam)
                x0, x1 = _along_null_line(t, g0, g1, x0, x1, lo0, hi0, lo1, hi1)
            elif g:  # "neutral" on the null line x + g t inside the bounds (see _secondary)
                g0, g1 = g
                gain = self.secondary_gain
                n0, n1 = self.neutral.tolist()
                t = (g0 * (-gain * (q0 - n0) - x0) + g1 * (-gain * (q1 - n1) - x1)) / (g0 * g0 + g1 * g1)
                x0, x1 = _along_null_line(t, g0, g1, x0, x1, lo0, hi0, lo1, hi1)
        out = np.array((x0, x1, pax * x0 + pbx * x1 + pvx, pay * x0 + pby * x1 + pvy, paz * x0 + pbz * x1 + pvz,
                        ex, ey, ez, dx, dy, dz))
        return SynergyStep(out[0:2], bool(active), active, out[2:5], out[5:8], out[8:11])

    def _describe(self, rows, lo, hi, lo_pos, hi_pos) -> tuple[tuple[str, str], ...]:
        n = self._n_p
        out = []
        for r in rows:
            i = r % n
            if r < n:
                kind = "upper" if hi[i] >= hi_pos[i] else "velocity_max"
            else:
                kind = "lower" if lo[i] <= lo_pos[i] else "velocity_min"
            out.append((self.prosthetic_joints[i], kind))
        return tuple(out)

    def _secondary(self, q, x1, PA, jh, rt, qd_u, lo, hi) -> np.ndarray:
        """Secondary objective over {x in bounds : P J_p x = P J_p x1} (null space of P J_p)."""
        vn = null_space(PA)  # orthonormal basis of the null space of P J_p, (n_p, k)
        if vn.shape[1] == 0:
            return x1
        if self.secondary == "neutral" and vn.shape[1] == 1:
            # min |g t - (c - x1)|^2 over the segment of the null line g inside the bounds
            g = vn[:, 0].tolist()
            c = (-self.secondary_gain * (q[self.p_idx] - self.neutral)).tolist()
            xs, los, his = x1.tolist(), lo.tolist(), hi.tolist()
            t = sum(gi * (ci - xi) for gi, ci, xi in zip(g, c, xs, strict=True)) / sum(gi * gi for gi in g)
            t_lo, t_hi = -math.inf, math.inf
            for gi, xi, li, hi_i in zip(g, xs, los, his, strict=True):
                if gi > _NULL_TOL:
                    t_lo, t_hi = max(t_lo, (li - xi) / gi), min(t_hi, (hi_i - xi) / gi)
                elif gi < -_NULL_TOL:
                    t_lo, t_hi = max(t_lo, (hi_i - xi) / gi), min(t_hi, (li - xi) / gi)
            t = min(max(t, t_lo), t_hi)
            return np.array([min(max(xi + gi * t, li), hi_i) for gi, xi, li, hi_i in zip(g, xs, los, his,
                                                                                        strict=True)])
        if self.secondary == "neutral":
            B = np.eye(self._n_p)
            c = -self.secondary_gain * (q[self.p_idx] - self.neutral)
        else:  # "palm": hand angular velocity relative to {R} towards the switch-on orientation
            w_u = np.zeros(3)
            if len(self._u_live):
                w_u = rt @ (jh[3:, self._u_cols] @ qd_u[self._u_live])
            B = rt @ jh[3:, self.p_idx]
            R_cur = rt @ self._arm.rotation(self._hid)
            e_rot = pin.log3(R_cur @ self._R0.T)  # rotation vector taking R0 to R_cur, {R} axes
            c = -w_u - self.secondary_gain * e_rot
        # "neutral": M has orthonormal columns, H = I already; "palm": damped like the primary.
        eps = self._lam if self.secondary == "palm" else 0.0
        if vn.shape[1] == 1:  # a segment of the null line: clip the 1-D minimiser (scalar arithmetic)
            g = vn[:, 0]
            m = B @ g
            t = float(m @ (c - B @ x1)) / (float(m @ m) + eps)
            t_lo, t_hi = -math.inf, math.inf
            for gi, xi, li, hi_i in zip(g.tolist(), x1.tolist(), lo.tolist(), hi.tolist(), strict=True):
                if gi > _NULL_TOL:
                    t_lo, t_hi = max(t_lo, (li - xi) / gi), min(t_hi, (hi_i - xi) / gi)
                elif gi < -_NULL_TOL:
                    t_lo, t_hi = max(t_lo, (hi_i - xi) / gi), min(t_hi, (li - xi) / gi)
            t = min(max(t, t_lo), t_hi)
            x = x1 + g * t
        else:
            M = B @ vn
            H = M.T @ M + eps * np.eye(vn.shape[1])
            f = M.T @ (c - B @ x1)
            t, _ = solve_qp(H, f, np.vstack([vn, -vn]), np.concatenate([hi - x1, x1 - lo]))
            x = x1 + vn @ t
        return np.minimum(np.maximum(x, lo), hi)  # removes rounding (ulps) at a bound only
