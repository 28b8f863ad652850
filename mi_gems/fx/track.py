"""The ``battle`` and ``keel_spray`` kinds of ``*.anim.json``.

``{"type": "keel_spray", "ship": ID, "ocean": ID, "shape": PARTICLES_ID, "seed": n,
"speed": m/s, "wind": [x, y, z], "hull": FILE?, "waterline": z?, "spray": {SprayParams}}``
    spray where the ship's hull plunges into the sea (:class:`mi_gems.fx.emitters.KeelSpray`),
    drawn by the ``particles`` shape ``shape``.  The ship's placement is the ``boat`` track
    of the instance ``ship`` declared before this one (every sub-step; without one, the
    instance's loaded ``to_world``); the sea is the ``gerstner`` shape ``ocean`` (its
    waves and the scene time; ``null``: a calm sea at z = 0).  ``speed``: the ship's speed
    through the water (the sea passes the hull at minus ``speed`` along the heading: the
    demo's ship holds station while the sea moves past it); ``wind``: the true wind (the
    spray drifts toward wind + current).  ``hull``: the hull mesh (PLY, ship frame;
    default: the bundled ship's), sampled between 2.5 m below and 1.5 m above the
    ``waterline`` (default: the boat's calm-water waterline).

``{"type": "battle", "ship": ID, "ocean": ID, "seed": n, "speed": m/s, "wind": [x, y, z],
"shapes": {"droplets": ID, "smoke": ID, "debris": ID}, "balls": [...],
"splash": {SplashParams}, "smoke": {SmokeParams}, "debris": {DebrisParams},
"smoke_volume": {"parameter": KEY, "bbox": [[x0, y0, z0], [x1, y1, z1]]}?}``
    cannonballs, their splashes, the cannons' smoke and the debris of hits on the hull.
    Each ball: ``{"fire": t, "flight_time": T, "from": {"port": i} | [x, y, z],
    "to": {"sea": [x, y]} | {"hull": [x, y, z]} | {"distance": d}, "elevation_deg": e,
    "shape": SPHERE_ID?, "radius": r, "drag": k, "smoke": true}``: fired at animation time
    ``t`` (seconds from frame 0; negative: before it) from a gun port of the ship (index in
    :meth:`mi_gems.ship.Ship.cannon_ports`: its cannon fires with a burst of smoke along
    the firing line) or a world point (an enemy out of view), it flies the exact
    trajectory of :mod:`mi_gems.fx.motion` (drag ``k``, gravity) that reaches its target
    after ``T`` seconds: a world point of the sea (a splash whose height follows the
    impact speed, :mod:`mi_gems.fx.laws`), a point of the hull in the ship frame (snapped
    to the hull's surface; followed as the ship moves: debris and a puff of dust), or the
    sea ``d`` metres along the port's firing line.  ``shape``: a ``sphere`` moved along
    the flight (hidden under the sea before and after).  ``smoke_volume``: also splat the
    smoke into the ``gridvolume`` whose data is ``KEY`` over ``bbox`` (the reference,
    :mod:`mi_gems.fx.volume`).

Both simulate on their own clock (the scene time, from the settling start on), emit,
step and kill particles every sub-step and push them to the shapes every frame through
``mi.traverse`` (fixed-size buffers, 64-byte-aligned uploads: no recompilation).
Deterministic for a seed: every event draws from its own random stream.
"""
from __future__ import annotations

import math
import os

import numpy as np

from ..errors import UserError
from ..sim.sequence import register_track
from .emitters import (DebrisParams, KeelSpray, SmokeParams, SplashParams, SprayParams,
                       debris_burst, event_rng, from_dict, hull_samples, smoke_burst, splash)
from .laws import G, PUFF_HALF_WIDTH, aim, puff_depth
from .motion import advance
from .pool import ParticlePool

__all__ = ["BattleTrack", "KeelSprayTrack", "ShipFrame", "sea_surface", "ShapeSink"]


class ShipFrame:
    """The ship's body-to-world placement: the ``boat`` track's for the instance ``ship``
    (declared earlier), else the instance's loaded ``to_world``."""

    def __init__(self, ctx, ship: str):
        self.boat = None
        for tr in getattr(ctx, "tracks", []):
            if getattr(tr, "shape", None) == ship and hasattr(tr, "boat"):
                self.boat = tr.boat
        key = f"{ship}.to_world"
        if self.boat is None:
            if key not in ctx.params.keys():
                raise UserError(f"animate: scene has no ship instance '{ship}' with a to_world")
            self.M0 = np.array(ctx.params[key].matrix, np.float64).reshape(4, 4)

    def matrix(self) -> np.ndarray:
        return self.boat.to_world() if self.boat is not None else self.M0

    def heading(self) -> np.ndarray:
        """Unit horizontal direction of the bow (the ship frame's +y)."""
        h = self.matrix()[:3, 1].copy()
        h[2] = 0.0
        return h / max(np.linalg.norm(h), 1e-12)


def sea_surface(scene, ocean):
    """``surface(x, y, t)`` of the ``gerstner`` shape ``ocean`` (None: calm sea at 0)."""
    from ..sim.boat import flat_surface, surface_from_waves
    if ocean is None:
        return flat_surface(0.0)
    for s in scene.shapes():
        if s.id() == ocean and hasattr(s, "waves"):
            return surface_from_waves(s.waves, getattr(s, "to_world_matrix", None))
    raise UserError(f"animate: scene has no gerstner shape with id '{ocean}'")


class ShapeSink:
    """Pushes a pool into a ``particles`` shape: positions, sizes (0 for the dead), fades,
    phases, orientations."""

    def __init__(self, params, shape: str, kind: str):
        import drjit as dr
        self.shape = shape
        k = f"{shape}.sizes"
        if k not in params.keys():
            raise UserError(f"animate: scene has no 'particles' shape with id '{shape}' ({kind})")
        self.capacity = dr.width(params[k])

    def push(self, params, pool: ParticlePool, fades=None, phases=None, orientations=False):
        import mitsuba as mi
        from ..jitutil import to_jit
        a = pool.alive
        s = np.where(a, pool.size(), 0.0)
        sid = self.shape
        params[f"{sid}.positions"] = to_jit(pool.x, mi.Float)
        params[f"{sid}.sizes"] = to_jit(s, mi.Float)
        if fades is not None:
            params[f"{sid}.fades"] = to_jit(np.where(a, fades, 0.0), mi.Float)
        if phases is not None:
            params[f"{sid}.phases"] = to_jit(phases, mi.Float)
        if orientations:
            params[f"{sid}.orientations"] = to_jit(pool.q, mi.Float)


def _vec3(d, key, default=(0.0, 0.0, 0.0)):
    v = np.asarray(d.get(key, default), np.float64).reshape(-1)
    if v.size == 2:
        v = np.append(v, 0.0)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"'{key}' must be 3 finite numbers")
    return v


class _Clocked:
    """A clock on the scene time; animation time = scene time - time_offset."""

    def _init_clock(self, ctx, d):
        self.time_offset = float(ctx.decl.get("time_offset", 0.0))
        self.time = self.time_offset
        self.ship = ShipFrame(ctx, d.get("ship", "ship"))
        self.surface = sea_surface(ctx.scene, d.get("ocean", "ocean"))
        self.seed = int(d.get("seed", 0))
        self.speed = float(d.get("speed", 0.0))
        if not (math.isfinite(self.speed) and abs(self.speed) < 100):
            raise ValueError("'speed' must be in (-100, 100) m/s")
        self.wind = _vec3(d, "wind")

    def set_clock(self, t_start: float):
        self.time = float(t_start)

    def current(self) -> np.ndarray:
        """The water's velocity past the ship (minus its speed along the heading)."""
        return -self.speed * self.ship.heading()


class KeelSprayTrack(_Clocked):
    def __init__(self, d: dict, ctx):
        self._init_clock(ctx, d)
        self.params = ctx.params
        self.sink = ShapeSink(ctx.params, d.get("shape", "spray"), "keel_spray")
        sp = from_dict(SprayParams, d.get("spray"), "keel_spray spray")
        if "hull" in d:
            from ..ship.mesh import read_ply
            f = d["hull"]
            mesh = read_ply(f if os.path.isabs(f) else os.path.join(ctx.base_dir, f))
        else:
            from ..ship import Ship
            mesh = Ship().hull_mesh()
        if "waterline" in d:
            wl = float(d["waterline"])
        elif self.ship.boat is not None:
            b = self.ship.boat
            wl = b.archimedes_draught() + b.hull.keel_z
        else:
            wl = 2.6
        P, N, A = hull_samples(mesh, wl)
        self.spray = KeelSpray(P, N, A, sp)
        self.pool = ParticlePool(self.sink.capacity, ambient=self.wind, name=f"keel_spray '{self.sink.shape}'")
        self.rng = event_rng(self.seed, 1000)
        self.M_prev = None

    def step(self, t: float, dt: float):
        self.time += dt
        M = self.ship.matrix()
        self.pool.ambient = self.wind + self.current()
        self.pool.step(dt, self.surface, self.time)
        if self.M_prev is not None:
            self.spray.emit(self.pool, self.rng, self.M_prev, M, dt, self.time, self.surface,
                            self.current())
        self.M_prev = M.copy()

    def apply(self, scene, params, t):
        p = self.pool
        self.sink.push(params, p, fades=p.strength(), phases=p.phase)


class _Ball:
    def __init__(self, d: dict, i: int):
        if "fire" not in d:
            raise ValueError(f"ball {i}: 'fire' (animation time, s) is required")
        self.i = i
        self.fire = float(d["fire"])
        self.T = float(d.get("flight_time", 1.0))
        self.k = float(d.get("drag", 0.05))
        self.radius = float(d.get("radius", 0.075))
        self.elev = math.radians(float(d.get("elevation_deg", 2.0)))
        self.shape = d.get("shape")
        self.smoke = bool(d.get("smoke", True))
        src = d.get("from", {"port": 0})
        self.port = int(src["port"]) if isinstance(src, dict) else None
        self.origin = None if isinstance(src, dict) else _vec3({"o": src}, "o")
        to = d.get("to", {"distance": 400.0})
        if not isinstance(to, dict) or len(to) != 1 or next(iter(to)) not in ("sea", "hull", "distance"):
            raise ValueError(f"ball {i}: 'to' must be {{\"sea\": [x, y]}}, {{\"hull\": [x, y, z]}} "
                             "or {\"distance\": d}")
        self.to_kind, self.to = next(iter(to.items()))
        if self.to_kind == "distance" and self.port is None:
            raise ValueError(f"ball {i}: 'to': {{'distance': d}} needs 'from': {{'port': i}}")
        if not (self.T > 0 and self.k >= 0 and self.radius > 0):
            raise ValueError(f"ball {i}: flight_time and radius must be > 0, drag >= 0")
        self.state = "waiting"
        self.x0 = self.v0 = self.target = None
        self.hit_point = self.hit_normal = None


class BattleTrack(_Clocked):
    def __init__(self, d: dict, ctx):
        self._init_clock(ctx, d)
        self.params = ctx.params
        shapes = d.get("shapes", {})
        self.splash_p = from_dict(SplashParams, d.get("splash"), "battle splash")
        self.smoke_p = from_dict(SmokeParams, d.get("smoke"), "battle smoke")
        self.debris_p = from_dict(DebrisParams, d.get("debris"), "battle debris")
        for p in (self.splash_p, self.smoke_p, self.debris_p):
            p.validate()
        self.sinks, self.pools = {}, {}
        amb = self.wind + self.current()
        for kind, pool_kw in (("droplets", dict(ambient=amb)),
                              ("smoke", dict(accel=(0.0, 0.0, self.smoke_p.buoyancy), ambient=amb,
                                             sinks=False)),
                              ("debris", dict(ambient=amb, spins=True, spin_drag=self.debris_p.spin_drag))):
            if shapes.get(kind):
                sink = ShapeSink(ctx.params, shapes[kind], f"battle {kind}")
                self.sinks[kind] = sink
                self.pools[kind] = ParticlePool(sink.capacity, name=f"battle {kind} '{sink.shape}'", **pool_kw)
        self.balls = [_Ball(b, i) for i, b in enumerate(d.get("balls", []))]
        for b in self.balls:
            if b.shape and f"{b.shape}.to_world" not in ctx.params.keys():
                raise UserError(f"animate: battle: scene has no shape '{b.shape}' with a to_world")
        self._ship_model = None
        self.bursts = []
        self.events = []            # (animation time, what, details) for the record
        self.volume = None
        sv = d.get("smoke_volume")
        if sv:
            from .volume import GridUpdater
            self.volume = GridUpdater(ctx.params, sv["parameter"])
            bb = np.asarray(sv["bbox"], np.float64)
            self.vol_lo, self.vol_hi = bb[0], bb[1]

    # -- the ship's guns and hull ----------------------------------------------------------
    def _model(self):
        if self._ship_model is None:
            from ..ship import Ship
            s = Ship()
            m = s.hull_mesh()
            tri = m.vertices[m.faces]
            an = 0.5 * np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
            self._ship_model = {"ports": s.cannon_ports(), "centroids": tri.mean(axis=1),
                                "normals": an / np.maximum(np.linalg.norm(an, axis=1, keepdims=True), 1e-30)}
        return self._ship_model

    def _muzzle(self, b: _Ball, M):
        cp = self._model()["ports"]
        if not 0 <= b.port < len(cp["position"]):
            raise UserError(f"animate: battle: ball {b.i}: port {b.port} is not in "
                            f"[0, {len(cp['position']) - 1}]")
        x = M[:3, :3] @ cp["position"][b.port] + M[:3, 3]
        d = M[:3, :3] @ cp["direction"][b.port]
        h = d.copy()
        h[2] = 0
        h /= max(np.linalg.norm(h), 1e-12)
        d = h * math.cos(b.elev) + np.array([0.0, 0.0, math.sin(b.elev)])
        return x, d

    def _hull_point(self, b: _Ball):
        """(point, outward normal) in the ship frame: the hull triangle nearest ``to``."""
        m = self._model()
        q = np.asarray(b.to, np.float64)
        j = int(np.argmin(np.linalg.norm(m["centroids"] - q, axis=1)))
        return m["centroids"][j], m["normals"][j]

    def _target(self, b: _Ball, M, t_hit_scene):
        if b.to_kind == "sea":
            xy = np.asarray(b.to, np.float64).reshape(-1)[:2]
            h, _ = self.surface(np.array([xy[0]]), np.array([xy[1]]), t_hit_scene)
            return np.array([xy[0], xy[1], float(h[0])])
        if b.to_kind == "hull":
            p, _ = b.hit_point, b.hit_normal
            return M[:3, :3] @ p + M[:3, 3]
        x, d = self._muzzle(b, M)                      # distance along the firing line
        h = d.copy()
        h[2] = 0
        h /= max(np.linalg.norm(h), 1e-12)
        xy = x[:2] + float(b.to) * h[:2]
        hh, _ = self.surface(np.array([xy[0]]), np.array([xy[1]]), t_hit_scene)
        return np.array([xy[0], xy[1], float(hh[0])])

    # -- simulation -------------------------------------------------------------------------
    def _fire(self, b: _Ball, M):
        t_fire = self.time_offset + b.fire
        if b.to_kind == "hull":
            b.hit_point, b.hit_normal = self._hull_point(b)
        if b.port is not None:
            b.x0, _ = self._muzzle(b, M)
        else:
            b.x0 = b.origin
        b.target = self._target(b, M, t_fire + b.T)
        b.v0 = aim(b.x0, b.target, b.T, b.k)
        b.state = "flying"
        self.events.append((b.fire, "fire", b.i))
        if b.port is not None and b.smoke and "smoke" in self.pools:
            d = b.v0 / max(np.linalg.norm(b.v0), 1e-12)
            self.bursts.append(("smoke", smoke_burst(t_fire, b.x0, d, event_rng(self.seed, 2 * b.i),
                                                      self.smoke_p)))

    def _impact(self, b: _Ball, M):
        t_hit = self.time_offset + b.fire + b.T
        x, v = advance(b.x0[None], b.v0[None], b.T, b.k, (0.0, 0.0, -G))
        x, v = x[0], v[0]
        speed = float(np.linalg.norm(v))
        rng = event_rng(self.seed, 2 * b.i + 1)
        b.state = "done"
        b.impact_speed = speed
        if b.to_kind == "hull":
            n = M[:3, :3] @ b.hit_normal
            if "debris" in self.pools:
                self.bursts.append(("debris", debris_burst(t_hit, x, n, v, rng, self.debris_p)))
            if "smoke" in self.pools:
                self.bursts.append(("smoke", smoke_burst(t_hit, x + 0.3 * n, n + np.array([0, 0, 0.3]),
                                                          rng, self.smoke_p, scale=0.2)))
            self.events.append((b.fire + b.T, "hull", b.i, speed))
        else:
            if "droplets" in self.pools:
                self.bursts.append(("droplets", splash(t_hit, x, speed, rng, self.splash_p,
                                                        current=self.current())))
            self.events.append((b.fire + b.T, "sea", b.i, speed))

    def step(self, t: float, dt: float):
        self.time += dt
        M = self.ship.matrix()
        tau = self.time - self.time_offset
        amb = self.wind + self.current()
        for name, pool in self.pools.items():
            pool.ambient = amb
            pool.step(dt, self.surface, self.time)
        for b in self.balls:
            if b.state == "waiting" and tau >= b.fire:
                self._fire(b, M)
            if b.state == "flying":
                if b.to_kind == "hull":             # follow the ship until the hit
                    b.target = self._target(b, M, 0.0)
                    left = b.fire + b.T - tau
                    if left > 1e-6:                  # re-aim from where the ball is now
                        x, v = self._ball_state(b, tau)
                        b.x0, b.v0 = x, aim(x, b.target, left, b.k)
                        b.fire, b.T = tau, left
                if tau >= b.fire + b.T:
                    self._impact(b, M)
        keep = []
        for kind, burst in self.bursts:
            burst.emit_due(self.pools[kind], self.time)
            if not burst.done:
                keep.append((kind, burst))
        self.bursts = keep

    def _ball_state(self, b: _Ball, tau: float):
        x, v = advance(b.x0[None], b.v0[None], max(tau - b.fire, 0.0), b.k, (0.0, 0.0, -G))
        return x[0], v[0]

    # -- what the renderer reads ------------------------------------------------------------
    def smoke_fields(self):
        """(sigma, cross section, central optical depth, phase) of the smoke pool's slots."""
        p = self.pools["smoke"]
        sigma = p.size() / PUFF_HALF_WIDTH
        C = p.strength()
        phase = np.modf(p.phase + p.age / max(self.smoke_p.phase_period, 1e-6))[0]
        return sigma, C, puff_depth(C, sigma), phase

    def apply(self, scene, params, t):
        if "droplets" in self.pools:
            p = self.pools["droplets"]
            self.sinks["droplets"].push(params, p, fades=p.strength(), phases=p.phase)
        if "smoke" in self.pools:
            p = self.pools["smoke"]
            sigma, C, tau0, phase = self.smoke_fields()
            self.sinks["smoke"].push(params, p, fades=tau0, phases=phase)
            if self.volume is not None:
                from .volume import splat
                a = p.alive
                shape = self.volume.shape
                res = (shape[2], shape[1], shape[0])
                self.volume.set(splat(p.x[a], sigma[a], C[a], self.vol_lo, self.vol_hi, res))
        if "debris" in self.pools:
            self.sinks["debris"].push(params, self.pools["debris"], orientations=True)
        tau = self.time - self.time_offset
        below = self.ship.matrix()[:3, 3] + np.array([0.0, 0.0, -60.0])
        for b in self.balls:
            if not b.shape:
                continue
            if b.state == "flying":
                x, _ = self._ball_state(b, tau)
                r = b.radius
            else:
                x, r = below, 1e-3
            M = np.eye(4)
            M[:3, :3] *= r
            M[:3, 3] = x
            key = f"{b.shape}.to_world"
            params[key] = type(params[key])(M.tolist())


register_track("keel_spray", lambda d, ctx: KeelSprayTrack(d, ctx))
register_track("battle", lambda d, ctx: BattleTrack(d, ctx))
