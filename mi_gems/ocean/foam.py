"""Foam on the Gerstner sea: where the surface folds or nearly folds, accumulated over time.

Source (Tessendorf 2001, sec. 4.6): the Jacobian determinant of the horizontal Gerstner
map, J = (1 - sxx)(1 - syy) - sxy^2 (:func:`mi_gems.ocean.waves.jacobian_dr`, the same
wave sum as the shape's), is 1 on a flat sea and drops towards 0 where crests compress
the surface; foam is made where J < ``coverage``.

Accumulation (Crest's foam simulation, the talk's render-to-texture with additive
blending), per step of dt seconds::

    foam <- foam * max(0, 1 - fade dt) + rate dt saturate(coverage - J)        (1)

clamped to [0, 1].  Crest's defaults are fade = 0.8 /s, rate = 5 /s (5 x strength 1),
coverage = 0.8, 30 steps per second; ours are the same but for rate = 60 /s (the J of
45 random-phase waves rarely drops as low as an FFT sea's) and 15 steps per second:
with them the whitecap fraction (foam > 0.5) of a 10 m/s Pierson-Moskowitz sea is
0.70 % (3 seeds x 3 times, 256 m patch), against Monahan & O'Muircheartaigh's 0.99 %
(that one wind speed is the calibration; the case ``ocean_foam`` reports 4 ... 20 m/s:
0.15 ... 0.72 x Monahan's, lowest at both ends; `mi-gems validate --case ocean_foam`).

Storage: a ``resolution`` x ``resolution`` texture over a square patch of the sea's
*base plane* (x0, y0): the Gerstner surface is a Lagrangian description (a water particle
keeps its (x0, y0) and orbits around it), so a texel follows its water particle and the
foam is advected with the surface for free.  Steps lie on a global lattice of times k dt,
so the foam at time t does not depend on how the time was reached (up to what has
faded: a fresh start at t - ``warmup`` keeps (1 - fade dt)^(warmup / dt) of the history).

Drawn: the opacity smoothstep(0.2, 0.8, foam) (:func:`opacity_dr`).  Outside the patch,
and as the patch border is approached, the foam of a point is the
steady state of (1) under its current source, saturate(rate / fade (coverage - J)): the
same mean in the unsaturated regime, without the trail a crest leaves behind.

Wake: :meth:`FoamField.deposit` splats foam at base-plane points (Gaussian footprint);
:func:`wake_points` gives the waterline of a hull and its speed relative to the water.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..jitutil import to_jit
from .waves import Waves, displace_dr, jacobian_dr

__all__ = ["FoamParams", "FoamField", "steady_foam_dr", "opacity_dr", "decay_factor",
           "wake_points", "monahan_coverage"]


def monahan_coverage(wind_speed):
    """Whitecap coverage fraction W = 3.84e-6 U^3.41 (Monahan & O'Muircheartaigh 1980,
    U at 10 m, m/s)."""
    return 3.84e-6 * np.asarray(wind_speed, np.float64) ** 3.41


def decay_factor(fade: float, dt: float) -> float:
    """The per-step decay max(0, 1 - fade dt) of (1)."""
    return max(0.0, 1.0 - float(fade) * float(dt))


@dataclass
class FoamParams:
    coverage: float = 0.8        # J threshold below which foam is made
    rate: float = 60.0           # foam made per second per unit of (coverage - J)
    fade: float = 0.8            # 1/s
    dt: float = 1.0 / 15.0       # step of the lattice, s
    warmup: float = 4.0          # seconds simulated before the first frame
    size: float = 256.0          # side of the patch, metres
    resolution: int = 256        # texels per side
    center: tuple = (0.0, 0.0)   # patch centre in the base plane
    border: float = 0.15         # fraction of the half-size over which the patch blends out
    opacity_lo: float = 0.2      # foam -> drawn opacity: smoothstep(lo, hi, foam)
    opacity_hi: float = 0.8

    def validate(self, who: str = "foam"):
        for name, lo, hi in (("coverage", -10.0, 10.0), ("rate", 0.0, 1e4), ("fade", 0.0, 1e3),
                             ("dt", 1e-4, 10.0), ("warmup", 0.0, 1e5), ("size", 1e-2, 1e6),
                             ("border", 0.0, 1.0)):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"{who}: {name} = {v:g} is out of range [{lo:g}, {hi:g}]")
        if not 0.0 <= self.opacity_lo < self.opacity_hi <= 1.0:
            raise ValueError(f"{who}: opacity_lo, opacity_hi = {self.opacity_lo:g}, "
                             f"{self.opacity_hi:g} must satisfy 0 <= lo < hi <= 1")
        if not 2 <= int(self.resolution) <= 8192:
            raise ValueError(f"{who}: resolution = {self.resolution} is out of range [2, 8192]")


def steady_foam_dr(J, p: FoamParams):
    """saturate(rate / fade (coverage - J)): the foam a constant source settles to."""
    import drjit as dr
    k = p.rate / max(p.fade, 1e-6)
    return dr.clip(k * (p.coverage - J), 0.0, 1.0)


def opacity_dr(foam, p: FoamParams):
    """The drawn opacity of a foam value: smoothstep(opacity_lo, opacity_hi, foam) -- crisp
    whitecaps instead of a haze of faint foam; opacity > 1/2 exactly where foam > 1/2 for
    the default (0.2, 0.8), so the whitecap fraction is the same on either scale."""
    import drjit as dr
    t = dr.clip((foam - p.opacity_lo) / (p.opacity_hi - p.opacity_lo), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


class FoamField:
    """Foam texture over a base-plane patch, stepped by (1).  ``state`` is an mi.Float of
    resolution^2 texels (row-major, row j = y0, column i = x0)."""

    def __init__(self, waves: Waves, params: FoamParams | None = None):
        import drjit as dr
        import mitsuba as mi
        self.p = params or FoamParams()
        self.p.validate()
        self.waves = waves
        n = int(self.p.resolution)
        self.n = n
        self.texel = self.p.size / n
        c = (np.arange(n) + 0.5) * self.texel - 0.5 * self.p.size
        X, Y = np.meshgrid(c + self.p.center[0], c + self.p.center[1])
        self.x0, self.y0 = to_jit(X, mi.Float), to_jit(Y, mi.Float)
        self.state = dr.zeros(mi.Float, n * n)
        dr.make_opaque(self.state)
        self.step_index = None             # lattice index k of the state (time k dt)
        self.external = False              # stepped by a sequence track, not by the shape
        self._fade = mi.Float(0.0)
        self._gain = mi.Float(0.0)

    # -- the law (1) -------------------------------------------------------------------
    def source(self, t: float):
        """saturate(coverage - J) at every texel at time t."""
        import drjit as dr
        table = self.waves.table(t)
        _, _, _, sxx, sxy, syy, _, _ = displace_dr(table, self.x0, self.y0)
        return dr.clip(self.p.coverage - jacobian_dr(sxx, sxy, syy), 0.0, 1.0)

    def step(self, t: float, dt: float | None = None):
        """One step of (1) ending at time t (source evaluated at t)."""
        import drjit as dr
        dt = self.p.dt if dt is None else float(dt)
        if not (math.isfinite(dt) and dt >= 0):
            raise ValueError(f"foam: dt = {dt} must be finite and >= 0")
        # decay and gain as opaque literals: a new dt never recompiles the kernel
        self._fade = type(self._fade)(decay_factor(self.p.fade, dt))
        self._gain = type(self._gain)(self.p.rate * dt)
        dr.make_opaque(self._fade, self._gain)
        self.state = dr.clip(self.state * self._fade + self._gain * self.source(t), 0.0, 1.0)
        dr.eval(self.state)

    def reset(self):
        import drjit as dr
        import mitsuba as mi
        self.state = dr.zeros(mi.Float, self.n * self.n)
        dr.make_opaque(self.state)
        self.step_index = None

    def advance_to(self, t: float):
        """Step on the lattice k dt up to time t: from the current state when it is less
        than ``warmup`` behind, else from zero foam at t - warmup."""
        dt = self.p.dt
        k_end = int(math.floor(t / dt + 1e-9))
        k_warm = int(math.ceil(self.p.warmup / dt))
        if self.step_index is None or k_end < self.step_index or \
                k_end - self.step_index > k_warm:
            self.reset()
            self.step_index = k_end - k_warm
        for k in range(self.step_index + 1, k_end + 1):
            self.step(k * dt, dt)
        self.step_index = k_end

    # -- wake --------------------------------------------------------------------------
    def deposit(self, x0, y0, amount, radius: float):
        """Add foam ``amount`` (per point) with a Gaussian footprint of std ``radius`` m
        (truncated at 3 radius) around base-plane points (x0, y0); clamps to 1."""
        import drjit as dr
        import mitsuba as mi
        x0 = np.atleast_1d(np.asarray(x0, np.float64))
        y0 = np.atleast_1d(np.asarray(y0, np.float64))
        amount = np.broadcast_to(np.asarray(amount, np.float64), x0.shape)
        r = max(float(radius), 0.5 * self.texel)
        h = int(math.ceil(3.0 * r / self.texel))
        o = np.arange(-h, h + 1)
        oi, oj = [a.reshape(-1) for a in np.meshgrid(o, o)]
        org = np.array(self.p.center) - 0.5 * self.p.size
        ci = np.floor((x0 - org[0]) / self.texel).astype(np.int64)
        cj = np.floor((y0 - org[1]) / self.texel).astype(np.int64)
        I = ci[:, None] + oi[None, :]
        Jj = cj[:, None] + oj[None, :]
        tx = org[0] + (I + 0.5) * self.texel
        ty = org[1] + (Jj + 0.5) * self.texel
        wgt = np.exp(-0.5 * ((tx - x0[:, None]) ** 2 + (ty - y0[:, None]) ** 2) / (r * r))
        wgt = wgt / np.maximum(wgt.sum(axis=1, keepdims=True), 1e-12) * \
            (2.0 * math.pi * r * r / self.texel ** 2)        # peak ~ amount at the centre
        ok = (I >= 0) & (I < self.n) & (Jj >= 0) & (Jj < self.n)
        idx = (Jj * self.n + I)[ok]
        val = (wgt * amount[:, None])[ok]
        if idx.size == 0:
            return
        add = dr.zeros(mi.Float, self.n * self.n)
        dr.scatter_add(add, to_jit(val, mi.Float), to_jit(idx, mi.UInt32))
        self.state = dr.clip(self.state + add, 0.0, 1.0)
        dr.eval(self.state)

    # -- lookups -----------------------------------------------------------------------
    def lookup_dr(self, x0, y0):
        """(foam, inside) at base-plane points: bilinear texel lookup, and the blend weight
        of the patch (1 inside, smoothly 0 over the outer ``border`` of the half-size)."""
        import drjit as dr
        import mitsuba as mi
        n = self.n
        org_x = self.p.center[0] - 0.5 * self.p.size
        org_y = self.p.center[1] - 0.5 * self.p.size
        u = (x0 - org_x) / self.texel - 0.5
        v = (y0 - org_y) / self.texel - 0.5
        u = dr.clip(u, 0.0, n - 1.0)
        v = dr.clip(v, 0.0, n - 1.0)
        i0 = mi.UInt32(dr.minimum(dr.floor(u), n - 2.0))
        j0 = mi.UInt32(dr.minimum(dr.floor(v), n - 2.0))
        fu = u - mi.Float(i0)
        fv = v - mi.Float(j0)
        base = j0 * n + i0
        f00 = dr.gather(mi.Float, self.state, base)
        f10 = dr.gather(mi.Float, self.state, base + 1)
        f01 = dr.gather(mi.Float, self.state, base + n)
        f11 = dr.gather(mi.Float, self.state, base + n + 1)
        f = dr.lerp(dr.lerp(f00, f10, fu), dr.lerp(f01, f11, fu), fv)
        half = 0.5 * self.p.size
        dx = dr.abs(x0 - self.p.center[0]) / half
        dy = dr.abs(y0 - self.p.center[1]) / half
        d = dr.maximum(dx, dy)
        b = max(self.p.border, 1e-6)
        t = dr.clip((1.0 - d) / b, 0.0, 1.0)
        return f, t * t * (3.0 - 2.0 * t)

    def coverage_fraction(self) -> float:
        """Mean foam (area fraction covered, foam being an opacity in [0, 1])."""
        return float(np.mean(self.as_numpy()))

    def as_numpy(self) -> np.ndarray:
        return np.array(self.state, dtype=np.float32).reshape(self.n, self.n)


def wake_points(waves: Waves, to_world_local: np.ndarray, prev_local: np.ndarray | None,
                half_beam: float, half_length: float, t: float, dt: float, count: int = 32,
                waterline: float = 0.0):
    """The waterline ring of a hull and the speed of each point relative to the water.

    ``to_world_local``: the hull's current 4x4 placement in the SEA'S LOCAL frame (x beam,
    y length, z up); ``prev_local``: the placement one step earlier (None: at rest).  The
    ring is the ellipse of the hull's half-beam and half-length at height ``waterline`` of
    the hull frame.  Returns (x0, y0, speed): the base-plane points under the ring (the
    horizontal Gerstner displacement inverted) and |v_hull - v_water| (m/s), v_water the
    Gerstner particle velocity dP/dt there.
    """
    from .waves import displace, height_at
    a = np.linspace(0.0, 2.0 * math.pi, int(count), endpoint=False)
    ring = np.stack([half_beam * np.cos(a), half_length * np.sin(a),
                     np.full_like(a, float(waterline)), np.ones_like(a)], axis=0)
    P = (to_world_local @ ring)[:3].T
    if prev_local is not None and dt > 0:
        v_hull = (P - (prev_local @ ring)[:3].T) / dt
    else:
        v_hull = np.zeros_like(P)
    _, _, (bx, by), _ = height_at(waves, P[:, 0], P[:, 1], t, iterations=8, return_base=True)
    h = 1e-3
    P1, _, _ = displace(waves, bx, by, t + h)
    P0, _, _ = displace(waves, bx, by, t - h)
    v_water = (P1 - P0) / (2.0 * h)
    speed = np.linalg.norm(v_hull - v_water, axis=1)
    return bx, by, speed

