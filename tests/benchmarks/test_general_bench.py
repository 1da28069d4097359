"""General synergy step speed (run by ``make bench``): one line per figure, its target and its
ratio to one Pinocchio ``computeFrameJacobian`` call measured in the same test."""

from __future__ import annotations

import ctypes
import shutil
import subprocess

import numpy as np
import pytest

from tests.benchmarks.timing import best_time, jacobian_call_us, line, min_time
from toolkit.arm.human_description import human_description_arm
from toolkit.arm.model import ArmModel
from toolkit.arm.prosthesis import Prosthesis
from toolkit.synergy.codegen import generate_c, io_offsets
from toolkit.synergy.general import GeneralSynergy
from toolkit.synergy.symbolic import SymbolicSynergy


def _best_us(fn, number: int, repeat: int = 5) -> float:
    """Least time per call (us): many short windows for fast calls, ``number`` x ``repeat`` runs
    (best of) for the slow CasADi calls and the batch."""
    if number >= 5000:
        return min_time(fn) * 1e6
    return best_time(fn, number, repeat) * 1e6


def _line(label: str, us: float, target_us: float | None = None) -> None:
    line(label, us, target_us, jacobian_call_us())


def _posture(arm):
    q = arm.neutral()
    q[3:7] = [0.1, 0.2, 0.5, 1.2]
    return q, np.array([0.05, -0.02, 0.03, 0.1, 0.2, 0.8])


@pytest.mark.parametrize("gain", [0.0, 20.0])
def test_general_step_one_elbow(gain):
    arm = ArmModel.from_subject()
    syn = GeneralSynergy(arm, gain=gain)
    q, qd_u = _posture(arm)
    syn.engage(q)
    loop = "closed" if gain else "open"
    _line(f"general step, Pinocchio Jacobians, toolkit arm, elbow, {loop} loop", _best_us(
        lambda: syn.step(q, qd_u), 20000), 4.0 if gain else 3.0)


def test_general_step_elbow_and_wrist_with_secondary():
    arm = ArmModel.from_subject(prosthesis=Prosthesis(wrist=True))
    syn = GeneralSynergy(arm, secondary="neutral")
    q = arm.neutral()
    q[3:8] = [0.1, 0.2, 0.5, 1.2, 0.3]
    syn.engage(q)
    qd_u = np.array([0.05, -0.02, 0.03, 0.1, 0.2, 0.8])
    _line("general step, elbow + wrist, null-space secondary (neutral wrist)", _best_us(
        lambda: syn.step(q, qd_u), 5000), 15.0)


def test_general_step_human_description():
    arm = human_description_arm()
    syn = GeneralSynergy(arm, origin_frame="left_shoulder_Z")
    q = np.zeros(arm.nq)
    q[arm.idx_q(["left_shoulder_X", "left_elbow_Z"])] = [0.4, 1.2]
    syn.engage(q)
    qd_u = np.full(len(syn.user_joints), 0.1)
    _line(f"general step, human_description left arm (nq={arm.nq}), elbow", _best_us(lambda: syn.step(q, qd_u), 10000))


def test_casadi_steps():
    arm = ArmModel.from_subject()
    syn = GeneralSynergy(arm, gain=20.0)
    sym = SymbolicSynergy(arm, gain=20.0)
    q, qd_u = _posture(arm)
    syn.engage(q)
    d, p0 = syn.d, syn.p0
    f = sym.step_function()
    _line("CasADi closed-form step (SX Function, called from Python)", _best_us(lambda: f(q, qd_u, d, p0), 2000))
    for solver in ("qrqp", "qpoases", "osqp"):
        qp = sym.qp_function(solver)
        _line(f"CasADi QP step ({solver}, one Function, called from Python)",
              _best_us(lambda qp=qp: qp(q, qd_u, d, p0), 500))


def test_generated_c_step(tmp_path):
    cc = shutil.which("cc")
    if cc is None:
        pytest.skip("no C compiler 'cc' on PATH")
    arm = ArmModel.from_subject()
    source, _ = generate_c(arm, tmp_path, gain=20.0)
    lib_path = tmp_path / "libstep.so"
    subprocess.run([cc, "-O2", "-shared", "-fPIC", "-o", str(lib_path), str(source), "-lm"], check=True)
    lib = ctypes.CDLL(str(lib_path))
    ptr = ctypes.POINTER(ctypes.c_double)
    lib.synergy_step_simple.argtypes = [ptr] * 8
    lib.synergy_step_batch.argtypes = [ctypes.c_int] + [ptr] * 8
    syn = GeneralSynergy(arm, gain=20.0)
    q, qd_u = _posture(arm)
    syn.engage(q)
    n = 100_000
    rng = np.random.default_rng(0)
    Q = np.tile(q, (n, 1)) + rng.normal(0, 0.01, (n, arm.nq))
    Q[:, 6] = np.clip(Q[:, 6], arm.lower[6], arm.upper[6])
    ins = [Q, np.tile(qd_u, (n, 1)), np.tile(syn.d, (n, 1)), np.tile(syn.p0, (n, 1))]
    outs = [np.zeros(n), np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n)]
    p = [a.ctypes.data_as(ptr) for a in ins + outs]
    _line(f"generated C step, amortised over a batch of {n} (cc -O2)",
          _best_us(lambda: lib.synergy_step_batch(n, *p), 3) / n, 1.0)
    one = [a[:1].ctypes.data_as(ptr) for a in ins + outs]
    _line("generated C step, one ctypes call of synergy_step_simple (8 pointers)",
          _best_us(lambda: lib.synergy_step_simple(*one), 20000))
    off = io_offsets(arm.nq, len(syn.user_joints))
    io = np.zeros(off["size"])
    io[off["q"]:off["qd_u"]], io[off["qd_u"]:off["d"]] = q, qd_u
    io[off["d"]:off["p0"]], io[off["p0"]:off["qd_p"]] = syn.d, syn.p0
    step_io = lib.synergy_step_io
    step_io.argtypes = [ctypes.c_void_p]
    buf = io.ctypes.data
    _line("generated C step, one sample from Python: synergy_step_io on a preallocated buffer",
          _best_us(lambda: step_io(buf), 20000), 1.0)
    q_in = io[off["q"]:off["qd_u"]]

    def copy_and_call():
        q_in[:] = q
        return step_io(buf)

    _line("  the same with this sample's q copied into the buffer first", _best_us(copy_and_call, 20000))
