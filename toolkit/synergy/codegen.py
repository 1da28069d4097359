"""C code of the synergy step for a prosthesis controller (CasADi ``Function.generate``).

The generated step is :meth:`toolkit.synergy.symbolic.SymbolicSynergy.step_function`: symbolic
kinematics of the subject's arm from {R} to the hand, and the exact bounded least squares for
ONE prosthetic joint in closed form (the clip of the unconstrained minimiser is exact for a 1-D
convex quadratic), so the C needs no QP solver library, only ``<math.h>``. Limits, damping,
control period and feedback gain are compiled in as constants.

Besides CasADi's own entry point (``<name>(arg, res, iw, w, mem)``), the source ends with a plain
API that owns its work arrays:

    int <name>_simple(const double q[NQ], const double qd_u[NU], const double d[3],
                      const double p0[3], double qd_p[1], double v_perp[3], double e_perp[3],
                      double *active);
    int <name>_batch(int n, ...same arrays, each with n consecutive rows...);
    int <name>_io(double io[<NAME>_IO_SIZE]);

``<name>_io`` reads and writes one buffer (offsets ``<NAME>_IO_Q``, ``_QD_U``, ``_D``, ``_P0`` for
the inputs and ``_QD_P``, ``_V_PERP``, ``_E_PERP``, ``_ACTIVE`` for the outputs, in the header;
:data:`IO_LAYOUT` here): a caller that keeps the buffer (e.g. a NumPy array passed once to
ctypes) makes each step one call with one pointer, the cheapest call from Python.

The plain API keeps the Python step's contract: a non-finite input returns ``<NAME>_ERR_NONFINITE``
(:data:`ERR_NONFINITE`), a joint out of range ``<NAME>_ERR_RANGE`` (:data:`ERR_RANGE`), with every
output zero (no command).
"""

from __future__ import annotations

import re
import tempfile
from pathlib import Path

import casadi as ca

from toolkit.arm.joints import ANGLE_LIMIT
from toolkit.arm.model import ArmModel
from toolkit.errors import OutputExistsError, SynergyInputError
from toolkit.io.atomic import write_atomic
from toolkit.synergy.step_limits import LIMIT_TOL
from toolkit.synergy.symbolic import ACTIVE_CODES, SymbolicSynergy

_C_NAME = re.compile(r"[A-Za-z](?:[A-Za-z0-9]|_(?!_)){0,62}")
"""A C identifier in the form CasADi's code generator accepts: a letter, then letters, digits and
single underscores."""
C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for goto if inline int "
    "long register restrict return short signed sizeof static struct switch typedef union unsigned void "
    "volatile while _Alignas _Alignof _Atomic _Bool _Complex _Generic _Imaginary _Noreturn _Static_assert "
    "_Thread_local".split()
) | {"null", "jac", "hess"}
"""C99/C11 keywords, and the names CasADi reserves: not usable as the function name."""
ERR_NONFINITE = 1
"""Return code of the plain C API for a non-finite input (the Python step's ``SynergyInputError``)."""
ERR_RANGE = 2
"""Return code for a revolute joint beyond +-``ANGLE_LIMIT`` or the prosthetic joint beyond its limits
by more than ``LIMIT_TOL`` (the Python step refuses both)."""
IO_LAYOUT = ("q", "qd_u", "d", "p0", "qd_p", "v_perp", "e_perp", "active")
"""Order of the blocks in the ``<name>_io`` buffer; sizes nq, nu, 3, 3, 1, 3, 3, 1."""


def io_offsets(nq: int, nu: int) -> dict[str, int]:
    """Offsets of the :data:`IO_LAYOUT` blocks in the ``<name>_io`` buffer, and ``"size"``."""
    sizes = dict(zip(IO_LAYOUT, (nq, nu, 3, 3, 1, 3, 3, 1), strict=True))
    out, k = {}, 0
    for block in IO_LAYOUT:
        out[block] = k
        k += sizes[block]
    out["size"] = k
    return out


def _input_check(name: str, nq: int, nu: int, angles: list[int], p: int, lo: float, hi: float) -> str:
    """C of ``<name>_check``: the Python step's refusals (:meth:`GeneralSynergy.step`) as error codes."""
    angle_list = ", ".join(map(str, angles)) or "-1"
    return f"""
static int {name}_check(const double *q, const double *qd_u, const double *d, const double *p0) {{
  static const int angles[] = {{{angle_list}}};
  int i;
  for (i = 0; i < {nq}; ++i) if (!isfinite(q[i])) return {ERR_NONFINITE};
  for (i = 0; i < {nu}; ++i) if (!isfinite(qd_u[i])) return {ERR_NONFINITE};
  for (i = 0; i < 3; ++i) if (!isfinite(d[i]) || !isfinite(p0[i])) return {ERR_NONFINITE};
  for (i = 0; i < {len(angles)}; ++i)
    if (fabs(q[angles[i]]) > {ANGLE_LIMIT!r}) return {ERR_RANGE};
  if (!(q[{p}] >= {lo - LIMIT_TOL!r} && q[{p}] <= {hi + LIMIT_TOL!r})) return {ERR_RANGE};
  return 0;
}}
"""


def _wrapper(f: ca.Function, name: str, check: str) -> tuple[str, str]:
    """Plain-C convenience functions (source, declarations) around CasADi's entry point; ``check``:
    the C of ``<name>_check`` (:func:`_input_check`)."""
    sizes = {k: max(1, int(v)) for k, v in
             (("ARG", f.sz_arg()), ("RES", f.sz_res()), ("IW", f.sz_iw()), ("W", f.sz_w()))}
    nq, nu = f.size1_in(0), f.size1_in(1)
    off = io_offsets(nq, nu)
    io_defs = "".join(f"#define {name.upper()}_IO_{k.upper()} {v}\n" for k, v in off.items())
    decl = f"""
/* --- plain API (synergy-toolkit) ------------------------------------------------------------ */
#define {name.upper()}_NQ {nq}
#define {name.upper()}_NU {nu}
/* Error codes of the plain API, as the Python step refuses: a non-finite input; a revolute joint
   beyond +-2 pi rad or the prosthetic joint outside its limits. The outputs are then all zero. */
#define {name.upper()}_ERR_NONFINITE {ERR_NONFINITE}
#define {name.upper()}_ERR_RANGE {ERR_RANGE}
{io_defs}/* One step on one buffer: inputs at the _IO_ offsets, outputs written at theirs. */
int {name}_io(double *io);
/* One step. Returns 0 on success, else an error code (above) with zero outputs.
   active: {", ".join(f"{k} {v or 'none'}" for k, v in ACTIVE_CODES.items())}. */
int {name}_simple(const double *q, const double *qd_u, const double *d, const double *p0,
                  double *qd_p, double *v_perp, double *e_perp, double *active);
/* n steps; row i of each array starts at i * (its length). Returns 0 on success. */
int {name}_batch(int n, const double *q, const double *qd_u, const double *d, const double *p0,
                 double *qd_p, double *v_perp, double *e_perp, double *active);
"""
    src = f"""
/* --- plain API (synergy-toolkit) ------------------------------------------------------------ */
#include <math.h>
{check}
int {name}_simple(const double *q, const double *qd_u, const double *d, const double *p0,
                  double *qd_p, double *v_perp, double *e_perp, double *active) {{
  const casadi_real *arg[{sizes['ARG']}];
  casadi_real *res[{sizes['RES']}];
  casadi_int iw[{sizes['IW']}];
  casadi_real w[{sizes['W']}];
  int i, err = {name}_check(q, qd_u, d, p0);
  if (err) {{
    qd_p[0] = 0.0; active[0] = 0.0;
    for (i = 0; i < 3; ++i) {{ v_perp[i] = 0.0; e_perp[i] = 0.0; }}
    return err;
  }}
  arg[0] = q; arg[1] = qd_u; arg[2] = d; arg[3] = p0;
  res[0] = qd_p; res[1] = v_perp; res[2] = e_perp; res[3] = active;
  return {name}(arg, res, iw, w, 0);
}}

int {name}_batch(int n, const double *q, const double *qd_u, const double *d, const double *p0,
                 double *qd_p, double *v_perp, double *e_perp, double *active) {{
  int i, flag;
  for (i = 0; i < n; ++i) {{
    flag = {name}_simple(q + i * {nq}, qd_u + i * {nu}, d + 3 * i, p0 + 3 * i,
                         qd_p + i, v_perp + 3 * i, e_perp + 3 * i, active + i);
    if (flag) return flag;
  }}
  return 0;
}}

int {name}_io(double *io) {{
  return {name}_simple(io + {off["q"]}, io + {off["qd_u"]}, io + {off["d"]}, io + {off["p0"]},
                       io + {off["qd_p"]}, io + {off["v_perp"]}, io + {off["e_perp"]}, io + {off["active"]});
}}
"""
    return src, decl


def generate_c(arm_model: ArmModel, out_dir: str | Path, name: str = "synergy_step", gain: float = 0.0,
               damping: float = 1e-6, dt: float = 1.0 / 90.0, force: bool = False) -> list[Path]:
    """Write ``<name>.c`` and ``<name>.h`` into ``out_dir`` and return their paths.

    Inputs of the C step: ``q`` (nq, rad, the model's joint order), ``qd_u`` (rad/s, user joints:
    trunk + shoulder groups), ``d`` (unit reach direction in {R}), ``p0`` (hand at switch-on in
    {R}, m); outputs ``qd_p`` (rad/s), ``v_perp`` and ``e_perp`` ({R}, m/s and m), ``active``.
    Existing files need ``force`` (checked before anything is written).
    """
    if not isinstance(name, str) or not _C_NAME.fullmatch(name):
        raise SynergyInputError(f"name: {name!r} is not a C identifier that CasADi accepts: a letter, then letters, "
                                "digits and single '_' (at most 63 characters)")
    if name in C_KEYWORDS:
        raise SynergyInputError(f"name: {name!r} is a C keyword (or reserved by CasADi); choose another name")
    out_dir = Path(out_dir)
    targets = [out_dir / f"{name}.c", out_dir / f"{name}.h"]
    if not force:
        for path in targets:
            if path.exists():
                raise OutputExistsError(f"{path}: exists; pass --force to overwrite")
    syn = SymbolicSynergy(arm_model, damping=damping, dt=dt, gain=gain)
    f = syn.step_function(name)
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(f"{name}.c", {"with_header": True, "casadi_real": "double"})
        cg.add(f)
        cg.generate(tmp + "/")
        source = (Path(tmp) / f"{name}.c").read_text()
        header = (Path(tmp) / f"{name}.h").read_text()
    p = int(syn.p_idx[0])
    check = _input_check(name, arm_model.nq, len(syn.user_joints), arm_model.angle_q.tolist(), p,
                         float(arm_model.lower[p]), float(arm_model.upper[p]))
    src_extra, decl = _wrapper(f, name, check)
    s = arm_model.subject
    who = (f"subject {s.name!r}: height {s.height:.4f} m, l_u {s.l_u:.4f} m, l_l {s.l_l:.4f} m, side {s.side}"
           if s is not None else f"model {arm_model.model.name}")
    names = arm_model.joint_names
    codes = ", ".join(f"{k} {v or 'none'}" for k, v in ACTIVE_CODES.items())
    about = (f"/* Task-space synergy step generated by synergy-toolkit (toolkit.synergy.codegen).\n"
             f" * {who}\n"
             f" * q order: {', '.join(names)}\n"
             f" * user joints (qd_u): {', '.join(syn.user_joints)}; prosthetic joint: {syn.prosthetic_joints[0]}\n"
             f" * constants: gain {syn.gain:g} 1/s, damping {syn.damping:g} m^2, dt {syn.dt:.9g} s, limits "
             f"[{arm_model.lower[syn.p_idx[0]]:.9g}, {arm_model.upper[syn.p_idx[0]]:.9g}] rad, "
             f"{arm_model.velocity_limit[syn.p_idx[0]]:.9g} rad/s\n"
             f" * inputs: q[{arm_model.nq}] rad (q order above); qd_u[{len(syn.user_joints)}] rad/s; d[3] unit reach\n"
             f" *   direction in {{R}} (trunk-fixed shoulder frame, x fwd, y up); p0[3] hand at switch-on in {{R}}, m\n"
             f" * outputs: qd_p[1] rad/s; v_perp[3] predicted perpendicular hand velocity in {{R}}, m/s;\n"
             f" *   e_perp[3] perpendicular hand error in {{R}}, m; active: {codes}\n"
             f" * qd_p = clip(a.b / (a.a + damping), lo, hi), a = P J_p, b = -P J_u qd_u - gain e_perp: the exact\n"
             f" *   bounded least squares for one joint (a 1-D convex quadratic is minimised by the clip).\n */\n")
    guard = f"{name.upper()}_PLAIN_API_H"
    header = about + header + f"\n#ifndef {guard}\n#define {guard}\n#ifdef __cplusplus\nextern \"C\" {{\n#endif\n" \
        + decl + f"#ifdef __cplusplus\n}}\n#endif\n#endif /* {guard} */\n"
    source = about + source + src_extra
    return [write_atomic(targets[0], source, force=force), write_atomic(targets[1], header, force=force)]
