"""Clear Sailing's four lights on the ship, as closed-form shading of a camera hit.

The talk lights the ship with four lights:

1. **the sun**, with a depth-map ("z-buffer") shadow: E_sun f(wi, l) S(p), the BSDF
   evaluated for the sun direction l (its diffuse *and* glossy response), E_sun the
   sun disk's irradiance (:func:`sun_irradiance`: the ``sunsky`` sun integrated over its
   disk), S the shadow-map visibility (:class:`SunShadow`: an orthographic depth map of the
   scene along the sun, cast from the ship's bounds, percentage-closer filtered);
2. **the sky**, diffuse and specular: f_d E_sky(n) + dfg S_sky(R, r), the irradiance of
   the sky hemisphere from nine SH coefficients (Ramamoorthi & Hanrahan 2001) and the
   GGX-prefiltered sky along the mirror direction with Karis's split sum, read from the
   ship's own materials (:mod:`mi_gems.env`); the sky is the ``sunsky`` with its sun off
   and nothing below the horizon;
3. **a constant ambient** radiance A (the light the ship receives from itself, that the
   other three leave out): f_d pi A;
4. **the bluish light reflected up from the water**: the sea below as a radiance that
   depends on the depression angle only, L_w(mu) (:class:`WaterLight`): its irradiance
   E_w(n_z) on a surface of normal n, plus its glossy reflection dfg L_w(R) for mirror
   directions R below the horizon.  L_w is measured once per render by a probe
   (:func:`water_probe`: the scene's own integrator looking down at the sea around the
   ship) or given as a constant (then E_w = pi L_w (1 - n_z) / 2).

A sail (``sail``) also transmits: tau/pi times the same four lights arriving from behind
(the sun: through ``eval``, which returns the transmission for a sun behind it).  A
phone-wire rope is shaded as its nested material, weighted by its opacity.  No ray is
traced towards any light: the only rays are the camera rays, the depth map's and the
water probe's, which is what makes it cheap; what it leaves out (sky occlusion, the
interreflections the ambient stands for, the sea's angular structure) is what the
validation case measures against the path-traced ship.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["split_sunsky", "sun_irradiance", "sky_lighting", "SunShadow", "water_probe",
           "WaterLight", "shiplight_spec", "SUN_APERTURE_DEG"]

#: Mitsuba's sunsky default sun aperture (degrees, full angle)
SUN_APERTURE_DEG = 0.5358


def shiplight_spec():
    from ..params import Param

    def water_ok(v):
        if isinstance(v, str) and v == "probe":
            return None
        try:
            vals = [float(x) for x in str(v).replace(",", " ").split()]
        except ValueError:
            vals = []
        if len(vals) in (1, 3) and all(math.isfinite(x) and x >= 0 for x in vals):
            return None
        return f"= {v!r} is not 'probe' or 1 or 3 radiance values >= 0"
    return [
        Param("ship", str, "ship", "shapes shaded by the four lights: the instance or shapes "
              "whose id starts with this (every shape inside an instance of that id too)"),
        Param("shadow_resolution", int, 1024, "texels per side of the sun's depth map",
              range=(16, 8192)),
        Param("pcf", int, 2, "percentage-closer filter: 1 nearest texel, 2 bilinear (4 taps), "
              "N > 2 an N x N box of taps", range=(1, 9)),
        Param("shadow_bias", float, 1.5, "depth bias in texels (plus the same times the slope "
              "tan(theta) of the surface to the sun)", range=(0.0, 64.0)),
        Param("water", str, "probe", "radiance of the light from the sea below: 'probe' "
              "(measured around the ship by the nested integrator) or 'r, g, b'",
              check=water_ok),
        Param("water_samples", int, 4096, "rays of the water probe", range=(64, 1 << 22)),
        Param("ambient", "rgb", (0.0, 0.0, 0.0), "constant ambient radiance A (f_d pi A)",
              range=(0.0, 1e6)),
        Param("sky_levels", int, 6, "prefiltered levels of the sky (specular)", range=(2, 16)),
        Param("sky_resolution", int, 128, "width of the sharpest prefiltered sky level",
              range=(8, 4096)),
        Param("sky_samples", int, 256, "GGX samples per texel of the sky prefiltering",
              range=(16, 65536)),
        Param("max_wires", int, 4, "phone-wire ropes a camera ray passes through (each "
              "blended by its opacity) before it is shaded", range=(0, 64)),
    ]


# ---------------------------------------------------------------------------------------
# sun and sky from the scene's emitters
# ---------------------------------------------------------------------------------------
def split_sunsky(emitter):
    """(sun-only emitter, sky-only emitter, unit direction to the sun) of a ``sunsky``."""
    import mitsuba as mi
    p = mi.traverse(emitter)
    d = np.array(p["sun_direction"], np.float64).reshape(-1)[:3]
    tw = np.array(p["to_world"].matrix, np.float64).reshape(4, 4) if "to_world" in p.keys() else np.eye(4)
    d_world = tw[:3, :3] @ d
    d_world /= np.linalg.norm(d_world)
    base = {"type": "sunsky", "sun_direction": mi.ScalarVector3f(*map(float, d)),
            "turbidity": float(np.array(p["turbidity"]).reshape(-1)[0]),
            "albedo": float(np.array(p["albedo.value"]).reshape(-1)[0]) if "albedo.value" in p.keys() else 0.3,
            "to_world": mi.ScalarTransform4f(tw.tolist())}
    sun_scale = float(np.array(p["sun_scale"]).reshape(-1)[0]) if "sun_scale" in p.keys() else 1.0
    sky_scale = float(np.array(p["sky_scale"]).reshape(-1)[0]) if "sky_scale" in p.keys() else 1.0
    sun = mi.load_dict({**base, "sun_scale": sun_scale, "sky_scale": 0.0}) if sun_scale > 0 else None
    sky = mi.load_dict({**base, "sun_scale": 0.0, "sky_scale": sky_scale})
    return sun, sky, d_world


def sun_irradiance(sun_emitter, direction, aperture_deg: float = SUN_APERTURE_DEG,
                   n: int = 96) -> np.ndarray:
    """Irradiance (rgb) of a sun-only emitter on a plane facing ``direction``: its
    radiance integrated over a cone of twice the disk's radius (polar midpoint rule,
    n x n cells; limb darkening included)."""
    import drjit as dr
    import mitsuba as mi
    from ..shadow.projection import orthonormal_basis
    if sun_emitter is None:
        return np.zeros(3)
    a = np.asarray(direction, np.float64)
    s, t = orthonormal_basis(a)
    theta_max = math.radians(aperture_deg)          # twice the radius
    ct = np.linspace(math.cos(theta_max), 1.0, n + 1)
    c = 0.5 * (ct[1:] + ct[:-1])                     # uniform in cos: equal solid angle
    ph = (np.arange(n) + 0.5) / n * 2 * math.pi
    C, P = np.meshgrid(c, ph, indexing="ij")
    S = np.sqrt(np.maximum(1 - C * C, 0))
    d = (S * np.cos(P))[..., None] * s + (S * np.sin(P))[..., None] * t + C[..., None] * a
    d = d.reshape(-1, 3)
    si = dr.zeros(mi.SurfaceInteraction3f, len(d))
    from ..jitutil import to_jit
    si.wi = -mi.Vector3f(*[to_jit(d[:, k], mi.Float) for k in range(3)])
    L = sun_emitter.eval(si)
    dr.eval(L)
    rgb = np.stack([np.array(L.x), np.array(L.y), np.array(L.z)], -1).reshape(n, n, 3)
    dw = 2 * math.pi * (1 - math.cos(theta_max)) / (n * n)
    return (rgb * C.reshape(n, n, 1) * dw).sum(axis=(0, 1))


def sky_lighting(sky_emitter, levels: int, resolution: int, samples: int, up=(0.0, 0.0, 1.0)):
    """:class:`mi_gems.env.shading.EnvLighting` of the sky alone: the emitter baked to a
    lat-long map with every texel below the horizon (``up``) set to 0."""
    from ..env import maps as _maps
    from ..env import source as _source
    from ..env.latlong import texel_directions
    from ..env.shading import EnvLighting
    env = _source.from_emitter(sky_emitter, report=False)
    h, w = env.data.shape[:2]
    d = texel_directions(w, h) @ np.asarray(env.to_world, np.float64)[:3, :3].T
    data = np.where((d @ np.asarray(up, np.float64) >= 0)[..., None], env.data, 0.0)
    sky = _source.from_array(data.astype(np.float32), name="sky (sun off)", to_world=env.to_world,
                             report=False)
    maps = _maps.build_maps(sky, levels, resolution, samples, "ggx", "half", True)
    return EnvLighting(maps, sky.to_world, "sh9"), maps


class WaterLight:
    """The light from the sea below as a function of elevation only: L_w(mu), mu = -w_z
    in (0, 1] the sine of the depression angle, in ``bins`` bins (the sea seen steeply is
    the up-welling colour, seen grazing it mirrors the sky), and from it

    * E_w(n_z) = int_{w_z < 0} L_w(-w_z) max(0, n . w) dw, the irradiance on a surface of
      normal n (azimuth-averaged: exact for an azimuthally uniform sea), tabulated over
      n_z in [-1, 1] by quadrature;
    * L_w(mu_R) along a mirror direction R below the horizon (glossy reflections).

    A constant L (``WaterLight.constant``) gives E_w = pi L (1 - n_z) / 2 exactly.
    """

    def __init__(self, L_mu: np.ndarray, table: int = 65):
        L_mu = np.asarray(L_mu, np.float64).reshape(-1, 3)
        self.L_mu = L_mu
        B = len(L_mu)
        # quadrature over the lower hemisphere: mu (midpoints), azimuth
        nm, nphi = 4 * B, 64
        mu = (np.arange(nm) + 0.5) / nm
        phi = (np.arange(nphi) + 0.5) / nphi * 2 * np.pi
        M, P = np.meshgrid(mu, phi, indexing="ij")
        S = np.sqrt(1 - M * M)
        w = np.stack([S * np.cos(P), S * np.sin(P), -M], -1)          # (nm, nphi, 3)
        dw = (1.0 / nm) * (2 * np.pi / nphi)                          # d(mu) d(phi)
        Lw = L_mu[np.minimum((mu * B).astype(int), B - 1)]            # (nm, 3)
        nz = np.linspace(-1.0, 1.0, table)
        n = np.stack([np.sqrt(1 - nz * nz), np.zeros_like(nz), nz], -1)   # azimuth 0
        cos = np.maximum(np.einsum("tk,mpk->tmp", n, w), 0.0)           # (table, nm, nphi)
        self.E_table = np.einsum("tmp,mc->tc", cos, Lw) * dw            # (table, 3)
        self.nz = nz
        self._jit = None

    @classmethod
    def constant(cls, L, bins: int = 8):
        return cls(np.broadcast_to(np.asarray(L, np.float64).reshape(1, 3), (bins, 3)))

    def jit(self):
        import drjit as dr
        import mitsuba as mi
        if self._jit is None:
            from ..jitutil import to_jit
            E, L = to_jit(self.E_table, mi.Float), to_jit(self.L_mu, mi.Float)
            dr.make_opaque(E, L)
            self._jit = (E, L)
        return self._jit

    def _lerp(self, table, x, n):
        import drjit as dr
        import mitsuba as mi
        t = dr.clip(x, 0.0, 1.0) * (n - 1)
        i0 = mi.UInt32(dr.minimum(dr.floor(t), n - 2))
        f = t - mi.Float(i0)
        out = []
        for c in range(3):
            a = dr.gather(mi.Float, table, i0 * 3 + c)
            b = dr.gather(mi.Float, table, (i0 + 1) * 3 + c)
            out.append(a + f * (b - a))
        return mi.Color3f(*out)

    def irradiance(self, n):
        """E_w(n) (Dr.Jit, mi.Color3f) for unit normals n."""
        E, _ = self.jit()
        return self._lerp(E, 0.5 * (n.z + 1.0), len(self.nz))

    def radiance(self, d):
        """L_w along directions d below the horizon (0 above), nearest bin."""
        import drjit as dr
        import mitsuba as mi
        _, L = self.jit()
        B = len(self.L_mu)
        mu = -d.z
        i = mi.UInt32(dr.clip(mu * B, 0, B - 1))
        out = [dr.gather(mi.Float, L, i * 3 + c) for c in range(3)]
        return dr.select(mu > 0, mi.Color3f(*out), 0.0)

    def mean(self) -> np.ndarray:
        """Cosine-weighted mean radiance (the light a downward-facing plane sees / pi)."""
        return self.E_table[0] / np.pi


# ---------------------------------------------------------------------------------------
# the sun's depth map
# ---------------------------------------------------------------------------------------
class SunShadow:
    """An orthographic depth map of the scene along the sun, over the ship's bounds.

    Built by casting one ray per texel centre from beyond the bounds along the light
    (rays pass through phone-wire ropes: the ropes cast no map shadow), storing the depth
    of the first hit along the light axis; looked up with a slope-scaled bias and a
    percentage-closer filter.  Uses :mod:`mi_gems.shadow`'s projection, storage and taps.
    """

    def __init__(self, resolution: int, pcf: int = 2, bias_texels: float = 1.5):
        self.R = int(resolution)
        self.pcf = int(pcf)
        self.bias = float(bias_texels)
        self.proj = None
        self.map = None

    def build(self, scene, light_travel, bounds_points, skip=None):
        import drjit as dr
        import mitsuba as mi
        from ..shadow import LayeredMap, Light, fit_projection
        light = Light("directional", direction=tuple(light_travel))
        self.proj = proj = fit_projection(light, np.asarray(bounds_points, np.float64), margin=0.5)
        R = self.R
        q_a = np.asarray(bounds_points, np.float64) @ proj.a
        start = float(q_a.min()) - 1.0
        idx = dr.arange(mi.UInt32, R * R)
        u = (mi.Float(idx % R) + 0.5) / R
        v = (mi.Float(idx // R) + 0.5) / R
        J = proj.jit()
        qs = u / J["scale"].x + J["offset"].x
        qt = v / J["scale"].y + J["offset"].y
        o = J["o"] + J["s"] * qs + J["t"] * qt + J["a"] * dr.opaque(mi.Float, start)
        ray = mi.Ray3f(mi.Point3f(o), mi.Vector3f(J["a"]))
        depth = dr.full(mi.Float, 1e30, R * R)
        alive = dr.full(mi.Bool, True, R * R)
        for _ in range(4):                      # through at most 3 skipped (rope) surfaces
            si = scene.ray_intersect(ray, alive)
            hit = alive & si.is_valid()
            passthrough = hit & skip(si) if skip is not None else dr.full(mi.Bool, False, R * R)
            stop = hit & ~passthrough
            d = dr.dot(si.p - J["o"], J["a"])
            depth = dr.select(stop, d, depth)
            alive = passthrough
            ray = si.spawn_ray(mi.Vector3f(J["a"]))
        dr.eval(depth)
        self.map = LayeredMap(1, 1, R, data=depth)
        return self

    def visibility(self, p, n, active=True):
        """Fraction of the PCF taps that see ``p`` lit (Dr.Jit), 1 outside the map."""
        import drjit as dr
        import mitsuba as mi
        from ..shadow import bilinear_taps, in_map, nearest_texel
        face, uv, depth, valid = self.proj.project(p)
        J = self.proj.jit()
        texel = 1.0 / self.proj.texels_per_unit(depth, self.R)
        cos_l = dr.clip(dr.abs(dr.dot(n, -J["a"])), 0.05, 1.0)
        tan_l = dr.sqrt(1.0 - cos_l * cos_l) / cos_l
        bias = texel * self.bias * (1.0 + dr.minimum(tan_l, 8.0))
        d = depth - bias
        inside = in_map(uv, valid) & active
        if self.pcf == 2:
            lit = mi.Float(0.0)
            for tx, w in bilinear_taps(face, uv, self.R):
                lit += w * dr.select(self.map.gather(tx, 0, inside) >= d, 1.0, 0.0)
        else:
            k = self.pcf
            lit = mi.Float(0.0)
            for j in range(k):
                for i in range(k):
                    off = mi.Vector2f(i - 0.5 * (k - 1), j - 0.5 * (k - 1))
                    tx = nearest_texel(face, uv, self.R, off)
                    lit += dr.select(self.map.gather(tx, 0, inside) >= d, 1.0, 0.0)
            lit = lit / float(k * k)
        return dr.select(inside, lit, 1.0)


# ---------------------------------------------------------------------------------------
# the sea's light
# ---------------------------------------------------------------------------------------
def water_probe(scene, integrator, bbox_min, bbox_max, level: float, samples: int,
                bins: int = 8, seed: int = 7) -> "WaterLight":
    """The sea's light around the ship: ``samples`` rays from a ring around the ship's
    bounds at ``level`` + 1 m, stratified over ``bins`` bins of mu = -w_z (uniform in
    azimuth and in mu within a bin), shaded by ``integrator`` (the scene's own); the mean
    radiance per bin is L_w(mu) of a :class:`WaterLight`."""
    import drjit as dr
    import mitsuba as mi
    n = int(samples) // bins * bins
    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(bbox_min, np.float64), np.asarray(bbox_max, np.float64)
    c = 0.5 * (lo + hi)
    rad = 0.5 * float(np.hypot(*(hi - lo)[:2])) + 3.0
    ang = rng.uniform(0, 2 * np.pi, n)
    o = np.stack([c[0] + rad * np.cos(ang), c[1] + rad * np.sin(ang),
                  np.full(n, level + 1.0)], 1)
    b = np.repeat(np.arange(bins), n // bins)
    mu = (b + rng.random(n)) / bins
    ph = rng.uniform(0, 2 * np.pi, n)
    s = np.sqrt(np.maximum(1 - mu * mu, 0))
    d = np.stack([s * np.cos(ph), s * np.sin(ph), -mu], 1)
    from ..jitutil import to_jit
    f = lambda a: to_jit(a, mi.Float)     # noqa: E731  (aligned: the same kernel every time)
    ray = mi.Ray3f(mi.Point3f(f(o[:, 0]), f(o[:, 1]), f(o[:, 2])),
                   mi.Vector3f(f(d[:, 0]), f(d[:, 1]), f(d[:, 2])))
    sampler = mi.load_dict({"type": "independent", "sample_count": 1})
    sampler.seed(seed, n)
    L, valid, _ = integrator.sample(scene, sampler, ray)
    L = mi.Color3f(L)
    dr.eval(L)                       # one kernel for the three channels
    rgb = np.stack([np.array(L[0]), np.array(L[1]), np.array(L[2])], -1)
    rgb = np.where(np.isfinite(rgb), rgb, 0.0)
    L_mu = np.stack([rgb[b == k].mean(axis=0) for k in range(bins)])
    return WaterLight(L_mu)
