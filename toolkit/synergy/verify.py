"""Consistency checks a controller engineer runs on a model before trusting it (``synergy verify``).

Each check measures an error and compares it with a tolerance; none compares against saved output.

- ``jacobian_fd``: hand and elbow Jacobians (world and {R} references, linear rows) against
  central finite differences of the frame positions (step 1e-6 rad), 8 random q; max abs error.
- ``symbolic_fk``: the CasADi kinematics (:class:`toolkit.synergy.symbolic.SymbolicArm`: hand
  position, orientation and Jacobian in {R}) against Pinocchio, 8 random q.
- ``planar_closed_form``: the general synergy (damping 0, first prosthetic joint) against the
  paper's closed form on in-plane motion: the shoulder turns about the normal of the
  shoulder-elbow-hand plane (through the shoulder joints), ``l_u``, ``l_l``, ``q_s`` and ``q_e``
  measured from frame positions in that plane; max relative error of the elbow velocity. Fails
  when the elbow does not turn about that normal (an axis tilted out of the arm's plane).
- ``c_step``: the generated C step (CasADi, compiled with ``cc``, loaded with ctypes) against the
  Python step, 40 cases; skipped without a C compiler or with more than one prosthetic joint.
- ``limits_random_walk``: 600 steps of the closed-loop synergy driven by random user velocities,
  the prosthesis integrated explicitly; max excess over the position and velocity limits.
- ``clearance_neutral``: prosthesis-to-body clearance at the neutral pose (m), must be >= 0;
  skipped when the model has no collision geometry on both sides.

Random configurations are drawn within the joint limits with a fixed seed.
"""

from __future__ import annotations

import ctypes
import math
import shutil
import subprocess
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from toolkit.arm.model import ArmModel
from toolkit.errors import ModelError, SynergyError

SEED = 0


@dataclass(frozen=True)
class Check:
    """One check: ``status`` PASS, FAIL or SKIP, the measured error against ``tolerance`` (same
    unit), and a short detail (what was measured, or why it was skipped)."""

    name: str
    status: str
    measured: float
    tolerance: float
    unit: str
    detail: str


def _result(name: str, measured: float, tol: float, unit: str, detail: str, at_least: bool = False) -> Check:
    ok = (measured >= tol) if at_least else (measured <= tol)
    return Check(name, "PASS" if ok and math.isfinite(measured) else "FAIL", measured, tol, unit, detail)


def _skip(name: str, why: str) -> Check:
    return Check(name, "SKIP", float("nan"), float("nan"), "", why)


def _random_qs(arm: ArmModel, n: int, rng: np.random.Generator) -> list[np.ndarray]:
    # Unbounded joints (continuous) sampled in +-pi.
    lo = np.where(np.isfinite(arm.lower) & (arm.lower > -1e3), arm.lower, -np.pi)
    hi = np.where(np.isfinite(arm.upper) & (arm.upper < 1e3), arm.upper, np.pi)
    return [rng.uniform(lo, hi) for _ in range(n)]


def check_jacobians(arm: ArmModel, h: float = 1e-6) -> Check:
    rng = np.random.default_rng(SEED)
    worst = 0.0
    for q in _random_qs(arm, 8, rng):
        for frame in ("hand", "elbow"):
            for ref, pos in (("world", lambda x, f=frame: arm.frame_position(x, f)),
                             ("shoulder", lambda x, f=frame: arm.position_in_reference(x, f))):
                fd = np.empty((3, arm.nv))
                for i in range(arm.nv):
                    dq = np.zeros(arm.nq)
                    dq[i] = h
                    fd[:, i] = (pos(q + dq) - pos(q - dq)) / (2 * h)
                worst = max(worst, float(np.abs(arm.frame_jacobian(q, frame, reference=ref)[:3] - fd).max()))
    return _result("jacobian_fd", worst, 1e-6, "m/rad", "hand, elbow; world and {R}; 8 random q vs central FD")


def check_symbolic(arm: ArmModel) -> Check:
    from toolkit.synergy.symbolic import SymbolicArm

    sym = SymbolicArm(arm)
    rng = np.random.default_rng(SEED + 1)
    worst = 0.0
    for q in _random_qs(arm, 8, rng):
        p, rot = (np.array(x) for x in sym.fk(q))
        o_r, o_h = arm.frame_placement(q, "shoulder"), arm.frame_placement(q, "hand")
        worst = max(worst, float(np.abs(p.ravel() - arm.position_in_reference(q, "hand")).max()),
                    float(np.abs(rot - o_r.rotation.T @ o_h.rotation).max()),
                    float(np.abs(np.array(sym.jac(q)) - arm.frame_jacobian(q, "hand", reference="shoulder")[:3]).max()))
    return _result("symbolic_fk", worst, 1e-9, "m, -", "CasADi hand position, rotation, Jacobian in {R} vs Pinocchio")


def _plane(arm: ArmModel, origin: str, q: np.ndarray):
    """Planar quantities at q: z_D (the shoulder-elbow-hand plane's unit normal), l_u, l_l, q_s,
    q_e, from frame positions relative to {R}, the shoulder centre at frame ``origin``."""
    p_o = arm.position_in_reference(q, origin)
    r_se = arm.position_in_reference(q, "elbow") - p_o
    r_sh = arm.position_in_reference(q, "hand") - p_o
    r_eh = r_sh - r_se
    x_d = r_sh / np.linalg.norm(r_sh)
    z_d = np.cross(r_se, x_d)
    if np.linalg.norm(z_d) < 1e-6:
        return None  # straight arm: no plane
    z_d /= np.linalg.norm(z_d)
    y_d = np.cross(z_d, x_d)
    q_s = math.atan2(r_se @ y_d, r_se @ x_d)
    q_e = math.atan2(r_eh @ y_d, r_eh @ x_d) - q_s
    q_e = (q_e + math.pi) % (2 * math.pi) - math.pi
    return z_d, float(np.linalg.norm(r_se)), float(np.linalg.norm(r_eh)), q_s, q_e


def check_planar(arm: ArmModel) -> Check:
    from toolkit.synergy.general import GeneralSynergy
    from toolkit.synergy.planar import elbow_velocity_scalar

    elbow = arm.groups["prosthesis"][0]
    origin = arm.joint_names[int(arm.idx_q("shoulder")[0])]  # GeneralSynergy's default origin frame
    syn = GeneralSynergy(arm, prosthetic_joints=[elbow], damping=0.0, dt=1e-4, origin_frame=origin)
    sh = arm.idx_q("shoulder")
    i_e = int(arm.idx_q([elbow])[0])
    rng = np.random.default_rng(SEED + 2)
    worst, used = 0.0, 0
    for _ in range(200):
        if used >= 20:
            break
        q = _random_qs(arm, 1, rng)[0]
        q[i_e] = rng.uniform(arm.lower[i_e] + 0.05 * (arm.upper[i_e] - arm.lower[i_e]),
                             arm.upper[i_e] - 0.05 * (arm.upper[i_e] - arm.lower[i_e]))
        plane = _plane(arm, origin, q)
        if plane is None:
            continue
        z_d, l_u, l_l, q_s, q_e = plane
        if abs(math.cos(q_s + q_e)) < 0.2:
            continue  # near the forearm-perpendicular singularity of the closed form
        # Shoulder angular velocity about z_D (0.3 rad/s) through the shoulder joints.
        j_ang = arm.frame_jacobian(q, "elbow", reference="shoulder")[3:, sh]
        qd_sh, *_ = np.linalg.lstsq(j_ang, 0.3 * z_d, rcond=None)
        if np.linalg.norm(j_ang @ qd_sh - 0.3 * z_d) > 1e-9:
            continue  # the shoulder joints cannot turn about z_D here
        qd_u = np.zeros(len(syn.user_joints))
        for k, name in enumerate(syn.user_joints):
            if name in arm.groups["shoulder"]:
                qd_u[k] = qd_sh[arm.groups["shoulder"].index(name)]
        syn.engage(q)
        step = syn.step(q, qd_u)
        if step.at_limit:
            continue
        ref = elbow_velocity_scalar(q_s, q_e, 0.3, l_u, l_l, qd_max=1e6)
        if ref.limited:
            continue
        worst = max(worst, abs(step.qd_p[0] - ref.qd_e) / max(1.0, abs(ref.qd_e)))
        used += 1
    if used == 0:
        return _skip("planar_closed_form", "no configuration where the shoulder can turn about the arm plane's normal")
    return _result("planar_closed_form", worst, 1e-6, "rel",
                   f"general synergy vs closed form, {used} in-plane shoulder motions")


def _cstep(lib_path: Path, name: str) -> Callable:
    lib = ctypes.CDLL(str(lib_path))
    ptr = ctypes.POINTER(ctypes.c_double)
    fn = getattr(lib, f"{name}_simple")
    fn.argtypes = [ptr] * 8
    fn.restype = ctypes.c_int

    def call(*inputs):
        outs = [np.zeros(1), np.zeros(3), np.zeros(3), np.zeros(1)]
        args = [np.ascontiguousarray(x, dtype=float) for x in inputs] + outs
        if fn(*[a.ctypes.data_as(ptr) for a in args]) != 0:
            raise ModelError("generated C step returned an error")
        return outs

    return call


def check_c_step(arm: ArmModel, gain: float = 25.0) -> Check:
    from toolkit.synergy.codegen import generate_c
    from toolkit.synergy.general import GeneralSynergy

    if len(arm.groups["prosthesis"]) != 1:
        return _skip("c_step", f"the C step has one prosthetic joint; this model has {len(arm.groups['prosthesis'])}")
    cc = shutil.which("cc")
    if cc is None:
        return _skip("c_step", "no C compiler 'cc' on PATH")
    syn = GeneralSynergy(arm, gain=gain)
    i_p = int(syn.p_idx[0])
    rng = np.random.default_rng(SEED + 3)
    with tempfile.TemporaryDirectory() as tmp:
        source, _ = generate_c(arm, tmp, gain=gain)
        lib = Path(tmp) / "libstep.so"
        done = subprocess.run([cc, "-O2", "-shared", "-fPIC", "-o", str(lib), str(source), "-lm"],
                              capture_output=True, text=True, timeout=120, check=False)
        if done.returncode != 0:
            return Check("c_step", "FAIL", float("nan"), 1e-9, "rad/s", f"cc failed: {done.stderr.strip()[:200]}")
        step_c = _cstep(lib, "synergy_step")
        worst = 0.0
        for q0 in _random_qs(arm, 40, rng):
            syn.engage(q0)
            q = q0 + rng.normal(0.0, 0.03, arm.nq)
            q = np.clip(q, arm.lower, arm.upper)
            q[i_p] = q0[i_p]
            qd_u = rng.normal(0.0, 1.5, len(syn.user_joints))
            ref = syn.step(q, qd_u)
            qd_p, v_perp, e_perp, _ = step_c(q, qd_u, syn.d, syn.p0)
            worst = max(worst, float(abs(qd_p[0] - ref.qd_p[0])), float(np.abs(v_perp - ref.v_perp).max()),
                        float(np.abs(e_perp - ref.e_perp).max()))
    return _result("c_step", worst, 1e-9, "rad/s, m/s, m", "compiled CasADi C step vs Python, 40 cases")


def check_limits(arm: ArmModel, steps: int = 600, dt: float = 1.0 / 90.0) -> Check:
    from toolkit.synergy.general import GeneralSynergy

    syn = GeneralSynergy(arm, gain=10.0, dt=dt)
    lower, upper, vmax = syn.limits
    rng = np.random.default_rng(SEED + 4)
    q = _random_qs(arm, 1, rng)[0]
    syn.engage(q)
    worst, limited = 0.0, 0
    qd_u = np.zeros(len(syn.u_idx))
    for _ in range(steps):
        qd_u = 0.9 * qd_u + rng.normal(0.0, 0.6, qd_u.size)  # a wandering user, rad/s
        step = syn.step(q, qd_u)
        limited += bool(step.at_limit)
        worst = max(worst, float(np.max(np.abs(step.qd_p) - vmax)))
        q = q.copy()
        q[syn.u_idx] = np.clip(q[syn.u_idx] + qd_u * dt, arm.lower[syn.u_idx], arm.upper[syn.u_idx])
        q[syn.p_idx] = q[syn.p_idx] + step.qd_p * dt
        worst = max(worst, float(np.max(q[syn.p_idx] - upper)), float(np.max(lower - q[syn.p_idx])))
    return _result("limits_random_walk", max(worst, 0.0), 1e-9, "rad, rad/s",
                   f"{steps} closed-loop steps ({limited} at a limit), random user velocities; excess over limits")


def check_clearance(arm: ArmModel) -> Check:
    try:
        c = arm.clearance(arm.neutral())
    except ModelError as exc:
        return _skip("clearance_neutral", str(exc))
    return _result("clearance_neutral", c.distance, 0.0, "m", f"nearest pair {c.prosthetic} / {c.body}",
                   at_least=True)


CHECKS = (check_jacobians, check_symbolic, check_planar, check_c_step, check_limits, check_clearance)


def verify(arm: ArmModel) -> list[Check]:
    """Run every check of the module docstring on ``arm``. A check that raises a toolkit error
    is reported as FAIL with the message."""
    out = []
    for fn in CHECKS:
        name = fn.__name__.replace("check_", "")
        try:
            out.append(fn(arm))
        except SynergyError as exc:
            out.append(Check(name, "FAIL", float("nan"), float("nan"), "", f"error: {exc}"))
    return out


def table(checks: list[Check]) -> str:
    """Text table: check, status, measured, tolerance, unit, detail."""
    lines = [f"{'check':<20}{'status':<8}{'measured':>12}{'tolerance':>12}  {'unit':<14}detail"]
    for c in checks:
        m = "-" if not math.isfinite(c.measured) else f"{c.measured:.3g}"
        t = "-" if not math.isfinite(c.tolerance) else (f">= {c.tolerance:g}" if c.name == "clearance_neutral"
                                                        else f"{c.tolerance:g}")
        lines.append(f"{c.name:<20}{c.status:<8}{m:>12}{t:>12}  {c.unit:<14}{c.detail}")
    return "\n".join(lines)
