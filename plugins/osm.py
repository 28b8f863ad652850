"""
Opacity shadow map emitter (:monosp:`osm`)
------------------------------------------

Wraps a nested ``spot``, ``point`` or ``directional`` emitter: the light reaching a
shading point is the nested emitter's, times the hair transmittance
``T = exp(-kappa * Omega(p))`` read from opacity shadow maps (Kim & Neumann 2001) or deep
opacity maps (Yuksel & Keyser 2008, the last layer extending to infinity) built from the
scene's hair curves (:mod:`mi_gems.hair.osm`, on the shadow-map machinery of
:mod:`mi_gems.shadow`).

It needs the :monosp:`osm_path` integrator, which builds the maps before the first
render, rebuilds them when the hair control points or the light change through
``mi.traverse``, traces this emitter's shadow rays against the non-hair geometry only
(the maps stand in for the hair) and applies T with the shading fibre left out of its own
shadow.  Under any other integrator the maps would be ignored, so a one-line error
(``osm: emitter 'key' needs the osm_path integrator ...``) is raised at load for a scene
loaded by ``mi-gems`` (``mi_gems.render.load_scene``: ``mi-gems render``, ``validate``,
``bench``), and at the first render for a scene loaded by ``mi.load_file`` /
``mi.load_dict`` directly (Mitsuba gives a Python emitter no hook at load time).  A scene
without hair builds nothing (T = 1).

.. pluginparameters::

 * - slices
   - |integer|
   - number of opacity slices (uniform) or layers (deep; the last one extends to infinity) (Default: 16). Accepted: [1, 256].

 * - resolution
   - |integer|
   - map resolution (texels per side; per cube face for a point light inside the hair) (Default: 512). Accepted: [4, 4096].

 * - kappa
   - |float|
   - extinction applied to the optical depth: T = exp(-kappa * Omega); 1 is physical for opaque fibres, lower values mimic light transmitted through fibres (Default: 1). Accepted: [0, 1000].
   - |exposed|

 * - layout
   - |string|
   - slice placement: 'uniform' (Kim & Neumann 2001, planes over the hair's depth range) or 'deep' (Yuksel & Keyser 2008, layers from each texel's first hit) (Default: 'uniform'). Accepted: one of 'uniform', 'deep'.

 * - lod
   - |float|
   - fraction of the strands splatted into the maps (opacity scaled by 1/lod) (Default: 1). Accepted: [0.0001, 1].

 * - deep_extent
   - |float|
   - deep layout: depth covered by the finite layers behind the first hit, in world units (0: a sixth of the hair's depth range); the last layer takes everything behind (Default: 0). Accepted: [0, inf].

 * - hair
   - |string|
   - comma-separated ids of the shapes that count as hair (empty: every linearcurve / bsplinecurve shape) (Default: '').

 * - (nested emitter)
   - |object|
   - the light: ``spot``, ``point`` or ``directional`` (required, exactly one).

Example (XML)::

    <integrator type="osm_path"/>
    <emitter type="osm">
        <integer name="slices" value="4"/>
        <string name="layout" value="deep"/>
        <emitter type="spot">
            <transform name="to_world"><lookat origin="1, 2, 1" target="0, 0, 0"/></transform>
            <float name="cutoff_angle" value="25"/>
            <rgb name="intensity" value="20"/>
        </emitter>
    </emitter>
    <shape type="linearcurve">
        <string name="filename" value="data/nalu_osm_hair.txt"/>
        <bsdf type="hair"/>
    </shape>

Example (Python)::

    scene = mi.load_dict({
        "type": "scene",
        "integrator": {"type": "osm_path"},
        "key": {"type": "osm", "slices": 4, "layout": "deep",
                "light": {"type": "spot", "cutoff_angle": 25.0, "intensity": 20.0,
                          "to_world": mi.ScalarTransform4f().look_at([1, 2, 1], [0, 0, 0], [0, 1, 0])}},
        "hair": {"type": "linearcurve", "filename": "data/nalu_osm_hair.txt", "bsdf": {"type": "hair"}},
    })
"""
from __future__ import annotations

import drjit as dr
import mitsuba as mi

from mi_gems.hair.osm import OSMConfig, build_osm
from mi_gems.hair.osm_params import OSM_SPEC
from mi_gems.hair.osm_scene import curves_from_shape, hair_shapes, mean_radius
from mi_gems.params import ParamError, parse_props
from mi_gems.registry import register_plugin
from mi_gems.shadow import ParamWatch, emitter_base, light_from_emitter, nested_emitter, ptr_ids

SPEC = OSM_SPEC      # the table lives with the maths (mi_gems.hair.osm_params)


class OSMEmitter(emitter_base()):
    PLUGIN = "osm"

    def __init__(self, props):
        super().__init__(props)
        p = parse_props("osm", props, OSM_SPEC, allow_objects=True,
                        extra_ok=lambda k: k == "sampling_weight")   # read by mi.Emitter
        self.set_nested(nested_emitter("osm", p))
        self.config = OSMConfig(slices=p["slices"], resolution=p["resolution"],
                                layout=p["layout"], lod=p["lod"], deep_extent=p["deep_extent"])
        self.config.validate("osm")
        self.hair_ids = p["hair"]
        self.kappa = dr.opaque(mi.Float, p["kappa"])
        self.maps = None          # OpacityShadowMap, built by update_maps()
        self._watch = ParamWatch()
        self._radii = []          # (shape id, mean fibre radius) of the hair shapes
        self.builds = 0           # how many times the maps were built (tests, benchmarks)

    # -- the shadow-map protocol (driven by osm_path) ---------------------------------------
    def casters(self, scene):
        return hair_shapes(scene, self.hair_ids)

    def update_maps(self, scene) -> bool:
        """(Re)build the maps if the hair or the light changed.  True if it built them."""
        self.attach(scene)
        shapes = self.casters(scene)
        light = light_from_emitter(self.nested, "osm")
        if not self._watch.changed(shapes, extra=light.key()):
            return False
        pairs = [(s, c) for s, c in ((s, curves_from_shape(s)) for s in shapes)
                 if c is not None and c.segments.size]
        if not pairs:
            self.maps, self._radii = None, []
            return False
        self.maps = build_osm([c for _, c in pairs], light, self.config)
        ids = ptr_ids([s for s, _ in pairs], mi.ShapePtr)
        self._radii = [(i, dr.opaque(mi.Float, mean_radius(c))) for i, (_, c) in zip(ids, pairs)]
        self.builds += 1
        return True

    def invalidate_maps(self):
        """Force a rebuild at the next render (benchmarks time build + render)."""
        self._watch.reset()

    def clear_maps(self, scene):
        """Drop the maps (T = 1): the integrator traces the hair's shadows instead."""
        self.attach(scene)
        self.maps, self._radii = None, []
        self._watch.reset()

    def _self_radius(self, si):
        sid = dr.reinterpret_array(mi.UInt32, si.shape)
        radius = mi.Float(0.0)
        for i, r in self._radii:
            radius = dr.select(sid == i, r, radius)
        return radius

    def visibility(self, si, active=True):
        """T at the shading point; a point on a hair fibre is left out of its own shadow."""
        if self.maps is None or self.maps.empty:
            return mi.Float(1.0)
        return self.maps.transmittance(si.p, self.kappa, active, self._self_radius(si))

    def fibres_in_front(self, si, active=True):
        """(n, T): the expected number of fibres the light crosses to reach the shading point
        (Omega, its own fibre left out; 0 without maps) -- the n of dual scattering
        (``osm_path`` with ``multiple_scattering="dual"``) -- and :meth:`visibility` from it."""
        if self.maps is None or self.maps.empty:
            return mi.Float(0.0), mi.Float(1.0)
        n = self.maps.fibres_in_front(si.p, active, self._self_radius(si))
        return n, self.maps.transmittance_of(n, self.kappa)

    # -- Mitsuba -------------------------------------------------------------------------
    def traverse(self, cb):
        cb.put("kappa", self.kappa, mi.ParamFlags.NonDifferentiable)
        cb.put("emitter", self.nested, mi.ParamFlags.NonDifferentiable)

    def parameters_changed(self, keys):
        # a light change is caught by the watch at the next render; kappa stays opaque
        k = float(dr.slice(self.kappa)) if dr.width(self.kappa) == 1 else float("nan")
        if not (0.0 <= k <= 1000.0):
            raise ParamError("osm", "kappa", f"= {k:g} is out of range [0, 1000]")
        dr.make_opaque(self.kappa)

    def to_string(self):
        return (f"OSMEmitter[layout={self.config.layout}, slices={self.config.slices}, "
                f"resolution={self.config.resolution}, lod={self.config.lod}, "
                f"built={self.maps is not None}, nested={self.nested.class_name()}]")


register_plugin("emitter", "osm", OSMEmitter,
                variants=lambda v: v.startswith(("llvm_", "cuda_")))
