"""Exact solvers for the general synergy's small bounded problems: the box-bounded damped least
squares of a step (:func:`box_least_squares`, in closed form for one and two variables), a strictly
convex QP over a few inequality rows (:func:`solve_qp`, by active-set enumeration), and the null
space of ``P J_p`` (:func:`null_space`) in which the secondary objective moves.

Scalar versions (:func:`box2`, :func:`null2`, :func:`along_null_line`) serve the per-sample step
of a two-joint prosthesis, in plain floats.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from toolkit.errors import SynergyInputError

# Floor on the damping (m^2) so that damping=0 still gives a strictly convex problem; it changes
# the solution by a relative 1e-15 / |P J_p|^2, far below any tolerance used here.
DAMPING_FLOOR = 1e-15
RANK_TOL = 1e-10  # m/rad: singular values of P J_p below this span its null space
# Components of the unit null direction below this are rounding (e.g. 1e-16 of the elbow in the
# wrist axis): they do not bound the null-space step, so a joint at its limit does not block the
# others; the final clip to the bounds removes what they would add (< 1e-11 rad/s).
NULL_TOL = 1e-12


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


def box2(h00: float, h01: float, h11: float, f0: float, f1: float, lo0: float, lo1: float, hi0: float,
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
    best: tuple[float, float, float, tuple[int, ...]] | None = None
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
    assert best is not None  # four edges, each a candidate
    return best[1], best[2], best[3]


def along_null_line(t: float, g0: float, g1: float, x0: float, x1: float,
                    lo0: float, hi0: float, lo1: float, hi1: float) -> tuple[float, float]:
    """Move ``(x0, x1)`` by ``t`` along the null line ``g`` of a two-joint step, ``t`` first limited to
    the stretch of the line inside the velocity bounds (scalars, for the per-sample step)."""
    t_lo, t_hi = -math.inf, math.inf
    for gi, xi, li, hi_i in ((g0, x0, lo0, hi0), (g1, x1, lo1, hi1)):
        if gi > NULL_TOL:
            t_lo, t_hi = max(t_lo, (li - xi) / gi), min(t_hi, (hi_i - xi) / gi)
        elif gi < -NULL_TOL:
            t_lo, t_hi = max(t_lo, (hi_i - xi) / gi), min(t_hi, (li - xi) / gi)
    t = min(max(t, t_lo), t_hi)
    return min(max(x0 + g0 * t, lo0), hi0), min(max(x1 + g1 * t, lo1), hi1)


def null2(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float) -> tuple[float, ...] | None:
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
        g = null2(a0, a1, a2, b0, b1, b2)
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
        x0, x1, rows = box2(g00 + lam, g01, g11 + lam, f0, f1, lo0, lo1, hi0, hi1)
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

