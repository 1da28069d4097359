"""Generated C step: compiled with the system C compiler, loaded with ctypes, checked against the
Python step; and the ``synergy codegen`` command."""

from __future__ import annotations

import ctypes
import json
import os
import shutil
import subprocess

import numpy as np
import pytest

from toolkit.arm.model import ArmModel
from toolkit.arm.prosthesis import Prosthesis
from toolkit.arm.subject import Subject
from toolkit.cli import main
from toolkit.errors import ModelError, OutputExistsError, SynergyInputError
from toolkit.synergy.codegen import generate_c, io_offsets
from toolkit.synergy.general import GeneralSynergy
from toolkit.synergy.symbolic import ACTIVE_CODES

GAIN = 25.0


def compile_shared(source, out):
    cc = shutil.which("cc")
    if cc is None:
        if os.environ.get("CI"):
            pytest.fail("no C compiler 'cc' on PATH, and CI must compile the generated step")
        pytest.skip("no C compiler 'cc' on PATH")
    subprocess.run([cc, "-O2", "-shared", "-fPIC", "-Wall", "-Werror", "-o", str(out), str(source), "-lm"],
                   check=True, capture_output=True, text=True)
    return out


class CStep:
    """ctypes binding of ``<name>_simple`` / ``<name>_batch``."""

    def __init__(self, lib_path, name="synergy_step"):
        self.lib = ctypes.CDLL(str(lib_path))
        ptr = ctypes.POINTER(ctypes.c_double)
        self.simple = getattr(self.lib, f"{name}_simple")
        self.simple.argtypes = [ptr] * 8
        self.simple.restype = ctypes.c_int
        self.batch = getattr(self.lib, f"{name}_batch")
        self.batch.argtypes = [ctypes.c_int] + [ptr] * 8
        self.batch.restype = ctypes.c_int

    @staticmethod
    def _p(a):
        return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))

    def __call__(self, q, qd_u, d, p0):
        outs = [np.zeros(1), np.zeros(3), np.zeros(3), np.zeros(1)]
        args = [np.ascontiguousarray(x, dtype=float) for x in (q, qd_u, d, p0)]
        assert self.simple(*[self._p(a) for a in args + outs]) == 0
        return outs

    def many(self, q, qd_u, d, p0):
        n = q.shape[0]
        outs = [np.zeros(n), np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n)]
        args = [np.ascontiguousarray(x, dtype=float) for x in (q, qd_u, d, p0)]
        assert self.batch(n, *[self._p(a) for a in args + outs]) == 0
        return outs


@pytest.fixture(scope="module")
def c_step(tmp_path_factory):
    out = tmp_path_factory.mktemp("codegen")
    arm = ArmModel.from_subject()
    source, header = generate_c(arm, out, gain=GAIN)
    assert header.read_text().count("synergy_step_simple") == 1
    return arm, CStep(compile_shared(source, out / "libsynergy_step.so"))


def _cases(arm, syn, rng, n):
    for _ in range(n):
        e, u = int(arm.idx_q("prosthesis")[0]), arm.idx_q([*arm.groups["trunk"], *arm.groups["shoulder"]])
        q0 = arm.random_q(rng)
        q0[e] = rng.choice([arm.lower[e], arm.upper[e], rng.uniform(0.2, 2.3)])
        syn.engage(q0)
        q = q0.copy()
        q[u] = np.clip(q0[u] + rng.normal(0, 0.03, 6), arm.lower[u], arm.upper[u])
        yield q, rng.normal(0, 1.5, 6)


def test_compiled_c_step_matches_python_step_to_1e_9(c_step, exact_step_check):
    arm, f = c_step
    syn = GeneralSynergy(arm, gain=GAIN)
    kinds = exact_step_check(f, syn, _cases(arm, syn, np.random.default_rng(12), 150), 1e-9, ACTIVE_CODES)
    assert len(kinds) >= 4


def test_compiled_batch_equals_single_steps(c_step):
    arm, f = c_step
    syn = GeneralSynergy(arm, gain=GAIN)
    rng = np.random.default_rng(13)
    rows = [(q, qd_u, syn.d.copy(), syn.p0.copy()) for q, qd_u in _cases(arm, syn, rng, 20)]
    batched = f.many(*(np.array([r[k] for r in rows]) for k in range(4)))
    for i, r in enumerate(rows):
        single = f(*r)
        for a, b in zip(single, batched, strict=True):
            np.testing.assert_array_equal(a.ravel(), np.atleast_1d(b[i]).ravel())


def _raw_step(f, q, qd_u, d, p0):
    """The C step's return code and outputs, the outputs first filled with 7s."""
    outs = [np.full(1, 7.0), np.full(3, 7.0), np.full(3, 7.0), np.full(1, 7.0)]
    args = [np.ascontiguousarray(x, dtype=float) for x in (q, qd_u, d, p0)]
    return f.simple(*[f._p(a) for a in args + outs]), outs


def test_compiled_step_refuses_what_the_python_step_refuses_with_a_zero_command(c_step):
    arm, f = c_step
    syn = GeneralSynergy(arm, gain=GAIN)
    q, qd_u = next(_cases(arm, syn, np.random.default_rng(14), 1))
    elbow = int(arm.idx_q("prosthesis")[0])
    shoulder = int(arm.idx_q("shoulder")[0])
    nan_q, nan_rate, over_elbow, degrees = q.copy(), qd_u.copy(), q.copy(), q.copy()
    nan_q[elbow] = np.nan
    nan_rate[0] = np.inf
    over_elbow[elbow] = 17.0 * arm.upper[elbow] if arm.upper[elbow] > 0 else 3.0
    degrees[shoulder] = 40.0  # degrees given as radians
    cases = [(nan_q, qd_u, 1), (q, nan_rate, 1), (over_elbow, qd_u, 2), (degrees, qd_u, 2)]
    for q_bad, u_bad, code in cases:
        with pytest.raises(SynergyInputError):
            syn.step(q_bad, u_bad)
        err, outs = _raw_step(f, q_bad, u_bad, syn.d, syn.p0)
        assert err == code
        assert all(np.all(o == 0.0) for o in outs)
    d_nan = syn.d.copy()
    d_nan[1] = np.nan
    assert _raw_step(f, q, qd_u, d_nan, syn.p0)[0] == 1
    assert _raw_step(f, q, qd_u, syn.d, syn.p0)[0] == 0  # the same inputs, finite and in range: a step


def test_codegen_refuses_existing_files_and_bad_requests(tmp_path):
    arm = ArmModel.from_subject()
    generate_c(arm, tmp_path)
    with pytest.raises(OutputExistsError, match="synergy_step.c"):
        generate_c(arm, tmp_path)
    generate_c(arm, tmp_path, force=True)
    with pytest.raises(SynergyInputError, match="C identifier"):
        generate_c(arm, tmp_path, name="2step")
    with pytest.raises(ModelError, match="exactly one prosthetic joint"):
        generate_c(ArmModel.from_subject(prosthesis=Prosthesis(wrist=True)), tmp_path / "w")


def test_cli_codegen_default_subject_user_file_and_force(tmp_path, capsys):
    out = tmp_path / "c"
    assert main(["codegen", "-o", str(out)]) == 0
    assert "default" in (out / "synergy_step.h").read_text()
    assert main(["codegen", "-o", str(out)]) == 2
    assert "exists" in capsys.readouterr().err
    user = Subject(1.68, 0.30, 0.26, 0.18, side="left", name="p07")
    info = tmp_path / "userInfo.json"
    info.write_text(json.dumps(user.to_vrproep()))
    assert main(["codegen", "--user", str(info), "--gain", "20", "--force", "-o", str(out)]) == 0
    header = (out / "synergy_step.h").read_text()
    assert f"l_u {user.l_u:.4f} m, l_l {user.l_l:.4f} m, side left" in header
    assert "gain 20 1/s" in header
    assert main(["codegen", "--rate", "0", "-o", str(tmp_path / "x")]) == 2


def test_one_buffer_entry_point_equals_the_plain_step(c_step):
    """``synergy_step_io`` on one preallocated buffer (offsets from io_offsets, also #defined in
    the header) gives the outputs of ``synergy_step_simple``."""
    arm, f = c_step
    syn = GeneralSynergy(arm, gain=GAIN)
    off = io_offsets(arm.nq, 6)
    io = np.zeros(off["size"])
    call = f.lib.synergy_step_io
    call.argtypes = [ctypes.c_void_p]
    ptr = io.ctypes.data
    for q, qd_u in _cases(arm, syn, np.random.default_rng(14), 30):
        io[off["q"]:off["qd_u"]], io[off["qd_u"]:off["d"]] = q, qd_u
        io[off["d"]:off["p0"]], io[off["p0"]:off["qd_p"]] = syn.d, syn.p0
        assert call(ptr) == 0
        qd_p, v_perp, e_perp, active = f(q, qd_u, syn.d, syn.p0)
        np.testing.assert_array_equal(io[off["qd_p"]:off["v_perp"]], qd_p)
        np.testing.assert_array_equal(io[off["v_perp"]:off["e_perp"]], v_perp)
        np.testing.assert_array_equal(io[off["e_perp"]:off["active"]], e_perp)
        assert io[off["active"]] == active[0]
