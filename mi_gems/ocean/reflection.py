"""The boat in the water: Clear Sailing's two occlusions of the reflected light.

The talk shades the sea with a reflection of the environment and of the sun; a boat on
the water must hide both where it stands in the reflected ray's way.  It does so without
tracing rays:

* **sky** -- "by casting the reflected ray into a 2-D copy of the boat": a billboard, a
  vertical plane through the boat's bounding-box centre facing the camera, holding the
  boat as seen from the camera mirrored in the sea plane (:class:`Billboard`).  The
  reflected ray r from a water point p is intersected with the plane; the texel it
  lands on gives the boat's premultiplied colour C and coverage alpha, and the sky is
  seen through (1 - alpha).  For a flat sea this *is* the planar reflection; waves tilt
  r and the boat's depth off the plane makes the copy approximate.
* **sun** -- "with a z-buffer (depth-map) shadow": an orthographic depth map of the boat
  seen from the sun (:class:`SunShadowMap`); the sun's reflection at p is hidden where
  p lies in the boat's shadow (2 x 2 percentage-closer filtering).

The billboard's texels are path traced (the boat under the scene's environment, the sea
left out), one ray per sample started where the mirrored-eye ray crosses the sea plane,
so only the boat above the water is copied.  The depth map is ray cast.  Both are built
on the host (:meth:`build`) and looked up in the render kernel (``*_dr``); both
are tiny, self-contained and free of any Mitsuba emitter machinery.

The depth map is kept deliberately small (one orthographic light-space projection, one
depth texture, a PCF lookup) so that it can move onto the shared shadow-map machinery
of :mod:`mi_gems.shadow` when that lands.

:func:`sun_of_environment` finds the sun of an environment (``sunsky``): direction,
angular radius, disk radiance and irradiance, and :func:`sky_without_sun_dr` evaluates
the environment with the disk replaced by the sky beside it (the sun is a separate
light in the talk's shader).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..jitutil import to_jit

__all__ = ["Sun", "sun_of_environment", "environment_copy", "sky_without_sun_dr",
           "Billboard", "SunShadowMap", "occluder_scene", "occluder_bbox", "OccluderScenes",
           "Packed"]


# ---------------------------------------------------------------------------------------
# the environment and its sun
# ---------------------------------------------------------------------------------------
@dataclass
class Sun:
    direction: np.ndarray      # unit, towards the sun (world)
    radius: float              # angular radius of the disk, rad
    radiance: np.ndarray       # rgb radiance of the disk above the sky beside it
    irradiance: np.ndarray     # rgb irradiance of the disk, radiance x solid angle
    packed: object = None      # the same for the kernels (:class:`Packed`)


def _eval_env(env, dirs: np.ndarray) -> np.ndarray:
    """Environment radiance along world directions (N x 3 numpy) -> N x 3."""
    import drjit as dr
    import mitsuba as mi
    si = dr.zeros(mi.SurfaceInteraction3f, dirs.shape[0])
    si.wi = mi.Vector3f(*[mi.Float(np.ascontiguousarray(-dirs[:, i], np.float32))
                          for i in range(3)])
    return np.array(env.eval(si), np.float64).reshape(3, -1).T


def _rotate_away(s: np.ndarray, ang: float, count: int = 1) -> np.ndarray:
    """``count`` directions at angle ``ang`` from s, evenly around it."""
    a = np.cross(s, [0.0, 0.0, 1.0])
    if np.linalg.norm(a) < 1e-6:
        a = np.cross(s, [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(s, a)
    phi = np.linspace(0.0, 2 * math.pi, count, endpoint=False)
    return (math.cos(ang) * s[None, :] + math.sin(ang) *
            (np.cos(phi)[:, None] * a[None, :] + np.sin(phi)[:, None] * b[None, :]))


def sun_of_environment(env) -> Sun | None:
    """The sun of ``env`` (a ``sunsky`` emitter; None for any environment without one).

    The disk edge is found by bisection on the radiance, the sky beside it as the mean
    on a ring at 1.5 disk radii; irradiance = (disk - sky) radiance x solid angle."""
    import mitsuba as mi
    if env is None:
        return None
    params = mi.traverse(env)
    if "sun_direction" not in params or "sun_scale" not in params:
        return None
    if float(params["sun_scale"]) <= 0.0:
        return None
    s = np.array(params["sun_direction"], np.float64).reshape(-1)[:3]
    s /= np.linalg.norm(s)
    l0 = _eval_env(env, s[None, :])[0]
    far = _eval_env(env, _rotate_away(s, math.radians(2.0), 8)).mean(0)
    if l0.mean() < 10.0 * max(far.mean(), 1e-12):
        return None                       # no disk (below the horizon, or scaled away)
    lo, hi = 0.0, math.radians(2.0)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lm = _eval_env(env, _rotate_away(s, mid, 4)).mean()
        lo, hi = (mid, hi) if lm > 0.5 * (l0.mean() + far.mean()) else (lo, mid)
    radius = 0.5 * (lo + hi)
    sky = _eval_env(env, _rotate_away(s, 1.5 * radius, 8)).mean(0)
    disk = np.maximum(l0 - sky, 0.0)
    omega = 2.0 * math.pi * (1.0 - math.cos(radius))
    sun = Sun(s, radius, disk, disk * omega)
    sun.packed = Packed(direction=s, irradiance=disk * omega,
                        cos_edge=math.cos(1.3 * radius), sin_edge=math.sin(1.3 * radius))
    return sun


def environment_copy(env):
    """A new emitter equal to ``env`` for a second (billboard) scene: giving the scene's
    own environment to another scene would reset its bounding sphere (set_scene).
    ``sunsky`` and ``constant`` are rebuilt from their parameters; any other environment
    is captured into a 512 x 256 lat-long ``envmap`` (16 samples per texel)."""
    import mitsuba as mi
    if env is None:
        return None
    params = mi.traverse(env)
    name = env.class_name() if hasattr(env, "class_name") else ""
    if "sun_direction" in params and "turbidity" in params:
        d = {"type": "sunsky",
             "sun_direction": np.array(params["sun_direction"], np.float64).reshape(-1)[:3].tolist(),
             "turbidity": float(np.array(params["turbidity"]).reshape(-1)[0]),
             "sun_scale": float(params["sun_scale"]), "sky_scale": float(params["sky_scale"])}
        if "albedo.value" in params:
            d["albedo"] = float(np.array(params["albedo.value"]).reshape(-1)[0])
        return mi.load_dict(d)
    if "Constant" in name and "radiance.value" in params:
        v = np.array(params["radiance.value"], np.float64).reshape(-1)
        return mi.load_dict({"type": "constant",
                             "radiance": {"type": "rgb", "value": (v.tolist() * 3)[:3]}})
    w, h, ss = 512, 256, 4
    j, i = np.meshgrid((np.arange(h * ss) + 0.5) / (h * ss), (np.arange(w * ss) + 0.5) / (w * ss),
                       indexing="ij")
    theta, phi = j * math.pi, i * 2 * math.pi
    # Mitsuba's envmap: y up in its local frame, u along phi
    d = np.stack([np.sin(theta) * np.sin(phi), np.cos(theta), -np.sin(theta) * np.cos(phi)], -1)
    L = _eval_env(env, d.reshape(-1, 3)).reshape(h, ss, w, ss, 3).mean((1, 3))
    return mi.load_dict({"type": "envmap", "bitmap": mi.Bitmap(L.astype(np.float32)),
                         "to_world": mi.ScalarTransform4f().rotate([1, 0, 0], 90.0)})


def sky_without_sun_dr(env, sun: Sun | None, direction):
    """(sky, disk): the environment along ``direction`` (world, Dr.Jit Vector3f) with the
    sun disk replaced by the sky just outside it, and the disk's excess radiance."""
    import drjit as dr
    import mitsuba as mi
    si = dr.zeros(mi.SurfaceInteraction3f)
    si.wi = -direction
    L = env.eval(si)
    if sun is None:
        return L, mi.Color3f(0.0)
    k = sun.packed
    s = k.vec("direction")
    c = dr.dot(direction, s)
    cos_edge, sin_edge = k["cos_edge"], k["sin_edge"]
    inside = c > cos_edge
    # push the direction out of the disk, along the great circle away from the sun
    t = dr.normalize(direction - c * s)
    t = dr.select(dr.squared_norm(direction - c * s) > 1e-20, t, mi.Vector3f(1, 0, 0))
    out = cos_edge * s + sin_edge * t
    si2 = dr.zeros(mi.SurfaceInteraction3f)
    si2.wi = -out
    L_out = env.eval(si2, inside)
    sky = dr.select(inside, L_out, L)
    disk = dr.maximum(L - sky, 0.0)
    return sky, disk


# ---------------------------------------------------------------------------------------
# the occluder
# ---------------------------------------------------------------------------------------
def occluder_scene(shapes, environment=None):
    """A scene holding only the boat's ``shapes`` (a shape or a list: meshes, curves,
    instances together with their ``shapegroup``), lit by ``environment`` if given."""
    import mitsuba as mi
    shapes = shapes if isinstance(shapes, (list, tuple)) else [shapes]
    # keyed by the objects' own ids: load_dict renames the objects it is given, and the
    # boat must stay e.g. 'ship' in the main scene's parameters
    d = {"type": "scene"}
    for k, sh in enumerate(shapes):
        d[sh.id() or f"occluder_{k}"] = sh
    if environment is not None:
        d["_environment_copy"] = environment
    return mi.load_dict(d)


class OccluderScenes:
    """The boat's two small scenes, kept across rebuilds: alone (the depth map) and lit by
    a copy of the environment (the 2-D copy).  A new scene would bake a new acceleration
    structure into the kernels and recompile them at every frame; :meth:`refresh`
    rebuilds the acceleration structures in place instead (the shapes' current
    transforms and vertices), and replaces the lit scene only when the environment
    changed."""

    def __init__(self, shapes):
        self.shapes = list(shapes)
        self.alone = occluder_scene(self.shapes)
        self.lit = None
        self._env_ids = None

    def refresh(self, environment, env_ids=None):
        import mitsuba as mi
        if self.lit is None or env_ids != self._env_ids:
            self.env_copy = environment_copy(environment)
            self.lit = occluder_scene(self.shapes, self.env_copy)
            self._env_ids = env_ids
            fresh = [self.alone]
        else:
            fresh = [self.alone, self.lit]
        prefixes = tuple((sh.id() or f"occluder_{k}") + "." for k, sh in enumerate(self.shapes))
        for sc in fresh:                    # rebuild the acceleration structure in place
            params = mi.traverse(sc)
            for k in params.keys():
                if k.startswith(prefixes) and k.endswith(("to_world", "vertex_positions",
                                                          "control_points")):
                    params.set_dirty(k)
            params.update()
        # the environment's bounding sphere (a literal in the kernels) must not follow
        # the boat: give it a fixed one
        if not hasattr(self, "_anchor"):
            self._anchor = mi.load_dict({"type": "scene", "a": {"type": "sphere",
                                                                "radius": 1e4}})
        self.env_copy.set_scene(self._anchor)


def occluder_bbox(scene) -> tuple[np.ndarray, np.ndarray]:
    b = scene.bbox()
    return (np.array(b.min, np.float64).reshape(-1)[:3],
            np.array(b.max, np.float64).reshape(-1)[:3])


class Packed:
    """Named floats and 3-vectors uploaded as ONE evaluated Dr.Jit array and gathered in
    the kernels: frame-dependent constants (a map's placement, the sun) that must not be
    literals (a new value would change the kernel's code and recompile it) and must not
    cost a kernel launch each either (as ``dr.opaque`` of many scalars would)."""

    def __init__(self, **values):
        import mitsuba as mi
        flat, self.slots = [], {}
        for name, v in values.items():
            v = np.atleast_1d(np.asarray(v, np.float64)).reshape(-1)
            self.slots[name] = (len(flat), v.size)
            flat.extend(v.tolist())
        self.buffer = to_jit(np.asarray(flat, np.float32), mi.Float)

    def __getitem__(self, name):
        import drjit as dr
        import mitsuba as mi
        i, n = self.slots[name]
        vals = [dr.gather(mi.Float, self.buffer, mi.UInt32(i + k)) for k in range(n)]
        return vals[0] if n == 1 else vals

    def vec(self, name, cls=None):
        import mitsuba as mi
        return (cls or mi.Vector3f)(*self[name])


def _corners(lo, hi) -> np.ndarray:
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                     for z in (lo[2], hi[2])])


def _texture(data: np.ndarray, linear: bool = True):
    """A clamped (bilinear or nearest) Dr.Jit texture of an H x W x C numpy array, from
    64-byte-aligned memory (the render kernel reads it: see :mod:`mi_gems.jitutil`)."""
    import drjit as dr
    import mitsuba as mi
    from ..jitutil import to_jit
    tensor = mi.TensorXf(to_jit(data, mi.Float), tuple(np.shape(data)))
    return mi.Texture2f(tensor, filter_mode=dr.FilterMode.Linear if linear
                        else dr.FilterMode.Nearest, wrap_mode=dr.WrapMode.Clamp)


# ---------------------------------------------------------------------------------------
# the 2-D copy of the boat
# ---------------------------------------------------------------------------------------
class Billboard:
    """The boat on a camera-facing vertical plane, as the mirrored camera sees it."""

    def __init__(self, resolution: int = 128, spp: int = 16, max_depth: int = 4):
        self.resolution = int(resolution)
        self.spp = int(spp)
        self.max_depth = int(max_depth)
        self.texture = None
        self.empty = True

    def build(self, scene, eye: np.ndarray, sea_z: float, seed: int = 0):
        """Render the copy: ``scene`` is :func:`occluder_scene` of the boat lit by an
        :func:`environment_copy` (the sea left out), ``eye`` the camera position (world),
        ``sea_z`` the mean sea level."""
        import drjit as dr
        import mitsuba as mi
        lo, hi = occluder_bbox(scene)
        if not np.all(np.isfinite(lo)) or np.any(hi < lo):
            self.empty = True
            return
        lo = np.array([lo[0], lo[1], max(lo[2], sea_z)])
        if hi[2] <= sea_z:
            self.empty = True                 # nothing above the water
            return
        c = 0.5 * (lo + hi)
        m_eye = np.array([eye[0], eye[1], 2.0 * sea_z - eye[2]])   # mirrored camera
        nrm = np.array([m_eye[0] - c[0], m_eye[1] - c[1], 0.0])
        if np.linalg.norm(nrm) < 1e-6:
            nrm = np.array([0.0, -1.0, 0.0])
        nrm /= np.linalg.norm(nrm)
        right = np.cross([0.0, 0.0, 1.0], nrm)
        right /= np.linalg.norm(right)
        up = np.array([0.0, 0.0, 1.0])
        # extent: the box corners projected from the mirrored eye onto the plane
        P = _corners(lo, hi)
        d = P - m_eye
        t = ((c - m_eye) @ nrm) / np.where(np.abs(d @ nrm) > 1e-9, d @ nrm, 1e-9)
        Q = m_eye + t[:, None] * d
        qu, qv = (Q - c) @ right, (Q - c) @ up
        pad = 0.02 * max(np.ptp(qu), np.ptp(qv), 1e-3)
        u0, u1 = qu.min() - pad, qu.max() + pad
        v0, v1 = qv.min() - pad, qv.max() + pad
        # a fixed n x n texture stretched over the rectangle: its size never changes the
        # kernels, and the frame enters them as parameters, not literals
        nu = nv = self.resolution
        self.frame = (c, nrm, right, up, float(u0), float(u1), float(v0), float(v1))
        self.sea_z = float(sea_z)
        self._k = Packed(C=c, N=nrm, R=right, U=up, u0=u0, du=1.0 / (u1 - u0), v1=v1,
                         dv=1.0 / (v1 - v0), z=sea_z - 1e-3)
        # rays: texel jitter x spp, from the mirrored eye through the plane point, started
        # where they cross the sea plane (only the boat above the water is copied)
        spp = self.spp
        rng = np.random.default_rng(seed)
        ii, jj = np.meshgrid(np.arange(nu), np.arange(nv))
        ii = np.repeat(ii.reshape(-1), spp)
        jj = np.repeat(jj.reshape(-1), spp)
        ju, jv = rng.random(ii.size), rng.random(ii.size)
        pu = u0 + (ii + ju) / nu * (u1 - u0)
        pv = v1 - (jj + jv) / nv * (v1 - v0)           # row 0 at the top
        Qp = c[None, :] + pu[:, None] * right[None, :] + pv[:, None] * up[None, :]
        dirs = Qp - m_eye[None, :]
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        ts = (sea_z - m_eye[2]) / np.where(np.abs(dirs[:, 2]) > 1e-9, dirs[:, 2], 1e-9)
        ts = np.maximum(ts, 0.0)
        org = m_eye[None, :] + ts[:, None] * dirs
        mini = scene
        integ = mi.load_dict({"type": "path", "max_depth": self.max_depth,
                              "hide_emitters": True})
        sampler = mi.load_dict({"type": "independent"})
        sampler.seed(seed, ii.size)
        ray = mi.Ray3f(mi.Point3f(*[to_jit(org[:, k], mi.Float) for k in range(3)]),
                       mi.Vector3f(*[to_jit(dirs[:, k], mi.Float) for k in range(3)]))
        L, valid, _ = integ.sample(mini, sampler, ray)
        rgb = np.array(L, np.float64).reshape(3, -1).T
        a = np.array(valid, np.float64)
        rgb = rgb.reshape(nv, nu, spp, 3).mean(2)
        a = a.reshape(nv, nu, spp).mean(2)
        self.image = np.concatenate([rgb, a[..., None]], -1)
        self.texture = _texture(self.image)
        self.empty = not np.any(a > 0)
        dr.eval()

    def lookup_dr(self, p, r):
        """(premultiplied colour, alpha) of the copy along the ray (p, r) (world)."""
        import drjit as dr
        import mitsuba as mi
        if self.empty or self.texture is None:
            return mi.Color3f(0.0), mi.Float(0.0)
        k = self._k
        C, N = k.vec("C", mi.Point3f), k.vec("N")
        den = dr.dot(r, N)
        t = dr.dot(C - p, N) / dr.select(dr.abs(den) > 1e-9, den, 1e-9)
        q = p + t * r
        u = (dr.dot(q - C, k.vec("R")) - k["u0"]) * k["du"]
        v = (k["v1"] - dr.dot(q - C, k.vec("U"))) * k["dv"]
        ok = (t > 0) & (u >= 0) & (u <= 1) & (v >= 0) & (v <= 1) & (q.z > k["z"])
        val = self.texture.eval(mi.Point2f(u, v), ok)
        a = dr.select(ok, val[3], 0.0)
        return dr.select(ok, mi.Color3f(val[0], val[1], val[2]), 0.0), a


# ---------------------------------------------------------------------------------------
# the boat's depth map from the sun
# ---------------------------------------------------------------------------------------
class SunShadowMap:
    """Orthographic depth map of the boat along the sun direction, with a PCF lookup."""

    def __init__(self, resolution: int = 256):
        self.resolution = int(resolution)
        self.texture = None
        self.empty = True

    def build(self, scene, sun_direction: np.ndarray, sea_z: float, reach: float = 0.0):
        """Ray cast the depth map.  ``reach``: how far (m) below the boat's box the
        shadow must reach (on the water, at sea level: derived from ``sea_z``)."""
        import drjit as dr
        import mitsuba as mi
        lo, hi = occluder_bbox(scene)
        if not np.all(np.isfinite(lo)) or np.any(hi < lo):
            self.empty = True
            return
        w = np.asarray(sun_direction, np.float64)
        w = w / np.linalg.norm(w)
        a = np.cross(w, [0.0, 0.0, 1.0])
        if np.linalg.norm(a) < 1e-6:
            a = np.cross(w, [1.0, 0.0, 0.0])
        a /= np.linalg.norm(a)
        b = np.cross(w, a)
        P = _corners(lo, hi)
        pu, pv, pw = P @ a, P @ b, P @ w
        pad = 0.02 * max(np.ptp(pu), np.ptp(pv), 1e-3)
        u0, u1, v0, v1 = pu.min() - pad, pu.max() + pad, pv.min() - pad, pv.max() + pad
        top = pw.max() + 1.0
        n = self.resolution
        self.frame = (a, b, w, float(u0), float(u1), float(v0), float(v1), float(top))
        self.texel = float(max((u1 - u0), (v1 - v0)) / n)
        self._k = Packed(A=a, B=b, W=w, u0=u0, du=1.0 / (u1 - u0), v0=v0, dv=1.0 / (v1 - v0),
                         top=top, bias=1.5 * self.texel + 0.02)
        uu = u0 + (np.arange(n) + 0.5) / n * (u1 - u0)
        vv = v0 + (np.arange(n) + 0.5) / n * (v1 - v0)
        U, V = np.meshgrid(uu, vv)
        org = U.reshape(-1, 1) * a + V.reshape(-1, 1) * b + top * w
        ray = mi.Ray3f(mi.Point3f(*[to_jit(org[:, k], mi.Float) for k in range(3)]),
                       mi.Vector3f(*[to_jit(np.full(n * n, -w[k]), mi.Float) for k in range(3)]))
        si = scene.ray_intersect_preliminary(ray)
        depth = np.where(np.array(si.is_valid()), np.array(si.t, np.float64), 1e30)
        self.depth = depth.reshape(n, n)
        self.texture = _texture(self.depth[..., None], linear=False)
        self.empty = not np.any(depth < 1e29)
        dr.eval()

    def visibility_dr(self, p):
        """Fraction of the sun seen from world points ``p`` past the boat: 2 x 2 PCF of
        depth tests (bias: 1.5 texels + 2 cm)."""
        import drjit as dr
        import mitsuba as mi
        if self.empty or self.texture is None:
            return mi.Float(1.0)
        k = self._k
        pd = mi.Vector3f(p)
        u = (dr.dot(pd, k.vec("A")) - k["u0"]) * k["du"]
        v = (dr.dot(pd, k.vec("B")) - k["v0"]) * k["dv"]
        depth_p = k["top"] - dr.dot(pd, k.vec("W"))
        n = self.resolution
        bias = k["bias"]
        inside = (u >= 0) & (u <= 1) & (v >= 0) & (v <= 1)
        x, y = u * n - 0.5, v * n - 0.5
        x0, y0 = dr.floor(x), dr.floor(y)
        fx, fy = x - x0, y - y0
        vis = mi.Float(0.0)
        for dx, dy, wt in ((0, 0, (1 - fx) * (1 - fy)), (1, 0, fx * (1 - fy)),
                           (0, 1, (1 - fx) * fy), (1, 1, fx * fy)):
            uv = mi.Point2f((x0 + dx + 0.5) / n, (y0 + dy + 0.5) / n)
            d = self.texture.eval(uv, inside)[0]
            vis += wt * dr.select(d + bias >= depth_p, 1.0, 0.0)
        return dr.select(inside, vis, 1.0)
