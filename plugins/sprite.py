"""
Particle sprite (:monosp:`sprite`)
----------------------------------

The texture of a ``particles`` sprite: the sprite is a thin slab of optical depth
``density`` x fade x P(u, v, w), where P is a procedural pattern stored as a 3-D texture
(the talk's "animated 3-D texture": u, v across the sprite, w = the particle's phase,
trilinear), fade and w the sprite's vertex attributes ``vertex_fade`` and
``vertex_phase`` (:mod:`mi_gems.fx.sprites`).

* ``output="opacity"`` gives 1 - exp(-density fade P): the ``opacity`` of a ``mask``.  With
  ``pattern="puff"`` a sprite is exactly a Gaussian smoke puff seen from any side (fade is
  its central optical depth C / (2 pi s^2), :mod:`mi_gems.fx.laws` eq. 5); ``"smoke"``
  adds rolling billows (the same optical mass); ``"droplets"`` are clusters of drops in a
  faint mist, one cluster per layer of w (the nearest layer: no blending of two).
* ``output="shade"`` gives ``color`` x (1 - ``underside`` (1 - smoothstep(v))): the talk's
  trick that darkens the underside of smoke "as if lit by the sun from above", for the
  reflectance of the BSDF inside the mask (the sprite's v axis follows the world's up).

Use it on a ``particles`` shape of kind 'sprites' (the mesh that carries the two vertex
attributes).

.. pluginparameters::

 * - pattern
   - |string|
   - sprite pattern P(u, v, w): 'puff' (a Gaussian puff seen from any side), 'smoke' (the puff with rolling billows), 'droplets' (clusters of drops in a mist; w picks one of the frames) (Default: 'smoke'). Accepted: one of 'puff', 'smoke', 'droplets'.

 * - output
   - |string|
   - 'opacity': 1 - exp(-density vertex_fade P(u, v, vertex_phase)), for a mask; 'shade': color times the talk's underside darkening 1 - underside (1 - smoothstep(v)), for the reflectance (Default: 'opacity'). Accepted: one of 'opacity', 'shade'.

 * - resolution
   - |integer|
   - pattern texels per side (Default: 64). Accepted: [4, 1024].

 * - frames
   - |integer|
   - pattern layers along w (animation frames or variants) (Default: 16). Accepted: [1, 256].

 * - seed
   - |integer|
   - seed of the pattern (Default: 0). Accepted: [0, 2147483647].

 * - density
   - |float|
   - scale of the optical depth (Default: 1). Accepted: [0, 1000000].

 * - color
   - |rgb|
   - shade: the colour at the top of the sprite (Default: (1, 1, 1)). Accepted: [0, 1000000].

 * - underside
   - |float|
   - shade: how much darker the bottom edge is (0: none, 1: black) (Default: 0). Accepted: [0, 1].

Example (XML)::

    <sensor type="perspective" id="camera">
        <transform name="to_world"><lookat origin="0, -10, 2" target="0, 0, 2" up="0, 0, 1"/></transform>
    </sensor>
    <shape type="particles" id="smoke">
        <integer name="capacity" value="128"/>
        <ref id="camera" name="sensor"/>
        <bsdf type="mask">
            <texture type="sprite" name="opacity"><string name="pattern" value="smoke"/></texture>
            <bsdf type="twosided">
                <bsdf type="diffuse">
                    <texture type="sprite" name="reflectance">
                        <string name="output" value="shade"/>
                        <rgb name="color" value="0.8, 0.8, 0.78"/>
                        <float name="underside" value="0.6"/>
                    </texture>
                </bsdf>
            </bsdf>
        </bsdf>
    </shape>

Example (Python)::

    opacity = mi.load_dict({"type": "sprite", "pattern": "droplets", "frames": 8})
"""
from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np

from mi_gems.fx.sprites import PATTERNS
from mi_gems.fx.specs import sprite_spec
from mi_gems.params import parse_props
from mi_gems.registry import register_plugin

SPEC = sprite_spec()


class Sprite(mi.Texture):
    def __init__(self, props: mi.Properties):
        super().__init__(props)
        p = parse_props("sprite", props, SPEC)
        self.p = p
        self.frames = p["frames"]
        self.opacity = p["output"] == "opacity"
        self.snap = p["pattern"] == "droplets"
        P = PATTERNS[p["pattern"]](p["resolution"], p["frames"], p["seed"])
        self.mean_value = float(np.mean(1.0 - np.exp(-p["density"] * P)))
        self.tex = mi.Texture3f(mi.TensorXf(np.ascontiguousarray(P[..., None], np.float32)),
                                use_accel=False, wrap_mode=dr.WrapMode.Repeat)
        self.density = mi.Float(p["density"])
        self.color = mi.Color3f(*p["color"])
        self.underside = mi.Float(p["underside"])

    def _opacity(self, si, active):
        fade = si.shape.eval_attribute_1("vertex_fade", si, active)
        w = si.shape.eval_attribute_1("vertex_phase", si, active)
        w = w - dr.floor(w)
        if self.snap:                   # droplets: the nearest layer, never two blended
            w = (dr.floor(w * self.frames) + 0.5) / self.frames
        P = self.tex.eval(mi.Point3f(si.uv.x, si.uv.y, w), active)[0]
        return 1.0 - dr.exp(-self.density * dr.maximum(fade, 0.0) * dr.maximum(P, 0.0))

    def _shade(self, si):
        v = dr.clip(si.uv.y, 0.0, 1.0)
        return 1.0 - self.underside * (1.0 - v * v * (3.0 - 2.0 * v))

    def eval_1(self, si, active=True):
        if self.opacity:
            return self._opacity(si, active)
        return dr.mean(self.color) * self._shade(si)

    def eval(self, si, active=True):
        if self.opacity:
            return mi.Color3f(self._opacity(si, active))
        return self.color * self._shade(si)

    def mean(self):
        if self.opacity:
            return self.mean_value
        return float(np.mean(self.p["color"])) * (1.0 - 0.5 * self.p["underside"])

    def traverse(self, cb):
        cb.put("density", self.density, mi.ParamFlags.NonDifferentiable)
        cb.put("color", self.color, mi.ParamFlags.NonDifferentiable)
        cb.put("underside", self.underside, mi.ParamFlags.NonDifferentiable)

    def parameters_changed(self, keys=[]):
        pass

    def to_string(self):
        return f"Sprite[pattern={self.p['pattern']}, output={self.p['output']}]"


register_plugin("texture", "sprite", Sprite, variants=lambda v: not v.startswith("scalar_"))
