"""The ship's rigging as strands: shrouds, stays, backstays, ratlines, halyards, lifts, braces.

Every rope runs between two attachment points of :mod:`mi_gems.ship.rig` and hangs as a
catenary: a uniform inextensible cable of length L = (1 + slack) |B - A| between A and
B, in the vertical plane through them.  With H the horizontal and V the vertical span,

    sqrt(L^2 - V^2) = 2 a sinh(H / 2a)          (solved for a: sinh(xi)/xi = k, xi = H/2a)
    z(x) = a [cosh((x - x0)/a) - cosh(x0/a)],   x0 = H/2 - a atanh(V / L),   x in [0, H]

sampled at equal steps in x (vectorised over ropes; Newton on xi).  A (nearly) vertical
or taut rope is the straight segment.

Three classes, one curve file each (``phonewire`` needs one true radius per shape):
``standing`` (shrouds, stays, backstays), ``ratlines`` (the rungs across the lower
shrouds) and ``running`` (halyards, lifts and braces, which sag more and sway: :class:`RopeSim`
runs them on the shared particle solver, :mod:`mi_gems.sim.particles`, both ends pinned
to the ship).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .rig import Rig

__all__ = ["catenary", "Rope", "Rigging", "build_rigging", "RADII", "RopeSim"]

#: true radii of the rope classes (metres)
RADII = {"standing": 0.035, "ratlines": 0.012, "running": 0.018}


def catenary(a, b, slack, n: int) -> np.ndarray:
    """(R, n, 3) points of R catenaries from a[r] to b[r] (R, 3) of length
    (1 + slack[r]) |b - a|, in the vertical plane through the ends (z up)."""
    a = np.atleast_2d(np.asarray(a, np.float64))
    b = np.atleast_2d(np.asarray(b, np.float64))
    slack = np.broadcast_to(np.asarray(slack, np.float64), (len(a),))
    if np.any(slack < 0) or n < 2:
        raise ValueError("catenary: slack must be >= 0 and n >= 2")
    d = b - a
    H = np.hypot(d[:, 0], d[:, 1])
    V = d[:, 2]
    L = (1.0 + slack) * np.linalg.norm(d, axis=1)
    t = np.linspace(0.0, 1.0, n)
    straight = a[:, None, :] + t[None, :, None] * d[:, None, :]
    ok = (H > 1e-6 * np.maximum(L, 1e-12)) & (L * L - V * V > H * H * (1 + 1e-12))
    if not np.any(ok):
        return straight
    Hk, Vk, Lk = H[ok], V[ok], L[ok]
    k = np.sqrt(Lk * Lk - Vk * Vk) / Hk                  # sinh(xi)/xi = k > 1
    xi = np.where(k < 1.5, np.sqrt(6.0 * (k - 1.0)), np.arcsinh(k) * 1.5)
    for _ in range(60):                                  # Newton, vectorised over ropes
        s, c = np.sinh(xi), np.cosh(xi)
        g = s / xi - k
        dg = (xi * c - s) / (xi * xi)
        xi = np.maximum(xi - g / dg, 1e-9)
    aa = Hk / (2.0 * xi)
    x0 = 0.5 * Hk - aa * np.arctanh(np.clip(Vk / Lk, -1 + 1e-15, 1 - 1e-15))
    x = t[None, :] * Hk[:, None]
    z = aa[:, None] * (np.cosh((x - x0[:, None]) / aa[:, None]) - np.cosh(x0 / aa)[:, None])
    out = straight.copy()
    h = d[ok, :2] / Hk[:, None]
    out[ok, :, 0] = a[ok, None, 0] + x * h[:, None, 0]
    out[ok, :, 1] = a[ok, None, 1] + x * h[:, None, 1]
    out[ok, :, 2] = a[ok, None, 2] + z
    return out


@dataclass
class Rope:
    kind: str          # 'shroud', 'stay', 'backstay', 'ratline', 'lift', 'brace'
    a: np.ndarray
    b: np.ndarray
    slack: float


@dataclass
class Rigging:
    """Rope strands by class: {class: (S, P, 3) points} (ship frame) and the ropes."""
    strands: dict
    ropes: dict = field(default_factory=dict)

    def count(self) -> dict:
        return {k: int(v.shape[0]) for k, v in self.strands.items()}


def _mirror(p):
    return np.asarray(p, np.float64) * np.array([-1.0, 1.0, 1.0])


def _ropes(rig: Rig) -> dict:
    """The ropes of each class from the rig's attachment points (both sides)."""
    out = {"standing": [], "ratlines": [], "running": []}
    masts = rig.masts
    bs0, bs1 = rig.bowsprit

    def both(kind, a, b, slack, cls="standing"):
        out[cls].append(Rope(kind, np.asarray(a, float), np.asarray(b, float), slack))
        out[cls].append(Rope(kind, _mirror(a), _mirror(b), slack))

    shroud_ends = {}
    for i, m in enumerate(masts):
        top = m.head - m.axis * 0.35
        ch = rig.channels[i]
        ends = []
        for c in ch:                         # lower shrouds to the channels
            both("shroud", top, c, 0.0004)
            ends.append(c)
        shroud_ends[i] = (top, np.array(ends))
        plat = 0.085 * m.height
        cross = m.cross - m.axis * 0.25
        for dy in (-0.6, 0.0, 0.6):          # topmast shrouds to the rim of the top
            both("shroud", cross, m.head + np.array([0.92 * plat, dy, 0.1]), 0.0004)
        tg = m.point(0.95)
        for dy in (-0.3, 0.3):               # topgallant shrouds to the crosstrees
            both("shroud", tg, m.cross + np.array([0.05 * m.height, dy, 0.05]), 0.0004)
        # backstays from the topmast and topgallant heads, abaft the channels
        aft = ch[0] + np.array([0.0, -1.6, 0.0])
        both("backstay", m.cross, aft, 0.0006)
        both("backstay", m.point(0.97), aft + np.array([0.0, -0.8, 0.0]), 0.0006)
    # fore-and-aft stays (on the centreline)
    def stay(a, b, slack=0.001):
        out["standing"].append(Rope("stay", np.asarray(a, float), np.asarray(b, float), slack))
    f, mm, mz = masts
    along = lambda s: bs0 + s * (bs1 - bs0)      # noqa: E731
    stay(f.head, along(0.42))
    stay(f.cross, along(0.78))
    stay(f.point(0.97), bs1)
    stay(mm.head, f.base + np.array([0.0, 0.0, 1.6]))
    stay(mm.cross, f.head)
    stay(mm.point(0.97), f.cross)
    stay(mz.head, mm.point(0.2))
    stay(mz.cross, mm.head)
    # ratlines across the lower shrouds, every 0.42 m
    for i, (top, ends) in shroud_ends.items():
        lo = ends[:, 2].max() + 0.7
        hi = lo + 0.82 * (top[2] - lo)
        for z in np.arange(lo, hi, 0.42):
            s = (z - ends[:, 2]) / (top[2] - ends[:, 2])
            pts = ends + s[:, None] * (top - ends)        # where the shrouds cross height z
            for p0, p1 in zip(pts[:-1], pts[1:]):
                both("ratline", p0, p1, 0.0, "ratlines")
    # running rigging: halyards (yard up to the mast above), lifts (yard arm up to the
    # mast above) and braces (aft)
    for i, m in enumerate(masts):
        ys = rig.square_yards(i)
        for y in ys:
            arm = y.ends[0]
            frac = (y.centre[2] - m.deck_z) / m.height
            out["running"].append(Rope("halyard", y.centre + np.array([0.0, 0.15, 0.1]),
                                       m.point(min(frac + 0.06, 0.99)) + np.array([0.0, 0.3, 0.0]),
                                       0.01))
            both("lift", arm, m.point(min(frac + 0.09, 0.99)), 0.01, "running")
            if i + 1 < len(masts):
                tgt = masts[i + 1].point(min(frac * 0.8, 0.9))
            else:
                tgt = np.array([arm[0] * 0.6, m.base[1] - 8.0, m.deck_z + 3.0])
            both("brace", arm, tgt, 0.02, "running")
    return out


def _points_per_rope(lengths, spacing: float, lo: int, hi: int) -> int:
    return int(np.clip(np.ceil(np.max(lengths) / spacing) + 1, lo, hi))


def build_rigging(rig: Rig, points: dict | None = None) -> Rigging:
    """Sample every rope class as (S, P, 3) strands (P points per rope of a class)."""
    pp = {"standing": 16, "ratlines": 2, "running": 14}
    pp.update(points or {})
    ropes = _ropes(rig)
    strands = {}
    for cls, rs in ropes.items():
        a = np.array([r.a for r in rs])
        b = np.array([r.b for r in rs])
        s = np.array([r.slack for r in rs])
        strands[cls] = catenary(a, b, s, pp[cls])
    return Rigging(strands=strands, ropes=ropes)


class RopeSim:
    """Ropes swaying on the shared particle solver: strands (S, P, 3) in the ship frame,
    both ends pinned to the ship (inverse mass 0), consecutive points held at their rest
    distances; simulated in the ship frame (``frame="head"``: the ship's heave, pitch and
    roll act as inertial forces) under gravity and wind drag."""

    def __init__(self, strands: np.ndarray, params=None, transform=None,
                 max_substep: float = 1.0 / 120.0):
        from ..sim.particles import ParticleSystem, SolverParams
        S, P, _ = strands.shape
        w = np.ones((S, P))
        w[:, 0] = w[:, -1] = 0.0
        p = params or SolverParams(iterations=20, damping=0.02, frame="head", tethers=False)
        self.shape = (S, P)
        self.max_substep = float(max_substep)
        self._T = None
        self.system = ParticleSystem(strands.reshape(-1, 3), w.ravel(), chains=(S, P),
                                     params=p, transform=transform)

    def step(self, dt: float, transform=None):
        """Advance by ``dt`` in sub-steps of at most ``max_substep`` (a nearly taut rope
        needs short steps for its length constraints to converge), the ship's transform
        interpolated linearly between the previous and the new one."""
        from ..sim.particles import as_matrix
        n = max(1, int(np.ceil(dt / self.max_substep - 1e-9)))
        T1 = as_matrix(transform) if transform is not None else self.system.T
        T0 = self.system.T
        for k in range(1, n + 1):
            Tk = T1 if k == n else _lerp_rigid(T0, T1, k / n)
            self.system.step(dt / n, Tk)

    def local(self) -> np.ndarray:
        """(S, P, 3) in the ship frame."""
        from ..sim.particles import transform_points, rigid_inverse
        W = self.system.world_positions()
        return transform_points(rigid_inverse(self.system.T), W).reshape(*self.shape, 3)


def _lerp_rigid(A: np.ndarray, B: np.ndarray, t: float) -> np.ndarray:
    """A rigid transform between A and B (translation lerp, rotation by the
    orthonormalised lerp: exact enough for the small turns of one frame)."""
    M = np.eye(4)
    R = (1 - t) * A[:3, :3] + t * B[:3, :3]
    U, _, Vt = np.linalg.svd(R)
    M[:3, :3] = U @ Vt
    M[:3, 3] = (1 - t) * A[:3, 3] + t * B[:3, 3]
    return M
