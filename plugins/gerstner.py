"""
Gerstner ocean surface (:monosp:`gerstner`)
-------------------------------------------

A triangle mesh of the sum of Gerstner waves of Clear Sailing (GPU Gems 1 ch. 1), with
exact analytic vertex normals.  Local frame: base plane xy, z up; ``to_world`` must be
rigid (a scale is rejected: wavelengths are metres).  The waves come from ``waves_file``,
from a wind (``wind_speed`` > 0: Pierson-Moskowitz or JONSWAP spectrum with directional
spreading, :mod:`mi_gems.ocean.spectrum`) or from Finch's generator.  The maths is
:mod:`mi_gems.ocean.waves`, the tessellations :mod:`mi_gems.ocean.grid`, the foam
:mod:`mi_gems.ocean.foam`.

``time`` is exposed through ``mi.traverse`` as an ``mi.Float64`` (so that t = 1e6 s +
1/30 s stays exact; float32 would quantise it to 1/16 s): setting it and calling
``params.update()`` recomputes vertices and normals with the kernel compiled for the
first frame (the time enters only as per-wave phase offsets reduced modulo 2 pi in
float64).

With ``tessellation="projected"`` give the camera as a child ``<ref id="camera"
name="sensor"/>``.  The grid follows the camera: after every ``mi.traverse(scene).update()``
the sea compares the sensor's transform, field of view and film size with those it was
built for and rebuilds the grid (and the scene its acceleration structure) when they
changed (:mod:`mi_gems.ocean.follow`); ``shape.set_camera(sensor)`` does it by hand.
(A ``SceneParameters`` of the sensor alone, ``mi.traverse(sensor)``, does not reach the
sea: traverse the scene.)

``antialias`` (default on) fades each wave out, per vertex, where its phase advances more
than pi/2 per grid step and removes it at pi (Nyquist): the projected grid's far rows are
metres to kilometres apart, and sampling short waves there makes spikes along the horizon.

The waves shorter than the mesh carries still scatter light: their mean square slope
(``micro_mss``: by default Cox & Munk's fit for the wind minus what the waves carry) plus
the slope the anti-aliasing removed at each vertex becomes the mesh attribute
``vertex_roughness`` (a Beckmann alpha), which ``ocean_water`` (and Mitsuba's
``roughdielectric`` through a ``mesh_attribute`` texture) draw as a rough reflection:
sun glitter, and a sea that darkens towards the horizon instead of turning into a mirror.

``foam`` (default off) adds a mesh attribute ``vertex_foam`` (an opacity in [0, 1],
smoothstep(0.2, 0.8) of the foam) that
``ocean_water`` draws as a white layer: the Jacobian foam of :mod:`mi_gems.ocean.foam`
accumulated on a ``foam_size`` m patch of ``foam_resolution``^2 texels (centred on the
base-plane origin, or in front of the camera for a projected grid), stepped on a lattice
of ``foam_dt`` from ``foam_warmup`` s before the first frame; outside the patch the
steady-state foam of the local Jacobian.  In ``mi-gems animate`` a ``{"type": "foam"}``
simulation steps it instead (and adds a boat's wake).

.. pluginparameters::

 * - size
   - |float|
   - side of the uniform grid, metres (Default: 200). Accepted: [0.001, 1000000].

 * - resolution
   - |integer|
   - vertices per side (resolution^2 vertices) (Default: 150). Accepted: [2, 8192].

 * - time
   - |float|
   - simulation time t, seconds (Default: 0). Accepted: [-1000000000, 1000000000].
   - |exposed|

 * - waves_file
   - |string|
   - CSV of explicit waves (amplitude,wavelength,direction_deg,steepness,phase); overrides the generator (Default: '').

 * - wind_speed
   - |float|
   - wind speed U, m/s (at 19.5 m for Pierson-Moskowitz, 10 m for JONSWAP); > 0 samples the waves from the wind's spectrum instead of Finch's generator (Default: 0). Accepted: [0, 100].

 * - spectrum
   - |string|
   - wind sea: 'pierson_moskowitz' (fully developed) or 'jonswap' (fetch-limited) (Default: 'pierson_moskowitz'). Accepted: one of 'pierson_moskowitz', 'jonswap'.

 * - fetch
   - |float|
   - wind sea, JONSWAP: fetch, metres (capped at full development) (Default: 100000). Accepted: [100, 10000000].

 * - gamma
   - |float|
   - wind sea, JONSWAP: peak enhancement (Default: 3.3). Accepted: [1, 20].

 * - spreading
   - |string|
   - wind sea: directional spreading, cos^2s with Hasselmann's s(omega) or a constant 'spread_exponent' (Default: 'hasselmann'). Accepted: one of 'hasselmann', 'cos2s'.

 * - spread_exponent
   - |float|
   - wind sea, spreading 'cos2s': the exponent s (Default: 10). Accepted: [0, 10000].

 * - min_wavelength
   - |float|
   - wind sea: shortest wave, metres (the spectrum's high-frequency cut) (Default: 1). Accepted: [0.01, 10000].

 * - choppiness
   - |float|
   - wind sea: Tessendorf's lambda, every wave's Q_i (1: the trochoid), lowered to the no-loop limit 1 / sum k_i A_i (Default: 0.7). Accepted: [0, 1].

 * - wave_count
   - |integer|
   - number of waves (generator or wind sea) (Default: 45). Accepted: [1, 4096].

 * - median_wavelength
   - |float|
   - Finch's generator: median wavelength, metres (Default: 12). Accepted: [0.001, 100000].

 * - wind_direction
   - |float|
   - wind (and wave) direction, degrees from +x towards +y (Default: 0). Accepted: [-360, 360].

 * - direction_spread
   - |float|
   - Finch's generator: half-angle of the wave directions around the wind, degrees (Default: 30). Accepted: [0, 180].

 * - amplitude_ratio
   - |float|
   - Finch's generator: amplitude / wavelength (Default: 0.01). Accepted: [0, 1].

 * - steepness
   - |float|
   - Finch's generator: Q = sum Q_i k_i A_i (Default: 0.6). Accepted: [0, 1].

 * - seed
   - |integer|
   - seed of the wave generator / wind sea (Default: 0). Accepted: [0, 2147483647].

 * - tessellation
   - |string|
   - grid: 'uniform' over size x size, or 'projected' (Johanson 2004) from the sensor given as child 'sensor' (Default: 'uniform'). Accepted: one of 'uniform', 'projected'.

 * - max_distance
   - |float|
   - projected grid: farthest tessellated distance from the camera, metres (Default: 2000). Accepted: [0.01, 10000000].

 * - bound_sigmas
   - |float|
   - projected grid: vertical displacement bound in RMS wave heights (0: the exact bound sum A_i, which never clips a crest) (Default: 0). Accepted: [0, 100].

 * - antialias
   - |boolean|
   - fade each wave out where its phase advances more than pi/2 per grid step (gone at pi, the Nyquist limit): no aliased spikes on coarse (far) rows (Default: True).

 * - micro_mss
   - |float|
   - mean square slope of the waves shorter than the mesh carries, drawn as shading roughness (mesh attribute 'vertex_roughness', Beckmann alpha = sqrt(micro_mss + the slopes the anti-aliasing removed)); -1: Cox & Munk 1954's 0.003 + 5.12e-3 U minus the carried waves' for a wind sea, else 0 (Default: -1). Accepted: [-1, 10].

 * - foam
   - |boolean|
   - Jacobian foam as the mesh attribute 'vertex_foam' (drawn by ocean_water) (Default: False).

 * - foam_coverage
   - |float|
   - foam: J threshold, foam is made where J < coverage (Crest: 0.8) (Default: 0.8). Accepted: [-10, 10].

 * - foam_rate
   - |float|
   - foam: made per second per unit of (coverage - J) (Crest: 5 x strength; 60 gives Monahan's 1 % whitecaps, foam > 0.5, at 10 m/s) (Default: 60). Accepted: [0, 10000].

 * - foam_fade
   - |float|
   - foam: decay rate, 1/s, foam *= max(0, 1 - fade dt) per step (Crest: 0.8) (Default: 0.8). Accepted: [0, 1000].

 * - foam_dt
   - |float|
   - foam: step of the simulation lattice, s (Default: 0.0666667). Accepted: [0.001, 10].

 * - foam_warmup
   - |float|
   - foam: seconds simulated before the first frame (Default: 4). Accepted: [0, 100000].

 * - foam_size
   - |float|
   - foam: side of the simulated patch, metres (Default: 256). Accepted: [0.01, 1000000].

 * - foam_resolution
   - |integer|
   - foam: texels per side of the patch (Default: 256). Accepted: [2, 8192].

 * - to_world
   - |transform|
   - rigid placement of the sea (rotation + translation only).

Example (XML)::

    <shape type="gerstner">
        <float name="wind_speed" value="10"/>
        <float name="wind_direction" value="80"/>
        <integer name="resolution" value="128"/>
        <float name="size" value="200"/>
        <boolean name="foam" value="true"/>
        <integer name="foam_resolution" value="128"/>
        <bsdf type="ocean_water"/>
    </shape>

Example (Python)::

    sea = mi.load_dict({"type": "gerstner", "wind_speed": 10.0, "spectrum": "jonswap",
                        "fetch": 5e4, "resolution": 128, "size": 200.0, "time": 12.5,
                        "bsdf": {"type": "ocean_water"}})
"""
from __future__ import annotations

import weakref

import numpy as np
import drjit as dr
import mitsuba as mi

from mi_gems.jitutil import to_jit
from mi_gems.params import ParamError, mesh_children, parse_props
from mi_gems.registry import register_plugin
from mi_gems.ocean import waves as W
from mi_gems.ocean import grid as Gd
from mi_gems.ocean import foam as Fm
from mi_gems.ocean import foam_track  # noqa: F401  (registers the "foam" sequence kind)
from mi_gems.ocean import follow
from mi_gems.ocean.params import GERSTNER_SPEC as SPEC, waves_from_params, micro_mss


def rigid_matrix(plugin: str, transform) -> np.ndarray:
    """4x4 numpy matrix of ``transform``; ParamError unless it is a rotation + translation."""
    try:
        m = np.array(transform.matrix, dtype=np.float64).reshape(4, 4)
    except Exception:
        raise ParamError(plugin, "to_world", "must be a transform") from None
    r = m[:3, :3]
    err = float(np.abs(r.T @ r - np.eye(3)).max())
    if not np.all(np.isfinite(m)) or err > 1e-4 or np.linalg.det(r) < 0 or \
            np.abs(m[3] - np.array([0, 0, 0, 1.0])).max() > 1e-9:
        sv = np.linalg.svd(r, compute_uv=False) if np.all(np.isfinite(r)) else [float("nan")]
        raise ParamError(plugin, "to_world", "must be rigid (rotation and translation only, "
                         f"no scale, shear or mirror: wavelengths are metres); singular "
                         f"values {np.round(sv, 6).tolist()}")
    return m


class Gerstner(mi.Mesh):
    def __init__(self, props: mi.Properties):
        p = parse_props("gerstner", props, SPEC, allow_objects=True,
                        extra_ok=lambda k: k == "to_world")
        self.p = p
        self.waves = waves_from_params(p, given=props.keys())
        m = rigid_matrix("gerstner", p["to_world"]) if "to_world" in p else np.eye(4)
        self.to_world_matrix = m
        n = int(p["resolution"])
        self.n = n
        base, sensor = mesh_children(props)      # bsdf, media, emitter: the base Shape takes them
        bsdf = next((props[k] for k in props.keys() if isinstance(props[k], mi.BSDF)), None)
        if p["tessellation"] == "projected" and sensor is None:
            raise ParamError("gerstner", "tessellation", "= 'projected' needs the camera as a "
                             "child: <ref id=\"...\" name=\"sensor\"/>")
        # an ocean_water BSDF whose reflections are looked up (not traced) supplies the
        # emitter that adds them; the shape carries it like an area light
        make_emitter = getattr(bsdf, "reflection_emitter", None)
        self._reflection = make_emitter() if callable(make_emitter) else None
        if self._reflection is not None:
            if any(isinstance(props[k], mi.Emitter) for k in props.keys()):
                raise ParamError("gerstner", "emitter", "cannot be combined with ocean_water's "
                                 "reflection='realtime' (the sea carries its reflection emitter)")
            base["reflection"] = self._reflection
        super().__init__(props.id() or "gerstner", n * n, 2 * (n - 1) ** 2, base, True, False)
        self.time = mi.Float64(p["time"])     # float64: 1e6 s + 1/30 s stays exact
        self._sensor = sensor
        self._camera = None
        self._camera_state = None             # what the grid was built for (camera_state)
        self._faces_flipped = None
        self._steps = None
        self.foam_field = None
        self.micro_mss = micro_mss(p, self.waves)
        self.has_roughness = p["antialias"] or self.micro_mss > 0.0
        # both attributes always exist (zero when unused), so that a scene may read them
        # through `mesh_attribute` textures whatever the switches
        self.add_attribute("vertex_foam", 1, dr.zeros(mi.Float, n * n))
        self.add_attribute("vertex_roughness", 1, dr.zeros(mi.Float, n * n))
        self._params = mi.traverse(self)
        if p["tessellation"] == "projected":
            self.set_camera(sensor, update=False)
        else:
            x0, y0 = Gd.uniform_grid(p["size"], n)
            self._set_base(x0, y0)
        if p["foam"]:
            self.foam_field = Fm.FoamField(self.waves, self._foam_params())
        for obj in (bsdf, self._reflection):
            attach = getattr(obj, "attach_shape", None)
            if callable(attach):
                attach(weakref.ref(self))
        self._recompute()

    # ------------------------------------------------------------------------------
    def _foam_params(self) -> Fm.FoamParams:
        p = self.p
        center = (0.0, 0.0)
        if self._camera is not None:   # projected grid: the patch lies in front of the camera
            f = self._camera.forward[:2]
            nf = float(np.linalg.norm(f))
            f = f / nf if nf > 1e-9 else np.array([1.0, 0.0])
            c = self._camera.origin[:2] + 0.4 * p["foam_size"] * f
            center = (float(c[0]), float(c[1]))
        fp = Fm.FoamParams(coverage=p["foam_coverage"], rate=p["foam_rate"],
                           fade=p["foam_fade"], dt=p["foam_dt"], warmup=p["foam_warmup"],
                           size=p["foam_size"], resolution=p["foam_resolution"], center=center)
        try:
            fp.validate("gerstner")
        except ValueError as e:
            raise ParamError("gerstner", "foam", str(e)) from None
        return fp

    def _set_base(self, x0: np.ndarray, y0: np.ndarray):
        """Store the undisplaced grid (local frame), its step vectors and the faces,
        oriented +z."""
        # 64-byte-aligned uploads: a moved camera must not compile another kernel variant
        self.x0, self.y0 = to_jit(x0, mi.Float), to_jit(y0, mi.Float)
        if self.p["antialias"]:
            self._steps = tuple(to_jit(s, mi.Float) for s in Gd.grid_steps(x0, y0, self.n))
        faces = Gd.grid_faces(self.n)
        # orientation: the geometric normal must point up (the water medium is below)
        a, b, c = faces[:, 0], faces[:, 1], faces[:, 2]
        cz = (x0[b] - x0[a]) * (y0[c] - y0[a]) - (y0[b] - y0[a]) * (x0[c] - x0[a])
        flipped = bool(np.sum(cz) < 0)
        if flipped:
            faces = faces[:, [0, 2, 1]]
        if flipped != self._faces_flipped:
            self._params["faces"] = mi.UInt32(np.ascontiguousarray(faces.reshape(-1)))
            self._faces_flipped = flipped

    def set_camera(self, sensor=None, update: bool = True):
        """Recompute the projected grid for ``sensor`` (default: the sea's own sensor)."""
        sensor = self._sensor if sensor is None else sensor
        if sensor is None:
            return
        self._sensor = sensor
        self._camera_state = Gd.camera_state(sensor)
        inv = np.linalg.inv(self.to_world_matrix)
        cam = Gd.camera_from_sensor(sensor, inv)
        self._camera = cam
        if self.p["tessellation"] != "projected":
            return
        h = self.waves.height_bound(self.p["bound_sigmas"])
        res = Gd.projected_grid(cam, self.n, -h, h, self.waves.max_horizontal(),
                                self.p["max_distance"])
        if res is None:        # the sea is outside the frustum: keep a uniform patch
            res = Gd.uniform_grid(self.p["size"], self.n)
        self._set_base(*res)
        if update:
            self._recompute()

    def camera_moved(self) -> bool:
        """True when the sensor moved (or changed its field of view) since the grid was
        built."""
        if self._sensor is None or self._camera_state is None:
            return False
        return Gd.camera_state(self._sensor) != self._camera_state

    def sync_after_update(self):
        """Called after every ``mi.traverse(...).update()`` that reaches this shape
        (:mod:`mi_gems.ocean.follow`): a projected grid follows its camera, the realtime
        reflection maps follow camera, boat and sun.  Returns the parameters it changed."""
        changed = []
        if self.p["tessellation"] == "projected" and self.camera_moved():
            self.set_camera(update=True)
            changed.append("vertex_positions")
        else:
            refresh = getattr(self._reflection, "refresh", None)
            if callable(refresh):
                refresh()
        return changed

    def _recompute(self):
        """Displace the grid at the current time: one kernel, compiled once."""
        t = float(self.time[0]) if dr.width(self.time) > 0 else 0.0
        table = self.waves.table(t, mi.Float)          # phase offsets reduced in float64
        px, py, pz, sxx, sxy, syy, zx, zy = W.displace_dr(table, self.x0, self.y0,
                                                          self._steps)
        nx, ny, nz = W.normal_from_derivatives_dr(sxx, sxy, syy, zx, zy)
        m = self.to_world_matrix
        P = mi.Point3f(self.x0 + px, self.y0 + py, pz)
        N = mi.Vector3f(nx, ny, nz)
        if not np.allclose(m, np.eye(4)):
            tr = mi.Transform4f(mi.ScalarTransform4f(m.astype(np.float32)))
            P = tr @ P
            N = tr @ N
        pos = dr.ravel(P)
        nrm = dr.ravel(N)
        if self.has_roughness:
            mss = mi.Float(self.micro_mss)
            if self._steps is not None:
                mss = mss + W.filtered_slope_variance_dr(table, self._steps)
            rough = dr.sqrt(mss)                # Beckmann alpha: the RMS slope
            dr.eval(rough)
            self._params["vertex_roughness"] = rough
        if self.foam_field is not None:
            ff = self.foam_field
            if not ff.external:
                ff.advance_to(t)
            f, inside = ff.lookup_dr(self.x0, self.y0)
            steady = Fm.steady_foam_dr(W.jacobian_dr(sxx, sxy, syy), ff.p)
            foam = Fm.opacity_dr(dr.lerp(steady, f, inside), ff.p)
            dr.eval(pos, nrm, foam)
            self._params["vertex_foam"] = foam
        else:
            dr.eval(pos, nrm)
        self._params["vertex_positions"] = pos
        self._params["vertex_normals"] = nrm
        self._params.update()
        refresh = getattr(self._reflection, "refresh", None)
        if callable(refresh):
            refresh()

    # ------------------------------------------------------------------------------
    def traverse(self, cb):
        super().traverse(cb)
        cb.put("time", self.time, mi.ParamFlags.NonDifferentiable)

    def parameters_changed(self, keys=[]):
        if "time" in keys:
            t = self.time
            if dr.width(t) != 1 or not np.isfinite(float(t[0])):
                raise ParamError("gerstner", "time", "must be one finite float")
        moved = self.p["tessellation"] == "projected" and self.camera_moved()
        if moved:
            self.set_camera(update=False)  # the grid follows the sensor
        if "time" in keys or moved:
            self._recompute()              # updates the vertex buffers (and the bbox)
            keys = [k for k in keys if k != "time"]
            if not keys:                   # [] would mean "everything changed" to Mesh
                return
        super().parameters_changed(keys)

    # convenience for floating bodies (mi_gems.sim) ----------------------------------
    def height_at(self, x, y, iterations: int = 12):
        """(height, normal) of the sea surface in the LOCAL frame at local (x, y)."""
        return W.height_at(self.waves, x, y, float(self.time[0]), iterations)

    def height_at_world(self, x, y, iterations: int = 12):
        """(world z, world normal) of the surface above WORLD horizontal positions (x, y).

        Requires a ``to_world`` that keeps local z along world z (rotation about z plus a
        translation), which is how a sea is placed; other rigid frames raise ValueError.
        """
        m = self.to_world_matrix
        r, t = m[:3, :3], m[:3, 3]
        if abs(r[2, 2] - 1.0) > 1e-6:
            raise ValueError("gerstner.height_at_world: to_world tilts the sea plane; use "
                             "height_at in the local frame")
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        lx = r[0, 0] * (x - t[0]) + r[1, 0] * (y - t[1])      # R^T (p - t), horizontal
        ly = r[0, 1] * (x - t[0]) + r[1, 1] * (y - t[1])
        h, n = self.height_at(lx, ly, iterations)
        return h + t[2], n @ r.T

    def to_string(self):
        return (f"Gerstner[waves={len(self.waves)}, resolution={self.n}, "
                f"tessellation={self.p['tessellation']}, time={float(self.time[0])}]")


# every traversal update lets the sea follow its camera, boat and sun
follow.install()
# The vertex update is a Dr.Jit kernel over the whole grid: JIT variants only.
register_plugin("shape", "gerstner", Gerstner, variants=lambda v: not v.startswith("scalar_"))
