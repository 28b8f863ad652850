"""
Four-light ship shading (:monosp:`shiplight`)
---------------------------------------------

Clear Sailing's real-time lighting of the ship: camera rays that hit the ship are shaded
in closed form by the talk's four lights -- the sun with a depth-map shadow, the sky
(diffuse from nine SH coefficients, specular from the GGX-prefiltered sky with the split
sum), a constant ambient, and the bluish light reflected up from the sea -- from the
ship's own materials (``diffuse``, ``roughplastic``, ``plastic``, ``roughconductor``, ...
through :mod:`mi_gems.env.materials`; ``sail`` with its transmission; ``phonewire`` ropes
blended by their opacity).  Every other camera ray (the sea, the sky, what is seen
through a rope) goes to the nested integrator, which is also what the reference renders
the ship with.  The scene's environment must be a ``sunsky`` (its sun is the first
light, its sky with the sun off the second).  The maths is :mod:`mi_gems.ship.lighting`;
the depth map uses :mod:`mi_gems.shadow`.  Per render: the depth map and the water probe
are rebuilt (the ship moves), the sky maps are cached by the sky's content.

.. pluginparameters::

 * - ship
   - |string|
   - shapes shaded by the four lights: the instance or shapes whose id starts with this (every shape inside an instance of that id too) (Default: 'ship').

 * - shadow_resolution
   - |integer|
   - texels per side of the sun's depth map (Default: 1024). Accepted: [16, 8192].

 * - pcf
   - |integer|
   - percentage-closer filter: 1 nearest texel, 2 bilinear (4 taps), N > 2 an N x N box of taps (Default: 2). Accepted: [1, 9].

 * - shadow_bias
   - |float|
   - depth bias in texels (plus the same times the slope tan(theta) of the surface to the sun) (Default: 1.5). Accepted: [0, 64].

 * - water
   - |string|
   - radiance of the light from the sea below: 'probe' (measured around the ship by the nested integrator) or 'r, g, b' (Default: 'probe').

 * - water_samples
   - |integer|
   - rays of the water probe (Default: 4096). Accepted: [64, 4194304].

 * - ambient
   - |rgb|
   - constant ambient radiance A (f_d pi A) (Default: (0, 0, 0)). Accepted: [0, 1000000].

 * - sky_levels
   - |integer|
   - prefiltered levels of the sky (specular) (Default: 6). Accepted: [2, 16].

 * - sky_resolution
   - |integer|
   - width of the sharpest prefiltered sky level (Default: 128). Accepted: [8, 4096].

 * - sky_samples
   - |integer|
   - GGX samples per texel of the sky prefiltering (Default: 256). Accepted: [16, 65536].

 * - max_wires
   - |integer|
   - phone-wire ropes a camera ray passes through (each blended by its opacity) before it is shaded (Default: 4). Accepted: [0, 64].

 * - (Nested plugin)
   - |integrator|
   - what renders everything but the ship (default: ``path`` with ``max_depth`` 6).

Example (XML)::

    <integrator type="shiplight">
        <integer name="shadow_resolution" value="1024"/>
        <integrator type="path">
            <integer name="max_depth" value="6"/>
        </integrator>
    </integrator>

Example (Python)::

    integrator = mi.load_dict({"type": "shiplight", "shadow_resolution": 512, "pcf": 3,
                               "inner": {"type": "path", "max_depth": 6}})
"""
from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np

from mi_gems.params import ParamError, parse_props
from mi_gems.registry import register_plugin
from mi_gems.shadow import ParamWatch
from mi_gems.ship import lighting as SL

SPEC = SL.shiplight_spec()


def _uid(obj, ptr_type) -> int:
    return int(dr.reinterpret_array(mi.UInt32, ptr_type(obj))[0])


def _rgb(text: str):
    v = [float(x) for x in str(text).replace(",", " ").split()]
    return v * 3 if len(v) == 1 else v


def _material(bsdf):
    """:func:`mi_gems.env.materials.material_of`, for BSDFs whose diffuse reflectance is a
    texture that needs the hit (``mesh_attribute``: the ship's paint).  material_of
    measures the diffuse lobe's angular correction on a probe interaction without a
    mesh, where such a texture is 0 and the lobe looks absent; the correction does not
    depend on the reflectance (it factors out of diffuse and plastic lobes), so it is
    measured on a twin with a constant reflectance."""
    from mi_gems.env.materials import material_of
    mat = material_of(bsdf)
    if mat.has_diffuse or mat.kind != "split_sum" or mat.specular not in (None, "dielectric"):
        return mat
    if mat.cls == "SmoothDiffuse":
        mat.has_diffuse, mat.diffuse_c = True, 1.0
    elif mat.cls in ("RoughPlastic", "SmoothPlastic"):
        twin = {"type": "roughplastic" if mat.cls == "RoughPlastic" else "plastic",
                "int_ior": float(mat.eta), "diffuse_reflectance": 0.5}
        if mat.cls == "RoughPlastic":
            twin["alpha"] = float(mat.alpha)
        mat.has_diffuse, mat.diffuse_c = True, material_of(mi.load_dict(twin)).diffuse_c
    return mat


class ShipLight(mi.SamplingIntegrator):
    def __init__(self, props):
        super().__init__(props)
        p = parse_props("shiplight", props, SPEC, allow_objects=True)
        inner = [v for v in p.values() if isinstance(v, mi.Integrator)]
        if len(inner) > 1:
            raise ParamError("shiplight", "integrator", "takes one nested integrator")
        self.inner = inner[0] if inner else mi.load_dict({"type": "path", "max_depth": 6})
        self.p = p
        self.shadow = SL.SunShadow(p["shadow_resolution"], p["pcf"], p["shadow_bias"])
        self.ambient = mi.Color3f(*p["ambient"])
        self._sky_key = None
        self.last = {}

    # -- preparation, once per render ------------------------------------------------------
    def prepare(self, scene):
        import time
        p = self.p
        t0 = time.perf_counter()
        suns = [e for e in scene.emitters() if e.class_name() == "SunskyEmitter"]
        if not suns:
            raise ParamError("shiplight", "scene", "needs a sunsky emitter (the sun and the sky "
                             "are two of its four lights)")
        sunsky = suns[0]
        key = repr(sorted((k, repr(v)) for k, v in mi.traverse(sunsky).items()))
        if key != self._sky_key:
            sun, sky, d = SL.split_sunsky(sunsky)
            self.sun_dir = d
            E = SL.sun_irradiance(sun, d)
            self.E_sun = mi.Color3f(*map(float, E))
            self.sky, maps = SL.sky_lighting(sky, p["sky_levels"], p["sky_resolution"],
                                             p["sky_samples"])
            self.sun_dir_jit = dr.opaque(mi.Vector3f, [float(x) for x in d])
            self._sky_key = key
            self.last.update(sun_irradiance=E.tolist(), sky_build_s=maps.info.get("build_s"))
        # the ship's shapes and materials (read again only when the scene's shapes change)
        prefix = p["ship"]
        skey = (scene.ptr, tuple(s.ptr for s in scene.shapes()))
        if getattr(self, "_shapes_key", None) != skey:
            self._read_ship(scene, prefix)
            self._shapes_key = skey
            self._watch = ParamWatch(own_only=True)
        # the depth map and the sea's light: again whenever a shape moved (the ship, the
        # sea's time, the sails and ropes) or the sky changed
        if self._watch.changed(scene.shapes(), extra=(self._sky_key,)):
            t1 = time.perf_counter()
            self.shadow.build(scene, -self.sun_dir, self._corners(), skip=self._is_wire)
            t2 = time.perf_counter()
            lo, hi = self._bounds()
            if p["water"] == "probe":
                self.water = SL.water_probe(scene, self.inner, lo, hi, 0.0, p["water_samples"])
            else:
                self.water = SL.WaterLight.constant(_rgb(p["water"]))
            t3 = time.perf_counter()
            self.last.update(water_radiance=self.water.mean().tolist(), shadow_build_s=t2 - t1,
                             water_probe_s=t3 - t2, rebuilt=True)
        else:
            self.last.update(rebuilt=False)
        self.last["prepare_s"] = time.perf_counter() - t0

    def render(self, scene, sensor=0, seed=0, spp=0, develop=True, evaluate=True):
        # SamplingIntegrator.render may come back here (with the sensor object): prepare()
        # rebuilds nothing that has not changed, so a second call costs a few traversals
        self.prepare(scene)
        return super().render(scene, sensor, seed, spp, develop, evaluate)

    def _read_ship(self, scene, prefix):
        self.shapes = [s for s in scene.shapes() if s.id().startswith(prefix)]
        if not self.shapes:
            raise ParamError("shiplight", "ship", f"= {prefix!r}: no shape of the scene has an "
                             "id starting with it")
        self.shape_ids = [_uid(s, mi.ShapePtr) for s in self.shapes]
        # BSDFs of the ship's shapes and of every shape inside a shape group (instanced)
        params = mi.traverse(scene)
        top_level = {s.ptr for s in scene.shapes()}
        nodes = list(self.shapes)
        for k in params.keys():
            node = params.properties[k][2]
            if isinstance(node, mi.Shape) and node.ptr not in top_level:
                nodes.append(node)
        bsdfs, seen = [], set()
        for node in nodes:
            b = node.bsdf()
            if b is None or b.ptr in seen:
                continue
            seen.add(b.ptr)
            bsdfs.append(b)
        self.materials = []
        for b in bsdfs:
            kind = ("wire" if getattr(b, "is_phonewire", False) else
                    "sail" if getattr(b, "is_sail", False) else "surface")
            shade = b.nested if kind == "wire" else b
            mat = _material(shade) if kind != "sail" else None
            self.materials.append((_uid(b, mi.BSDFPtr), kind, b, mat))
        self.wire_ids = [i for i, k, _, _ in self.materials if k == "wire"]

    def _bounds(self):
        lo = np.full(3, np.inf)
        hi = np.full(3, -np.inf)
        for s in self.shapes:
            bb = s.bbox()
            lo = np.minimum(lo, np.array(bb.min, np.float64).ravel())
            hi = np.maximum(hi, np.array(bb.max, np.float64).ravel())
        return lo, hi

    def _corners(self):
        lo, hi = self._bounds()
        return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                         for z in (lo[2], hi[2])])

    # -- which hits are the ship -----------------------------------------------------------
    def _is_ship(self, si):
        sid = dr.reinterpret_array(mi.UInt32, si.shape)
        iid = dr.reinterpret_array(mi.UInt32, si.instance)
        m = mi.Bool(False)
        for u in self.shape_ids:
            m |= (sid == u) | (iid == u)
        return si.is_valid() & m

    def _is_wire(self, si):
        bid = dr.reinterpret_array(mi.UInt32, si.bsdf())
        m = mi.Bool(False)
        for u in getattr(self, "wire_ids", []):
            m |= bid == u
        return m

    # -- the four lights -------------------------------------------------------------------
    def _shade(self, si, v, active):
        """(radiance of the hit by the four lights, opacity: alpha for ropes, 1 else)."""
        from mi_gems.env.shading import shade_split_sum
        bid = dr.reinterpret_array(mi.UInt32, si.bsdf())
        front = mi.Frame3f.cos_theta(si.wi) > 0
        n = si.sh_frame.n * dr.select(front, 1.0, -1.0)
        L = mi.Color3f(0.0)
        alpha = mi.Float(1.0)
        ctx = mi.BSDFContext()
        l_local = si.to_local(self.sun_dir_jit)
        vis = self.shadow.visibility(si.p, n, active)
        for ident, kind, bsdf, mat in self.materials:
            m = active & (bid == ident)
            if kind == "wire":
                a = bsdf.alpha(si, m)
                alpha = dr.select(m, a, alpha)
                shade_bsdf = bsdf.nested
            else:
                shade_bsdf = bsdf
            # 1. the sun, with the depth-map shadow (the BSDF itself: diffuse, glossy, and
            #    a sail's transmission when the sun is behind it)
            f_sun = mi.Color3f(shade_bsdf.eval(ctx, si, l_local, m))
            Ls = f_sun * self.E_sun * vis
            if kind == "sail":
                rho, tau = bsdf.rho, bsdf.tau
                E_f = self.sky.irradiance(n, m) + self.water.irradiance(n)
                E_b = self.sky.irradiance(-n, m) + self.water.irradiance(-n)
                amb = dr.pi * self.ambient
                Lo = (rho * (E_f + amb) + tau * (E_b + amb)) * dr.inv_pi
            else:
                f_d, dfg, a_ggx = mat.eval(si, self.sky, m)
                lit = m & (front | mat.twosided)
                diff, spec = shade_split_sum(self.sky, n, v, f_d, dr.select(lit, dfg, 0.0),
                                             a_ggx, lit)
                # 4. the sea below: diffuse, and glossy for mirror directions under the horizon
                R = 2.0 * dr.dot(n, v) * n - v
                Lo = (diff + spec + f_d * (self.water.irradiance(n) + dr.pi * self.ambient)
                      + dfg * self.water.radiance(R))
                Lo = dr.select(lit, Lo, 0.0)
            L = dr.select(m, Ls + Lo, L)
        return L, alpha

    def sample(self, scene, sampler, ray, medium=None, active=True):
        active = mi.Bool(active)
        ray = mi.Ray3f(ray)
        L = mi.Color3f(0.0)
        throughput = mi.Color3f(1.0)
        todo = mi.Bool(active)              # lanes still looking for their surface
        to_inner = mi.Bool(False)           # lanes the nested integrator finishes
        n_wires = self.p["max_wires"]
        for k in range(n_wires + 1):
            si = scene.ray_intersect(ray, ray_flags=mi.RayFlags.All, coherent=(k == 0),
                                     active=todo)
            ship = todo & self._is_ship(si)
            to_inner |= todo & ~ship
            Ls, alpha = self._shade(si, -ray.d, ship)
            # a rope: its share alpha, then on through it (the last one counts as opaque)
            wire = (ship & self._is_wire(si)) if k < n_wires else mi.Bool(False)
            w = dr.select(wire, alpha, 1.0)
            L += dr.select(ship, throughput * Ls * w, 0.0)
            throughput = dr.select(wire, throughput * (1.0 - w), throughput)
            todo = wire
            if k < n_wires:
                ray = dr.select(todo, si.spawn_ray(ray.d), ray)
        Li, _, _ = self.inner.sample(scene, sampler, ray, medium, to_inner)
        L += dr.select(to_inner, throughput * mi.Color3f(Li), 0.0)
        L = dr.select(dr.all(dr.isfinite(L)), L, 0.0)
        return mi.Spectrum(L), active, []

    def traverse(self, cb):
        cb.put("ambient", self.ambient, mi.ParamFlags.NonDifferentiable)

    def parameters_changed(self, keys):
        dr.make_opaque(self.ambient)

    def to_string(self):
        p = self.p
        return (f"ShipLight[ship={p['ship']}, shadow_resolution={p['shadow_resolution']}, "
                f"pcf={p['pcf']}, water={p['water']}, inner={self.inner}]")


register_plugin("integrator", "shiplight", ShipLight,
                variants=lambda v: v.startswith(("llvm_", "cuda_")) and "rgb" in v)
