"""Gerstner waves (GPU Gems 1, ch. 1, Finch 2004): the one wave evaluation of mi_gems.

Everything that needs the sea surface -- the ``gerstner`` shape, the projected grid,
the validation cases and the boat dynamics of :mod:`mi_gems.sim` -- calls the functions
of this module; there is no second copy of the formula.

Frame: the undisplaced sea is the plane z = 0 of the shape's local frame (x, y
horizontal, z up, metres, seconds).

Formulae (Finch 2004, Eq. 9 with the deep-water dispersion relation of Eq. 5)::

    k_i = 2 pi / L_i                     wavenumber
    w_i = sqrt(g k_i),  g = 9.81         deep-water dispersion
    theta_i = k_i D_i . x0 - w_i t + phi_i
    P(x0, y0, t) = ( x0 + sum Q_i A_i D_ix cos theta_i,
                     y0 + sum Q_i A_i D_iy cos theta_i,
                          sum A_i sin theta_i )

No loops (the surface does not fold over itself) iff sum_i Q_i k_i A_i <= 1.
The normal is the exact one, normalize(dP/dx0 x dP/dy0) from the closed-form partial
derivatives, including the cross terms between waves that Finch's Eq. 12 drops.

Large times: ``w_i t`` is reduced modulo 2 pi in float64 on the host
(:meth:`Waves.phase_offsets`) and only the reduced per-wave offsets enter a kernel, so
the phase stays exact at t = 1e6 s even in float32 kernels, and a new time never
recompiles a kernel (the offsets are a Dr.Jit array, not literals).

API
---
``Waves(amplitude, wavelength, direction, steepness, phase)``
    float64 numpy arrays of length N (``direction``: N x 2 unit vectors).
    Validates every value (ValueError) and clamps looping wave sets with a warning.
``Waves.generate(wave_count=45, median_wavelength=12, wind_direction=0,
direction_spread=30, amplitude_ratio=0.01, steepness=0.6, seed=0)``
    Finch's generator: wavelengths uniform in [L_med/2, 2 L_med], directions within
    +-spread of the wind (degrees), A_i = ratio * L_i, Q_i = Q / (k_i A_i N).
``waves.k``, ``waves.omega``, ``waves.speed``, ``waves.loop_sum()``, ``waves.max_height()``,
``waves.mean_square_slope()``,
``waves.rms_height()``, ``waves.height_bound(sigmas)``, ``waves.max_horizontal()``,
``waves.phase_offsets(t)``, ``waves.subset(count)`` (the ``count`` largest waves).
``Waves.from_csv(path)`` / ``waves.to_csv(path)``
    header ``amplitude,wavelength,direction_deg,steepness,phase``; a bad row raises
    :class:`WaveFileError` naming the file and line.
``displace(waves, x0, y0, t) -> (P, dP_dx0, dP_dy0)``
    numpy in, numpy out (M x 3 each, float64 evaluation).
``normal(waves, x0, y0, t) -> N``  (M x 3, unit, analytic).
``height_at(waves, x, y, t, iterations=12) -> (height, normal)``
    at WORLD-horizontal positions (x, y) of the local frame: the horizontal Gerstner
    displacement is inverted by the fixed-point iteration x0 <- (x, y) - D_xy(x0).
``jacobian(waves, x0, y0, t) -> J``
    the Jacobian determinant of the horizontal displacement (foam: J < threshold).
``waves.table(t, float_type)`` / ``displace_dr(table, x0, y0, steps=None)`` /
``normal_from_derivatives_dr(...)`` / ``jacobian_dr(...)``
    the Dr.Jit kernel form used by the plugin (one symbolic loop over the waves;
    ``steps``: the grid's anti-aliasing filter, :func:`antialias_weight_dr`).
Wind seas sampled from ocean spectra: :mod:`mi_gems.ocean.spectrum`; the ``gerstner``
shape's parameter table: :mod:`mi_gems.ocean.params`.

The ``gerstner`` shape exposes its wave set as ``shape.waves`` and its rigid placement as
``shape.to_world_matrix`` (4x4 numpy); ``shape.height_at_world(x, y)`` answers in world
coordinates for a sea whose local z is world z.
"""
from __future__ import annotations

import csv
import math
import os
import warnings
from dataclasses import dataclass

import numpy as np

__all__ = ["G", "Waves", "WaveFileError", "WaveTable", "displace", "normal", "jacobian",
           "height_at", "displace_dr", "antialias_weight_dr", "filtered_slope_variance_dr",
           "jacobian_dr",
           "normal_from_derivatives_dr", "CSV_COLUMNS"]

G = 9.81  #: gravitational acceleration (m/s^2) of the dispersion relation
CSV_COLUMNS = ("amplitude", "wavelength", "direction_deg", "steepness", "phase")
_TWO_PI = 2.0 * math.pi


class WaveFileError(ValueError):
    """A malformed wave CSV file; the message names the file and the line."""


def _arr(x, name, n=None):
    a = np.atleast_1d(np.asarray(x, dtype=np.float64))
    if a.ndim != 1:
        raise ValueError(f"Waves: {name} must be a 1-D array")
    if n is not None and a.shape[0] != n:
        raise ValueError(f"Waves: {name} has {a.shape[0]} entries, expected {n}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"Waves: {name} contains NaN or Inf")
    return a


@dataclass(frozen=True)
class WaveTable:
    """Per-frame Dr.Jit arrays of a wave set (see :meth:`Waves.table`)."""
    n: int
    kx: object      # k_i D_ix
    ky: object      # k_i D_iy
    qax: object     # Q_i A_i D_ix
    qay: object     # Q_i A_i D_iy
    amp: object     # A_i
    offset: object  # (phi_i - w_i t) mod 2 pi, reduced in float64 on the host


class Waves:
    """A set of N Gerstner waves (float64 numpy arrays)."""

    def __init__(self, amplitude, wavelength, direction, steepness, phase=None, *,
                 clamp: bool = True, source: str = "Waves"):
        self.amplitude = _arr(amplitude, "amplitude")
        n = self.amplitude.shape[0]
        if n == 0:
            raise ValueError("Waves: at least one wave is needed")
        self.wavelength = _arr(wavelength, "wavelength", n)
        d = np.asarray(direction, dtype=np.float64).reshape(n, 2)
        if not np.all(np.isfinite(d)):
            raise ValueError("Waves: direction contains NaN or Inf")
        length = np.linalg.norm(d, axis=1)
        if np.any(length < 1e-12):
            raise ValueError("Waves: a direction vector has zero length")
        self.direction = d / length[:, None]
        self.steepness = _arr(steepness, "steepness", n)
        self.phase = np.zeros(n) if phase is None else _arr(phase, "phase", n)
        if np.any(self.amplitude < 0):
            raise ValueError("Waves: amplitude must be >= 0")
        if np.any(self.wavelength <= 0):
            raise ValueError("Waves: wavelength must be > 0")
        if np.any(self.steepness < 0):
            raise ValueError("Waves: steepness must be >= 0")
        self.clamped = False
        s = self.loop_sum()
        if s > 1.0 + 1e-12:
            if not clamp:
                raise ValueError(f"Waves: sum Q_i k_i A_i = {s:.4g} > 1, the surface loops")
            # no-loop clamp: scale every Q_i by the same factor so that sum Q_i k_i A_i = 1
            self.steepness = self.steepness / s
            self.clamped = True
            warnings.warn(f"{source}: sum of Q_i k_i A_i = {s:.4g} > 1 would make the "
                          f"surface loop; steepness scaled by {1.0 / s:.4g}", RuntimeWarning,
                          stacklevel=2)

    # derived quantities ------------------------------------------------------------
    def __len__(self) -> int:
        return int(self.amplitude.shape[0])

    @property
    def k(self) -> np.ndarray:
        """Wavenumbers k_i = 2 pi / L_i (rad/m)."""
        return _TWO_PI / self.wavelength

    @property
    def omega(self) -> np.ndarray:
        """Angular frequencies from deep-water dispersion, w_i = sqrt(g k_i) (Finch Eq. 5)."""
        return np.sqrt(G * self.k)

    @property
    def speed(self) -> np.ndarray:
        """Phase speeds c_i = w_i / k_i (m/s)."""
        return self.omega / self.k

    def mean_square_slope(self) -> float:
        """sum_i (A_i k_i)^2 / 2: the slope variance the waves carry (both axes)."""
        return float(np.sum(0.5 * (self.amplitude * self.k) ** 2))

    def loop_sum(self) -> float:
        """sum_i Q_i k_i A_i; <= 1 means the surface never loops."""
        return float(np.sum(self.steepness * self.k * self.amplitude))

    def max_height(self) -> float:
        """Bound on |z|: sum A_i."""
        return float(np.sum(self.amplitude))

    def rms_height(self) -> float:
        """RMS height sqrt(sum A_i^2 / 2) of the sum (random phases)."""
        return float(np.sqrt(0.5 * np.sum(self.amplitude ** 2)))

    def height_bound(self, sigmas: float = 0.0) -> float:
        """Bound on |z| for the projected grid: sum A_i (exact) if ``sigmas`` is 0, else
        min(sum A_i, sigmas * rms_height) (a crest above it may be clipped at the screen
        edge; 4 sigma is exceeded at about 1e-4 of the surface)."""
        exact = self.max_height()
        return exact if sigmas <= 0 else min(exact, float(sigmas) * self.rms_height())

    def max_horizontal(self) -> float:
        """Bound on the horizontal displacement: sum Q_i A_i."""
        return float(np.sum(self.steepness * self.amplitude))

    def phase_offsets(self, t: float) -> np.ndarray:
        """(phi_i - w_i t) mod 2 pi in float64: the only place time enters."""
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f"Waves: time = {t} must be finite")
        wt = np.fmod(self.omega * t, _TWO_PI)          # exact reduction in float64
        return np.mod(self.phase - wt, _TWO_PI)

    def subset(self, count: int) -> "Waves":
        """The ``count`` largest waves (by amplitude), e.g. for a wave-count sweep."""
        idx = np.argsort(-self.amplitude, kind="stable")[:max(1, int(count))]
        return Waves(self.amplitude[idx], self.wavelength[idx], self.direction[idx],
                     self.steepness[idx], self.phase[idx])

    # construction ------------------------------------------------------------------
    @classmethod
    def generate(cls, wave_count: int = 45, median_wavelength: float = 12.0,
                 wind_direction: float = 0.0, direction_spread: float = 30.0,
                 amplitude_ratio: float = 0.01, steepness: float = 0.6,
                 seed: int = 0) -> "Waves":
        """Finch's wave generator (GPU Gems 1 ch. 1, sec. 1.2.4).

        Wavelengths uniform in [L_med/2, 2 L_med]; A_i = amplitude_ratio * L_i; directions
        uniform within +-direction_spread degrees of wind_direction (angle from +x towards
        +y); random phases; Q_i = Q / (k_i A_i N) so that sum Q_i k_i A_i = Q <= 1.
        """
        n = int(wave_count)
        if n < 1:
            raise ValueError("Waves.generate: wave_count must be >= 1")
        for name, v, lo, hi in (("median_wavelength", median_wavelength, 1e-6, None),
                                ("amplitude_ratio", amplitude_ratio, 0.0, None),
                                ("steepness", steepness, 0.0, 1.0),
                                ("direction_spread", direction_spread, 0.0, 180.0),
                                ("wind_direction", wind_direction, None, None)):
            v = float(v)
            if not math.isfinite(v) or (lo is not None and v < lo) or (hi is not None and v > hi):
                raise ValueError(f"Waves.generate: {name} = {v} is out of range")
        rng = np.random.default_rng(int(seed))
        lam = median_wavelength * rng.uniform(0.5, 2.0, n)
        ang = np.radians(wind_direction + rng.uniform(-direction_spread, direction_spread, n))
        amp = amplitude_ratio * lam
        phase = rng.uniform(0.0, _TWO_PI, n)
        k = _TWO_PI / lam
        ka = k * amp
        q = np.where(ka > 0, steepness / np.maximum(ka * n, 1e-300), 0.0)
        return cls(amp, lam, np.stack([np.cos(ang), np.sin(ang)], axis=1), q, phase)

    @classmethod
    def from_csv(cls, path) -> "Waves":
        """Read ``amplitude,wavelength,direction_deg,steepness,phase`` rows (header first).

        Empty lines and lines starting with ``#`` are skipped.  A malformed row raises
        :class:`WaveFileError` naming the file and the line; a looping set is clamped
        with a warning.
        """
        path = os.fspath(path)
        if not os.path.isfile(path):
            raise WaveFileError(f"{path}: no such wave file")
        rows = []
        header = None
        with open(path, newline="") as f:
            for lineno, row in enumerate(csv.reader(f), start=1):
                if not row or all(not c.strip() for c in row) or row[0].lstrip().startswith("#"):
                    continue
                cells = [c.strip() for c in row]
                if header is None:
                    header = [c.lower() for c in cells]
                    if tuple(header) != CSV_COLUMNS:
                        raise WaveFileError(f"{path}, line {lineno}: header must be "
                                            f"'{','.join(CSV_COLUMNS)}', got '{','.join(cells)}'")
                    continue
                if len(cells) != len(CSV_COLUMNS):
                    raise WaveFileError(f"{path}, line {lineno}: expected {len(CSV_COLUMNS)} "
                                        f"values, got {len(cells)}")
                try:
                    vals = [float(c) for c in cells]
                except ValueError:
                    raise WaveFileError(f"{path}, line {lineno}: not a number in "
                                        f"'{','.join(cells)}'") from None
                a, lam, deg, q, ph = vals
                problem = None
                if not all(math.isfinite(v) for v in vals):
                    problem = "NaN or Inf"
                elif a < 0:
                    problem = f"amplitude = {a:g} must be >= 0"
                elif lam <= 0:
                    problem = f"wavelength = {lam:g} must be > 0"
                elif q < 0:
                    problem = f"steepness = {q:g} must be >= 0"
                if problem:
                    raise WaveFileError(f"{path}, line {lineno}: {problem}")
                rows.append(vals)
        if header is None or not rows:
            raise WaveFileError(f"{path}: no waves (header and at least one row needed)")
        r = np.array(rows, dtype=np.float64)
        ang = np.radians(r[:, 2])
        return cls(r[:, 0], r[:, 1], np.stack([np.cos(ang), np.sin(ang)], axis=1), r[:, 3],
                   r[:, 4], source=path)

    def to_csv(self, path) -> str:
        """Write the waves as CSV (atomically)."""
        from mi_gems.io import atomic_path
        path = os.fspath(path)
        deg = np.degrees(np.arctan2(self.direction[:, 1], self.direction[:, 0]))
        with atomic_path(path) as tmp:
            with open(tmp, "w", newline="") as f:
                f.write(",".join(CSV_COLUMNS) + "\n")
                for row in zip(self.amplitude, self.wavelength, deg, self.steepness, self.phase):
                    f.write(",".join(repr(float(v)) for v in row) + "\n")
        return path

    # kernel form -------------------------------------------------------------------
    def table(self, t: float, float_type=None) -> WaveTable:
        """Dr.Jit arrays of this wave set at time ``t`` (``float_type``: mi.Float default).

        The arrays are evaluated memory, so kernels gather from them: a new time or a new
        wave set of the same size reuses the compiled kernel.
        """
        import drjit as dr
        if float_type is None:
            import mitsuba as mi
            float_type = mi.Float
        k = self.k
        qa = self.steepness * self.amplitude
        def mk(a):
            v = float_type(np.ascontiguousarray(a, dtype=np.float64))
            dr.make_opaque(v)
            return v
        return WaveTable(len(self), mk(k * self.direction[:, 0]), mk(k * self.direction[:, 1]),
                         mk(qa * self.direction[:, 0]), mk(qa * self.direction[:, 1]),
                         mk(self.amplitude), mk(self.phase_offsets(t)))


# --------------------------------------------------------------------------------------
# The Gerstner sum, once (Dr.Jit, any float type / backend)
# --------------------------------------------------------------------------------------
def antialias_weight_dr(kx, ky, steps):
    """Per-wave fade of the grid's anti-aliasing filter (1 when ``steps`` is None).

    ``steps`` = (sux, suy, svx, svy): the base-plane step vectors between neighbouring
    grid vertices along the two grid directions.  A wave whose phase advances
    m = max(|k . s_u|, |k . s_v|) per step is kept whole for m <= pi/2 (four vertices per
    wavelength), removed for m >= pi (the Nyquist limit: the grid cannot carry it, its
    samples would alias into spikes) and faded by a smoothstep in between.
    """
    import drjit as dr
    if steps is None:
        return 1.0
    sux, suy, svx, svy = steps
    m = dr.maximum(dr.abs(dr.fma(kx, sux, ky * suy)), dr.abs(dr.fma(kx, svx, ky * svy)))
    t = dr.clip((dr.pi - m) * (2.0 / dr.pi), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def displace_dr(table: WaveTable, x0, y0, steps=None):
    """Gerstner displacement and its partial derivatives at base-plane points (x0, y0).

    Returns (px, py, pz, sxx, sxy, syy, zx, zy), Dr.Jit arrays of the type of ``x0``::

        P      = (x0 + px, y0 + py, pz)                                   (Finch Eq. 9)
        dP/dx0 = (1 - sxx, -sxy, zx),   dP/dy0 = (-sxy, 1 - syy, zy)
        sxx = sum Q A k Dx^2 sin(theta), sxy = sum Q A k Dx Dy sin(theta),
        syy = sum Q A k Dy^2 sin(theta), zx = sum A k Dx cos(theta), zy = sum A k Dy cos(theta)

    ``steps``: optional per-point grid step vectors; each wave's A_i (and Q_i A_i) is then
    scaled by :func:`antialias_weight_dr` (the weight is treated as locally constant in
    the derivatives).  One symbolic loop over the waves: the kernel does not depend on
    the wave values.
    """
    import drjit as dr
    F = type(x0)
    UI = dr.uint32_array_t(F)
    w = max(dr.width(x0), dr.width(y0))
    x0 = F(x0)
    y0 = F(y0)
    z = dr.zeros(F, w)
    i = dr.zeros(UI, w)
    n = table.n

    def cond(i, *_):
        return i < n

    def body(i, px, py, pz, sxx, sxy, syy, zx, zy):
        kx = dr.gather(F, table.kx, i)
        ky = dr.gather(F, table.ky, i)
        qax = dr.gather(F, table.qax, i)
        qay = dr.gather(F, table.qay, i)
        a = dr.gather(F, table.amp, i)
        if steps is not None:
            fade = antialias_weight_dr(kx, ky, steps)
            qax, qay, a = qax * fade, qay * fade, a * fade
        theta = dr.fma(kx, x0, dr.fma(ky, y0, dr.gather(F, table.offset, i)))  # theta_i
        s, c = dr.sincos(theta)
        px = dr.fma(qax, c, px)                 # sum Q_i A_i D_ix cos
        py = dr.fma(qay, c, py)
        pz = dr.fma(a, s, pz)                   # sum A_i sin
        sxx = dr.fma(qax * kx, s, sxx)          # d/dx0 of the x displacement (negated)
        sxy = dr.fma(qax * ky, s, sxy)
        syy = dr.fma(qay * ky, s, syy)
        zx = dr.fma(a * kx, c, zx)              # d/dx0 of the height
        zy = dr.fma(a * ky, c, zy)
        return i + 1, px, py, pz, sxx, sxy, syy, zx, zy

    out = dr.while_loop((i, z, dr.zeros(F, w), dr.zeros(F, w), dr.zeros(F, w),
                         dr.zeros(F, w), dr.zeros(F, w), dr.zeros(F, w), dr.zeros(F, w)),
                        cond, body, labels=("i", "px", "py", "pz", "sxx", "sxy", "syy",
                                            "zx", "zy"))
    return out[1:]


def filtered_slope_variance_dr(table: WaveTable, steps):
    """Mean square slope the anti-aliasing filter removes at each point:
    sum_i (1 - w_i^2) (A_i k_i)^2 / 2, w_i = :func:`antialias_weight_dr` (a sinusoid of
    amplitude A and wavenumber k has slope variance (A k)^2 / 2).  What the surface's
    shading roughness must carry so that filtered waves still scatter the light."""
    import drjit as dr
    F = type(steps[0])
    UI = dr.uint32_array_t(F)
    w = dr.width(steps[0])
    n = table.n

    def body(i, acc):
        kx = dr.gather(F, table.kx, i)
        ky = dr.gather(F, table.ky, i)
        a = dr.gather(F, table.amp, i)
        fade = antialias_weight_dr(kx, ky, steps)
        ak2 = a * a * dr.fma(kx, kx, ky * ky)
        return i + 1, dr.fma(0.5 * ak2, 1.0 - fade * fade, acc)

    return dr.while_loop((dr.zeros(UI, w), dr.zeros(F, w)), lambda i, acc: i < n, body,
                         labels=("i", "mss"))[1]


def jacobian_dr(sxx, sxy, syy):
    """Jacobian determinant of the horizontal Gerstner map (x0, y0) -> (x, y):
    J = (1 - sxx)(1 - syy) - sxy^2 (Tessendorf 2001 sec. 4.6 with his lambda in Q_i).
    J = 1 on a flat sea, J < 1 where crests compress the surface, J <= 0 where it folds."""
    return (1.0 - sxx) * (1.0 - syy) - sxy * sxy


def normal_from_derivatives_dr(sxx, sxy, syy, zx, zy):
    """normalize(dP/dx0 x dP/dy0) from the sums of :func:`displace_dr` (exact normal).

    With the tangents Tx = (1 - sxx, -sxy, zx) and Ty = (-sxy, 1 - syy, zy) the normal
    is Tx x Ty, cross terms between waves included (unlike Finch's Eq. 12).
    At a cusp (sum Q k A = 1 on a crest) both tangents degenerate; the limit normal
    there is vertical and is returned instead of NaN.
    """
    import drjit as dr
    ax, ay, az = 1.0 - sxx, -sxy, zx          # Tx
    bx, by, bz = -sxy, 1.0 - syy, zy          # Ty
    nx = ay * bz - az * by
    ny = az * bx - ax * bz
    nz = ax * by - ay * bx
    len2 = dr.fma(nx, nx, dr.fma(ny, ny, nz * nz))
    ok = len2 > 1e-20
    inv = dr.select(ok, dr.rsqrt(dr.select(ok, len2, 1.0)), 0.0)
    nx = dr.select(ok, nx * inv, 0.0)
    ny = dr.select(ok, ny * inv, 0.0)
    nz = dr.select(ok, nz * inv, 1.0)
    # a folded-over surface (only reachable past the clamp) would point down: keep it up
    flip = nz < 0
    return (dr.select(flip, -nx, nx), dr.select(flip, -ny, ny), dr.select(flip, -nz, nz))


# --------------------------------------------------------------------------------------
# numpy front-ends (float64 evaluation through the same Dr.Jit function)
# --------------------------------------------------------------------------------------
def _f64_type():
    import drjit as dr
    import mitsuba as mi
    return dr.detached_t(dr.float64_array_t(mi.Float))


def _points(x0, y0):
    x = np.asarray(x0, dtype=np.float64)
    y = np.asarray(y0, dtype=np.float64)
    x, y = np.broadcast_arrays(x, y)
    shape = x.shape
    x = np.ascontiguousarray(x.reshape(-1))
    y = np.ascontiguousarray(y.reshape(-1))
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise ValueError("waves: positions contain NaN or Inf")
    return x, y, shape


def _eval(waves: Waves, x, y, t):
    F = _f64_type()
    table = waves.table(t, F)
    res = displace_dr(table, F(x), F(y))
    n = normal_from_derivatives_dr(*res[3:])
    import drjit as dr
    dr.eval(*res, *n)
    return [np.array(r, dtype=np.float64) for r in res], [np.array(c, dtype=np.float64) for c in n]


def displace(waves: Waves, x0, y0, t: float):
    """P, dP/dx0, dP/dy0 (each ``shape + (3,)``) at base-plane points (x0, y0), time t."""
    x, y, shape = _points(x0, y0)
    (px, py, pz, sxx, sxy, syy, zx, zy), _ = _eval(waves, x, y, t)
    P = np.stack([x + px, y + py, pz], axis=-1)
    dPdx = np.stack([1.0 - sxx, -sxy, zx], axis=-1)
    dPdy = np.stack([-sxy, 1.0 - syy, zy], axis=-1)
    return (P.reshape(shape + (3,)), dPdx.reshape(shape + (3,)), dPdy.reshape(shape + (3,)))


def jacobian(waves: Waves, x0, y0, t: float) -> np.ndarray:
    """J(x0, y0, t) of :func:`jacobian_dr` (numpy in, numpy out, float64)."""
    x, y, shape = _points(x0, y0)
    (_, _, _, sxx, sxy, syy, _, _), _ = _eval(waves, x, y, t)
    return ((1.0 - sxx) * (1.0 - syy) - sxy * sxy).reshape(shape)


def normal(waves: Waves, x0, y0, t: float) -> np.ndarray:
    """Exact unit normal normalize(dP/dx0 x dP/dy0) at base-plane points (x0, y0)."""
    x, y, shape = _points(x0, y0)
    _, n = _eval(waves, x, y, t)
    return np.stack(n, axis=-1).reshape(shape + (3,))


def height_at(waves: Waves, x, y, t: float, iterations: int = 12, return_base: bool = False):
    """Surface height and normal at horizontal positions (x, y) of the displaced surface.

    The Gerstner surface moves points horizontally, so the height above (x, y) is
    P_z(x0, y0) at the base point whose displaced position lies over (x, y).  It is
    found by the fixed-point iteration x0 <- (x, y) - D_xy(x0, t), which contracts since
    sum Q_i k_i A_i <= 1 (the Jacobian of D_xy has norm <= that sum).  Returns
    (height, normal) with shapes ``shape`` and ``shape + (3,)``; with ``return_base``
    also the base points (x0, y0) and the remaining horizontal residual (metres).
    """
    import drjit as dr
    xw, yw, shape = _points(x, y)
    iterations = int(iterations)
    if iterations < 0:
        raise ValueError("height_at: iterations must be >= 0")
    F = _f64_type()
    table = waves.table(t, F)
    X, Y = F(xw), F(yw)
    bx, by = F(xw), F(yw)
    for _ in range(iterations):        # fixed, small number of vectorised passes
        px, py = displace_dr(table, bx, by)[:2]
        bx, by = X - px, Y - py
        dr.eval(bx, by)
    res = displace_dr(table, bx, by)
    nrm = normal_from_derivatives_dr(*res[3:])
    dr.eval(*res, *nrm)
    h = np.array(res[2], dtype=np.float64).reshape(shape)
    nn = np.stack([np.array(c, dtype=np.float64) for c in nrm], axis=-1).reshape(shape + (3,))
    if not return_base:
        return h, nn
    b0 = np.array(bx, dtype=np.float64)
    b1 = np.array(by, dtype=np.float64)
    resid = np.hypot(b0 + np.array(res[0]) - xw, b1 + np.array(res[1]) - yw)
    return h, nn, (b0.reshape(shape), b1.reshape(shape)), resid.reshape(shape)
