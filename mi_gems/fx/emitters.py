"""Emitters: splash, keel spray, smoke burst, debris burst.

A *burst* (:class:`Burst`) is sampled once, when its event happens (a ball strikes the
sea or the hull, a cannon fires), from its own random stream (``seed``, event number):
every particle gets a birth time inside the burst's duration, a birth position and
velocity, and its fields.  Each step emits the particles born since the last one, moved
to the present by the exact motion (:meth:`mi_gems.fx.pool.ParticlePool.emit` with
``age``), so a splash is the same for any frame rate.  The keel spray
(:class:`KeelSpray`) is continuous: its rate follows the hull's motion relative to the
sea, step by step.

Sizes are sprite half-widths (m); a smoke puff's sprite half-width is 3.5 s (s its
Gaussian standard deviation, :mod:`mi_gems.fx.laws` eq. 4, PUFF_HALF_WIDTH = 3.5), which is
what the pool stores as size for smoke.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from .laws import G, PUFF_HALF_WIDTH, RHO_IRON, crater_radius, launch_speed_for_apex, splash_height

__all__ = ["Burst", "SplashParams", "SmokeParams", "DebrisParams", "SprayParams", "splash",
           "smoke_burst", "debris_burst", "KeelSpray", "hull_samples", "event_rng", "from_dict"]


def event_rng(seed: int, event: int) -> np.random.Generator:
    """The random stream of event number ``event`` (independent of every other)."""
    return np.random.default_rng(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, int(event), 18]))


def from_dict(cls, d: dict | None, who: str):
    """``cls(**d)`` with a clear error for unknown fields (lists become tuples)."""
    d = d or {}
    names = {f.name for f in fields(cls)}
    bad = sorted(k for k in d if k not in names)
    if bad:
        raise ValueError(f"{who}: unknown field(s) {bad} (accepted: {sorted(names)})")
    return cls(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items()})


def _frame(n):
    """Two unit vectors orthogonal to unit ``n`` (N, 3) each."""
    n = np.asarray(n, np.float64)
    a = np.where(np.abs(n[..., 2:3]) < 0.9, np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]))
    t = np.cross(n, a)
    t /= np.linalg.norm(t, axis=-1, keepdims=True)
    return t, np.cross(n, t)


def _cone(rng, axis, half_angle, n):
    """n unit directions uniformly distributed in a cone of ``half_angle`` (rad) about
    ``axis`` (3,)."""
    axis = np.asarray(axis, np.float64)
    axis = axis / np.linalg.norm(axis)
    cos_t = 1.0 - rng.random(n) * (1.0 - math.cos(half_angle))
    sin_t = np.sqrt(np.maximum(0.0, 1.0 - cos_t * cos_t))
    ph = 2 * math.pi * rng.random(n)
    t, b = _frame(axis[None, :])
    return (cos_t[:, None] * axis + sin_t[:, None] * (np.cos(ph)[:, None] * t + np.sin(ph)[:, None] * b))


class Burst:
    """Particles born at given times (seconds after the burst starts), emitted into a
    pool as their time comes."""

    def __init__(self, start: float, birth, x, v, **fields_):
        order = np.argsort(np.asarray(birth, np.float64), kind="stable")
        self.start = float(start)
        self.birth = np.asarray(birth, np.float64)[order]
        self.x = np.asarray(x, np.float64)[order]
        self.v = np.asarray(v, np.float64)[order]
        self.fields = {k: (np.asarray(f)[order] if np.ndim(f) and len(f) == len(order) else f)
                       for k, f in fields_.items()}
        self.next = 0

    @property
    def done(self) -> bool:
        return self.next >= len(self.birth)

    def emit_due(self, pool, t: float) -> int:
        """Emit every particle born at or before scene time ``t``; returns how many."""
        j = int(np.searchsorted(self.birth, t - self.start, side="right"))
        i = self.next
        if j <= i:
            return 0
        sl = slice(i, j)
        kw = {k: (f[sl] if np.ndim(f) else f) for k, f in self.fields.items()}
        age = (t - self.start) - self.birth[sl]
        pool.emit(self.x[sl], self.v[sl], age=age, **kw)
        self.next = j
        return j - i


# --------------------------------------------------------------------------------------
# Splash of a cannonball striking the sea
# --------------------------------------------------------------------------------------
@dataclass
class SplashParams:
    diameter: float = 0.15            # ball diameter, m
    ball_density: float = RHO_IRON    # kg/m^3
    efficiency: float = 0.25          # share of the ball's kinetic energy in the crater
    jet_ratio: float = 2.5            # jet height / crater radius
    crown_ratio: float = 0.45         # crown height / jet height
    droplets: int = 1200              # sprites for a 1.5 m crater (scales with its area)
    max_droplets: int = 4000
    crown_fraction: float = 0.5       # share of the sprites in the crown (rest: jet, mist)
    mist_fraction: float = 0.1
    drag: float = 0.6                 # 1/s: a sprite is a cloud of millimetre drops
    size: tuple = (0.12, 0.35)        # sprite half-width range at birth, m (1.5 m crater)
    spread: float = 1.8               # size grows to spread x birth size
    life: float = 4.0                 # s (most fall back into the sea first)
    fade: float = 2.5                 # opacity time constant, s

    def validate(self):
        for k in ("diameter", "ball_density", "efficiency", "jet_ratio", "crown_ratio",
                  "drag", "spread", "life", "fade"):
            v = float(getattr(self, k))
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"splash: {k} = {v!r} must be finite and >= 0")
        if not (0 <= self.crown_fraction and 0 <= self.mist_fraction
                and self.crown_fraction + self.mist_fraction <= 1):
            raise ValueError("splash: crown_fraction + mist_fraction must be in [0, 1]")
        if not (0 < self.size[0] <= self.size[1]):
            raise ValueError(f"splash: size {self.size!r} must be 0 < lo <= hi")


def splash(t: float, point, speed: float, rng, p: SplashParams | None = None,
           current=(0.0, 0.0, 0.0)) -> Burst:
    """The splash of a ball striking the sea at ``point`` (3,) (on the surface) with
    impact speed ``speed`` at scene time ``t``: a crown thrown from the crater's rim at
    once, the central jet when the crater collapses (after ~1.2 sqrt(R / g)), a little
    mist; every sprite's vertical launch speed makes it rise to its share of H(U) with
    its drag (:func:`mi_gems.fx.laws.launch_speed_for_apex`).  ``current``: the water's
    velocity (sprites inherit it)."""
    p = p or SplashParams()
    p.validate()
    R = float(crater_radius(speed, p.diameter, p.ball_density, efficiency=p.efficiency))
    H = float(splash_height(speed, p.diameter, p.ball_density, efficiency=p.efficiency,
                            jet_ratio=p.jet_ratio))
    n = int(np.clip(round(p.droplets * (R / 1.5) ** 2), 16, p.max_droplets))
    n_c = int(round(n * p.crown_fraction))
    n_m = int(round(n * p.mist_fraction))
    n_j = n - n_c - n_m
    point = np.asarray(point, np.float64)
    scale = math.sqrt(max(R, 1e-3) / 1.5)
    t_c = 1.2 * math.sqrt(max(R, 1e-3) / G)          # crater collapse: the jet's start

    # crown: on the rim, thrown outward 55-80 degrees above the horizon
    ph = 2 * math.pi * rng.random(n_c)
    rr = R * (0.75 + 0.35 * rng.random(n_c))
    radial = np.stack([np.cos(ph), np.sin(ph), np.zeros(n_c)], 1)
    xc = point + rr[:, None] * radial
    hc = p.crown_ratio * H * (0.25 + 0.75 * rng.random(n_c) ** 0.5)
    wc = launch_speed_for_apex(hc, p.drag)
    th = np.radians(55 + 25 * rng.random(n_c))
    vc = radial * (wc / np.tan(th))[:, None]
    vc[:, 2] = wc
    bc = 0.12 * rng.random(n_c) * scale

    # jet: the central column, nearly vertical, its tip at H
    rj = 0.22 * R * np.sqrt(rng.random(n_j))
    pj = 2 * math.pi * rng.random(n_j)
    xj = point + np.stack([rj * np.cos(pj), rj * np.sin(pj), np.zeros(n_j)], 1)
    hj = H * (0.3 + 0.7 * rng.random(n_j) ** 0.6)
    wj = launch_speed_for_apex(hj, p.drag)
    lat = 0.07 * wj[:, None] * np.concatenate([rng.normal(size=(n_j, 2)), np.zeros((n_j, 1))], 1)
    vj = lat.copy()
    vj[:, 2] = wj
    bj = t_c + 0.3 * rng.random(n_j) * scale

    # mist: large faint sprites rising slowly around the column
    rm = 0.9 * R * np.sqrt(rng.random(n_m))
    pm = 2 * math.pi * rng.random(n_m)
    xm = point + np.stack([rm * np.cos(pm), rm * np.sin(pm), np.zeros(n_m)], 1)
    hm = 0.5 * H * rng.random(n_m)
    wm = launch_speed_for_apex(hm, 3 * p.drag)
    vm = np.zeros((n_m, 3))
    vm[:, 2] = wm
    bm = t_c * (0.5 + rng.random(n_m))

    x = np.concatenate([xc, xj, xm])
    v = np.concatenate([vc, vj, vm]) + np.asarray(current, np.float64)
    birth = np.concatenate([bc, bj, bm])
    lo, hi = p.size
    s0 = scale * np.exp(rng.uniform(math.log(lo), math.log(hi), n))
    s0[n_c + n_j:] *= 3.0
    drag = np.full(n, p.drag)
    drag[n_c + n_j:] *= 3.0
    w0 = np.ones(n)
    w0[n_c + n_j:] = 0.3
    return Burst(t, birth, x, v, life=p.life * (0.8 + 0.4 * rng.random(n)), drag=drag,
                 size0=s0, size1=p.spread * s0, size_tau=1.0, w0=w0, fade_tau=p.fade,
                 phase=rng.random(n), sink=0.2)


# --------------------------------------------------------------------------------------
# Smoke of a cannon firing
# --------------------------------------------------------------------------------------
@dataclass
class SmokeParams:
    puffs: int = 140
    duration: float = 0.15           # s over which the charge's smoke leaves the muzzle
    speed: tuple = (3.0, 42.0)       # launch speed range along the firing line, m/s
    cone_deg: float = 9.0            # half angle of the blast cone
    drag: float = 2.2                # 1/s: slows quickly
    buoyancy: float = 0.35           # m/s^2 upward (hot gas): rises at buoyancy / drag
    sigma: tuple = (0.12, 0.2)       # puff standard deviation at birth, m
    growth: float = 9.0              # s1 / s0
    growth_time: float = 1.4         # tau_s, s
    cross_section: float = 3.0       # C0 of a puff, m^2 (optical depth 12 at 0.2 m)
    fade: float = 4.0                # tau_f, s
    life: float = 10.0               # s
    phase_period: float = 6.0        # s per cycle of the sprite's animated texture

    def validate(self):
        for k in ("duration", "cone_deg", "drag", "buoyancy", "growth", "growth_time",
                  "cross_section", "fade", "life", "phase_period"):
            v = float(getattr(self, k))
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"smoke: {k} = {v!r} must be finite and >= 0")
        if not (0 <= self.speed[0] <= self.speed[1]) or not (0 < self.sigma[0] <= self.sigma[1]):
            raise ValueError("smoke: speed and sigma ranges must be 0 <= lo <= hi")


def smoke_burst(t: float, muzzle, direction, rng, p: SmokeParams | None = None,
                carrier=(0.0, 0.0, 0.0), scale: float = 1.0) -> Burst:
    """The smoke of a cannon firing at scene time ``t`` from ``muzzle`` (3,) along
    ``direction`` (3,): puffs leave along the firing line, fast ones first, within a
    narrow cone.  Pool fields: size = sprite half-width = 3.5 s(t), strength = C(t).
    ``carrier``: the velocity of the gun (the ship); ``scale`` multiplies the count and
    the sizes (a small puff of dust where a ball strikes the hull)."""
    p = p or SmokeParams()
    p.validate()
    n = max(1, int(round(p.puffs * scale)))
    d = np.asarray(direction, np.float64)
    d = d / np.linalg.norm(d)
    u = rng.random(n)
    speed = p.speed[0] + (p.speed[1] - p.speed[0]) * u ** 1.5
    dirs = _cone(rng, d, math.radians(p.cone_deg), n)
    birth = p.duration * (1.0 - u) * rng.random(n) ** 0.5      # the fast ones leave first
    x = np.asarray(muzzle, np.float64) + 0.15 * rng.normal(size=(n, 3)) * scale
    v = dirs * speed[:, None] + np.asarray(carrier, np.float64)
    s0 = scale ** 0.5 * rng.uniform(*p.sigma, n)
    return Burst(t, birth, x, v, life=p.life * (0.85 + 0.3 * rng.random(n)),
                 drag=p.drag * (0.8 + 0.4 * rng.random(n)), size0=PUFF_HALF_WIDTH * s0,
                 size1=PUFF_HALF_WIDTH * s0 * p.growth * (0.7 + 0.6 * rng.random(n)),
                 size_tau=p.growth_time, w0=p.cross_section * scale * (0.6 + 0.8 * rng.random(n)),
                 fade_tau=p.fade, phase=rng.random(n))


# --------------------------------------------------------------------------------------
# Debris of a ball striking the hull
# --------------------------------------------------------------------------------------
@dataclass
class DebrisParams:
    pieces: int = 260
    duration: float = 0.04
    speed: tuple = (3.0, 16.0)       # m/s
    cone_deg: float = 40.0           # about the blend of the hull normal and the rebound
    drag: float = 0.25               # 1/s
    spin: tuple = (4.0, 30.0)        # rad/s
    spin_drag: float = 0.3           # 1/s (a pool constant)
    size: tuple = (0.04, 0.3)        # half-length range, m (log-uniform: many small ones)
    life: float = 8.0                # s (most fall into the sea first)

    def validate(self):
        for k in ("duration", "cone_deg", "drag", "spin_drag", "life"):
            v = float(getattr(self, k))
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"debris: {k} = {v!r} must be finite and >= 0")
        if not (0 <= self.speed[0] <= self.speed[1] and 0 <= self.spin[0] <= self.spin[1]
                and 0 < self.size[0] <= self.size[1]):
            raise ValueError("debris: speed, spin and size ranges must be 0 <= lo <= hi")


def debris_burst(t: float, point, normal, incoming, rng, p: DebrisParams | None = None,
                 carrier=(0.0, 0.0, 0.0)) -> Burst:
    """Splinters thrown from the hull at ``point`` (3,) where a ball arriving along
    ``incoming`` (3,) strikes it (outward hull ``normal`` (3,)): speeds in ``speed``,
    random spin axes, random orientations."""
    p = p or DebrisParams()
    p.validate()
    n = int(p.pieces)
    nrm = np.asarray(normal, np.float64)
    nrm = nrm / np.linalg.norm(nrm)
    inc = np.asarray(incoming, np.float64)
    inc = inc / max(np.linalg.norm(inc), 1e-12)
    axis = 0.75 * nrm - 0.25 * inc + np.array([0.0, 0.0, 0.45])
    dirs = _cone(rng, axis, math.radians(p.cone_deg), n)
    speed = rng.uniform(*p.speed, n)
    v = dirs * speed[:, None] + np.asarray(carrier, np.float64)
    x = np.asarray(point, np.float64) + 0.2 * rng.normal(size=(n, 3)) * np.array([1, 1, 0.5])
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    ax = rng.normal(size=(n, 3))
    ax /= np.linalg.norm(ax, axis=1, keepdims=True)
    omega = ax * rng.uniform(*p.spin, n)[:, None]
    size = np.exp(rng.uniform(math.log(p.size[0]), math.log(p.size[1]), n))
    return Burst(t, p.duration * rng.random(n), x, v, life=p.life, drag=p.drag, size0=size,
                 q=q, omega=omega, phase=rng.random(n), sink=0.05)


# --------------------------------------------------------------------------------------
# Keel spray: the hull plunging into the sea
# --------------------------------------------------------------------------------------
@dataclass
class SprayParams:
    band: tuple = (-0.4, 1.0)        # sample points from this far above to below the sea, m
    threshold: float = 0.4           # m/s of plunge before any spray
    rate: float = 12.0               # sprites per second per m^2 of hull per m/s of plunge
    gain: float = 1.8                # launch speed / plunge speed
    angle_deg: tuple = (45.0, 78.0)  # launch elevation range
    drag: float = 0.9                # 1/s
    size: tuple = (0.06, 0.2)        # sprite half-width range, m
    spread: float = 2.0
    life: float = 2.0                # s
    fade: float = 1.2                # s
    max_per_step: int = 2000

    def validate(self):
        for k in ("threshold", "rate", "gain", "drag", "spread", "life", "fade"):
            v = float(getattr(self, k))
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"keel spray: {k} = {v!r} must be finite and >= 0")
        if not (0 < self.size[0] <= self.size[1]) or not self.band[0] < self.band[1]:
            raise ValueError("keel spray: size and band ranges must be lo < hi")


class KeelSpray:
    """Spray where the hull moves into the sea, from sample points on the hull.

    ``points``, ``normals`` (N, 3) on the hull in its body frame (outward normals),
    ``areas`` (N,) the hull area each stands for.  Every step, with the body-to-world
    transforms at its start and end: the point's velocity v_p (the finite difference of
    the two placements, exact for the boat's discrete motion), the sea's vertical
    velocity at the point (the height's difference in time) and ``current`` (the water's
    horizontal velocity past the hull: minus the ship's speed through the water) give the
    hull's velocity relative to the sea, v_rel = v_p - u_sea.  A point within ``band``
    of the surface plunging into it (v_n = v_rel . n > ``threshold``) throws
    Poisson(rate A (v_n - threshold) dt) sprites from the waterline, outward and up at
    gain v_n: the faster the motion, the higher (~ v_n^2) and farther the spray.
    """

    def __init__(self, points, normals, areas, params: SprayParams | None = None):
        self.p = params or SprayParams()
        self.p.validate()
        self.points = np.asarray(points, np.float64).reshape(-1, 3)
        n = np.asarray(normals, np.float64).reshape(-1, 3)
        self.normals = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        self.areas = np.asarray(areas, np.float64).reshape(-1)
        if not (len(self.points) == len(self.normals) == len(self.areas)):
            raise ValueError("keel spray: points, normals and areas must have one row each")
        self.last = {}

    def plunge(self, M0, M1, h, t, surface, current=(0.0, 0.0, 0.0)):
        """(world points, world normals, sea heights, v_n) at the end of a step of ``h``
        from placement ``M0`` to ``M1`` (4x4) ending at scene time ``t``."""
        P0 = self.points @ M0[:3, :3].T + M0[:3, 3]
        P1 = self.points @ M1[:3, :3].T + M1[:3, 3]
        N1 = self.normals @ M1[:3, :3].T
        hs1, _ = surface(P1[:, 0], P1[:, 1], t)
        hs0, _ = surface(P1[:, 0], P1[:, 1], t - h)
        u = np.zeros_like(P1) + np.asarray(current, np.float64)
        u[:, 2] += (hs1 - hs0) / h
        vrel = (P1 - P0) / h - u
        vn = np.einsum("ij,ij->i", vrel, N1)
        return P1, N1, hs1, vn

    def emit(self, pool, rng, M0, M1, h: float, t: float, surface, current=(0.0, 0.0, 0.0)) -> int:
        """Emit this step's spray into ``pool``; returns the number emitted."""
        if not (h > 0):
            return 0
        P, N, hs, vn = self.plunge(np.asarray(M0, np.float64), np.asarray(M1, np.float64),
                                   h, t, surface, current)
        depth = hs - P[:, 2]
        ok = np.isfinite(vn) & (depth > self.p.band[0]) & (depth < self.p.band[1])
        excess = np.where(ok, np.maximum(vn - self.p.threshold, 0.0), 0.0)
        self.last = {"max_plunge": float(np.max(np.where(ok, vn, 0.0), initial=0.0)),
                     "active": int((excess > 0).sum())}
        lam = self.p.rate * self.areas * excess * h
        k = rng.poisson(np.minimum(lam, 1e4))
        total = int(k.sum())
        if total == 0:
            return 0
        if total > self.p.max_per_step:
            k = np.floor(k * (self.p.max_per_step / total)).astype(np.int64)
            total = int(k.sum())
        src = np.repeat(np.arange(len(P)), k)
        nh = N[src].copy()
        nh[:, 2] = 0.0
        nh /= np.maximum(np.linalg.norm(nh, axis=1, keepdims=True), 1e-9)
        base = P[src].copy()
        base[:, 2] = hs[src]                         # from the waterline
        base += 0.15 * nh + 0.25 * rng.normal(size=(total, 3)) * np.array([1.0, 1.0, 0.2])
        el = np.radians(rng.uniform(*self.p.angle_deg, total))
        spd = self.p.gain * vn[src] * (0.6 + 0.6 * rng.random(total))
        v = (nh * np.cos(el)[:, None] + np.array([0.0, 0.0, 1.0]) * np.sin(el)[:, None]) * spd[:, None]
        v += np.asarray(current, np.float64)
        lo, hi = self.p.size
        s0 = np.exp(rng.uniform(math.log(lo), math.log(hi), total)) * (1 + 0.15 * vn[src])
        pool.emit(base, v, age=h * rng.random(total), life=self.p.life * (0.7 + 0.6 * rng.random(total)),
                  drag=self.p.drag, size0=s0, size1=self.p.spread * s0, size_tau=0.8,
                  w0=0.8, fade_tau=self.p.fade, phase=rng.random(total), sink=0.1)
        return total


def hull_samples(mesh, waterline: float, below: float = 2.5, above: float = 1.5):
    """Spray sample points of a hull mesh (``mi_gems.ship.mesh.TriMesh`` in the ship frame):
    the centroids, outward normals and areas of its triangles between ``below`` metres
    under and ``above`` metres over the design ``waterline`` (the ribs' and keel's band)."""
    V, F = mesh.vertices, mesh.faces
    tri = V[F]
    c = tri.mean(axis=1)
    an = 0.5 * np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = np.linalg.norm(an, axis=1)
    keep = (c[:, 2] > waterline - below) & (c[:, 2] < waterline + above) & (area > 1e-8)
    return c[keep], an[keep] / area[keep, None], area[keep]
