"""
Sprite pass (:monosp:`spritepass`)
----------------------------------

Draws the scene's particle sprites the way the talk does: after the scene, each sprite lit
once and alpha-blended over what lies behind it, instead of path-traced as surfaces (where
every path and shadow ray crosses every overlapping quad and the stochastic pass-through
leaves the smoke grainy).  Per render (:mod:`mi_gems.fx.composite`):

1. at every live particle's centre, the light its puff scatters toward the camera,
   S = int L T p dw (p: Henyey-Greenstein of asymmetry ``g``), from ``light_samples``
   emitter samples, each shadow ray attenuated by the other sprites' transparency (and
   stopped by other surfaces), multiple scattering added as ``octaves`` of ever weaker
   light through ever thinner smoke (Wrenninge 2013: sum_n r^n int L exp(-r^n tau)
   p_{r^n g});
2. the nested integrator renders the frame with the sprites collapsed (no recompilation);
3. ``spp`` camera rays per pixel collect the sprites in front of the first opaque surface
   front to back (the ray tracer's order: no sort), each adding T alpha rho S
   (a puff: alpha its ``mask`` opacity, rho the reflectance plus transmittance
   of its BSDF at the hit, so the ``sprite`` texture's underside shade applies) and
   multiplying T by 1 - alpha; phone-wire ropes are crossed with probability their
   transparency;
4. pixel = mean(C) + mean(T) x the nested render (alpha channel 1 - mean(T)(1 - a)).

Sprites do not appear in reflections and cast no shadows on the scene; light reaches them
directly from the emitters only.  The reference for what this leaves out is the smoke as a
heterogeneous volume under ``volpath`` (``mi-gems validate --case fx_smoke``).  Shapes
other than ``particles`` sprites (the debris triangles, the ship) are the nested
integrator's.

.. pluginparameters::

 * - enabled
   - |boolean|
   - blend the sprites over the nested render; false renders the scene as it is (the sprites path-traced by the nested integrator) (Default: True).

 * - spp
   - |integer|
   - camera rays per pixel of the blending pass (0: the render's samples per pixel) (Default: 0). Accepted: [0, 65536].

 * - light_samples
   - |integer|
   - emitter samples per particle of its light (the sprites' lighting, shadowed through the other sprites) (Default: 64). Accepted: [1, 65536].

 * - max_layers
   - |integer|
   - sprites (and phone-wire ropes) a camera or shadow ray crosses at most (Default: 128). Accepted: [1, 4096].

 * - g
   - |float|
   - Henyey-Greenstein asymmetry of the sprites' scattering (0: isotropic; > 0: forward, backlit smoke glows) (Default: 0). Accepted: [-0.95, 0.95].

 * - octaves
   - |integer|
   - multiple scattering as Wrenninge's octaves: the light sums n = 0 .. octaves-1 terms r^n int L exp(-r^n tau) p_{r^n g}; 1 is single scattering (Default: 2). Accepted: [1, 8].

 * - octave_ratio
   - |float|
   - r of the octaves (0.5: Wrenninge 2013, Hillaire 2016) (Default: 0.5). Accepted: [0.01, 1].

 * - shapes
   - |string|
   - ids of the particles shapes to blend, comma separated (empty: every particles shape of kind 'sprites') (Default: '').

 * - (Nested plugin)
   - |integrator|
   - renders the scene without the sprites (default: ``volpath``).

Example (XML)::

    <integrator type="spritepass">
        <integer name="light_samples" value="64"/>
        <integrator type="volpath"/>
    </integrator>

Example (Python)::

    integrator = mi.load_dict({"type": "spritepass", "spp": 4,
                               "nested": {"type": "volpath", "max_depth": 8}})
"""
from __future__ import annotations

import time

import mitsuba as mi
import numpy as np

from mi_gems.fx import composite as CP
from mi_gems.fx.specs import spritepass_spec
from mi_gems.params import ParamError, parse_props
from mi_gems.post.integrator import find_nested
from mi_gems.registry import register_plugin

SPEC = spritepass_spec()


class SpritePass(mi.SamplingIntegrator):
    def __init__(self, props):
        super().__init__(props)
        p = parse_props("spritepass", props, SPEC, allow_objects=True)
        objects = {k: v for k, v in p.items() if isinstance(v, mi.Object)}
        self.nested = (find_nested("spritepass", objects)[1] if objects
                       else mi.load_dict({"type": "volpath"}))
        self.p = {k: v for k, v in p.items() if k not in objects}
        ids = [s.strip() for s in self.p["shapes"].split(",") if s.strip()]
        self.ids = ids or None
        self.last: dict = {}

    def render(self, scene, sensor=0, seed=0, spp=0, develop=True, evaluate=True):
        sprites = CP.sprite_set(scene, self.ids)
        if self.ids:
            missing = sorted(set(self.ids) - {s.id() for s in sprites.shapes})
            if missing:
                raise ParamError("spritepass", "shapes", f"names {missing[0]!r}, which is not a "
                                 "particles shape of kind 'sprites' in the scene")
        if not (self.p["enabled"] and develop and sprites):
            return self.nested.render(scene, sensor, seed, spp, develop, evaluate)
        sens = scene.sensors()[sensor] if isinstance(sensor, int) else sensor
        n = self.p["spp"] or int(spp) or sens.sampler().sample_count()
        t0 = time.perf_counter()
        r = self.p["octave_ratio"]
        octaves = [(r ** k, r ** k, r ** k) for k in range(self.p["octaves"])]
        phi = CP.particle_radiance(scene, sprites, self.p["light_samples"], seed,
                                   self.p["max_layers"], octaves, self.p["g"])
        t1 = time.perf_counter()
        params = mi.traverse(scene)
        with CP.hidden(scene, sprites, params):
            beauty = np.array(self.nested.render(scene, sensor, seed, spp, develop, evaluate),
                              np.float32)
        t2 = time.perf_counter()
        size = sens.film().crop_size()
        ray = CP.camera_rays(sens, size, n, seed)
        C, T = CP.sprite_layers(scene, sprites, phi, ray, seed, self.p["max_layers"])
        C, T = CP.channels(C), CP.channels(T)
        out = CP.composite(beauty, C, T, n)
        self.last = {"light_s": t1 - t0, "nested_s": t2 - t1,
                     "blend_s": time.perf_counter() - t2, "particles": sprites.total}
        return mi.TensorXf(out)

    def aov_names(self):
        return self.nested.aov_names()

    def to_string(self):
        return f"SpritePass[spp={self.p['spp']}, light_samples={self.p['light_samples']}, nested={self.nested}]"


register_plugin("integrator", "spritepass", SpritePass, variants=lambda v: not v.startswith("scalar_"))
