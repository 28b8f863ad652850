"""Clear Sailing's powder smoke: camera-facing sprites against a heterogeneous volume.

The smoke of one cannon shot (:func:`mi_gems.fx.emitters.smoke_burst`, seed 18, flown
``AGE`` seconds by the exact motion with buoyancy and wind) seen side-on, lit by a sun
from above and a uniform sky.

* Reference: every puff is the Gaussian of :mod:`mi_gems.fx.laws` eq. (4), splatted into
  a ``gridvolume`` of extinction (:func:`mi_gems.fx.volume.splat`: each puff's integral
  is its cross section exactly) inside a ``heterogeneous`` medium rendered by Mitsuba's
  ``volpath`` (albedo ``ALBEDO``, isotropic phase): self-shadowing, multiple scattering
  and the darker underside come from the light transport.  The sprites share none of
  this code: they are quads of the ``particles`` shape with the ``sprite`` texture.
* ``composite``: the talk's way, the scene's sprites (pattern ``smoke``, the darker
  underside 0.55, four octaves of multiple scattering) lit once per particle and
  alpha-blended over the frame by the ``spritepass`` integrator (x: its camera rays per
  pixel); ``composite_flat``: the same without the underside, two octaves;
* ``sprites``: the scene's smoke sprites (pattern ``smoke``, the talk's darker underside
  ``underside`` = 0.55, a ``sail``-like diffuse reflection + transmission BSDF)
  path-traced by volpath as ``mask`` surfaces, over spp;
  ``sprites_flat``: the same without the underside trick (underside 0); ``puff``: the
  plain Gaussian pattern (no billows); ``volume``: the reference's own estimator at low
  spp (what the error of the sprites costs against the truth, for time).
* ``fx_smoke_backlit``: the same with the sun low behind the smoke and forward
  scattering (HG g = 0.6) in the volume and in the pass (``composite_isotropic``: the
  pass with g = 0, what ignoring the phase function costs).
* ``fx_smoke_opacity`` (the coverage): the same puffs black on a white sky (albedo 0:
  the image is the transmittance exp(-tau)).  Reference: the exact transmittance of the
  sum of Gaussians, exp(-sum_i C_i / (2 pi s_i^2) exp(-b_i^2 / (2 s_i^2))) with b_i the
  distance of the camera ray from puff i (the line integral of eq. 4), averaged over
  4 x 4 rays per pixel (:func:`exact_transmittance`; no noise, no grid, no sprite code).
  Sprites with pattern ``puff`` carry that optical depth per puff (their transparencies
  multiply), so their error is noise (the ``mask``'s stochastic pass-through), the
  perspective and the tapered rim; ``smoke`` moves the depth around inside each puff
  (billows, the same optical mass); ``volume`` is the grid reference of ``fx_smoke``;
  ``composite`` the ``puff`` sprites blended by ``spritepass`` (no stochastic
  pass-through: what is left is the rim, the perspective and the antialiasing).
"""
from __future__ import annotations

import math

import numpy as np

from mi_gems.validate import Case, Point, Render

AGE = 1.6              # s after the shot
SEED = 18
ALBEDO = 0.9
WIND = (1.5, 4.0, 0.0)
SUN = (0.25, 0.35, -0.9)      # direction of travel of the sun's light
BACKLIT_SUN = (-0.1, -0.94, -0.33)   # fx_smoke_backlit: low, behind the smoke, towards the camera
BACKLIT_G = 0.6                      # its Henyey-Greenstein asymmetry (forward scattering)
SUN_IRRADIANCE = 3.0
SKY = 0.35
GRID = (96, 32, 48)


def puffs(age: float = AGE, seed: int = SEED):
    """(positions (N, 3), sigma (N,), cross sections (N,), phases (N,)) of the smoke of one
    shot ``age`` seconds after it, fired from the origin along +x."""
    from mi_gems.fx.emitters import SmokeParams, event_rng, smoke_burst
    from mi_gems.fx.laws import PUFF_HALF_WIDTH
    from mi_gems.fx.pool import ParticlePool
    p = SmokeParams()
    pool = ParticlePool(1024, accel=(0.0, 0.0, p.buoyancy), ambient=WIND, sinks=False,
                        name="fx case smoke")
    b = smoke_burst(0.0, [0.0, 0.0, 0.0], [1.0, 0.0, 0.04], event_rng(seed, 0), p)
    t, dt = 0.0, 1.0 / 120.0
    while t < age - 1e-9:
        h = min(dt, age - t)
        t += h
        pool.step(h)
        b.emit_due(pool, t)
    a = pool.alive
    sigma = pool.size()[a] / PUFF_HALF_WIDTH
    phase = np.modf(pool.phase[a] + pool.age[a] / p.phase_period)[0]
    return pool.x[a].copy(), sigma, pool.strength()[a], phase


def _bbox(P, s):
    lo = (P - 3.2 * s[:, None]).min(axis=0)
    hi = (P + 3.2 * s[:, None]).max(axis=0)
    return lo, hi


def _camera(P, width, height, spp):
    import mitsuba as mi
    c = 0.5 * (P.min(axis=0) + P.max(axis=0))
    T = mi.ScalarTransform4f
    return {"type": "perspective", "fov": 40.0, "near_clip": 0.5, "far_clip": 1e4,
            "to_world": T().look_at(origin=[float(c[0]), float(c[1]) - 48.0, float(c[2]) + 2.0],
                                    target=[float(c[0]), float(c[1]), float(c[2])], up=[0, 0, 1]),
            "sampler": {"type": "independent", "sample_count": spp},
            "film": {"type": "hdrfilm", "width": width, "height": height,
                     "rfilter": {"type": "box"}, "pixel_format": "rgb"}}


def _lights(lit: bool, sun=SUN) -> dict:
    if not lit:
        return {"sky": {"type": "constant", "radiance": 1.0}}
    return {"sky": {"type": "constant", "radiance": SKY},
            "sun": {"type": "directional", "direction": list(sun), "irradiance": SUN_IRRADIANCE}}


def volume_dict(width, height, spp, lit=True, grid=GRID, max_depth=32, sun=SUN, g=0.0) -> dict:
    """The reference: the puffs as a heterogeneous medium (albedo 0 when not ``lit``),
    isotropic or Henyey-Greenstein (``g``)."""
    import mitsuba as mi
    from mi_gems.fx.volume import box_transforms, splat
    phase = {"type": "hg", "g": float(g)} if g else {"type": "isotropic"}
    P, s, C, _ = puffs()
    lo, hi = _bbox(P, s)
    g = splat(P, s, C, lo, hi, grid).astype(np.float32)
    cube, gm = box_transforms(lo, hi)
    d = {"type": "scene", "integrator": {"type": "volpath", "max_depth": max_depth},
         "camera": _camera(P, width, height, spp),
         "smoke": {"type": "cube", "to_world": mi.ScalarTransform4f(cube.tolist()),
                   "bsdf": {"type": "null"},
                   "interior": {"type": "heterogeneous",
                                "sigma_t": {"type": "gridvolume", "data": mi.TensorXf(g[..., None]),
                                            "to_world": mi.ScalarTransform4f(gm.tolist()),
                                            "filter_type": "trilinear"},
                                "albedo": ALBEDO if lit else 0.0, "scale": 1.0,
                                "phase": phase}}}
    d.update(_lights(lit, sun))
    return d


def sprites_dict(width, height, spp, lit=True, pattern="smoke", underside=0.55,
                 max_depth=32, octaves=None, sun=SUN, g=0.0) -> dict:
    """The approximation: the scene's smoke sprites (``particles`` + ``sprite``); load it
    with :func:`load_sprites` (the particles are set through ``mi.traverse``).  With
    ``octaves`` (an int) the sprites are blended by the ``spritepass`` integrator with
    that many octaves of multiple scattering (``spp`` camera rays per pixel); without,
    volpath path-traces them as ``mask`` surfaces."""
    P, s, C, _ = puffs()
    n = len(P)
    if lit:
        shade = {"type": "blendbsdf",
                 "weight": {"type": "sprite", "output": "shade", "underside": underside},
                 "bsdf_0": {"type": "diffuse", "reflectance": 0.0},
                 "bsdf_1": {"type": "sail", "reflectance": [0.6, 0.6, 0.58],
                            "transmittance": [0.3, 0.3, 0.29]}}
    else:
        shade = {"type": "diffuse", "reflectance": 0.0}
    integrator = {"type": "volpath", "max_depth": max_depth}
    if octaves is not None:
        integrator = {"type": "spritepass", "octaves": int(octaves), "light_samples": 64,
                      "g": float(g), "nested": integrator}
    d = {"type": "scene", "integrator": integrator,
         "camera": _camera(P, width, height, spp),
         "smoke": {"type": "particles", "capacity": n, "sensor": {"type": "ref", "id": "camera"},
                   "bsdf": {"type": "mask",
                            "opacity": {"type": "sprite", "pattern": pattern},
                            "material": shade}}}
    d.update(_lights(lit, sun))
    return d


def load_sprites(d: dict):
    """Load :func:`sprites_dict` and push the puffs into its ``particles`` shape."""
    import mitsuba as mi
    from mi_gems.fx.laws import PUFF_HALF_WIDTH, puff_depth
    from mi_gems.jitutil import to_jit
    from mi_gems.render import load_scene
    scene = load_scene(d)
    P, s, C, ph = puffs()
    params = mi.traverse(scene)
    params["smoke.positions"] = to_jit(P, mi.Float)
    params["smoke.sizes"] = to_jit(PUFF_HALF_WIDTH * s, mi.Float)
    params["smoke.fades"] = to_jit(puff_depth(C, s), mi.Float)
    params["smoke.phases"] = to_jit(ph, mi.Float)
    params.update()
    return scene


class SpriteJob:
    """A point of the case: the sprite scene, loaded once (the harness's warm-up), then
    rendered (the timed runs)."""

    def __init__(self, size, spp, **kw):
        self.size, self.spp, self.kw = size, spp, kw
        self.scene = None

    def __call__(self) -> np.ndarray:
        from mi_gems.render import render
        if self.scene is None:
            self.scene = load_sprites(sprites_dict(self.size[0], self.size[1], self.spp, **self.kw))
        return render(self.scene, spp=self.spp)

    def release(self):
        """Drop the scene (the harness calls this once the point is measured)."""
        self.scene = None


def exact_transmittance(width: int, height: int, ss: int = 4, chunk: int = 4096) -> np.ndarray:
    """(height, width, 3) pixel averages of the exact transmittance of the puffs (``ss`` x
    ``ss`` stratified rays per pixel through the case's camera)."""
    import mitsuba as mi
    P, s, C, _ = puffs()
    cam = mi.load_dict(_camera(P, width, height, 1))
    j, i = np.mgrid[0:height * ss, 0:width * ss]
    pos = mi.Point2f(((i + 0.5) / (width * ss)).ravel().astype(np.float32),
                     ((j + 0.5) / (height * ss)).ravel().astype(np.float32))
    ray, _ = cam.sample_ray(0.0, 0.5, pos, mi.Point2f(0.5, 0.5))
    o = np.array(ray.o, np.float64).T
    d = np.array(ray.d, np.float64).T
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    depth = C / (2.0 * math.pi * s * s)
    tau = np.empty(len(d))
    for a in range(0, len(d), chunk):                 # chunks of rays x all puffs
        w = P[None, :, :] - o[a:a + chunk, None, :]
        t = np.einsum("rpk,rk->rp", w, d[a:a + chunk])
        b2 = np.maximum(np.einsum("rpk,rpk->rp", w, w) - t * t, 0.0)
        tau[a:a + chunk] = (depth[None] * np.exp(-b2 / (2.0 * s[None] ** 2)) * (t > 0)).sum(axis=1)
    T = np.exp(-tau).reshape(height, ss, width, ss).mean(axis=(1, 3))
    return np.repeat(T[..., None], 3, axis=-1).astype(np.float32)


def _exact(size):
    from mi_gems.validate import Computed
    return Computed(lambda: exact_transmittance(*size),
                    key=f"fx_smoke_T|{size}|{AGE}|{SEED}|{WIND}")


def _volume(size, spp, lit=True, grid=GRID, sun=SUN, g=0.0):
    key = f"fx_smoke|{lit}|{size}|{grid}|{AGE}|{SEED}|{ALBEDO}|{WIND}|{sun}|{SUN_IRRADIANCE}|{SKY}|{g}"
    return Render(lambda: volume_dict(size[0], size[1], spp, lit, grid, sun=sun, g=g), spp=spp,
                  size=size, key=key)


def _points(family, spps, job, label="{family} {spp} spp"):
    """One point of ``family`` per sample count: ``job(spp)`` measured, x = spp."""
    return [Point(family=family, label=label.format(family=family, spp=s), x={"spp": s},
                  job=job(s)) for s in spps]


def _sprites(family, sz, spps, **kw):
    return _points(family, spps, lambda s: SpriteJob(sz, s, **kw))


def cases():
    size, qsize = (192, 96), (96, 48)
    # the talk's way: lit once per particle, blended over the frame (spritepass), from one
    # ray per pixel up
    composites = (("composite", {"octaves": 4}),
                  ("composite_flat", {"underside": 0.0, "octaves": 2}))

    def shade_points(sz, spps):
        out = []
        for fam, kw in (("sprites", {}), ("sprites_flat", {"underside": 0.0}),
                        ("puff", {"pattern": "puff"})):
            out += _sprites(fam, sz, spps, **kw)
        out += _points("volume", spps[:2], lambda s: _volume(sz, s))
        for fam, kw in composites:
            out += _sprites(fam, sz, (1,) + tuple(spps), **kw)
        return out

    def cover_points(sz, spps):
        out = []
        for fam, pat in (("puff", "puff"), ("smoke", "smoke")):
            out += _sprites(fam, sz, spps, lit=False, pattern=pat)
        out += _points("volume", spps, lambda s: _volume(sz, s, lit=False))
        out += _points("composite", (1,) + tuple(spps),
                       lambda s: SpriteJob(sz, s, lit=False, pattern="puff", octaves=1),
                       label="composite puff {spp} spp")
        return out

    def backlit_points(sz, spps):
        bl = {"sun": BACKLIT_SUN, "g": BACKLIT_G}
        out = []
        for fam, kw in (composites[0], ("composite_isotropic", {"octaves": 4, "g": 0.0}),
                        composites[1]):
            out += _sprites(fam, sz, (1,) + tuple(spps), **{**bl, **kw})
        out += _sprites("sprites", sz, spps, **bl)
        out += _points("volume", spps[:2], lambda s: _volume(sz, s, **bl))
        return out

    return [
        Case(name="fx_smoke_backlit",
             description="The smoke of fx_smoke with the sun low behind it (towards the camera) "
                         "and forward scattering (Henyey-Greenstein g = 0.6) in the reference "
                         "volume and in spritepass (composite_isotropic: the pass with g = 0); "
                         "the path-traced sprites' sail BSDF has no phase function; reference "
                         "1024 spp (quick: 128).",
             reference=_volume(size, 1024, sun=BACKLIT_SUN, g=BACKLIT_G),
             quick_reference=_volume(qsize, 128, sun=BACKLIT_SUN, g=BACKLIT_G),
             points=backlit_points(size, (4, 16, 64)), quick_points=backlit_points(qsize, (4, 16)),
             x_axis="time"),
        Case(name="fx_smoke",
             description="Powder smoke of one shot as the talk's sprites (particles + sprite "
                         "texture, darker underside; blended by spritepass, or path-traced "
                         "as mask surfaces) vs the same Gaussian puffs as a "
                         "heterogeneous volume rendered by volpath (albedo 0.9, sun from above "
                         "and sky); reference 1024 spp (quick: 128).",
             reference=_volume(size, 1024), quick_reference=_volume(qsize, 128),
             points=shade_points(size, (4, 16, 64)), quick_points=shade_points(qsize, (4, 16)),
             x_axis="time"),
        Case(name="fx_smoke_opacity",
             description="Coverage of the smoke: black puffs on a white sky (image = "
                         "transmittance); sprites (Gaussian 'puff', billowed 'smoke'; "
                         "path-traced, or 'puff' blended by spritepass) vs the "
                         "absorbing grid volume; reference: the exact transmittance of the "
                         "Gaussians (line integrals, 16 rays per pixel).",
             reference=_exact(size), quick_reference=_exact(qsize),
             points=cover_points(size, (4, 16, 64)), quick_points=cover_points(qsize, (4, 16)),
             hdr=False, x_axis="spp"),
    ]
