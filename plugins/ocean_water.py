"""
Real-time ocean water (:monosp:`ocean_water`)
---------------------------------------------

Clear Sailing's water shading as a BSDF: the reflected environment (sky, sun disk) and
an optional Phong sun-highlight lobe, blended with an up-welling body colour by a
Fresnel factor -- Schlick with a configurable exponent, or the exact dielectric factor
(eta = 1.333) -- under a semi-transparent white foam layer.  The maths is
:mod:`mi_gems.ocean.water`; the path-traced reference is Mitsuba's ``dielectric`` over a
water medium rendered with ``volpath``.  One-sided: light arriving from below the
surface is not reflected.

Foam: on a ``gerstner`` shape with ``foam`` enabled the BSDF reads the mesh attribute
``vertex_foam`` (opacity f in [0, 1]) and is f x diffuse(``foam_albedo``) + (1 - f) x water.

Reflections (``reflection``):

* ``traced`` (default): the mirror lobe is a delta reflection and the highlight a glossy
  lobe; the path tracer follows them, so the boat (and anything else) reflects for free;
* ``realtime``: the talk's look-ups, no reflection rays: F x [(1 - alpha) L_sky(r) + C +
  V_sun (disk(r) (1 - g) + g Phong(r . s) E_sun)], with L_sky the ``environment`` along the
  mirror direction r (sun disk removed), C and alpha the 2-D copy of the ``occluder``
  (a billboard), V_sun its depth-map shadow from the sun (:mod:`mi_gems.ocean.reflection`).
  The term is emitted by the sea itself (an emitter the ``gerstner`` shape carries,
  never sampled by next-event estimation); the BSDF keeps the up-welling and foam lobes.
  It needs the BSDF on a ``gerstner`` shape that has a ``sensor`` (the billboard faces
  the camera).  The copy and the depth map are rebuilt when the camera, the occluder or
  the sun changed, after every ``mi.traverse(scene).update()`` and every ``time`` step
  (:mod:`mi_gems.ocean.follow`).

.. pluginparameters::

 * - fresnel
   - |string|
   - Fresnel term: Schlick with 'exponent', or the exact dielectric factor (Default: 'schlick'). Accepted: one of 'schlick', 'exact'.

 * - exponent
   - |float|
   - Schlick exponent p in F0 + (1 - F0)(1 - cos)^p (Default: 5). Accepted: [0.5, 16].
   - |exposed|

 * - eta
   - |float|
   - relative index of refraction of water (Default: 1.333). Accepted: [1, 3].

 * - upwelling
   - |rgb|
   - body reflectance rho of the up-welling term (1 - F_o)(1 - F_i) rho / pi (Default: (0.017, 0.1, 0.25)). Accepted: [0, 1].
   - |exposed|

 * - glossy_weight
   - |float|
   - fraction g of the Fresnel reflection in the Phong sun-highlight lobe (the rest is a mirror) (Default: 0). Accepted: [0, 1].

 * - shininess
   - |float|
   - Phong exponent n of the highlight lobe (Default: 400). Accepted: [1, 1000000].

 * - roughness
   - |float|
   - Beckmann alpha (RMS slope) of the reflection where the shape has no 'vertex_roughness' attribute (gerstner provides one); 0: a mirror (Default: 0). Accepted: [0, 2].

 * - foam_albedo
   - |rgb|
   - reflectance of the foam layer (diffuse), drawn with the opacity of the shape's 'vertex_foam' attribute (gerstner foam) (Default: (0.8, 0.8, 0.8)). Accepted: [0, 1].

 * - reflection
   - |string|
   - 'traced': the mirror and highlight lobes are path traced (the boat's reflection for free); 'realtime': the talk's look-ups -- sky along the mirror direction occluded by a 2-D copy of 'occluder', sun highlight occluded by its depth map from the sun (needs 'environment') (Default: 'traced'). Accepted: one of 'traced', 'realtime'.

 * - occlusion
   - |boolean|
   - realtime: hide the reflections behind 'occluder' (false: the sky and sun are reflected through the boat, the naive look) (Default: True).

 * - billboard_resolution
   - |integer|
   - realtime: texels along the 2-D copy's longer side (Default: 128). Accepted: [4, 4096].

 * - billboard_spp
   - |integer|
   - realtime: path-traced samples per texel of the copy (Default: 4). Accepted: [1, 4096].

 * - shadow_resolution
   - |integer|
   - realtime: texels per side of the boat's depth map from the sun (Default: 256). Accepted: [4, 8192].

 * - occluder, occluder_*
   - |shape|
   - realtime: the boat, ``<ref id="ship" name="occluder"/>`` (declared before the sea); any
     number of shapes under names beginning with ``occluder`` (its ``shapegroup`` when it
     is an ``instance``, e.g. ``occluder_geometry``; sails, rigging).

 * - environment
   - |emitter|
   - realtime: the sky, ``<ref id="sky" name="environment"/>`` (a ``sunsky`` also gives the sun).

Example (XML)::

    <bsdf type="ocean_water">
        <string name="fresnel" value="schlick"/>
        <float name="exponent" value="4"/>
        <rgb name="upwelling" value="0.02, 0.1, 0.2"/>
        <float name="roughness" value="0.1"/>
    </bsdf>

Example (Python)::

    bsdf = mi.load_dict({"type": "ocean_water", "fresnel": "exact", "roughness": 0.1,
                         "upwelling": {"type": "rgb", "value": [0.02, 0.1, 0.2]},
                         "foam_albedo": 0.8})
"""
from __future__ import annotations

import weakref

import numpy as np
import drjit as dr
import mitsuba as mi

from mi_gems.params import ParamError, parse_props
from mi_gems.registry import register_plugin
from mi_gems.ocean import water as Wt
from mi_gems.ocean import reflection as Rf
from mi_gems.ocean.grid import camera_state
from mi_gems.ocean.params import WATER_SPEC as SPEC


#: below this Beckmann alpha the reflection is a mirror (a delta lobe)
ALPHA_DELTA = 1e-3


def _hash2(p):
    """Two uniform numbers in [0, 1) per surface point (TEA of its coordinates' bits)."""
    ux = dr.reinterpret_array(mi.UInt32, p.x)
    uy = dr.reinterpret_array(mi.UInt32, p.y)
    uz = dr.reinterpret_array(mi.UInt32, p.z)
    a = mi.sample_tea_float32(ux ^ (uz * 0x9E3779B9), uy, 4)
    b = mi.sample_tea_float32(uy ^ (uz * 0x85EBCA6B), ux, 4)
    return mi.Point2f(a, b)


def _state(obj) -> bytes:
    """The values of every traversed parameter of ``obj`` as bytes (compared by value,
    outside kernel recording: what the realtime maps were built for)."""
    if obj is None:
        return b""
    params = mi.traverse(obj)
    out = []
    for k in sorted(params.keys()):
        v = params[k]
        v = v.matrix if hasattr(v, "matrix") else v
        try:
            out.append(k.encode() + np.array(v, dtype=np.float64).tobytes())
        except (TypeError, ValueError):
            out.append(k.encode() + repr(v).encode())
    return b"|".join(out)


class OceanWater(mi.BSDF):
    def __init__(self, props: mi.Properties):
        super().__init__(props)
        p = parse_props("ocean_water", props, SPEC, allow_objects=True)
        self.p = p
        self.mode = p["fresnel"]
        self.eta = float(p["eta"])
        self.f0 = Wt.f0_from_eta(self.eta)
        self.exponent = mi.Float(p["exponent"])
        self.upwelling = mi.Color3f(*p["upwelling"])
        self.foam_albedo = mi.Color3f(*p["foam_albedo"])
        dr.make_opaque(self.exponent, self.upwelling, self.foam_albedo)
        self.g = float(p["glossy_weight"])
        self.shininess = float(p["shininess"])
        self.realtime = p["reflection"] == "realtime"
        # the boat: every object parameter named occluder* (its instance, the instance's
        # shapegroup, sails, rigging ...) and the sky
        self.occluders = [v for k, v in sorted(p.items()) if k.startswith("occluder")
                          and isinstance(v, mi.Object)]
        self.environment = p.get("environment")
        for k, v in p.items():
            if k.startswith("occluder") and isinstance(v, mi.Object) and \
                    not isinstance(v, mi.Shape):
                raise ParamError("ocean_water", k, f"must be a shape (got {type(v).__name__})")
        if self.environment is not None and not isinstance(self.environment, mi.Emitter):
            raise ParamError("ocean_water", "environment", "must be an emitter (got "
                             f"{type(self.environment).__name__})")
        unknown = [k for k, v in p.items() if isinstance(v, mi.Object) and not isinstance(
            v, mi.Texture) and not k.startswith("occluder") and k != "environment"]
        if unknown:
            raise ParamError("ocean_water", unknown[0], "is unknown (objects accepted: "
                             "occluder* (shapes), environment)")
        kinds = [o.class_name() for o in self.occluders]
        if self.realtime and "Instance" in kinds and not any(k.startswith("ShapeGroup") for k in kinds):
            raise ParamError("ocean_water", "occluder", "is an instance: also give its shapegroup, "
                             "<ref id=\"...\" name=\"occluder_geometry\"/>")
        if self.realtime and self.environment is None:
            raise ParamError("ocean_water", "reflection", "= 'realtime' needs the sky: "
                             "<ref id=\"...\" name=\"environment\"/>")
        self.has_mirror = self.g < 1.0 and not self.realtime
        self.has_glossy = self.g > 0.0 and not self.realtime
        self.has_foam = False                   # set when a shape with foam attaches
        self.roughness = float(p["roughness"])
        self.has_roughness = self.roughness > 0.0
        self._roughness_attr = False            # a shape with a roughness attribute
        self._shapes: list = []
        self._maps = None
        self._occluder_scenes = None
        self._building = False                  # maps being built: skip the stale checks
        self._set_flags()

    def _set_flags(self):
        comps, flags = [], mi.BSDFFlags.FrontSide
        if self.has_mirror:
            comps.append(mi.BSDFFlags.DeltaReflection | mi.BSDFFlags.FrontSide)
        if self.has_glossy or (self.has_mirror and self.has_roughness):
            comps.append(mi.BSDFFlags.GlossyReflection | mi.BSDFFlags.FrontSide)
        comps.append(mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide)
        for c in comps:
            flags = flags | c
        self.m_components = comps
        self.m_flags = flags

    # -- the shapes that carry this BSDF ----------------------------------------------
    def attach_shape(self, ref):
        """Called by a ``gerstner`` shape (a weak reference to it) at construction."""
        self._shapes.append(ref)
        sh = ref()
        if sh is not None and getattr(sh, "foam_field", None) is not None:
            self.has_foam = True
        if sh is not None and getattr(sh, "has_roughness", False):
            self.has_roughness = self._roughness_attr = True
            self._set_flags()

    def _live_shapes(self):
        return [s for s in (r() for r in self._shapes) if s is not None]

    def reflection_emitter(self):
        """The emitter of the realtime reflection term, for the shape to carry (None in
        traced mode)."""
        if not self.realtime:
            return None
        props = mi.Properties()
        props["sampling_weight"] = 0.0          # never chosen by next-event estimation
        return _ReflectionEmitter(props, weakref.ref(self))

    # ---------------------------------------------------------------------------------
    def _fresnel(self, cos_t):
        return Wt.fresnel(cos_t, self.mode, self.exponent, self.eta)

    def _foam(self, si, active=True):
        if not self.has_foam:
            return mi.Float(0.0)
        return dr.clip(si.shape.eval_attribute_1("vertex_foam", si, active), 0.0, 1.0)

    def _alpha(self, si, active=True):
        """Beckmann alpha of the shape's unresolved waves (0: a mirror)."""
        if not self._roughness_attr:
            return mi.Float(self.roughness)
        return dr.maximum(si.shape.eval_attribute_1("vertex_roughness", si, active), 0.0)

    def _lobe_probs(self, F, f):
        """Selection probabilities of the reflection (mirror or rough), Phong, up-welling
        and foam lobes."""
        w = 1.0 - f
        pm = w * F * (1.0 - self.g) if self.has_mirror else mi.Float(0.0)
        pg = w * F * self.g if self.has_glossy else mi.Float(0.0)
        pu = w * (1.0 - F) * (1.0 - self.f0) * dr.mean(self.upwelling)
        pf = f * dr.mean(self.foam_albedo) if self.has_foam else mi.Float(0.0)
        total = pm + pg + pu + pf
        inv = dr.select(total > 0, dr.rcp(total), 0.0)
        return pm * inv, pg * inv, pu * inv, pf * inv

    @staticmethod
    def _normal(si):
        """The shading normal (local +z), or the geometric one where the interpolated
        normal faces away from a viewer the triangle faces (grazing views of wave backs:
        without this fallback those pixels would be black)."""
        ng = si.to_local(si.n)
        back = (mi.Frame3f.cos_theta(si.wi) <= 1e-4) & (dr.dot(si.wi, ng) > 1e-4)
        return dr.select(back, ng, mi.Vector3f(0.0, 0.0, 1.0))

    @staticmethod
    def _mirror(si, n):
        """Mirror direction about ``n``, kept above the geometric surface.

        With interpolated (analytic) vertex normals the mirror direction can point below
        the triangle, into the sea; as real-time water shaders do, it is then reflected
        about the geometric tangent plane (:func:`mi_gems.ocean.water.mirror_above_geometry`).
        """
        r = 2.0 * dr.dot(si.wi, n) * n - si.wi
        return Wt.mirror_above_geometry(r, si.to_local(si.n))

    def _setup(self, si, active=True):
        n = self._normal(si)
        cos_o = dr.dot(si.wi, n)
        F = self._fresnel(cos_o)
        alpha = self._alpha(si, active)
        return n, cos_o, F, self._foam(si, active), alpha

    def _microfacet(self, alpha):
        return mi.MicrofacetDistribution(mi.MicrofacetType.Beckmann,
                                         dr.maximum(alpha, ALPHA_DELTA), True)

    def _rough(self, si, wo, n, alpha):
        """(f cos, pdf) of the rough reflection (Walter et al. 2007, Beckmann, visible
        normals) in the frame of ``n``: F(wi.m) D G / (4 cos_i), D_vis / (4 wo.m)."""
        fr = mi.Frame3f(n)
        wi_l, wo_l = fr.to_local(si.wi), fr.to_local(wo)
        distr = self._microfacet(alpha)
        m = dr.normalize(wi_l + wo_l)
        ok = (wi_l.z > 0) & (wo_l.z > 0)
        D = distr.eval(m)
        G = distr.G(wi_l, wo_l, m)
        Fm = self._fresnel(dr.dot(wi_l, m))
        value = Fm * D * G / (4.0 * dr.maximum(wi_l.z, 1e-6))
        pdf = distr.pdf(wi_l, m) / (4.0 * dr.maximum(dr.abs(dr.dot(wo_l, m)), 1e-6))
        return dr.select(ok, value, 0.0), dr.select(ok, pdf, 0.0)

    def _smooth(self, si, wo, n, cos_o, F, f, alpha, pm, pg, pu, pf):
        """(f cos, pdf) of every non-delta lobe for direction ``wo``."""
        cos_i = dr.dot(wo, n)
        ok = (cos_o > 0) & (cos_i > 0)
        Fi = self._fresnel(cos_i)
        # up-welling: (1 - F_o)(1 - F_i) rho / pi cos_i, under the foam
        value = self.upwelling * ((1.0 - f) * (1.0 - F) * (1.0 - Fi) * dr.inv_pi * cos_i)
        pdf = (pu + pf) * dr.inv_pi * cos_i
        if self.has_foam:
            value += self.foam_albedo * (f * dr.inv_pi * cos_i)
        if self.has_glossy:
            r = 2.0 * cos_o * n - si.wi
            lobe = Wt.phong_lobe(dr.dot(wo, r), self.shininess)
            value += (1.0 - f) * F * self.g * lobe  # f cos = F g (n+1)/(2 pi) cos^n alpha
            pdf += pg * lobe
        if self.has_mirror and self.has_roughness:
            rough = alpha > ALPHA_DELTA
            v_r, p_r = self._rough(si, wo, n, alpha)
            value += dr.select(rough, (1.0 - f) * (1.0 - self.g) * v_r, 0.0)
            pdf += dr.select(rough, pm * p_r, 0.0)
        return dr.select(ok, value, 0.0), dr.select(ok, pdf, 0.0)

    def sample(self, ctx, si, sample1, sample2, active=True):
        n, cos_o, F, f, alpha = self._setup(si, active)
        active = active & (cos_o > 0)
        pm, pg, pu, pf = self._lobe_probs(F, f)
        bs = mi.BSDFSample3f()
        wo = mi.Frame3f(n).to_world(mi.warp.square_to_cosine_hemisphere(sample2))
        sel_mirror = sample1 < pm
        rough = (alpha > ALPHA_DELTA) if self.has_roughness else mi.Bool(False)
        sel_delta = sel_mirror & ~rough
        if self.has_glossy:
            sel_glossy = ~sel_mirror & (sample1 < pm + pg)
            lx, ly, lz = Wt.phong_sample(sample2.x, sample2.y, self.shininess)
            r = 2.0 * cos_o * n - si.wi
            wo_g = mi.Frame3f(r).to_world(mi.Vector3f(lx, ly, lz))
            wo = dr.select(sel_glossy, wo_g, wo)
        if self.has_mirror:
            if self.has_roughness:
                fr = mi.Frame3f(n)
                wi_l = fr.to_local(si.wi)
                m, _ = self._microfacet(alpha).sample(wi_l, sample2)
                wo_r = fr.to_world(2.0 * dr.dot(wi_l, m) * m - wi_l)
                wo = dr.select(sel_mirror & rough, wo_r, wo)
            wo = dr.select(sel_delta, self._mirror(si, n), wo)
        value, pdf = self._smooth(si, wo, n, cos_o, F, f, alpha, pm, pg, pu, pf)
        weight = dr.select(pdf > 0, value / dr.select(pdf > 0, pdf, 1.0), 0.0)
        # the mirror lobe: weight (1 - f) F (1 - g) / pm
        w_m = dr.select(pm > 0, (1.0 - f) * F * (1.0 - self.g) / dr.select(pm > 0, pm, 1.0), 0.0)
        bs.wo = wo
        bs.pdf = dr.select(sel_delta, pm, pdf)
        bs.eta = 1.0
        smooth_type = mi.UInt32(+mi.BSDFFlags.DiffuseReflection)
        if self.has_glossy:
            smooth_type = dr.select(sel_glossy, mi.UInt32(+mi.BSDFFlags.GlossyReflection),
                                    smooth_type)
        if self.has_roughness and self.has_mirror:
            smooth_type = dr.select(sel_mirror & rough, mi.UInt32(+mi.BSDFFlags.GlossyReflection),
                                    smooth_type)
        bs.sampled_type = dr.select(sel_delta, mi.UInt32(+mi.BSDFFlags.DeltaReflection),
                                    smooth_type)
        bs.sampled_component = dr.select(sel_mirror, mi.UInt32(0), mi.UInt32(1))
        weight = dr.select(sel_delta, mi.Color3f(w_m), weight)
        active = active & (bs.pdf > 0) & (dr.select(sel_delta, 1.0, dr.dot(wo, n)) > 0)
        return (bs, dr.select(active, weight, 0.0))

    def eval(self, ctx, si, wo, active=True):
        n, cos_o, F, f, alpha = self._setup(si, active)
        pm, pg, pu, pf = self._lobe_probs(F, f)
        value, _ = self._smooth(si, wo, n, cos_o, F, f, alpha, pm, pg, pu, pf)
        return dr.select(active, value, 0.0)

    def pdf(self, ctx, si, wo, active=True):
        n, cos_o, F, f, alpha = self._setup(si, active)
        pm, pg, pu, pf = self._lobe_probs(F, f)
        _, pdf = self._smooth(si, wo, n, cos_o, F, f, alpha, pm, pg, pu, pf)
        return dr.select(active, pdf, 0.0)

    def eval_pdf(self, ctx, si, wo, active=True):
        n, cos_o, F, f, alpha = self._setup(si, active)
        pm, pg, pu, pf = self._lobe_probs(F, f)
        value, pdf = self._smooth(si, wo, n, cos_o, F, f, alpha, pm, pg, pu, pf)
        return dr.select(active, value, 0.0), dr.select(active, pdf, 0.0)

    # -- realtime reflections -------------------------------------------------------
    def _state_of(self, shape) -> bytes:
        """What the maps depend on: camera, occluder, environment (values)."""
        cam = camera_state(shape._sensor) if shape._sensor is not None else b""
        return b"#".join([cam, *[_state(o) for o in self.occluders], _state(self.environment)])

    def refresh_maps(self, shape, force: bool = False):
        """(Re)build the sun, the 2-D copy and the depth map when what they depend on
        changed (or ``force``).  The sea calls it after every time step and every
        ``mi.traverse(...).update()`` (:mod:`mi_gems.ocean.follow`)."""
        if not self.realtime:
            return
        if shape._sensor is None:
            raise ParamError("ocean_water", "reflection", "= 'realtime' needs the sea to have "
                             "the camera as a child: <ref id=\"...\" name=\"sensor\"/>")
        if abs(shape.to_world_matrix[2, 2] - 1.0) > 1e-6:
            raise ParamError("ocean_water", "reflection", "= 'realtime' needs a horizontal sea "
                             "(the gerstner shape's to_world must keep z up)")
        state = self._state_of(shape)
        if not force and self._maps is not None and self._maps["state"] == state:
            return
        self._building = True
        try:
            self._build_maps(shape)
            # what the maps were built for, read after building (the small scenes'
            # acceleration structures were rebuilt from the occluder's current values)
            self._maps["state"] = self._state_of(shape)
        finally:
            self._building = False

    def _build_maps(self, shape):
        m = shape.to_world_matrix
        sea_z = float(m[2, 3])
        eye = np.array(shape._sensor.world_transform().matrix, np.float64).reshape(4, 4)[:3, 3]
        sun = Rf.sun_of_environment(self.environment)
        maps = {"sun": sun, "billboard": None, "shadow": None}

        if self.occluders and self.p["occlusion"]:
            if self._occluder_scenes is None:
                self._occluder_scenes = Rf.OccluderScenes(self.occluders)
            scenes = self._occluder_scenes
            scenes.refresh(self.environment, _state(self.environment))
            bb = Rf.Billboard(self.p["billboard_resolution"], self.p["billboard_spp"])
            bb.build(scenes.lit, eye, sea_z)
            maps["billboard"] = bb
            if maps["sun"] is not None:
                sm = Rf.SunShadowMap(self.p["shadow_resolution"])
                sm.build(scenes.alone, maps["sun"].direction, sea_z)
                maps["shadow"] = sm
        self._maps = maps


    def realtime_radiance(self, si, active=True):
        """The realtime reflection term at a sea hit (the emitter's eval)."""
        if self._building or self._maps is None:
            return mi.Color3f(0.0)             # recorded while the maps are being built
        maps = self._maps
        n = self._normal(si)
        cos_o = dr.dot(si.wi, n)
        active = active & (cos_o > 0)
        F = self._fresnel(cos_o)
        f = self._foam(si, active)
        r_l = self._mirror(si, n)
        F_r = F                                 # Fresnel weight of the looked-up ray
        alpha = self._alpha(si, active)
        rough = alpha > ALPHA_DELTA
        if self.has_roughness:
            # "a few pixels of noise break up the reflection": one microfacet normal per
            # surface point from a hash of its position (no sampler here), the look-up
            # along its mirror direction, weighted as a visible-normal sample, F(wi.m) G1
            fr = mi.Frame3f(n)
            wi_f = fr.to_local(si.wi)
            u = _hash2(si.p)
            distr = self._microfacet(alpha)
            m, _ = distr.sample(wi_f, u)
            ro = 2.0 * dr.dot(wi_f, m) * m - wi_f
            ok = rough & (ro.z > 0)
            r_l = dr.select(ok, fr.to_world(ro), r_l)
            F_r = dr.select(ok, self._fresnel(dr.dot(wi_f, m)) * distr.smith_g1(ro, m),
                            dr.select(rough, 0.0, F))
        r = si.to_world(r_l)
        r = mi.Vector3f(r.x, r.y, dr.abs(r.z))  # the shader's r.z = |r.z|: no sea below the sky
        sky, disk = Rf.sky_without_sun_dr(self.environment, maps["sun"], r)
        L = sky
        if maps["billboard"] is not None:
            C, a = maps["billboard"].lookup_dr(si.p, r)
            L = (1.0 - a) * sky + C
        L = F_r * L
        sun = maps["sun"]
        if sun is not None:
            vis = maps["shadow"].visibility_dr(si.p) if maps["shadow"] is not None \
                else mi.Float(1.0)
            s = sun.packed.vec("direction")     # kernel parameters, not literals
            E = sun.packed.vec("irradiance", mi.Color3f)
            L_sun = (1.0 - self.g) * F * disk        # a mirror: the disk along r
            if self.has_roughness:              # rough: the sun through the lobe, analytic
                v_r, _ = self._rough(si, si.to_local(s), n, alpha)  # F(wi.m) D G / (4 cos_o)
                L_sun = dr.select(rough, (1.0 - self.g) * v_r * E, L_sun)
            if self.g > 0:
                lit = dr.dot(si.to_world(n), s) > 0
                L_sun += dr.select(lit, F * self.g * Wt.phong_lobe(dr.dot(r, s), self.shininess),
                                   0.0) * E
            L = L + vis * L_sun
        return dr.select(active, (1.0 - f) * L, 0.0)

    # ---------------------------------------------------------------------------------
    def traverse(self, cb):
        cb.put("exponent", self.exponent, mi.ParamFlags.NonDifferentiable)
        cb.put("upwelling", self.upwelling, mi.ParamFlags.NonDifferentiable)

    def parameters_changed(self, keys):
        dr.make_opaque(self.exponent, self.upwelling)

    def to_string(self):
        return (f"OceanWater[fresnel={self.mode}, exponent={self.p['exponent']}, "
                f"eta={self.eta}, upwelling={self.p['upwelling']}, glossy_weight={self.g}, "
                f"reflection={self.p['reflection']}]")


class _ReflectionEmitter(mi.Emitter):
    """Emits ``ocean_water``'s realtime reflection term from the sea surface; zero
    sampling weight, zero pdf: reached only by rays that hit the sea."""

    def __init__(self, props, bsdf_ref):
        super().__init__(props)
        self.m_flags = mi.EmitterFlags.Surface
        self._bsdf = bsdf_ref
        self._shape = None

    def attach_shape(self, ref):
        self._shape = ref

    def refresh(self):
        b, s = self._bsdf(), self._shape() if self._shape is not None else None
        if b is not None and s is not None:
            b.refresh_maps(s)

    def eval(self, si, active=True):
        b = self._bsdf()
        if b is None:
            return mi.Color3f(0.0)
        return b.realtime_radiance(si, active)

    def sample_direction(self, it, sample, active=True):
        return dr.zeros(mi.DirectionSample3f), mi.Color3f(0.0)

    def pdf_direction(self, it, ds, active=True):
        return mi.Float(0.0)

    def eval_direction(self, it, ds, active=True):
        return mi.Color3f(0.0)

    def sample_ray(self, time, sample1, sample2, sample3, active=True):
        return dr.zeros(mi.Ray3f), mi.Color3f(0.0)

    def sample_position(self, time, sample, active=True):
        return dr.zeros(mi.PositionSample3f), mi.Float(0.0)

    def traverse(self, cb):
        pass

    def to_string(self):
        return "OceanWaterReflection[]"


register_plugin("bsdf", "ocean_water", OceanWater)
