"""The ``foam`` simulation kind of ``*.anim.json`` sequences (:mod:`mi_gems.sim.sequence`).

::

    {"type": "foam", "ocean": "ocean",
     "wake": {"shape": "ship", "half_beam": 2.0, "half_length": 6.0,
              "rate": 4.0, "speed_scale": 1.0, "radius": 0.6, "points": 48}}

steps the foam of the ``gerstner`` shape ``ocean`` (which must have ``foam`` enabled)
with the sequence's own step instead of the shape's lattice: every sub-step applies the
foam law of :mod:`mi_gems.ocean.foam` at the sequence's clock.  ``wake`` (optional) adds
foam along the waterline of a moving hull: at every frame, each of ``points`` points of
the ellipse (``half_beam``, ``half_length`` at height ``waterline`` of the hull frame;
defaults from the declaration's boat hull, mesh or box) receives rate x frame time x min(1, speed / speed_scale) of foam in a Gaussian of
std ``radius`` m, ``speed`` being the hull's speed relative to the water particles
there (the Gerstner orbital velocity).  The hull frame is the boat's (x along the beam,
y along the length, z up).  List it after the boat simulation so that it sees the boat's
new placement.
"""
from __future__ import annotations

import numpy as np

from .foam import wake_points
from ..errors import UserError

__all__ = ["FoamTrack"]


class FoamTrack:
    def __init__(self, d: dict, ctx):
        ocean_id = d.get("ocean", "ocean")
        ocean = next((s for s in ctx.scene.shapes() if s.id() == ocean_id), None)
        if ocean is None or not hasattr(ocean, "waves"):
            raise UserError(f"animate: foam: scene has no gerstner shape with id '{ocean_id}'")
        if getattr(ocean, "foam_field", None) is None:
            raise UserError(f"animate: foam: the gerstner shape '{ocean_id}' has no foam "
                            "(set <boolean name=\"foam\" value=\"true\"/>)")
        unknown = sorted(set(d) - {"type", "ocean", "wake"})
        if unknown:
            raise UserError(f"animate: foam: unknown field(s) {unknown} (accepted: ocean, wake)")
        self.ocean = ocean
        self.field = ocean.foam_field
        self.clock = None
        self.wake = None
        self.prev = None
        w = d.get("wake")
        if w is not None:
            hb, hl, zw = _hull_waterline(ctx.decl, w.get("shape", "ship"), ctx.base_dir)
            self.wake = {"shape": w.get("shape", "ship"), "half_beam": float(w.get("half_beam", hb)),
                         "half_length": float(w.get("half_length", hl)),
                         "waterline": float(w.get("waterline", zw)),
                         "rate": float(w.get("rate", 4.0)),
                         "speed_scale": float(w.get("speed_scale", 1.0)),
                         "radius": float(w.get("radius", 0.6)), "points": int(w.get("points", 48))}
            bad = sorted(set(w) - set(self.wake))
            if bad:
                raise UserError(f"animate: foam: unknown wake field(s) {bad}")
            key = f"{self.wake['shape']}.to_world"
            if key not in ctx.params.keys():
                raise UserError(f"animate: foam: wake shape '{self.wake['shape']}' has no "
                                "to_world in the scene parameters")
            for k in ("half_beam", "half_length", "speed_scale", "radius"):
                if not self.wake[k] > 0:
                    raise UserError(f"animate: foam: wake {k} must be > 0")
        self.field.external = True              # the sequence steps it from now on

    def set_clock(self, t_start: float):
        self.clock = float(t_start)
        self.field.reset()
        self.field.advance_to(self.clock)       # warm up to the settling start

    def step(self, t: float, dt: float):
        if self.clock is None:
            self.set_clock(0.0)
        self.clock += dt
        self.field.step(self.clock, dt)

    def _hull_local(self, params) -> np.ndarray:
        M = np.array(params[f"{self.wake['shape']}.to_world"].matrix, np.float64).reshape(4, 4)
        return np.linalg.inv(self.ocean.to_world_matrix) @ M

    def apply(self, scene, params, t):
        if self.wake is None:
            return
        M = self._hull_local(params)
        tc = self.clock if self.clock is not None else float(t)
        if self.prev is not None and tc > self.prev[1]:
            dt = tc - self.prev[1]
            x0, y0, speed = wake_points(self.ocean.waves, M, self.prev[0], self.wake["half_beam"],
                                        self.wake["half_length"], tc, dt, self.wake["points"],
                                        self.wake["waterline"])
            amount = self.wake["rate"] * dt * np.minimum(1.0, speed / self.wake["speed_scale"])
            self.field.deposit(x0, y0, amount, self.wake["radius"])
        self.prev = (M, tc)


def _hull_waterline(decl: dict, shape: str, base_dir: str) -> tuple:
    """(half_beam, half_length, waterline z) of the boat simulation of ``shape`` in the
    declaration: the extents of its hull mesh's vertices within 0.3 m of the calm-water
    waterline of its mass (a box hull: its half sizes at z = 0); (2, 6, 0) without one."""
    for s in decl.get("simulations", []):
        if s.get("type") != "boat" or s.get("shape", "ship") != shape:
            continue
        hull = s.get("hull", {})
        if "box" in hull:
            return 0.5 * float(hull["box"][0]), 0.5 * float(hull["box"][1]), 0.0
        if "mesh" in hull:
            from ..sim.boat import Hull
            h = Hull.from_declaration(hull, base_dir)
            mass = float(s.get("params", {}).get("mass", 0.0))
            try:
                zw = h.draught_for_volume(mass / 1025.0) if mass > 0 else h.keel_z
            except ValueError:
                zw = h.keel_z
            V = h.vertices
            near = np.abs(V[:, 2] - zw) < 0.3
            if near.sum() >= 3:
                return (float(np.abs(V[near, 0]).max()), float(np.abs(V[near, 1]).max()),
                        float(zw))
    return 2.0, 6.0, 0.0


def _register():
    from ..sim.sequence import register_track
    register_track("foam", FoamTrack)


_register()
