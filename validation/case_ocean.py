"""Clear Sailing's ocean: tessellation and wave count against references.

* ``ocean_tessellation``: Johanson's projected grid and a uniform grid at equal vertex
  counts (64^2 ... 256^2) against a uniform 2048^2 mesh of the same 45 waves (768^2 in
  quick mode), all shaded with ``ocean_water``; image FLIP versus time, plus (``extra``)
  the screen-space geometric error of primary hits -- relative depth error, normal error
  and coverage mismatch -- at three simulation times.
* ``ocean_waves``: wave count (the N largest of the 45 waves) and projected-grid
  resolution sweep against the same reference.

The shading (calibration and held-out views) is in ``case_ocean_shading``; the sea of
issue 17 (reflections, foam, the whole frame, the horizon) in ``case_ocean_sea``.
"""
from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import numpy as np

from mi_gems.validate import Case, Point, Render

WAVES_CSV = "data/clear_sailing_waves.csv"
CAM_ORIGIN = (0.0, 0.0, 5.0)
CAM_PITCH = 6.0           # degrees below the horizon of the view centre (horizon in view)
SIZE = 1000.0             # uniform grids (and the reference) span [-500, 500]^2 = 2 x MAX_DIST
MAX_DIST = 500.0          # the projected grid tessellates up to 500 m from the camera
BOUND_SIGMAS = 4.0        # projected grid: vertical bound of 4 RMS heights (exact: 9 here)
TIME = 12.5


# ---------------------------------------------------------------------------------------
# wave files and the tessellation scene
# ---------------------------------------------------------------------------------------
def _waves():
    from mi_gems.ocean.waves import Waves
    from mi_gems.paths import SCENES_DIR
    return Waves.from_csv(SCENES_DIR / WAVES_CSV)


def _waves_file(count: int | None) -> str:
    """The bundled 45 waves, or a CSV of the ``count`` largest of them (cached)."""
    from mi_gems.paths import SCENES_DIR, cache_dir
    src = SCENES_DIR / WAVES_CSV
    if count is None or count >= len(_waves()):
        return str(src)
    from mi_gems.refcache import source_key
    digest = source_key("ocean_waves", count, hashlib.sha256(src.read_bytes()).hexdigest())[:12]
    path = cache_dir() / f"ocean_waves_{count}_{digest}.csv"
    if not path.is_file():
        _waves().subset(count).to_csv(path)
    return str(path)


def sea_dict(tessellation: str, resolution: int, wave_count: int | None = None,
             t: float = TIME, width: int = 96, height: int = 54, spp: int = 8,
             with_bsdf: bool = True, bound_sigmas: float = BOUND_SIGMAS) -> dict:
    """A mi.load_dict scene: the sky (no sun disk: its glints would make relMSE a lottery)
    and the sea seen from CAM_ORIGIN (no ship), shaded as a Fresnel mirror (ocean_water
    without up-welling: noise-free but for pixel jitter, every difference is geometric)."""
    import mitsuba as mi
    T = mi.ScalarTransform4f
    o = np.array(CAM_ORIGIN)
    p = math.radians(CAM_PITCH)
    target = o + np.array([0.0, math.cos(p), -math.sin(p)])
    sea = {"type": "gerstner", "waves_file": _waves_file(wave_count), "time": float(t),
           "resolution": int(resolution), "size": SIZE, "tessellation": tessellation,
           "max_distance": MAX_DIST}
    if tessellation == "projected":
        sea["sensor"] = {"type": "ref", "id": "camera"}
        sea["bound_sigmas"] = float(bound_sigmas)
    if with_bsdf:
        sea["bsdf"] = {"type": "ocean_water", "glossy_weight": 0.0, "upwelling": 0.0}
    return {
        "type": "scene",
        "integrator": {"type": "path", "max_depth": 4},
        "camera": {"type": "perspective", "fov": 60.0, "near_clip": 0.05, "far_clip": 2000.0,
                   "to_world": T().look_at(origin=o.tolist(), target=target.tolist(),
                                           up=[0, 0, 1]),
                   "sampler": {"type": "independent", "sample_count": int(spp)},
                   "film": {"type": "hdrfilm", "width": int(width), "height": int(height),
                            "rfilter": {"type": "box"}, "pixel_format": "rgb"}},
        "sky": {"type": "sunsky", "sun_direction": [-0.30, 0.85, 0.42], "turbidity": 3.0,
                "sun_scale": 0.0},
        "ocean": sea,
    }


def _sea_render(tessellation, resolution, wave_count=None, size=(96, 54), spp=8):
    def build():
        return sea_dict(tessellation, resolution, wave_count, width=size[0], height=size[1],
                        spp=spp)
    src = Path(_waves_file(wave_count))
    key = (f"ocean|{tessellation}|{resolution}|{wave_count}|{TIME}|{CAM_ORIGIN}|{CAM_PITCH}|"
           f"{SIZE}|{MAX_DIST}|{BOUND_SIGMAS}|nosun-mirror|{hashlib.sha256(src.read_bytes()).hexdigest()[:16]}|"
           "{'type': 'gerstner'} {'type': 'ocean_water'} {'type': 'sunsky'}")
    return Render(build, spp=spp, size=size, key=key)


# ---------------------------------------------------------------------------------------
# screen-space geometric error of primary hits
# ---------------------------------------------------------------------------------------
def pixel_center_hits(scene):
    """(ray, surface interaction, width, height) of one ray through every pixel centre
    (row-major) of the scene's first sensor."""
    import drjit as dr
    import mitsuba as mi
    sensor = scene.sensors()[0]
    w, h = [int(v) for v in sensor.film().crop_size()]
    idx = dr.arange(mi.UInt32, w * h)
    px = mi.Float(idx % w) + 0.5
    py = mi.Float(idx // w) + 0.5
    ray, _ = sensor.sample_ray(0.0, 0.5, mi.Point2f(px / w, py / h), mi.Point2f(0.5, 0.5))
    return ray, scene.ray_intersect(ray), w, h


def primary_hits(scene):
    """(hit mask, distance, shading normal) of one ray through every pixel centre."""
    import drjit as dr
    _, si, _, _ = pixel_center_hits(scene)
    n = si.sh_frame.n
    dr.eval(si.t, n)
    valid = np.array(si.is_valid())
    return valid, np.where(valid, np.array(si.t), np.inf), np.stack(
        [np.array(n.x), np.array(n.y), np.array(n.z)], 1)


def geometric_error(a, ref) -> dict:
    va, ta, na = a
    vr, tr, nr = ref
    both = va & vr
    if not np.any(both):
        return {"coverage_mismatch": float(np.mean(va != vr))}
    rel = np.abs(ta[both] - tr[both]) / tr[both]
    ang = np.degrees(np.arccos(np.clip(np.sum(na[both] * nr[both], 1), -1.0, 1.0)))
    return {"depth_rel_mean": float(rel.mean()), "depth_rel_p95": float(np.quantile(rel, 0.95)),
            "normal_deg_mean": float(ang.mean()), "coverage_mismatch": float(np.mean(va != vr))}


def _tessellation_extra(ref_res, configs, times, size):
    def extra(quick: bool) -> dict:
        import mitsuba as mi
        import time as _time
        out = {"reference_resolution": ref_res, "times_s": list(times), "rows": []}

        def hits_over_time(d):
            scene = mi.load_dict(d)
            params = mi.traverse(scene)
            res = []
            for t in times:
                params["ocean.time"] = float(t)
                params.update()
                res.append(primary_hits(scene))
            return res, scene

        ref_hits, _ = hits_over_time(sea_dict("uniform", ref_res, width=size[0],
                                              height=size[1], with_bsdf=False))
        for tess, res, bound in configs:
            hits, scene = hits_over_time(sea_dict(tess, res, width=size[0], height=size[1],
                                                  with_bsdf=False, bound_sigmas=bound))
            shape = [s for s in scene.shapes() if s.id() == "ocean"][0]
            t0 = _time.perf_counter()
            for k in range(5):
                shape.time = mi.Float64(TIME + 0.1 * k)
                shape._recompute()
            import drjit as dr
            dr.sync_thread()
            upd = (_time.perf_counter() - t0) / 5
            errs = [geometric_error(h, r) for h, r in zip(hits, ref_hits)]
            row = {"tessellation": tess, "resolution": res, "vertices": res * res,
                   "bound_sigmas": bound if tess == "projected" else None,
                   "update_ms": 1e3 * upd}
            for key in errs[0]:
                row[key] = float(np.mean([e[key] for e in errs if key in e]))
                row[key + "_per_time"] = [e.get(key) for e in errs]
            out["rows"].append(row)
        return out
    return extra


# ---------------------------------------------------------------------------------------
def cases():
    size, qsize = (128, 72), (80, 45)
    spp, qspp = 16, 8
    ref_res, qref_res = 2048, 768
    tess_res, qtess_res = (64, 100, 150, 256), (64, 150)
    ref = _sea_render("uniform", ref_res, size=size, spp=64)
    qref = _sea_render("uniform", qref_res, size=qsize, spp=32)

    def tess_pts(resolutions, sz, sp):
        return [Point(family=tess, label=f"{tess} {r}^2", x={"resolution": r},
                      job=_sea_render(tess, r, size=sz, spp=sp))
                for tess in ("uniform", "projected") for r in resolutions]

    out = [Case(
        name="ocean_tessellation",
        description="Projected grid (Johanson 2004) vs uniform grid at equal vertex count, "
                    "against a uniform 2048^2 mesh of the same 45 Gerstner waves (quick: "
                    "768^2); extra: screen-space geometric error of primary hits.",
        reference=ref, quick_reference=qref,
        points=tess_pts(tess_res, size, spp), quick_points=tess_pts(qtess_res, qsize, qspp),
        extra=lambda quick: _tessellation_extra(
            qref_res if quick else ref_res,
            [(t, r, BOUND_SIGMAS) for t in ("uniform", "projected")
             for r in (qtess_res if quick else tess_res)] + [("projected", 150, 0.0)],
            (TIME, TIME + 5.0, TIME + 10.0) if not quick else (TIME,),
            qsize if quick else size)(quick),
    )]

    def wave_pts(counts, resolutions, sz, sp):
        pts = [Point(family="wave_count", label=f"N={n}", x={"wave_count": n},
                     job=_sea_render("projected", 150, n, size=sz, spp=sp)) for n in counts]
        pts += [Point(family="resolution", label=f"{r}^2", x={"resolution": r},
                      job=_sea_render("projected", r, size=sz, spp=sp)) for r in resolutions]
        return pts

    out.append(Case(
        name="ocean_waves",
        description="Wave count (largest N of 45) and projected-grid resolution against 45 "
                    "waves on the uniform 2048^2 reference mesh (quick: 768^2).",
        reference=ref, quick_reference=qref,
        points=wave_pts((5, 10, 20, 30, 45), (50, 100, 150, 200, 300), size, spp),
        quick_points=wave_pts((10, 45), (75,), qsize, qspp)))
    return out
