"""
Shadow-map path tracer (:monosp:`osm_path`)
-------------------------------------------

A unidirectional path tracer with next-event estimation and multiple importance
sampling that behaves like Mitsuba's ``path`` and drives every **shadow-map emitter** of
the scene (:monosp:`osm`: hair opacity maps; :monosp:`shadowmap`: depth maps with PCF /
PCSS and texture-space diffusion, whose map stands for every shape, so its light traces no
shadow rays; see :mod:`mi_gems.shadow`):

* before each render it builds, or rebuilds when what they depend on changed through
  ``mi.traverse``, the maps of every shadow-map emitter (``shadows="maps"``), or drops
  them (``shadows="rays"``: the ray-traced reference);
* the shadow rays of such an emitter are traced against the scene **without** the shapes
  its maps stand for (for ``osm``: the hair), and its light is multiplied by the maps'
  visibility at the shading point (for ``osm``: T with the shading fibre left out of its
  own shadow).  Those shadow-ray scenes are rebuilt when a shape they contain changes
  through ``mi.traverse`` (a moving floor or head shadows where it is now);
* unless ``fibre_self_shadow`` is set, a shadow ray that leaves a hair fibre passes through
  that fibre (its segment and the neighbouring ones): the fibre BSDF (Chiang 2016,
  Marschner 2003) is a far-field model that already includes the light's passage through
  its own fibre, so a fibre must not shadow itself.  Other fibres still occlude the
  shadow rays of the other emitters, and of every emitter with ``shadows="rays"``: this is
  *reference A* of :mod:`mi_gems.validation.case_osm`.  With ``shadows="rays"`` the
  estimator is Mitsuba's ``path``: ``tests/test_osm_integrator.py`` renders both on the
  bundled hair scene and compares them.

**Dual scattering** (``multiple_scattering="dual"``, :mod:`mi_gems.hair.dual`): the light of
every delta emitter reaches a hair fibre as in Zinke et al. 2008 -- direct, forward-scattered
through the fibres in front (global) and backscattered by the hair around it (local) -- and
reaches other surfaces through the hair.  The fibres in front are counted in the deep
opacity maps of an ``osm`` emitter (``shadows="maps"``; the real-time variant) or by shadow
rays through the curves, each fibre at its own angle (``shadows="rays"``; the paper's
offline variant).  The fibre statistics are integrated from the hair's ``marschner`` /
``marschner_table`` BSDF at the first render and again whenever its parameters change
through ``mi.traverse``.  Reference: ``shadows="rays"``, ``multiple_scattering="none"``
and a large ``max_depth`` (path tracing, reference B).

A shadow-map emitter under any other integrator raises a one-line error naming
``osm_path``: at load for scenes loaded by ``mi-gems`` (``mi_gems.render.load_scene``),
at the first render for ``mi.load_file`` / ``mi.load_dict``.  Scenes without hair or
without shadow-map emitters build nothing and render like ``path``.  Extension point: :meth:`OSMPathIntegrator.emitter_sample` is the one
place where a sampled light is shadowed (``shadow_factor``) and shaded; dual scattering
plugs in there (:meth:`OSMPathIntegrator.emitter_sample_dual`).

.. pluginparameters::

 * - max_depth
   - |integer|
   - longest path depth (-1: unbounded; 2: direct light only) (Default: -1). Accepted: [-1, inf].

 * - rr_depth
   - |integer|
   - depth from which Russian roulette starts (Default: 5). Accepted: [1, inf].

 * - hide_emitters
   - |boolean|
   - hide directly visible emitters (Default: False).

 * - shadows
   - |string|
   - how shadow-map emitters (``osm``, ``shadowmap``) shadow their light: 'maps' (the maps; their shadow rays skip the shapes the maps stand for) or 'rays' (maps never built, shadow rays traced against every shape: the ray-traced reference) (Default: 'maps'). Accepted: one of 'maps', 'rays'.

 * - fibre_self_shadow
   - |boolean|
   - let a hair fibre occlude the shadow rays that leave it; off by default: the fibre BSDF is a far-field model that already accounts for the light crossing its own fibre.  On the bundled hair scene the two settings differ by 0.006 % in mean brightness and both match Mitsuba's ``path`` (``python -m mi_gems.validation.case_osm anchor``: self_shadow_mean_ratio) (Default: False).

 * - multiple_scattering
   - |string|
   - multiple scattering in hair for the delta lights: 'none' (single scattering; longer paths only by path tracing, max_depth) or 'dual' (Zinke et al. 2008: global and local multiple scattering from the number of fibres in front, counted in the deep opacity maps of the shadow-map emitter with shadows='maps', by shadow rays through the curves with shadows='rays'; deeper paths (max_depth > 2) trace the light other surfaces reflect, never a path from hair to hair again). Needs marschner or marschner_table hair (Default: 'none'). Accepted: one of 'none', 'dual'.

 * - d_f
   - |float|
   - dual scattering: forward density factor, the share of the forward-scattered light that stays in the hair and reaches the shading point (Default: 0.7). Accepted: [0, 1].

 * - d_b
   - |float|
   - dual scattering: backward density factor, the share of the light backscattered by the hair around the shading point that returns to it (Default: 0.7). Accepted: [0, 1].

 * - fibre_count
   - |string|
   - dual scattering from the maps' expected count n of fibres in front: 'poisson' (T_f = E[a_f^N], N Poisson of mean n, as the maps' visibility exp(-n)) or 'mean' (Zinke et al.'s a_f^n) (Default: 'poisson'). Accepted: one of 'poisson', 'mean'.

Example (XML)::

    <integrator type="osm_path">
        <integer name="max_depth" value="2"/>
        <string name="shadows" value="maps"/>
        <string name="multiple_scattering" value="dual"/>
    </integrator>

Example (Python)::

    integrator = mi.load_dict({"type": "osm_path", "max_depth": 2, "shadows": "rays"})
    # dual scattering from the maps of the scene's osm emitter (marschner hair):
    dual = mi.load_dict({"type": "osm_path", "max_depth": 2, "multiple_scattering": "dual"})
"""
from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np

from mi_gems.hair import dual as _dual
from mi_gems.hair import frames as _frames
from mi_gems.hair.dual_scene import DUAL_SPEC, DualScattering
from mi_gems.hair.osm_scene import is_curve_shape
from mi_gems.params import parse_props
from mi_gems.registry import register_plugin
from mi_gems.render import register_scene_hook
from mi_gems.shadow import (ShadowScenes, driving, is_shadow_map_emitter, ptr_ids, require_driver,
                            shape_ids)
from mi_gems.shadow.params import PATH_SPEC

# the tables live with the machinery (mi_gems.shadow.params) and the hair maths (dual_scene)
SPEC = PATH_SPEC + DUAL_SPEC


def _mis(a, b):
    a2 = a * a
    w = a2 / (a2 + b * b)
    return dr.select(dr.isfinite(w), w, 0.0)


def _any_equal(value, ids):
    out = mi.Bool(False)
    for i in ids:
        out |= value == i
    return out


class OSMPathIntegrator(mi.SamplingIntegrator):
    #: the driver of every shadow-map emitter (mi_gems.shadow.require_driver)
    drives_shadow_maps = True

    def __init__(self, props):
        super().__init__(props)
        p = parse_props("osm_path", props, SPEC)
        self.max_depth = p["max_depth"] if p["max_depth"] >= 0 else 2 ** 31 - 1
        self.rr_depth = p["rr_depth"]
        self.hide_emitters = p["hide_emitters"]
        self.fibre_self_shadow = p["fibre_self_shadow"]
        self.use_maps = p["shadows"] == "maps"
        self.shadow_scenes = ShadowScenes()
        self._prepared = None
        # -- dual scattering (multiple_scattering="dual"): mi_gems.hair.dual ---------------
        self.dual = (DualScattering(p["d_f"], p["d_b"], p["fibre_count"])
                     if p["multiple_scattering"] == "dual" else None)

    # -- preparation (Python, once per render) ---------------------------------------------
    def prepare_scene(self, scene):
        """Build/rebuild the maps; collect the shadow-ray scenes and the hair fibres."""
        sm = [e for e in scene.emitters() if is_shadow_map_emitter(e)]
        groups = {}       # excluded shapes -> emitters whose shadow rays skip them
        for e in sm:
            if self.use_maps:
                e.update_maps(scene)
                excl = frozenset(s.ptr for s in e.casters(scene))
            else:
                e.clear_maps(scene)
                excl = frozenset()
            if excl:
                groups.setdefault(excl, []).append(e)
        self.shadow_scenes.update(scene, list(groups))
        fibres = [s for s in scene.shapes() if is_curve_shape(s)]
        rmax = 0.0
        for s in fibres:
            cp = np.array(mi.traverse(s)["control_points"]).reshape(-1, 4)
            rmax = max(rmax, float(np.abs(cp[:, 3]).max()) if cp.size else 0.0)
        self._prepared = {
            "key": shape_ids(scene), "emitters": sm,
            "mapped": [(ptr_ids([e], mi.EmitterPtr)[0], e) for e in sm if self.use_maps],
            "groups": [(ptr_ids(es, mi.EmitterPtr), self.shadow_scenes.get(excl))
                       for excl, es in groups.items()],
            "fibre_ids": ptr_ids(fibres, mi.ShapePtr), "rmax": dr.opaque(mi.Float, rmax)}
        if self.dual is not None:
            P = self._prepared
            P["dual"] = self.dual.update(fibres, P["fibre_ids"]) if fibres else []
            # emitters whose maps count the fibres in front (the others: counting shadow rays)
            P["counted"] = [(i, e) for i, e in P["mapped"] if hasattr(e, "fibres_in_front")]
        return self._prepared

    def render(self, scene, sensor=0, seed=0, spp=0, develop=True, evaluate=True):
        self.prepare_scene(scene)
        with driving():
            return super().render(scene, sensor, seed, spp, develop, evaluate)

    def _state(self, scene):
        P = self._prepared
        return P if P is not None and P["key"] == shape_ids(scene) else self.prepare_scene(scene)

    # -- shadows ---------------------------------------------------------------------------
    def _visible(self, scene, si, ds, active):
        """Shadow ray toward the sampled light: against the scene without the shapes the
        light's maps stand for, or (other lights) the whole scene."""
        P = self._state(scene)
        ray = dr.select(dr.isfinite(ds.dist), si.spawn_ray_to(ds.p), si.spawn_ray(ds.d))
        if not P["groups"]:
            return active & ~self._occluded(scene, si, ray, P, active)
        eid = dr.reinterpret_array(mi.UInt32, ds.emitter)
        rest = mi.Bool(active)
        occluded = mi.Bool(False)
        for ids, shadow in P["groups"]:
            mine = active & _any_equal(eid, ids)
            rest &= ~mine
            if shadow is not None:       # None: the maps stand for every shape
                occluded = dr.select(mine, shadow.ray_test(ray, mine), occluded)
        occluded = dr.select(rest, self._occluded(scene, si, ray, P, rest), occluded)
        return active & ~occluded

    def shadow_factor(self, scene, si, ds, active):
        """The maps' visibility of the sampled light at ``si`` (1 for other lights)."""
        P = self._state(scene)
        T = mi.Float(1.0)
        if not P["mapped"]:
            return T
        eid = dr.reinterpret_array(mi.UInt32, ds.emitter)
        for i, e in P["mapped"]:
            mask = active & (eid == i)
            T = dr.select(mask, e.visibility(si, mask), T)
        return T

    @dr.syntax
    def _occluded(self, scene, si, ray, P, active):
        """Shadow ray against the whole scene; without ``fibre_self_shadow`` a hit on the
        fibre segment the ray leaves from (or a neighbouring segment of the same shape) is
        passed through: a far-field fibre does not shadow itself."""
        if dr.hint(not P["fibre_ids"] or self.fibre_self_shadow, mode="scalar"):
            return scene.ray_test(ray, active)
        sid = dr.reinterpret_array(mi.UInt32, si.shape)
        on_fibre = _any_equal(sid, P["fibre_ids"])
        prim = mi.Int32(si.prim_index)
        step = P["rmax"] * 1e-3
        ray = mi.Ray3f(ray)
        occluded = mi.Bool(False)
        todo = mi.Bool(active)
        while dr.hint(todo, label="osm_path_shadow", max_iterations=-1):
            pi = scene.ray_intersect_preliminary(ray, coherent=False, active=todo)
            hit = pi.is_valid()
            own = hit & on_fibre & (dr.reinterpret_array(mi.UInt32, pi.shape) == sid) & \
                (dr.abs(mi.Int32(pi.prim_index) - prim) <= 1)
            occluded |= hit & ~own
            adv = pi.t + step
            ray.o = dr.select(own, ray.o + ray.d * adv, ray.o)
            ray.maxt = dr.select(own, ray.maxt - adv, ray.maxt)
            todo = own & (ray.maxt > 0)
        return occluded

    # -- the path tracer -----------------------------------------------------------------
    def emitter_sample(self, scene, si, bsdf, ctx, sample, active):
        """Next-event estimation: sample a light, shadow it (shadow ray, then the maps'
        ``shadow_factor``), shade it.  Returns (contribution without the path throughput,
        the visibility mask)."""
        if self.dual is not None and self._state(scene).get("dual"):
            return self.emitter_sample_dual(scene, si, bsdf, ctx, sample, active)
        ds, em_w = scene.sample_emitter_direction(si, sample, False, active)
        active &= ds.pdf != 0.0
        vis = self._visible(scene, si, ds, active)
        em_w = em_w * self.shadow_factor(scene, si, ds, vis)
        f_em, pdf_em = bsdf.eval_pdf(ctx, si, si.to_local(ds.d), vis)
        mis_em = dr.select(ds.delta, 1.0, _mis(ds.pdf, pdf_em))
        return mis_em * f_em * em_w, vis

    def emitter_sample_dual(self, scene, si, bsdf, ctx, sample, active):
        """:meth:`emitter_sample` with dual scattering (:mod:`mi_gems.hair.dual`) for the
        delta lights: the fibres in front from the light's maps where it has them, else by
        counting shadow rays; fibres get the direct, global and local terms, other surfaces
        the light transmitted through the hair.  Other lights as :meth:`emitter_sample`."""
        P = self._state(scene)
        D, fibres = self.dual, P["dual"]
        ds, em_w = scene.sample_emitter_direction(si, sample, False, active)
        active &= ds.pdf != 0.0
        f_em, pdf_em = bsdf.eval_pdf(ctx, si, si.to_local(ds.d), active)
        dual = active & ds.delta
        sid = dr.reinterpret_array(mi.UInt32, si.shape)
        eid = dr.reinterpret_array(mi.UInt32, ds.emitter)
        on_fibre = active & _any_equal(sid, P["fibre_ids"])
        # fibres in front: maps (expected count n, visibility V) ...
        n, V, maps = mi.Float(0.0), mi.Float(1.0), mi.Bool(False)
        for i, e in P["counted"]:
            m = dual & (eid == i)
            n_e, V_e = e.fibres_in_front(si, m)
            n, V = dr.select(m, n_e, n), dr.select(m, V_e, V)
            maps |= m
        rays = dual & ~maps
        vis = self._visible(scene, si, ds, active & ~rays)     # maps: the non-hair geometry
        # ... or shadow rays through the real curves (each fibre at its own angle)
        ray = dr.select(dr.isfinite(ds.dist), si.spawn_ray_to(ds.p), si.spawn_ray(ds.d))
        occl, count, log_t, s2_r = D.count(scene, si, ray, fibres, P["fibre_ids"], P["rmax"],
                                           on_fibre, rays)
        frame, wi_f = _frames.local_wi(si, on_fibre, True)
        wo_f = _frames.local_wo(si, frame, si.to_local(ds.d))
        theta = dr.asin(dr.clip(wo_f.y, -1.0, 1.0))
        rows = D.select_rows(fibres, sid, theta, on_fibre)
        iso = D.iso_row(fibres)
        row = {k: dr.select(on_fibre, rows[k], iso[k]) for k in ("a_f", "beta2_f")}
        T_m, s2_m = _dual.forward_from_count(row, n, D.count_model)
        T_f = dr.select(rays, dr.exp(log_t), T_m)
        s2 = dr.select(rays, s2_r, s2_m)
        V = dr.select(rays, dr.select((count == 0) & ~occl, 1.0, 0.0), V)
        vis = dr.select(rays, active & ~occl, vis)
        F = f_em * (V + D.d_f * dr.maximum(T_f - V, 0.0))       # not a fibre: transmitted light
        for i, tabs, _ in fibres:
            m = on_fibre & (sid == i)
            F_i = _dual.fibre_radiance_factor(tabs, rows, wi_f, wo_f, f_em, V, T_f, s2, D.d_f,
                                              D.d_b, m)
            F = dr.select(m, F_i, F)
        em_w_std = em_w * self.shadow_factor(scene, si, ds, vis & ~dual)
        mis_em = dr.select(ds.delta, 1.0, _mis(ds.pdf, pdf_em))
        Ld = dr.select(dual, F * em_w, mis_em * f_em * em_w_std)
        return Ld, vis

    @dr.syntax
    def sample(self, scene, sampler, ray, medium=None, active=True):
        ctx = mi.BSDFContext()
        ray = mi.Ray3f(ray)
        L = mi.Spectrum(0.0)
        beta = mi.Spectrum(1.0)
        eta = mi.Float(1.0)
        depth = mi.UInt32(0)
        valid_ray = mi.Bool(False)
        active = mi.Bool(active)
        prev_si = dr.zeros(mi.SurfaceInteraction3f)
        prev_pdf = mi.Float(1.0)
        prev_delta = mi.Bool(True)
        prev_hair = mi.Bool(False)        # dual scattering: the previous vertex was on hair
        hide = self.hide_emitters
        max_depth = self.max_depth
        rr_depth = self.rr_depth

        while dr.hint(active, label="osm_path"):
            si = scene.ray_intersect(ray, ray_flags=mi.RayFlags.All, coherent=(depth == 0))

            # emission from the surface hit, MIS-weighted against the previous NEE
            ds_hit = mi.DirectionSample3f(scene, si=si, ref=prev_si)
            em_pdf = scene.pdf_emitter_direction(prev_si, ds_hit, ~prev_delta)
            mis_hit = dr.select(prev_delta, 1.0, _mis(prev_pdf, em_pdf))
            active_e = active & ((depth > 0) | (not hide))
            Le = ds_hit.emitter.eval(si, active_e)
            L = dr.select(active_e, L + beta * mis_hit * Le, L)

            active_next = ((depth + 1) < max_depth) & si.is_valid() & active
            if dr.hint(self.dual is not None, mode="scalar"):
                # dual scattering stands for every path from hair to hair: not traced again
                on_hair = si.is_valid() & _any_equal(dr.reinterpret_array(mi.UInt32, si.shape),
                                                     self._state(scene)["fibre_ids"])
                active_next &= ~(prev_hair & on_hair)
                prev_hair = on_hair
            bsdf = si.bsdf(ray)

            # next-event estimation
            active_em = active_next & mi.has_flag(bsdf.flags(), mi.BSDFFlags.Smooth)
            Ld, vis = self.emitter_sample(scene, si, bsdf, ctx, sampler.next_2d(), active_em)
            L = dr.select(vis, L + beta * Ld, L)

            # BSDF sampling
            bs, bsdf_w = bsdf.sample(ctx, si, sampler.next_1d(), sampler.next_2d(), active_next)
            ray = si.spawn_ray(si.to_world(bs.wo))
            beta = dr.select(active_next, beta * bsdf_w, beta)
            eta = dr.select(active_next, eta * bs.eta, eta)
            valid_ray |= active & si.is_valid() & ~mi.has_flag(bsdf.flags(), mi.BSDFFlags.Null)
            prev_si = dr.detach(si, True)
            prev_pdf = bs.pdf
            prev_delta = mi.has_flag(bs.sampled_type, mi.BSDFFlags.Delta)
            depth = dr.select(si.is_valid(), depth + 1, depth)

            # Russian roulette
            q = dr.minimum(dr.max(beta) * eta * eta, 0.95)
            rr = depth >= rr_depth
            keep = sampler.next_1d() < q
            beta = dr.select(rr & keep, beta * dr.rcp(q), beta)
            active = active_next & (~rr | keep) & (dr.max(beta) != 0.0) & (bs.pdf > 0.0)

        return L, valid_ray, []

    def to_string(self):
        return (f"OSMPathIntegrator[max_depth={self.max_depth}, rr_depth={self.rr_depth}, "
                f"shadows={'maps' if self.use_maps else 'rays'}, fibre_self_shadow={self.fibre_self_shadow}, "
                f"multiple_scattering={'dual' if self.dual is not None else 'none'}]")


register_plugin("integrator", "osm_path", OSMPathIntegrator,
                variants=lambda v: v.startswith(("llvm_", "cuda_")))
register_scene_hook("shadow_map_driver", require_driver)   # the load-time check
