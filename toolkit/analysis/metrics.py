"""Motion metrics of reaches: pure functions on numpy arrays (method.md section 6).

Positions are in metres in whatever fixed frame the caller uses (the VRProEP log world frame
for recorded trials: y up, the subject faces -x); times in seconds; angles in radians.

Definitions, and where they depart from the published MATLAB scripts:

- Velocities are second-order finite differences of positions over the logged times
  (``numpy.gradient``), not the scripts' ``x(k) - x(k-1)/dt`` (an operator-precedence bug).
- ``sparc``: spectral arc length (Balasubramanian 2015) of a speed profile.
- ``normalise_path`` (Yang 2002): start at the origin, the end of the reach at (1, 0, 0); the
  second axis is the direction of maximum deviation from the start->end line (see there).
- ``resample``: anti-aliasing FIR low-pass, then linear interpolation onto ``n`` samples.
- ``path_variability`` and ``path_difference`` work on any number of coordinates; the z
  component of the difference uses both paths' z (the scripts subtracted the AB x).
- The ``*_xy`` variants, ``target_frame_path`` and ``pad_paths`` are the authors' scripts'
  forms: raw samples, trials of different lengths padded with their last sample.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from toolkit.errors import SynergyInputError
from toolkit.protocol import TARGET_TABLE, TARGETS

N_SAMPLES = 200
"""Samples per resampled path (the paper)."""
FILTER_HALF_LENGTH = 5
"""Anti-aliasing filter half-length in output samples (MATLAB ``resample``'s ``n``; the paper: 5)."""
KAISER_BETA = 20.0
"""Kaiser window parameter of the anti-aliasing filter (the paper: 20)."""
UP = (0.0, 1.0, 0.0)
"""Vertical axis of the VRProEP log world frame: fixes the sign of the reach plane's second axis."""
FORWARD = (-1.0, 0.0, 0.0)
"""Where the subject faces in the VRProEP log world frame."""
RIGHT = (0.0, 0.0, 1.0)
"""The subject's right in the VRProEP log world frame (Unity's left-handed world)."""


def _array(name: str, value, ndim: tuple[int, ...], min_len: int = 1) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise SynergyInputError(f"{name}: expected a numeric array, got {type(value).__name__}") from None
    if arr.ndim not in ndim:
        dims = " or ".join(f"{d}-D" for d in ndim)
        raise SynergyInputError(f"{name}: expected a {dims} array, got shape {arr.shape}")
    if arr.shape[0] < min_len:
        raise SynergyInputError(f"{name}: needs at least {min_len} samples, got {arr.shape[0]}")
    if not np.isfinite(arr).all():
        raise SynergyInputError(f"{name}: contains NaN or infinite values")
    return arr


def _times(t, n: int) -> np.ndarray:
    t = _array("t", t, (1,), min_len=2)
    if t.shape[0] != n:
        raise SynergyInputError(f"t: has {t.shape[0]} samples, the signal has {n}")
    if not (np.diff(t) > 0).all():
        raise SynergyInputError("t: must be strictly increasing")
    return t


def row_norms(x) -> np.ndarray:
    """Euclidean norm of each row of ``x`` (N, d), d < 8: the same floats as
    ``np.linalg.norm(x, axis=1)`` (whose sum over so few columns runs left to right too), in a
    third of its time."""
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or not 0 < x.shape[1] < 8:
        raise SynergyInputError(f"x: expected (N, d) rows with 1 <= d < 8, got shape {x.shape}")
    total = x[:, 0] * x[:, 0]
    for j in range(1, x.shape[1]):
        total += x[:, j] * x[:, j]
    return np.sqrt(total)


def velocity(position, t) -> np.ndarray:
    """Velocity (N, d) of positions ``position`` (N, d) sampled at times ``t`` (N,): second-order
    central differences inside (the non-uniform-spacing formula), first-order one-sided at the
    ends: what ``numpy.gradient(position, t, axis=0)`` computes, without its generic overhead."""
    p = _array("position", position, (1, 2), min_len=2)
    t = _times(t, p.shape[0])
    v = np.empty_like(p)
    h = np.diff(t)
    v[0] = (p[1] - p[0]) / h[0]
    v[-1] = (p[-1] - p[-2]) / h[-1]
    if p.shape[0] > 2:
        hs, hd = h[:-1], h[1:]
        if p.ndim == 2:
            hs, hd = hs[:, None], hd[:, None]
        v[1:-1] = (hs * hs * p[2:] + (hd * hd - hs * hs) * p[1:-1] - hd * hd * p[:-2]) / (hs * hd * (hd + hs))
    return v


def speed(position, t) -> np.ndarray:
    """Speed (N,) = |velocity|, in the positions' unit per second."""
    v = velocity(position, t)
    return np.abs(v) if v.ndim == 1 else row_norms(v)


def sparc(speed, fs: float, fc: float = 10.0, amp_th: float = 0.05, padlevel: int = 4) -> float:
    """Spectral arc length (SPARC, Balasubramanian et al. 2015) of a speed profile sampled at
    ``fs`` Hz: the negative arc length of the normalised Fourier magnitude spectrum over
    frequencies normalised by the selected band. Zero padding to ``2**(ceil(log2 N) + padlevel)``
    points; the band runs from 0 Hz up to ``fc`` and is cut to the last frequency whose magnitude
    is at least ``amp_th`` of the peak. Dimensionless, negative; more negative = less smooth."""
    v = _array("speed", speed, (1,), min_len=2)
    return _sparc_rows(v[None, :], fs, fc, amp_th, padlevel, ["speed"])[0]


def sparcs(speeds, fs: float, fc: float = 10.0, amp_th: float = 0.05, padlevel: int = 4) -> list[float]:
    """``sparc`` of each row of ``speeds`` (k, N), profiles of one length (e.g. the hand and joint
    speeds of one trial): the spectra in one FFT call, the same values as ``sparc`` row by row."""
    v = _array("speeds", speeds, (2,))
    if v.shape[1] < 2:
        raise SynergyInputError(f"speeds: needs at least 2 samples, got {v.shape[1]}")
    return _sparc_rows(v, fs, fc, amp_th, padlevel, [f"speeds row {k}" for k in range(v.shape[0])])


def _sparc_rows(v: np.ndarray, fs, fc, amp_th, padlevel, names: list[str]) -> list[float]:
    """``sparc`` of each row of the checked profiles ``v`` (k, N); ``names`` name the rows in errors."""
    for name, value in (("fs", fs), ("fc", fc)):
        try:
            ok = not isinstance(value, bool) and math.isfinite(float(value)) and float(value) > 0
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise SynergyInputError(f"{name}: expected a positive frequency in Hz, got {value!r}")
    if not (0 < amp_th < 1):
        raise SynergyInputError(f"amp_th: expected a fraction in (0, 1), got {amp_th!r}")
    if isinstance(padlevel, bool) or not isinstance(padlevel, (int, np.integer)) or not 0 <= padlevel <= 10:
        raise SynergyInputError(f"padlevel: expected an integer in [0, 10], got {padlevel!r}")
    nfft = 2 ** (int(math.ceil(math.log2(v.shape[1]))) + int(padlevel))
    magnitudes = np.abs(np.fft.rfft(v, nfft, axis=1))  # each row as its own rfft, to the bit
    peaks = magnitudes.max(axis=1)
    for name, peak in zip(names, peaks.tolist(), strict=True):
        if peak == 0:
            raise SynergyInputError(f"{name}: all zero, smoothness is undefined for a still signal")
    f = np.arange(magnitudes.shape[1]) * (float(fs) / nfft)
    f = f[:int(np.count_nonzero(f <= float(fc)))]  # the band, from 0 Hz: f increases
    magnitudes = magnitudes[:, :f.shape[0]] / peaks[:, None]
    # The band keeps every bin from the first to the last one above the threshold (the authors'
    # code), so gaps below the threshold inside the band still count.
    above = magnitudes >= amp_th
    firsts = np.argmax(above, axis=1).tolist()
    lasts = np.where(above.any(axis=1), above.shape[1] - np.argmax(above[:, ::-1], axis=1), firsts).tolist()
    # Each row's arc: the terms elementwise for all rows, each row's sum over its own band
    # (np.sum of the same contiguous run as before: the same rounding).
    df = np.diff(f)[None, :] / np.array([f[b - 1] - f[a] if b - a >= 2 else 1.0
                                         for a, b in zip(firsts, lasts, strict=True)])[:, None]
    arcs = np.sqrt(df**2 + np.diff(magnitudes, axis=1) ** 2)
    return [-float(np.sum(arc[a:b - 1])) if b - a >= 2 else 0.0 for arc, a, b in zip(arcs, firsts, lasts, strict=True)]


def reach_frame(path, end=None, up=UP) -> tuple[np.ndarray, np.ndarray, float]:
    """Origin, rotation and length of the normalised frame of a 3-D reach.

    ``e1`` points from the start ``path[0]`` to ``end`` (default ``path[-1]``). ``e2`` is the unit
    vector perpendicular to ``e1`` that maximises the sum over samples of the squared
    projection of the path's deviation from the start->end line (first right singular vector of
    the deviations); its sign makes ``e2 . up > 0`` (ties: the largest deviation is positive).
    When the path is straight, ``e2`` is ``up`` made perpendicular to ``e1``. ``e3 = e1 x e2``.
    Returns ``(origin (3,), R (3, 3) with rows e1, e2, e3, length)``.
    """
    p = _array("path", path, (2,), min_len=2)
    if p.shape[1] != 3:
        raise SynergyInputError(f"path: expected (N, 3) positions, got shape {p.shape}")
    origin = p[0]
    end = p[-1] if end is None else _array("end", end, (1,))
    if end.shape != (3,):
        raise SynergyInputError(f"end: expected a 3-D position, got shape {end.shape}")
    length = float(np.linalg.norm(end - origin))
    scale = max(float(np.abs(p).max()), 1.0)
    if length <= 1e-9 * scale:
        raise SynergyInputError("path: start and end of the reach coincide, cannot normalise")
    e1 = (end - origin) / length
    up = _array("up", up, (1,))
    d = p - origin
    dev = d - np.outer(d @ e1, e1)
    _, s, vt = np.linalg.svd(dev, full_matrices=False)
    if s[0] > 1e-9 * length:
        e2 = vt[0] - (vt[0] @ e1) * e1
    else:
        e2 = up - (up @ e1) * e1
        if np.linalg.norm(e2) < 1e-9:  # straight vertical reach: any perpendicular will do
            e2 = np.array([1.0, 0.0, 0.0]) - e1[0] * e1
    e2 /= np.linalg.norm(e2)
    along_up = float(e2 @ up)
    if abs(along_up) > 1e-9 * np.linalg.norm(up):
        e2 *= math.copysign(1.0, along_up)
    else:
        proj = dev @ e2
        e2 *= 1.0 if proj[np.argmax(np.abs(proj))] >= 0 else -1.0
    (a1, a2, a3), (b1, b2, b3) = e1.tolist(), e2.tolist()  # e1 x e2, as np.cross computes it
    return origin, np.array([e1, e2, [a2 * b3 - a3 * b2, a3 * b1 - a1 * b3, a1 * b2 - a2 * b1]]), length


def normalise_path(path, end=None, up=UP) -> np.ndarray:
    """Spatially normalised path (Yang 2002), dimensionless: translated so the start is the
    origin, rotated and scaled so ``end`` (default: the last sample, the end of the reach) is at
    (1, 0[, 0]). 3-D: columns along the reach, along the direction of maximum deviation, and out
    of that plane (``reach_frame``). 2-D (N, 2): rotation in the plane, second axis
    counter-clockwise from the first."""
    p = _array("path", path, (2,), min_len=2)
    if p.shape[1] == 3:
        origin, rot, length = reach_frame(p, end, up)
        return (p - origin) @ rot.T / length
    if p.shape[1] != 2:
        raise SynergyInputError(f"path: expected (N, 2) or (N, 3) positions, got shape {p.shape}")
    end = p[-1] if end is None else _array("end", end, (1,))
    if end.shape != (2,):
        raise SynergyInputError(f"end: expected a 2-D position, got shape {end.shape}")
    d = end - p[0]
    length = float(np.linalg.norm(d))
    if length <= 1e-9 * max(float(np.abs(p).max()), 1.0):
        raise SynergyInputError("path: start and end of the reach coincide, cannot normalise")
    c, s = d / length
    return (p - p[0]) @ np.array([[c, -s], [s, c]]) / length


@lru_cache(maxsize=1024)
def antialias_taps(n_in: int, n_out: int) -> np.ndarray:
    """Anti-aliasing FIR taps, at the input rate, for taking ``n_in`` samples to ``n_out`` over the
    same span (decimation factor ``r = (n_in - 1) / (n_out - 1) > 1``).

    The same design as MATLAB ``resample(x, p, q, 5, 20)``, which the paper used ("order 5,
    Kaiser beta 20"): a windowed sinc whose cutoff is the output Nyquist frequency and whose
    half-length is 5 output sample periods, Kaiser window beta 20. MATLAB builds it at the
    upsampled rate ``p fs``; here it is built directly at the input rate (cutoff ``1/r`` of the
    input Nyquist, ``2 ceil(5 r) + 1`` taps), the same continuous response. Unit DC gain.
    """
    r = (n_in - 1) / (n_out - 1)
    half = int(math.ceil(FILTER_HALF_LENGTH * r))
    # scipy.signal.firwin(2 half + 1, 1 / r, window=("kaiser", beta)), written out with numpy (equal
    # to 1e-16, a test checks): importing scipy.signal costs a second in every process.
    cutoff = 1.0 / r
    taps = cutoff * np.sinc(cutoff * np.arange(-half, half + 1)) * _kaiser(2 * half + 1)
    return taps / taps.sum()


@lru_cache(maxsize=256)
def _kaiser(length: int) -> np.ndarray:
    """``np.kaiser(length, KAISER_BETA)`` (read-only): a few lengths serve every log length."""
    return _read_only(np.kaiser(length, KAISER_BETA))


@lru_cache(maxsize=1024)
def _ramp(m: int) -> np.ndarray:
    """``arange(m) / (m - 1)`` (read-only): the fraction of the span at each of ``m`` samples."""
    return _read_only(np.arange(m) / (m - 1))


@lru_cache(maxsize=1024)
def _output_grid(m: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """For ``n`` instants evenly spaced over ``m`` samples: the sample before each and the fraction
    of the step to the next (n, 1), read-only."""
    positions = np.arange(n) * ((m - 1.0) / (n - 1))
    i0 = np.minimum(positions.astype(np.intp), m - 2)
    return _read_only(i0), _read_only((positions - i0)[:, None])


def _read_only(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


def resample(x, n: int = N_SAMPLES, t=None) -> np.ndarray:
    """``x`` (N,) or (N, d) resampled to ``n`` samples evenly spaced from its first to its last
    sample (in time ``t`` if given, else in sample index).

    Non-uniform ``t`` is first interpolated linearly onto N uniform times. When N > n the signal
    is low-pass filtered (``antialias_taps``; symmetric taps, centred: zero phase) and then
    interpolated linearly at the ``n`` output instants. Before filtering the straight line from the
    first to the last sample is removed and the remainder padded by odd reflection, so the first
    and last samples are kept exactly (MATLAB pads with zeros, which drags the ends of a
    normalised path away from (0,0) and (1,0)); the line is added back afterwards.
    """
    arr = _array("x", x, (1, 2), min_len=2)
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
        raise SynergyInputError(f"n: expected an integer >= 2 samples, got {n!r}")
    flat = arr.ndim == 1
    y = arr[:, None] if flat else arr
    m = y.shape[0]
    if t is not None:
        t = _times(t, m)
        uniform = t[0] + (t[-1] - t[0]) * _ramp(m)
        if np.abs(t - uniform).max() > 1e-6 * (t[-1] - t[0]):
            y = np.column_stack([np.interp(uniform, t, col) for col in y.T])
    if m > n:
        line = y[0] + _ramp(m)[:, None] * (y[-1] - y[0])
        taps = antialias_taps(m, n)
        half = taps.shape[0] // 2
        rest = y - line  # zero at both ends: odd reflection about them is a sign flip
        rest = np.concatenate([-rest[half:0:-1], rest, -rest[-2:-half - 2:-1]])
        # Symmetric taps: the convolution is a dot product with each window, all columns at once
        # (rest's windows along its first axis, as sliding_window_view makes them).
        windows = np.lib.stride_tricks.as_strided(rest, (m, rest.shape[1], taps.shape[0]),
                                                  (rest.strides[0], rest.strides[1], rest.strides[0]),
                                                  writeable=False)
        y = windows @ taps + line
    i0, frac = _output_grid(m, n)
    out = y[i0] * (1.0 - frac) + y[i0 + 1] * frac
    out[-1] = y[-1]
    return out[:, 0] if flat else out


def _paths(name: str, paths) -> np.ndarray:
    arr = _array(name, paths, (2, 3))
    return arr[:, :, None] if arr.ndim == 2 else arr


def mean_path(paths) -> np.ndarray:
    """Mean over iterations of equally sampled paths (K, n[, d]) -> (n[, d])."""
    return np.asarray(_array("paths", paths, (2, 3)).mean(axis=0))


def path_variability(paths) -> float:
    """``sigma_mu``: mean over samples of the spread across iterations of equally sampled paths
    (K, n[, d]). Spread at a sample = sqrt(sum over coordinates of the sample variance, ddof=1),
    i.e. the RMS distance from the mean path (rotation invariant; one coordinate: the std).
    Units of the paths."""
    p = _paths("paths", paths)
    if p.shape[0] < 2:
        raise SynergyInputError(f"paths: path variability needs at least 2 paths, got {p.shape[0]}")
    return float(np.sqrt(p.var(axis=0, ddof=1).sum(axis=1)).mean())


def path_difference(path_a, path_b) -> float:
    """``Delta_mu``: sum over samples of the Euclidean distance between two equally sampled paths
    (n[, d]) (e.g. the mean AB and mean prosthetic paths), every coordinate from both paths."""
    a = _array("path_a", path_a, (1, 2))
    b = _array("path_b", path_b, (1, 2))
    if a.shape != b.shape:
        raise SynergyInputError(
            f"path_a, path_b: shapes differ ({a.shape} vs {b.shape}); resample both first"
        )
    d = a - b
    return float(np.abs(d).sum() if d.ndim == 1 else np.linalg.norm(d, axis=1).sum())


SCRIPTS_START = (0.5, 0.55, 0.0)
"""Where the authors' scripts start a reach, in the units of ``toolkit.protocol.TARGET_TABLE``: the
table's Start but 0.55 heights up, not 0.5 (found from the authors' tables: ``target_frame_path``)."""
# Rounded to the table's two decimals: 0.65 - 0.55 is 0.10000000000000009 in floats.
SCRIPTS_TARGETS = {t: tuple(round(p - s, 2) for p, s in zip(TARGET_TABLE[t], SCRIPTS_START, strict=True))
                   for t in TARGETS}
"""Each target's offset from the start of the reach as the authors' scripts place it: forward in arm
lengths (upper arm + forearm + hand / 2), up in heights, to the right in metres; the protocol's
positions less :data:`SCRIPTS_START`."""


def _length(name: str, value) -> float:
    """``value`` as a positive finite length (m), else ``SynergyInputError`` naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) or not (
            math.isfinite(value) and value > 0):
        raise SynergyInputError(f"{name}: expected a positive length in metres, got {value!r}")
    return float(value)


def scripts_target(target: str, arm_length: float, height: float) -> tuple[np.ndarray, float]:
    """The target offset (3,) (m: forward, up, right) of ``SCRIPTS_TARGETS`` for a subject's arm
    length and height (m), and the length (m) the scripts divide the first coordinate of the planar
    path by: the forward-vertical distance ``hypot(forward, up)``, but for ``high`` the height
    alone (what the authors' tables show: on S1-S9 High's distance is 0.64-0.77 m, their tables
    are made with ``0.35 h``, 0.57-0.68 m)."""
    if target not in SCRIPTS_TARGETS:
        raise SynergyInputError(f"target: {target!r} is not one of {', '.join(SCRIPTS_TARGETS)}")
    forward, up, right = SCRIPTS_TARGETS[target]
    offset = np.array([forward * _length("arm_length", arm_length), up * _length("height", height), right])
    return offset, float(offset[1] if target == "high" else math.hypot(offset[0], offset[1]))


def target_frame_path(path, offset=None, scale=None) -> np.ndarray:
    """The authors' planar hand path (``xData_Hand_new``, ``yData_Hand_new`` of ``Scripts/Process``,
    made by their unpublished ``NormalizePaths``) as their tables show it (exact to their five
    digits on S1-S9: docs/analysis.md). ``path`` (N, 3) in the VRProEP log world, from its start, in
    the subject's frame (forward ``-x``, up ``y``, right ``z``), is turned by the azimuth
    ``psi = atan2(right, forward)`` and the elevation ``phi = atan2(up, forward)`` of the target
    ``offset`` (3,) (m, forward, up, right; ``scripts_target``): the elevation over the forward
    component, not over the horizontal distance, as the scripts do. The first coordinate, along
    ``(cos phi cos psi, sin phi, cos phi sin psi)``, is divided by ``scale`` (m); the second, along
    ``(-sin phi cos psi, cos phi, -sin phi sin psi)``, stays in metres. ``offset`` ``None``: the
    reach's own end stands in for the target; ``scale`` ``None``: ``hypot(forward, up)`` of the
    offset. (N, 2)."""
    p = _array("path", path, (2,), min_len=2)
    if p.shape[1] != 3:
        raise SynergyInputError(f"path: expected (N, 3) positions, got shape {p.shape}")
    frame = np.array([FORWARD, UP, RIGHT])
    d = (p - p[0]) @ frame.T
    if offset is None:
        offset = d[-1]
    o = _array("offset", offset, (1,))
    if o.shape != (3,):
        raise SynergyInputError(f"offset: expected a 3-D offset (forward, up, right), got shape {o.shape}")
    if scale is None:
        scale = math.hypot(o[0], o[1])
        if scale <= 1e-9 * max(float(np.abs(p).max()), 1.0):
            raise SynergyInputError("path: start and end of the reach coincide, cannot normalise")
    else:
        scale = _length("scale", scale)
    psi, phi = math.atan2(o[2], o[0]), math.atan2(o[1], o[0])
    along = np.array([math.cos(phi) * math.cos(psi), math.sin(phi), math.cos(phi) * math.sin(psi)])
    across = np.array([-math.sin(phi) * math.cos(psi), math.cos(phi), -math.sin(phi) * math.sin(psi)])
    return np.column_stack([d @ along / scale, d @ across])


def pad_paths(paths) -> np.ndarray:
    """Paths of different lengths (a sequence of (n_k, d) arrays) on one sample axis, as the authors'
    scripts put a cell's trials: each padded with its last sample to the longest. (K, n, d)."""
    arrays = [_array("paths", p, (2,)) for p in paths]
    if not arrays:
        raise SynergyInputError("paths: no paths given")
    if len({a.shape[1] for a in arrays}) > 1:
        raise SynergyInputError(f"paths: coordinates differ: {sorted({a.shape[1] for a in arrays})}")
    out = np.empty((len(arrays), max(a.shape[0] for a in arrays), arrays[0].shape[1]))
    for k, a in enumerate(arrays):
        out[k, :a.shape[0]] = a
        out[k, a.shape[0]:] = a[-1]
    return out


def path_variability_xy(paths) -> float:
    """``sigma_mu`` as the authors compute it (``StatsAnalysis/GenerateTables.m`` on the standard
    deviations of ``AnalyseNormalisedPaths.m`` / ``CalculateSEMeanRelationship.m``): the cell's
    paths (a sequence of (n_k, d >= 2) arrays, raw samples, any lengths) padded with their last
    sample (``pad_paths``), the standard deviation across paths (ddof=1) at each sample of each of
    the first two coordinates, its mean over samples, and the norm of the two means:
    ``hypot(mean_n sd_x(n), mean_n sd_y(n))``. Units of the paths."""
    p = pad_paths(paths)
    if p.shape[0] < 2:
        raise SynergyInputError(f"paths: path variability needs at least 2 paths, got {p.shape[0]}")
    if p.shape[2] < 2:
        raise SynergyInputError(f"paths: the 2-D variability needs 2 coordinates, got {p.shape[2]}")
    sd = p[:, :, :2].std(axis=0, ddof=1).mean(axis=0)
    return float(np.hypot(sd[0], sd[1]))


def path_difference_xy(path_a, path_b) -> float:
    """``Delta_mu`` of one iteration as the authors compute it
    (``Scripts/Process/CalculateDifferencePerIteration.m``): over the samples of ``path_b`` (the
    prosthetic trial), ``path_a`` (the AB trial) padded with its last sample or cut to that length,
    the sum of the absolute differences of the first coordinate, ``sum_n |x_a - x_b|``. The script
    writes ``norm(sum_x, sum_y)``, but MATLAB's ``norm(v, p)`` of a scalar ``v`` is ``|v|`` whatever
    the ``p``: the y sum drops out (the authors' tables agree, docs/analysis.md). Paths (n_a, d),
    (n_b, d), d >= 2."""
    a = _array("path_a", path_a, (2,))
    b = _array("path_b", path_b, (2,))
    if a.shape[1] != b.shape[1] or a.shape[1] < 2:
        raise SynergyInputError(
            f"path_a, path_b: expected (n, d >= 2) paths of the same d, got {a.shape} and {b.shape}"
        )
    n, m = b.shape[0], min(a.shape[0], b.shape[0])
    d = np.empty(n)
    d[:m] = a[:m, 0] - b[:m, 0]
    d[m:] = a[-1, 0] - b[m:, 0]  # a padded with its last sample
    return float(np.abs(d).sum())


def displacement(position) -> float:
    """``phi_mu``: distance (m) between the first and last positions (N, 3) of a tracker."""
    p = _array("position", position, (2,), min_len=1)
    return float(np.linalg.norm(p[-1] - p[0]))


def completion_time(t) -> float:
    """Task time (s): last logged time minus the first (the log starts at grasp)."""
    t = _array("t", t, (1,), min_len=1)
    return float(t[-1] - t[0])


RELEASE_SPEED = 0.03
"""Hand speed (m/s) below which the hand counts as stopped for ``release_index``."""
RELEASE_RADIUS = 0.03
"""Distance (m) from the final hand position within which a stop counts as the release."""


def release_index(hand, t, stop_speed: float = RELEASE_SPEED, radius: float = RELEASE_RADIUS,
                  window: int = 3) -> int | None:
    """Sample at which the object was released, or ``None`` if no stop is found.

    The platform released the object automatically when the hand stopped inside the target
    area, then logged about 0.3 s more. The release is taken as the first sample at which the
    trailing ``window``-sample mean of the hand speed (backward differences, what the platform
    saw online) is below ``stop_speed`` while the hand is within ``radius`` of its final logged
    position (a stand-in for the unlogged target area).
    """
    h = _array("hand", hand, (2,), min_len=2)
    t = _times(t, h.shape[0])
    step = row_norms(h[1:] - h[:-1]) / (t[1:] - t[:-1])
    kernel = np.ones(window) / window
    trailing = np.convolve(step, kernel, mode="full")[: step.shape[0]]
    trailing[: window - 1] = np.inf  # incomplete windows
    near = row_norms(h[1:] - h[-1]) < radius
    hits = np.nonzero((trailing < stop_speed) & near)[0]
    return int(hits[0]) + 1 if hits.size else None


def terminal_error(end_position, target) -> float:
    """``delta``: distance (m) between a final hand position (3,) and a target position (3,)."""
    p = _array("end_position", end_position, (1,))
    q = _array("target", target, (1,))
    if p.shape != q.shape:
        raise SynergyInputError(f"end_position, target: shapes differ ({p.shape} vs {q.shape})")
    return float(np.linalg.norm(p - q))


def wrap_angle(angle) -> np.ndarray:
    """Angles (rad) wrapped to [-pi, pi)."""
    return (np.asarray(angle, dtype=np.float64) + np.pi) % (2 * np.pi) - np.pi
