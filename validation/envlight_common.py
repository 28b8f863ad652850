"""Scenes and measurements shared by the envlight validation case and its benchmark.

Every scene is a ``mi.load_dict`` dict under ``scenes_xml/data/timbury_env_sky.exr`` (the
showcase's fp16 sky, sun 40× the brightest sky texel); its key string names everything that
shapes the dict, the sky file's digest included, so cached references follow any change.

* :func:`sphere_scene` — one unit sphere seen by an orthographic camera (nothing else in the
  scene: no self-occlusion, only the prefiltering error); the view angle of a pixel is
  asin(r) for its distance r to the centre, so :func:`sphere_masks` are exact;
* :func:`torus_scene` — a torus, which occludes itself (the error of ignoring visibility);
* :func:`lens_scene` — one meniscus lens (``dielectric``, η = 1.5, two interfaces) turned by
  the view angle, in front of the sky;
* :func:`masked_relmse` (noise-corrected with two references), :func:`time_at_error`,
  :func:`speed_ratio`.
"""
from __future__ import annotations

import functools
import hashlib
import math
import time

import numpy as np

from mi_gems.paths import SCENES_DIR

SKY = SCENES_DIR / "data" / "timbury_env_sky.exr"
#: camera azimuth relative to the sun for the spheres: the sun behind the camera's left
#: shoulder, so that its highlight lies inside the 60° region
SPHERE_VIEW_AZIMUTH = 30.0
SPHERE_EXTENT = 1.05


@functools.lru_cache(maxsize=1)
def sky_digest() -> str:
    return hashlib.sha256(SKY.read_bytes()).hexdigest()[:12]


def materials(alpha: float) -> dict:
    """The sphere materials at GGX roughness α (Mitsuba's ``alpha``)."""
    return {
        "roughconductor": {"type": "roughconductor", "distribution": "ggx", "alpha": alpha,
                           "material": "Au"},
        "roughplastic": {"type": "roughplastic", "distribution": "ggx", "alpha": alpha,
                         "diffuse_reflectance": {"type": "rgb", "value": [0.5, 0.12, 0.1]}},
        "principled": {"type": "principled", "roughness": math.sqrt(alpha), "metallic": 0.5,
                       "base_color": {"type": "rgb", "value": [0.25, 0.45, 0.8]}},
    }


TEXTURED_DIFFUSE = {"type": "diffuse", "reflectance": {
    "type": "checkerboard", "color0": {"type": "rgb", "value": [0.75, 0.6, 0.35]},
    "color1": {"type": "rgb", "value": [0.15, 0.3, 0.6]},
    "to_uv": {"type": "scale_uv", "value": [8, 4]}}}


def _json_key(obj) -> str:
    import json
    return json.dumps(obj, sort_keys=True, default=str)


def _sun_azimuth() -> float:
    from mi_gems.env.sky import sun_direction
    s = sun_direction()
    return math.atan2(s[0], -s[2])


def _sensor(origin, target, size, spp, extent, up=(0, 1, 0)):
    import mitsuba as mi
    return {"type": "orthographic",
            "to_world": mi.ScalarTransform4f().look_at(origin=list(origin), target=list(target),
                                                       up=list(up)).scale([extent, extent, 1]),
            "film": {"type": "hdrfilm", "width": size[0], "height": size[1],
                     "rfilter": {"type": "box"}, "pixel_format": "rgb"},
            "sampler": {"type": "independent", "sample_count": spp}}


def _to_uv_fix(bsdf):
    """load_dict wants a transform object, not a name, for ``to_uv``."""
    import copy
    import mitsuba as mi
    b = copy.deepcopy(bsdf)
    tex = b.get("reflectance") if isinstance(b.get("reflectance"), dict) else None
    if tex and isinstance(tex.get("to_uv"), dict) and tex["to_uv"].get("type") == "scale_uv":
        s = tex["to_uv"]["value"]
        tex["to_uv"] = mi.ScalarTransform4f().scale([s[0], s[1], 1])
    return b


def sphere_scene(bsdf: dict, integrator: dict, size=(64, 64), spp=16,
                 azimuth: float = SPHERE_VIEW_AZIMUTH):
    """(callable -> dict, key) of the sphere scene."""
    key = f"envlight-sphere|{_json_key(bsdf)}|{_json_key(integrator)}|{azimuth}|{sky_digest()}"

    def make():
        a = _sun_azimuth() + math.radians(azimuth)
        o = (3 * math.sin(a), 1.2, -3 * math.cos(a))
        return {"type": "scene", "integrator": dict(integrator),
                "sensor": _sensor(o, (0, 0, 0), size, spp, SPHERE_EXTENT),
                "env": {"type": "envmap", "filename": str(SKY)},
                "sphere": {"type": "sphere", "bsdf": _to_uv_fix(bsdf)}}
    return make, key


def sphere_masks(size) -> dict:
    """Pixel masks by view angle (angle between the normal and the view direction)."""
    w, h = size
    cx = -SPHERE_EXTENT + (np.arange(w) + 0.5) * 2 * SPHERE_EXTENT / w
    cy = -SPHERE_EXTENT + (np.arange(h) + 0.5) * 2 * SPHERE_EXTENT / h
    X, Y = np.meshgrid(cx, cy)
    r = np.sqrt(X * X + Y * Y)
    s60 = math.sin(math.radians(60.0))
    return {"below_60": r < s60, "grazing_60_85": (r >= s60) & (r < math.sin(math.radians(85.0))),
            "sphere": r < 1.0}


def torus_scene(bsdf: dict, integrator: dict, size=(96, 64), spp=16):
    key = f"envlight-torus|{_json_key(bsdf)}|{_json_key(integrator)}|{sky_digest()}"

    def make():
        import mitsuba as mi
        from mi_gems.env import shapes
        V, N, F = shapes.torus_mesh(1.0, 0.42, 96, 48)
        mesh = shapes.to_mitsuba("torus", V, N, F)
        mesh.set_bsdf(mi.load_dict(_to_uv_fix(bsdf)))
        a = _sun_azimuth() + math.radians(40.0)
        o = (3.2 * math.sin(a), 2.4, -3.2 * math.cos(a))
        return {"type": "scene", "integrator": dict(integrator),
                "sensor": _sensor(o, (0, 0, 0), size, spp, 1.55),
                "env": {"type": "envmap", "filename": str(SKY)}, "torus": mesh}
    return make, key


def lens_scene(thickness: float, angle: float, integrator: dict, size=(64, 64), spp=16):
    """One lens of radius 1 (radii of curvature 4) turned by ``angle`` degrees about y,
    seen from 15° above the horizon."""
    key = f"envlight-lens|{thickness}|{angle}|{_json_key(integrator)}|{sky_digest()}"

    def make():
        import mitsuba as mi
        from mi_gems.env import shapes
        V, N, F = shapes.lens_mesh(1.0, thickness, 4.0)
        mesh = shapes.to_mitsuba("lens", V, N, F)
        mesh.set_bsdf(mi.load_dict({"type": "dielectric", "int_ior": 1.5, "ext_ior": 1.0}))
        # the camera looks at the lens from its +z side, 15° down; the lens turns by `angle`
        el = math.radians(15.0)
        a = math.radians(angle)
        o = (3 * math.sin(a) * math.cos(el), 3 * math.sin(el), 3 * math.cos(a) * math.cos(el))
        return {"type": "scene", "integrator": dict(integrator),
                "sensor": _sensor(o, (0, 0, 0), size, spp, 1.1),
                "env": {"type": "envmap", "filename": str(SKY),
                        "to_world": mi.ScalarTransform4f().rotate([0, 1, 0], 200)},
                "lens": mesh}
    return make, key


def coverage_mask(make, size) -> np.ndarray:
    """Pixels whose centre sees geometry: one camera ray through each pixel centre."""
    import mitsuba as mi
    scene = mi.load_dict(make())
    w, h = size
    x, y = np.meshgrid((np.arange(w) + 0.5) / w, (np.arange(h) + 0.5) / h)
    pos = mi.Point2f(x.reshape(-1).astype(np.float32), y.reshape(-1).astype(np.float32))
    ray, _ = scene.sensors()[0].sample_ray(0.0, 0.5, pos, mi.Point2f(0.5, 0.5))
    return np.array(scene.ray_intersect(ray).is_valid()).reshape(h, w)


def masked_relmse(img, ref, mask=None, ref2=None) -> float:
    """relMSE over the pixels of ``mask`` (all when None); with a second, independent
    reference ``ref2``, the harness's noise-corrected relMSE* (the error against the
    noise-free truth, :func:`mi_gems.metrics.relmse_corrected`)."""
    return masked_relmse_se(img, ref, mask, ref2)[0]


def masked_relmse_se(img, ref, mask=None, ref2=None) -> tuple[float, float]:
    """(relMSE or relMSE*, its standard error (0 without ``ref2``)) over ``mask``."""
    from mi_gems import metrics
    img, ref = np.asarray(img, np.float64)[..., :3], np.asarray(ref, np.float64)[..., :3]
    if mask is None:
        mask = np.ones(img.shape[:2], bool)
    if not np.any(mask):
        return float("nan"), float("nan")
    if ref2 is None:
        return metrics.relmse(img[mask][None], ref[mask][None]), 0.0
    keep = mask[..., None]
    ref2 = np.asarray(ref2, np.float64)[..., :3]
    # zero outside the mask keeps the pixel neighbourhoods the standard error needs;
    # the zeros add nothing to the sums, so rescale the mean to the masked pixels
    v, se = metrics.relmse_corrected(img * keep, ref * keep, ref2 * keep)
    scale = mask.size / float(mask.sum())
    return v * scale, se * scale


def render_timed(make, spp: int, seed: int = 0, repeats: int = 3):
    """(image, median warm seconds) of a scene dict factory (loaded once, warmed up)."""
    import mitsuba as mi
    import drjit as dr
    scene = mi.load_dict(make())
    img = mi.render(scene, spp=spp, seed=seed)
    dr.sync_thread()
    ts = []
    for i in range(repeats):
        t0 = time.perf_counter()
        img = mi.render(scene, spp=spp, seed=seed + 1 + i)
        dr.eval(img)
        dr.sync_thread()
        ts.append(time.perf_counter() - t0)
    return np.array(img, dtype=np.float32), float(np.median(ts))


def time_at_error(curve, err: float) -> tuple[float, str]:
    """Time a method needs for relMSE ``err``, from its (time, relMSE) curve: log-log
    interpolation; below the lowest measured error, extrapolated with the Monte Carlo law
    relMSE ∝ 1/time from the lowest-error point."""
    pts = sorted((float(e), float(t)) for t, e in curve if e > 0 and t > 0)
    es = np.log([p[0] for p in pts])
    ts = np.log([p[1] for p in pts])
    le = math.log(err)
    if le < es[0]:
        return math.exp(ts[0] + es[0] - le), "extrapolated (relMSE ~ 1/time)"
    if le > es[-1]:
        return math.exp(ts[-1]), "at most (above the highest measured error)"
    order = np.argsort(es)
    return math.exp(float(np.interp(le, es[order], ts[order]))), "interpolated"


def speed_ratio(make_path, make_env, ref, ref2, path_spp=(1, 2, 4, 8, 16, 32, 64),
                env_spp=(1, 4), mask=None) -> dict:
    """Path tracing's relMSE*-against-time curve and the time it needs for envlight's
    relMSE* (at each of ``env_spp``), measured in one process (warm kernels); the ratio is
    envlight's speed-up.  relMSE* is the error against the noise-free truth (two
    independent references ``ref`` and ``ref2``)."""
    def err(a):
        return max(masked_relmse(a, ref, mask, ref2), 1e-12)
    curve = []
    for spp in path_spp:
        img, t = render_timed(make_path, spp, seed=100)
        curve.append((t, err(img)))
    out = {"path_curve": [{"spp": s, "time_s": t, "relmse_corrected": e}
                          for s, (t, e) in zip(path_spp, curve)], "envlight": []}
    for spp in env_spp:
        img, t_env = render_timed(make_env, spp, seed=100)
        e_env = err(img)
        t_eq, how = time_at_error(curve, e_env)
        out["envlight"].append({"spp": spp, "time_s": t_env, "relmse_corrected": e_env,
                                "path_time_at_equal_relmse_s": t_eq, "how": how,
                                "speed_ratio": t_eq / t_env})
    best = max(out["envlight"], key=lambda r: r["speed_ratio"])
    out["speed_ratio"] = best["speed_ratio"]
    out["best_envlight_spp"] = best["spp"]
    return out
