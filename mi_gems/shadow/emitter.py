"""The base class of shadow-map emitters: a delta light wrapped with maps that stand in for
the occlusion by some shapes, driven by the ``osm_path`` integrator.

nanobind classes take one base, so the base is made per variant by :func:`emitter_base`
(a plugin module, re-imported on every variant switch, subclasses ``emitter_base()``).

The protocol the integrator relies on (``plugins/osm_path.py``):

* ``casters(scene) -> list[mi.Shape]``: the shapes the maps stand for; this emitter's
  shadow rays are traced against the other shapes only (``[]``: ordinary shadow rays);
* ``update_maps(scene) -> bool``: (re)build the maps if what they depend on changed
  (True if built); ``clear_maps(scene)``: drop them (the ray-traced reference);
* ``visibility(si, active) -> mi.Float``: the maps' visibility of the light at the shading
  point, in [0, 1] (1 where there are no maps);
* :func:`driving`: the integrator renders inside ``with driving():``.  Any other integrator
  would ignore the maps (and trace the casters' shadows, or none), so an emitter that the
  driver never prepared raises :class:`ShadowMapError` — one line naming the plugin and
  ``osm_path`` — when a render samples it.  Dr.Jit traces the emitters of *every* live
  scene in each render (a virtual call covers all instances), so the check cannot tell its
  own scene's render from another's: an emitter that ``osm_path`` has prepared once is not
  checked again, and outside a driven render an unprepared one raises even while another
  scene is being rendered.
* :func:`require_driver`: the same error **at load** for every scene loaded through
  :func:`mi_gems.render.load_scene` (``mi-gems render``, ``validate``, ``bench``; a scene
  hook registered by ``osm_path``): a shadow-map emitter in a scene whose integrator is not
  the driver.  Mitsuba 3.9 calls no method of a Python emitter while it loads a scene, so a
  scene loaded by ``mi.load_file`` / ``mi.load_dict`` directly gets the render-time error.
"""
from __future__ import annotations

from contextlib import contextmanager

__all__ = ["emitter_base", "nested_emitter", "ShadowMapError", "DRIVER", "is_shadow_map_emitter",
           "driving", "require_driver", "drives_shadow_maps"]

#: the integrator that drives every shadow-map emitter
DRIVER = "osm_path"

_BASES: dict = {}
_DRIVING = {"depth": 0}


@contextmanager
def driving():
    """The driver's renders run inside this block (shadow-map emitters may be sampled)."""
    _DRIVING["depth"] += 1
    try:
        yield
    finally:
        _DRIVING["depth"] -= 1


class ShadowMapError(RuntimeError):
    """A shadow-map emitter used where its maps cannot work (one line)."""


def is_shadow_map_emitter(e) -> bool:
    return bool(getattr(e, "is_shadow_map_emitter", False))


def drives_shadow_maps(integrator) -> bool:
    """Whether ``integrator`` is the driver (its class sets ``drives_shadow_maps``)."""
    return bool(getattr(integrator, "drives_shadow_maps", False))


def _not_driven(plugin: str, emitter_id: str) -> str:
    name = f" '{emitter_id}'" if emitter_id else ""
    return (f"{plugin}: emitter{name} needs the {DRIVER} integrator "
            f"(<integrator type=\"{DRIVER}\">): another integrator would ignore its maps")


def require_driver(scene) -> None:
    """Raise :class:`ShadowMapError` (one line) if ``scene`` holds a shadow-map emitter and
    its integrator is not the driver (the load-time check; a ``load_scene`` hook)."""
    if drives_shadow_maps(scene.integrator()):
        return
    bad = [e for e in scene.emitters() if is_shadow_map_emitter(e)]
    if bad:
        # reported here, once: the refused scene lives on in the traceback, and its
        # emitters must not make the renders of other scenes raise (the render-time check)
        for e in bad:
            e.prepared = True
        raise ShadowMapError(_not_driven(getattr(bad[0], "PLUGIN", "shadow map"), bad[0].id()))


def nested_emitter(plugin: str, values: dict):
    """The one nested delta emitter among parsed properties ``values``; one-line
    ``ParamError`` otherwise (none, several, a non-emitter object, not a delta light)."""
    import mitsuba as mi
    from ..params import ParamError
    nested = [v for v in values.values() if isinstance(v, mi.Emitter)]
    others = [k for k, v in values.items() if isinstance(v, mi.Object)
              and not isinstance(v, mi.Emitter) and k != "sampling_weight"]
    if others:
        raise ParamError(plugin, others[0], "is not an emitter (accepted: one nested spot, point "
                         "or directional emitter)")
    if len(nested) != 1:
        raise ParamError(plugin, "emitter", f"needs exactly one nested emitter (got {len(nested)}): "
                         "a spot, point or directional light")
    e = nested[0]
    fl = e.flags()
    if not (fl & int(mi.EmitterFlags.DeltaPosition) or fl & int(mi.EmitterFlags.DeltaDirection)):
        raise ParamError(plugin, "emitter", f"= {e.class_name()} is not a spot, point or "
                         "directional light (shadow maps need a delta light)")
    return e


def emitter_base():
    """``ShadowMapEmitter(mi.Emitter)`` of the active variant (cached per variant)."""
    import mitsuba as mi
    v = mi.variant()
    if v not in _BASES:
        _BASES[v] = _make_base()
    return _BASES[v]


def _make_base():
    import drjit as dr  # noqa: F401  (used by subclasses' kernels)
    import mitsuba as mi

    class ShadowMapEmitter(mi.Emitter):
        """Forwards everything to ``self.nested`` (set by the subclass with
        :func:`nested_emitter`); ``PLUGIN`` names the plugin in messages."""
        is_shadow_map_emitter = True
        PLUGIN = "shadow map"

        def __init__(self, props):
            super().__init__(props)
            self.nested = None
            self.prepared = False      # set once the driver has prepared this emitter
            self._scene_ready = None

        def set_nested(self, nested):
            self.nested = nested
            self.m_flags = nested.flags()

        def parse_with_nested(self, props, spec) -> dict:
            """``parse_props`` of the plugin's table (nested objects allowed, Mitsuba's
            ``sampling_weight`` passed through), the one nested delta light set."""
            from ..params import parse_props
            p = parse_props(self.PLUGIN, props, spec, allow_objects=True,
                            extra_ok=lambda k: k == "sampling_weight")   # read by mi.Emitter
            self.set_nested(nested_emitter(self.PLUGIN, p))
            return p

        # -- protocol (overridden) ---------------------------------------------------
        def casters(self, scene) -> list:
            return []

        def update_maps(self, scene) -> bool:
            self.attach(scene)
            return False

        def clear_maps(self, scene):
            self.attach(scene)

        def visibility(self, si, active=True):
            return mi.Float(1.0)

        # -- helpers -----------------------------------------------------------------
        def attach(self, scene):
            """Give the nested emitter the scene (a directional light needs its bounds)."""
            self.prepared = True
            if self._scene_ready != scene.ptr:   # a pointer: no reference cycle
                self.nested.set_scene(scene)
                self._scene_ready = scene.ptr

        def check_driven(self):
            if not (self.prepared or _DRIVING["depth"]):
                raise ShadowMapError(_not_driven(self.PLUGIN, self.id()))

        # -- emitter interface -------------------------------------------------------
        def sample_direction(self, it, sample, active=True):
            self.check_driven()
            ds, w = self.nested.sample_direction(it, sample, active)
            ds.emitter = mi.EmitterPtr(self)   # the sample is this emitter's, not the nested one's
            return ds, w

        def eval_direction(self, it, ds, active=True):
            self.check_driven()
            return self.nested.eval_direction(it, ds, active)

        def pdf_direction(self, it, ds, active=True):
            return self.nested.pdf_direction(it, ds, active)

        def eval(self, si, active=True):
            return self.nested.eval(si, active)

        def sample_ray(self, time, sample1, sample2, sample3, active=True):
            self.check_driven()
            return self.nested.sample_ray(time, sample1, sample2, sample3, active)

        def sample_position(self, time, sample, active=True):
            return self.nested.sample_position(time, sample, active)

        def pdf_position(self, ps, active=True):
            return self.nested.pdf_position(ps, active)

        def sample_wavelengths(self, si, sample, active=True):
            return self.nested.sample_wavelengths(si, sample, active)

        def bbox(self):
            return self.nested.bbox()

    return ShadowMapEmitter
