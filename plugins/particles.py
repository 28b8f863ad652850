"""
Particle mesh (:monosp:`particles`)
-----------------------------------

A fixed number of particle slots drawn as one triangle mesh: camera-facing sprites
(splashes, spray, smoke: a quad per particle, facing the ``sensor``'s position, its v
axis along the world's up) or tumbling triangles (debris: a splinter per particle turned
by its orientation).  The geometry is :mod:`mi_gems.fx.sprites`; the simulations that
drive it are :mod:`mi_gems.fx` (the ``battle`` and ``keel_spray`` kinds of
``*.anim.json``).

``mi.traverse`` exposes ``positions`` (3 x capacity floats), ``sizes`` (capacity: sprite
half-widths or splinter half-lengths, 0 for a dead particle), ``fades`` and ``phases``
(sprites: the vertex attributes ``vertex_fade`` and ``vertex_phase`` the ``sprite``
texture reads) and ``orientations`` (triangles: 4 x capacity quaternion floats w x y z).
Setting any of them and calling ``params.update()`` rebuilds the vertices (numpy) and
uploads them from 64-byte-aligned memory: the buffers never change size, so no kernel
is recompiled from one frame to the next.  Sprites face the sensor's position at the last
update.  Triangles carry a per-vertex ``vertex_color`` (wood tones) for a
``mesh_attribute`` texture.

.. pluginparameters::

 * - capacity
   - |integer|
   - number of particle slots (fixed: the mesh never changes size; dead particles are drawn with zero size) (Default: 1024). Accepted: [1, 4000000].

 * - kind
   - |string|
   - 'sprites': a camera-facing quad per particle (texcoords, vertex attributes vertex_fade and vertex_phase for the sprite texture); 'triangles': a tumbling splinter per particle (vertex_color) (Default: 'sprites'). Accepted: one of 'sprites', 'triangles'.

 * - rotate
   - |boolean|
   - sprites: turn each quad in its plane by an angle drawn from its phase (droplets; leave off for smoke, whose pattern keeps its underside down) (Default: False).

 * - up
   - |rgb|
   - sprites: the world's up direction (a sprite's v axis follows it) (Default: (0, 0, 1)).

 * - seed
   - |integer|
   - triangles: seed of the splinter shapes and colours (Default: 0). Accepted: [0, 2147483647].

 * - sensor
   - |sensor|
   - sprites: the camera they face, ``<ref id="camera" name="sensor"/>`` (required for
     sprites).

Example (XML)::

    <sensor type="perspective" id="camera">
        <transform name="to_world"><lookat origin="0, -10, 2" target="0, 0, 2" up="0, 0, 1"/></transform>
    </sensor>
    <shape type="particles" id="spray">
        <integer name="capacity" value="256"/>
        <ref id="camera" name="sensor"/>
        <bsdf type="mask">
            <texture type="sprite" name="opacity"><string name="pattern" value="droplets"/></texture>
            <bsdf type="diffuse"/>
        </bsdf>
    </shape>

Example (Python)::

    debris = mi.load_dict({"type": "particles", "kind": "triangles", "capacity": 64,
                           "bsdf": {"type": "diffuse", "reflectance": {
                               "type": "mesh_attribute", "name": "vertex_color"}}})
    params = mi.traverse(debris)
    params["sizes"] = mi.Float(np.full(64, 0.2, np.float32))
    params.update()
"""
from __future__ import annotations

import numpy as np
import drjit as dr
import mitsuba as mi

from mi_gems.fx import sprites as S
from mi_gems.fx.specs import particles_spec
from mi_gems.jitutil import to_jit
from mi_gems.params import ParamError, mesh_children, parse_props
from mi_gems.registry import register_plugin
import mi_gems.fx.track  # noqa: F401  (registers the "battle" and "keel_spray" kinds of *.anim.json)

SPEC = particles_spec()
_MINE = ("positions", "sizes", "fades", "phases", "orientations")


class Particles(mi.Mesh):
    def __init__(self, props: mi.Properties):
        p = parse_props("particles", props, SPEC, allow_objects=True)
        self.p = p
        base, sensor = mesh_children(props)
        n = self.n = p["capacity"]
        self.sprites = p["kind"] == "sprites"
        if self.sprites and sensor is None:
            raise ParamError("particles", "sensor", "is required for kind='sprites' "
                             "(the camera the sprites face): <ref id=\"camera\" name=\"sensor\"/>")
        up = np.asarray(p["up"], np.float64)
        if not np.linalg.norm(up) > 0:
            raise ParamError("particles", "up", "must be a non-zero direction")
        self.up = up / np.linalg.norm(up)
        self._sensor = sensor
        if self.sprites:
            super().__init__(props.id() or "particles", 4 * n, 2 * n, base, False, True)
            self.add_attribute("vertex_fade", 1, to_jit(np.zeros(4 * n), mi.Float))
            self.add_attribute("vertex_phase", 1, to_jit(np.zeros(4 * n), mi.Float))
            faces = S.sprite_faces(n)
        else:
            super().__init__(props.id() or "particles", 3 * n, n, base, False, False)
            self.templates = S.splinters(n, p["seed"])
            col = np.repeat(S.wood_colours(n, p["seed"]), 3, axis=0)
            self.add_attribute("vertex_color", 3, to_jit(col, mi.Float))
            faces = S.triangle_faces(n)
        self.positions = to_jit(np.zeros(3 * n), mi.Float)
        self.sizes = to_jit(np.zeros(n), mi.Float)
        self.fades = to_jit(np.zeros(n), mi.Float)
        self.phases = to_jit(np.zeros(n), mi.Float)
        q = np.zeros((n, 4))
        q[:, 0] = 1.0
        self.orientations = to_jit(q, mi.Float)
        self._params = mi.traverse(self)
        self._params["faces"] = to_jit(faces, mi.UInt32)
        self._rebuild()

    @property
    def particle_sprites(self) -> bool:
        """Whether these are camera-facing sprites (what the spritepass integrator blends)."""
        return self.sprites

    def eye(self) -> np.ndarray:
        M = np.array(self._sensor.world_transform().matrix, np.float64).reshape(4, 4)
        return M[:3, 3]

    def _rebuild(self):
        n = self.n
        c = np.array(self.positions, np.float64).reshape(n, 3)
        s = np.array(self.sizes, np.float64)
        if self.sprites:
            ph = np.array(self.phases, np.float64)
            ang = 2 * np.pi * np.modf(17.0 * ph)[0] if self.p["rotate"] else None
            V, UV = S.billboards(c, s, self.eye(), self.up, ang)
            self._params["vertex_texcoords"] = to_jit(UV, mi.Float)
            self._params["vertex_fade"] = to_jit(np.repeat(np.array(self.fades, np.float64), 4), mi.Float)
            self._params["vertex_phase"] = to_jit(np.repeat(ph, 4), mi.Float)
        else:
            q = np.array(self.orientations, np.float64).reshape(n, 4)
            V = S.tumbling(c, s, q, self.templates)
        self._params["vertex_positions"] = to_jit(V, mi.Float)
        self._params.update()

    def traverse(self, cb):
        super().traverse(cb)
        for k in _MINE:
            cb.put(k, getattr(self, k), mi.ParamFlags.NonDifferentiable)

    def parameters_changed(self, keys=[]):
        if any(k in _MINE for k in keys):
            for k, w in (("positions", 3), ("sizes", 1), ("fades", 1), ("phases", 1),
                         ("orientations", 4)):
                if dr.width(getattr(self, k)) != w * self.n:
                    raise ParamError("particles", k, f"must hold {w * self.n} floats "
                                     f"(capacity {self.n}), got {dr.width(getattr(self, k))}")
            self._rebuild()
            keys = [k for k in keys if k not in _MINE]
            if not keys:
                return
        super().parameters_changed(keys)

    def to_string(self):
        return f"Particles[kind={self.p['kind']}, capacity={self.n}]"


register_plugin("shape", "particles", Particles, variants=lambda v: not v.startswith("scalar_"))
