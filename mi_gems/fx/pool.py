"""Fixed-capacity particle storage: emitted, stepped and killed per frame, vectorised.

A :class:`ParticlePool` holds ``capacity`` slots as structure-of-arrays numpy buffers
(float64).  :meth:`ParticlePool.emit` fills the lowest free slots (deterministic); when
the pool is full the excess is dropped, counted in :attr:`ParticlePool.dropped` and
reported once with a warning naming the pool and its capacity.  :meth:`ParticlePool.step`
advances every live particle with the exact motion model of :mod:`mi_gems.fx.motion`,
ages it, and kills it at the end of its life or when it falls below the sea
(``surface(x, y, t) -> (height, normal)``, the boat simulation's sea,
:func:`mi_gems.sim.boat.surface_from_waves`).  Dead slots keep no state that matters: the
renderer draws them with zero size (:mod:`mi_gems.fx.sprites`), so buffer sizes -- and the
renderer's kernels -- never change from frame to frame.

Per particle: position ``x``, velocity ``v``, ``age``, ``life``, linear ``drag``
(1/s), size s(t) = s1 - (s1 - s0) exp(-age / size_tau) (a puff grows toward s1; s0 = s1 is
a constant size), strength w(t) = w0 exp(-age / fade_tau) (a smoke puff's optical cross
section, a droplet sprite's opacity), ``phase`` (the sprite pattern's variant / animation
offset), orientation ``q`` and angular velocity ``omega`` (debris).  Per pool: the
acceleration ``accel`` (gravity or buoyancy), the ambient velocity ``ambient`` (wind) and
the angular drag ``spin_drag``.
"""
from __future__ import annotations

import math
import warnings

import numpy as np

from .motion import advance, spin

__all__ = ["ParticlePool", "CapacityWarning"]

G = 9.81


class CapacityWarning(UserWarning):
    """A pool was full: particles were not emitted."""


_SCALARS = ("age", "life", "drag", "size0", "size1", "size_tau", "w0", "fade_tau", "phase",
            "sink")
_VECTORS = {"x": 3, "v": 3, "q": 4, "omega": 3}
_DEFAULTS = {"age": 0.0, "life": 1.0, "drag": 0.0, "size0": 0.1, "size1": None,
             "size_tau": 1.0, "w0": 1.0, "fade_tau": math.inf, "phase": 0.0, "sink": 0.0,
             "q": (1.0, 0.0, 0.0, 0.0), "omega": (0.0, 0.0, 0.0)}


class ParticlePool:
    """``capacity`` particle slots; ``accel`` (3,) m/s^2, ``ambient`` (3,) m/s,
    ``spin_drag`` 1/s; ``sinks``: particles die when they fall below the sea (a
    particle's ``sink`` field lowers its own death level, metres); ``name`` appears in the
    capacity warning."""

    def __init__(self, capacity: int, accel=(0.0, 0.0, -G), ambient=(0.0, 0.0, 0.0),
                 spin_drag: float = 0.0, sinks: bool = True, name: str = "particles",
                 spins: bool = False):
        capacity = int(capacity)
        if not 1 <= capacity <= 10_000_000:
            raise ValueError(f"{name}: capacity {capacity} must be in [1, 10000000]")
        self.capacity = capacity
        self.name = name
        self.accel = np.asarray(accel, np.float64).reshape(3)
        self.ambient = np.asarray(ambient, np.float64).reshape(3)
        self.spin_drag = float(spin_drag)
        if not (np.all(np.isfinite(self.accel)) and np.all(np.isfinite(self.ambient))
                and math.isfinite(self.spin_drag) and self.spin_drag >= 0):
            raise ValueError(f"{name}: accel, ambient must be finite and spin_drag >= 0")
        self.sinks = bool(sinks)
        self.spins = bool(spins)
        self.alive = np.zeros(capacity, bool)
        for k in _SCALARS:
            setattr(self, k, np.zeros(capacity))
        for k, w in _VECTORS.items():
            setattr(self, k, np.zeros((capacity, w)))
        self.q[:, 0] = 1.0
        self.size_tau[:] = 1.0
        self.fade_tau[:] = np.inf
        self.dropped = 0
        self.emitted = 0
        self._warned = False

    # -- emission ------------------------------------------------------------------------
    @property
    def count(self) -> int:
        return int(self.alive.sum())

    def emit(self, x, v, **fields) -> np.ndarray:
        """Emit particles at positions ``x`` (n, 3) with velocities ``v`` (n, 3); other
        fields (``life``, ``drag``, ``size0``, ``size1``, ``size_tau``, ``w0``,
        ``fade_tau``, ``phase``, ``sink``, ``age``, ``q``, ``omega``) as scalars or (n,)
        arrays.  Returns the slots filled (fewer than n when the pool is full)."""
        x = np.asarray(x, np.float64).reshape(-1, 3)
        n = len(x)
        v = np.broadcast_to(np.asarray(v, np.float64), (n, 3))
        bad = set(fields) - set(_DEFAULTS)
        if bad:
            raise TypeError(f"{self.name}: unknown particle field(s) {sorted(bad)}")
        free = np.flatnonzero(~self.alive)
        m = min(n, len(free))
        if m < n:
            self.dropped += n - m
            if not self._warned:
                warnings.warn(f"{self.name}: capacity {self.capacity} reached, {n - m} "
                              "particle(s) not emitted (raise the capacity)", CapacityWarning,
                              stacklevel=2)
                self._warned = True
        if m == 0:
            return free[:0]
        idx = free[:m]
        ok = np.all(np.isfinite(x[:m]), axis=1) & np.all(np.isfinite(v[:m]), axis=1)
        self.x[idx] = np.where(ok[:, None], x[:m], 0.0)
        self.v[idx] = np.where(ok[:, None], v[:m], 0.0)
        for k, d in _DEFAULTS.items():
            val = fields.get(k, d)
            if k == "size1" and val is None:
                val = fields.get("size0", _DEFAULTS["size0"])
            arr = getattr(self, k)
            if k in _VECTORS:
                arr[idx] = np.broadcast_to(np.asarray(val, np.float64), (n, arr.shape[1]))[:m]
            else:
                arr[idx] = np.broadcast_to(np.asarray(val, np.float64), (n,))[:m]
        # sane, finite values whatever the caller passed
        self.life[idx] = np.clip(np.nan_to_num(self.life[idx], nan=0.0), 0.0, 1e6)
        self.drag[idx] = np.clip(np.nan_to_num(self.drag[idx], nan=0.0), 0.0, 1e6)
        self.size_tau[idx] = np.clip(np.nan_to_num(self.size_tau[idx], nan=1.0), 1e-6, 1e9)
        self.fade_tau[idx] = np.clip(np.nan_to_num(self.fade_tau[idx], nan=np.inf), 1e-6, np.inf)
        self.alive[idx] = ok
        self.emitted += int(ok.sum())
        # a particle born ``age`` seconds ago (an emission time inside the last step) is
        # moved to now by the exact motion: the result does not depend on the frame step
        born = self.age[idx]
        if np.any(born > 0):
            ago = np.clip(np.nan_to_num(born, nan=0.0), 0.0, 1e6)
            self.age[idx] = 0.0
            self._move(idx, ago)
            self.age[idx] = ago
            self.alive[idx] &= self.age[idx] < self.life[idx]
        return idx

    def kill(self, mask) -> None:
        self.alive &= ~np.asarray(mask, bool)

    def clear(self) -> None:
        self.alive[:] = False

    # -- stepping ------------------------------------------------------------------------
    def step(self, h: float, surface=None, t: float = 0.0) -> None:
        """Advance every live particle by ``h`` seconds; kill those whose life is over and
        (for a sinking pool with a ``surface``) those below the sea at scene time ``t``."""
        h = float(h)
        if not (math.isfinite(h) and h >= 0):
            raise ValueError(f"{self.name}: step {h!r} must be finite and >= 0")
        a = np.flatnonzero(self.alive)
        if len(a) == 0 or h == 0:
            return
        x, v = self._move(a, h)
        self.age[a] += h
        dead = self.age[a] >= self.life[a]
        if self.sinks and surface is not None:
            hs, _ = surface(x[:, 0], x[:, 1], t)
            hs = np.where(np.isfinite(hs), hs, -np.inf)
            dead |= (x[:, 2] < hs - self.sink[a]) & (v[:, 2] < 0)
        self.alive[a[dead]] = False

    def _move(self, idx, h):
        """Advance slots ``idx`` by ``h`` (scalar or per slot) with the exact motion."""
        x, v = advance(self.x[idx], self.v[idx], h, self.drag[idx], self.accel, self.ambient)
        self.x[idx], self.v[idx] = x, v
        if self.spins:
            self.q[idx], self.omega[idx] = spin(self.q[idx], self.omega[idx], h, self.spin_drag)
        return x, v

    # -- what the renderer reads -----------------------------------------------------------
    def size(self) -> np.ndarray:
        """s(t) of every slot (capacity,)."""
        return self.size1 - (self.size1 - self.size0) * np.exp(-self.age / self.size_tau)

    def strength(self) -> np.ndarray:
        """w(t) = w0 exp(-age / fade_tau) of every slot (capacity,)."""
        return self.w0 * np.exp(-self.age / self.fade_tau)
