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

Here: :class:`GeneralSynergy` (set-up, the reach line, the one-joint step). Beside it:
:mod:`~toolkit.synergy.redundant` (the step for 2-3 joints and the secondary objective),
:mod:`~toolkit.synergy.bounded_qp` (the exact solvers), :mod:`~toolkit.synergy.step_limits`
(the bounds over one step, :class:`~toolkit.synergy.step_limits.SynergyStep`) and
:mod:`~toolkit.synergy.reach_line` (directions and targets in {R}).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NoReturn

import numpy as np

from toolkit.arm.joints import ANGLE_LIMIT
from toolkit.arm.model import ArmModel
from toolkit.errors import ModelError, SynergyInputError
from toolkit.synergy.bounded_qp import DAMPING_FLOOR
from toolkit.synergy.reach_line import MIN_NORM, NO_ERROR, TARGET_FRAMES, in_reference, unit, vector3
from toolkit.synergy.redundant import step_many
from toolkit.synergy.step_limits import LIMIT_TOL, SynergyStep, velocity_bounds

SECONDARY = (None, "neutral", "palm")
MAX_PROSTHETIC_JOINTS = 3
_F64 = np.dtype(np.float64)
_ZERO3 = np.zeros(3)
_ZERO3.flags.writeable = False
_new_step = tuple.__new__  # SynergyStep from a tuple, without the NamedTuple's keyword handling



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
        self._angles = self.arm_model.angle_q.tolist()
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
        self._R0: np.ndarray  # the "palm" objective's switch-on hand orientation in {R}, set by engage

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
            new_target = vector3(target, "target")
            d = unit(in_reference(new_target, target_frame, rt, p_r) - p_h, "target - hand")
        elif direction is not None:
            d = unit(vector3(direction, "direction"), "direction")
        else:
            p_o = rt @ (self._arm.position(self._oid) - p_r)
            d = unit(p_h - p_o, "shoulder -> hand")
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
        if self.d is None:
            self._not_engaged()
        p_h = self.hand_in_reference(q)
        e = p_h - self.p0
        return e - self.d * float(self.d @ e)

    def _not_engaged(self) -> NoReturn:
        raise SynergyInputError("step: the synergy is not engaged; call engage(q) at switch-on first")

    # --- step ---------------------------------------------------------------------------------
    def _check(self, q, qd_u) -> tuple[np.ndarray, np.ndarray]:
        if type(q) is not np.ndarray or q.dtype is not _F64:
            q = self.arm_model.check_q(q)  # raises for what is not numbers
        if type(qd_u) is not np.ndarray or qd_u.dtype is not _F64:
            try:
                qd_u = np.asarray(qd_u, dtype=float)
            except (TypeError, ValueError):
                raise SynergyInputError(f"qd_u: expected {self._nu} joint velocities (rad/s) for user joints "
                                        f"{', '.join(self.user_joints)}, got {qd_u!r}") from None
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
        self._check_angles(q)
        return q, qd_u

    def _check_angles(self, q: np.ndarray) -> None:
        """``SynergyInputError`` for a revolute joint beyond the range every check shares
        (:data:`toolkit.arm.joints.ANGLE_LIMIT`); a few comparisons when all are within it."""
        ql = q.tolist()
        if not all(-ANGLE_LIMIT <= ql[i] <= ANGLE_LIMIT for i in self._angles):
            self.arm_model.check_q(q)  # raises, naming the joint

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
            return step_many(self, q, qd_u)
        if self.d is None:
            self._not_engaged()
        (run, chain, three, Mt, mt_u, u_src, hand, q_shape, u_shape, i_p, lower_ok, upper_ok, lower1, upper1, vmin1,
         vmax1, inv_dt, lam) = self._c1
        if type(q) is not np.ndarray or q.dtype is not _F64 or type(qd_u) is not np.ndarray \
                or qd_u.dtype is not _F64:
            q, qd_u = self._check(q, qd_u)
        ql, ul = q.tolist(), qd_u.tolist()
        # A NaN or inf anywhere makes the sum non-finite (cheaper than np.isfinite on tiny arrays).
        if q.shape != q_shape or qd_u.shape != u_shape or not math.isfinite(sum(ql, sum(ul))):
            q, qd_u = self._check(q, qd_u)  # raises, naming the field
        for i in self._angles:
            if not -ANGLE_LIMIT <= ql[i] <= ANGLE_LIMIT:
                self.arm_model.check_q(q)  # raises, naming the joint
        qp = ql[i_p]
        if not lower_ok <= qp <= upper_ok:  # LIMIT_TOL outside the range at most
            velocity_bounds(q[self.p_idx], self._lower, self._upper, self._vmax, self._inv_dt,
                            self.prosthetic_joints)  # raises, naming the joint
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
        if hi < lo:  # as in velocity_bounds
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
            if not n > MIN_NORM:
                unit(np.zeros(3), "target - hand")
            return (tx / n, ty / n, tz / n), NO_ERROR
        dx, dy, dz = self._d3
        px, py, pz = self._p03
        ex, ey, ez = hx - px, hy - py, hz - pz
        de = dx * ex + dy * ey + dz * ez
        return self._d3, (ex - dx * de, ey - dy * de, ez - dz * de)
