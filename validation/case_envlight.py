"""Validation of prefiltered environment lighting (``envlight``) against path tracing.

The case ``envlight`` (``mi-gems validate --case envlight``):

* curves: a rough gold sphere (GGX α = 0.2) under the fp16 sky of ``timbury_env.xml``; the
  reference is Mitsuba's ``path`` with the same ``envmap`` and material, converged; the
  families are ``envlight`` (1-16 spp: the samples only anti-alias) and ``path`` at
  1-1024 spp: relMSE against time, one curve per method;
* ``extra`` (the table under the plot):
  - ``spheres``: one sphere per material (textured ``diffuse``, ``roughconductor``,
    ``roughplastic``, ``principled``) and GGX α from 0.05 to 1: relMSE* (noise-corrected)
    at view angles below 60° and, apart, 60-85° (grazing, where split-sum is known to fail);
    target relMSE ≤ 0.01 below 60°; the gold spheres also with Timbury's Phong lobes, the
    spheres with a diffuse lobe also with the irradiance map (``diffuse=map``) instead of
    SH9 (the curves' gold sphere has no diffuse lobe: SH9 and map render it identically);
  - ``speed``: the time path tracing needs to reach envlight's relMSE (its measured
    relMSE-against-time curve, same process, warm kernels) over envlight's time; target ≥ 20;
  - ``irradiance``: SH9 and the cosine-convolved map against the exact cosine convolution of
    the environment (Mitsuba's ``envmap`` evaluated on a 1024×512 grid), mean and max
    relative error over 2,048 normals; on the sky without its sun (target 1 % mean / 5 % max,
    RH2001) and with suns of 10× to 3,000× the brightest sky: when SH9 needs the map;
  - ``fp16``: the same render with the maps at fp16 and at float32 (target: fp16 adds
    ≤ 0.1 % relMSE);
  - ``occlusion``: a torus (it occludes itself): envlight without visibility and with
    ambient-occlusion rays against path;
  - ``glasses``: a meniscus lens (η = 1.5, two interfaces, ``dielectric``) against path, for
    lens thickness and view angle, for the view ray refracted once (Timbury) and passed
    through a thin shell;
  - ``build``: the time to prefilter the maps (quick: at resolution 128).
"""
from __future__ import annotations

import math
import time

import drjit as dr
import mitsuba as mi
import numpy as np

from mi_gems.validate import Case, Point, Render

from mi_gems import metrics
from mi_gems.validation import envlight_common as ec

ALPHAS = (0.05, 0.1, 0.2, 0.35, 0.5, 0.75, 1.0)
QUICK_ALPHAS = (0.05, 0.35, 1.0)
CURVE_BSDF = ec.materials(0.2)["roughconductor"]
PATH = {"type": "path"}
ENVLIGHT = {"type": "envlight"}


def _render(make_key, spp, size, seed=0):
    make, key = make_key
    return Render(make, spp=spp, size=size, key=key, seed=seed)


def _ref(job, log=lambda *a: None):
    from mi_gems.validate import reference_image
    img, _ = reference_image(job, log=log)
    return img


def _noise(job) -> tuple[np.ndarray, np.ndarray]:
    """(reference, second reference with another seed)."""
    return _ref(job), _ref(job.with_seed(job.seed + 1))


# ----------------------------------------------------------------------------- curves
def _curve_points(size, env_spp, path_spp):
    pts = []
    for spp in env_spp:      # (a conductor has no diffuse lobe: sh9 and map are the same)
        pts.append(Point(family="envlight", label=f"spp={spp}", x={"spp": spp},
                         job=_render(ec.sphere_scene(CURVE_BSDF, ENVLIGHT, size, spp), spp, size)))
    for spp in path_spp:
        pts.append(Point(family="path", label=f"spp={spp}", x={"spp": spp},
                         job=_render(ec.sphere_scene(CURVE_BSDF, PATH, size, spp), spp, size)))
    return pts


# ----------------------------------------------------------------------------- extras
def _spheres(quick: bool) -> dict:
    import mitsuba as mi
    size = (48, 48) if quick else (64, 64)
    ref_spp = 512 if quick else 2048
    masks = ec.sphere_masks(size)
    rows = []
    todo = [("diffuse_textured", None, ec.TEXTURED_DIFFUSE)]
    for a in (QUICK_ALPHAS if quick else ALPHAS):
        for name, b in ec.materials(a).items():
            if quick and name == "principled":
                continue
            todo.append((name, a, b))
    for name, a, bsdf in todo:
        ref, ref2 = _noise(_render(ec.sphere_scene(bsdf, PATH, size, ref_spp), ref_spp, size))
        img = np.array(mi.render(mi.load_dict(ec.sphere_scene(bsdf, ENVLIGHT, size, 16)[0]()), seed=3))
        row = {"material": name, "alpha": a}
        for k in ("below_60", "grazing_60_85"):
            v, se = ec.masked_relmse_se(img, ref, masks[k], ref2)
            row[f"relmse_{k}"] = v
            row[f"se_{k}"] = se
        if name != "roughconductor":          # a diffuse lobe: the irradiance map instead of SH9
            mp = np.array(mi.render(mi.load_dict(ec.sphere_scene(
                bsdf, {"type": "envlight", "diffuse": "map"}, size, 16)[0]()), seed=3))
            for k in ("below_60", "grazing_60_85"):
                row[f"relmse_{k}_map_irradiance"] = ec.masked_relmse(mp, ref, masks[k], ref2)
            row["mean_abs_sh9_minus_map_over_mean"] = float(
                np.abs(img - mp)[masks["below_60"]].mean() / img[masks["below_60"]].mean())
        if name == "roughconductor":          # Timbury's Phong lobes instead of GGX
            ph = np.array(mi.render(mi.load_dict(ec.sphere_scene(
                bsdf, {"type": "envlight", "lobe": "phong"}, size, 16)[0]()), seed=3))
            row["relmse_below_60_phong_lobes"] = ec.masked_relmse(ph, ref, masks["below_60"], ref2)
        rows.append(row)
    worst = max(rows, key=lambda r: r["relmse_below_60"])
    return {"size": size, "reference_spp": ref_spp, "envlight_spp": 16,
            "figure": "relMSE* (noise-corrected, two reference seeds) and its standard error",
            "rows": rows, "worst_below_60": worst, "target_below_60": 0.01,
            "met": bool(worst["relmse_below_60"] <= 0.01)}


def _speed(quick: bool) -> dict:
    size = (256, 256)
    ref_spp = 1024 if quick else 4096
    out = {}
    todo = [("roughconductor_0.2", CURVE_BSDF)]
    if not quick:
        todo.append(("roughplastic_0.35", ec.materials(0.35)["roughplastic"]))
    for name, bsdf in todo:
        ref, ref2 = _noise(_render(ec.sphere_scene(bsdf, PATH, size, ref_spp), ref_spp, size))
        make_p, _ = ec.sphere_scene(bsdf, PATH, size, 1)
        make_e, _ = ec.sphere_scene(bsdf, ENVLIGHT, size, 1)
        path_spp = (1, 4, 16, 64) if quick else (1, 2, 4, 8, 16, 32, 64, 128, 256)
        r = ec.speed_ratio(make_p, make_e, ref, ref2, path_spp=path_spp, env_spp=(1, 4))
        r["met"] = bool(r["speed_ratio"] >= 20.0)
        out[name] = r
    out["size"] = size
    out["reference_spp"] = ref_spp
    out["target"] = 20.0
    out["note"] = ("relMSE* (noise-corrected, two reference seeds); times measured in one "
                   "process, warm kernels, on a shared 2-core machine (under load)")
    return out


def exact_irradiance(data: np.ndarray, normals: np.ndarray, grid=(1024, 512)) -> np.ndarray:
    """E(n) = ∫ L(ω) max(0, n·ω) dω with L = Mitsuba's own ``envmap`` (bilinear) evaluated
    on a midpoint grid of ``grid`` directions (independent of mi_gems.env): a Dr.Jit loop
    over the directions, lanes = normals."""
    import drjit as dr
    import mitsuba as mi
    emitter = mi.load_dict({"type": "envmap",
                            "bitmap": mi.Bitmap(np.ascontiguousarray(data, np.float32))})
    W, H = grid
    j, i = np.meshgrid(np.arange(H), np.arange(W), indexing="ij")
    th = (j + 0.5) * math.pi / H
    ph = (i + 0.5) * 2 * math.pi / W
    d = np.stack([np.sin(ph) * np.sin(th), np.cos(th), -np.cos(ph) * np.sin(th)], -1).reshape(-1, 3)
    dw = (np.sin(th) * (math.pi / H) * (2 * math.pi / W)).reshape(-1)
    si = dr.zeros(mi.SurfaceInteraction3f, len(d))
    si.wi = -mi.Vector3f(*(d[:, k].astype(np.float32) for k in range(3)))
    Lw = np.array(emitter.eval(si)).T * dw[:, None]
    tabs = [mi.Float(np.ascontiguousarray(a, np.float32)) for a in
            (d[:, 0], d[:, 1], d[:, 2], Lw[:, 0], Lw[:, 1], Lw[:, 2])]
    n = normals.astype(np.float32)
    acc = _cosine_sum(mi.Vector3f(n[:, 0], n[:, 1], n[:, 2]), dr.opaque(mi.UInt32, len(d)), tabs)
    return np.stack([np.array(acc.x), np.array(acc.y), np.array(acc.z)], -1).astype(np.float64)


@dr.syntax
def _cosine_sum(n, count, tabs):
    i = dr.zeros(mi.UInt32, dr.width(n))
    acc = mi.Vector3f(0.0)
    while i < count:
        w = dr.maximum(dr.dot(n, mi.Vector3f(dr.gather(mi.Float, tabs[0], i),
                                              dr.gather(mi.Float, tabs[1], i),
                                              dr.gather(mi.Float, tabs[2], i))), 0.0)
        acc += w * mi.Vector3f(dr.gather(mi.Float, tabs[3], i), dr.gather(mi.Float, tabs[4], i),
                               dr.gather(mi.Float, tabs[5], i))
        i += 1
    return acc


def fibonacci_sphere(n: int) -> np.ndarray:
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    ph = math.pi * (1 + 5 ** 0.5) * i
    r = np.sqrt(1 - z * z)
    return np.stack([r * np.cos(ph), z, r * np.sin(ph)], -1)


def _irradiance(quick: bool) -> dict:
    from mi_gems.env import maps as emaps, sh, source
    from mi_gems.env.latlong import lookup
    from mi_gems.env.sky import timbury_env_sky
    lum = np.array([0.2126, 0.7152, 0.0722])
    normals = fibonacci_sphere(512 if quick else 2048)
    width = 256 if quick else 512
    ratios = (0, 40) if quick else (0, 10, 40, 100, 300, 1000, 3000)
    rows = []
    for ratio in ratios:
        data = timbury_env_sky(width, sun_ratio=ratio)
        env = source.from_array(data, name=f"sky sun={ratio}x", report=False)
        m = emaps.build_maps(env, levels=2, resolution=16, samples=16, storage="float")
        exact = exact_irradiance(env.data, normals, (512, 256) if quick else (1024, 512)) @ lum
        e_sh = sh.irradiance(m.sh_matrix, normals) @ lum
        e_sh_raw = sh.irradiance(m.sh_matrix, normals, clamp=False) @ lum
        e_map = lookup(m.irradiance, normals) @ lum
        row = {"sun_ratio": ratio}
        for name, e in (("sh9", e_sh), ("map", e_map)):
            d = np.abs(e - exact)
            row[name] = {"mean": float((d / exact).mean()), "max": float((d / exact).max()),
                         "mean_of_mean_E": float(d.mean() / exact.mean()),
                         "max_of_mean_E": float(d.max() / exact.mean())}
        row["sh9_min_unclamped_over_mean_E"] = float(e_sh_raw.min() / exact.mean())
        row["exact_min_over_mean_E"] = float(exact.min() / exact.mean())
        rows.append(row)
    no_sun = rows[0]

    def met(r):
        return bool(r["mean"] <= 0.01 and r["max"] <= 0.05)
    need_map = [r["sun_ratio"] for r in rows if r["sun_ratio"] and r["sh9"]["max_of_mean_E"] > 0.05]
    return {"normals": len(normals), "rows": rows,
            "definitions": "mean/max: of |E - E_exact| / E_exact (pointwise); *_of_mean_E: of "
                           "|E - E_exact| / mean(E_exact) (errors relative to the average "
                           "irradiance)",
            "target_no_sun": {"mean": 0.01, "max": 0.05},
            "met_sh9_pointwise": met(no_sun["sh9"]), "met_map_pointwise": met(no_sun["map"]),
            "met_sh9_of_mean_E": bool(no_sun["sh9"]["mean_of_mean_E"] <= 0.01
                                      and no_sun["sh9"]["max_of_mean_E"] <= 0.05),
            "sh9_max_error_above_5pct_of_mean_E_from_sun_ratio": (min(need_map) if need_map else None)}


def _fp16(quick: bool) -> dict:
    import mitsuba as mi
    size = (48, 48) if quick else (96, 96)
    ref_spp = 1024 if quick else 4096
    ref, ref2 = _noise(_render(ec.sphere_scene(CURVE_BSDF, PATH, size, ref_spp), ref_spp, size))
    imgs = {}
    for st in ("half", "float"):
        make, _ = ec.sphere_scene(CURVE_BSDF, {"type": "envlight", "storage": st}, size, 16)
        imgs[st] = np.array(mi.render(mi.load_dict(make()), seed=5))
    e_half, e_float = (ec.masked_relmse(imgs[k], ref, None, ref2) for k in ("half", "float"))
    between = metrics.relmse(imgs["half"], imgs["float"])
    return {"relmse_half": e_half, "relmse_float": e_float, "added_by_fp16": e_half - e_float,
            "relmse_half_vs_float": between, "target": 0.001,
            "met": bool(between <= 0.001 and e_half - e_float <= 0.001)}


def _occlusion(quick: bool) -> dict:
    import mitsuba as mi
    size = (72, 48) if quick else (144, 96)
    ref_spp = 512 if quick else 2048
    out = {}
    for name, bsdf in (("diffuse", {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.7, 0.7, 0.7]}}),
                       ("roughconductor_0.3", ec.materials(0.3)["roughconductor"])):
        job = _render(ec.torus_scene(bsdf, PATH, size, ref_spp), ref_spp, size)
        ref, ref2 = _noise(job)
        mask = ec.coverage_mask(ec.torus_scene(bsdf, PATH, size, 1)[0], size)
        row = {}
        for label, integ, spp in (("none", ENVLIGHT, 16),
                                  ("ao_4", {"type": "envlight", "occlusion": "ao", "ao_samples": 4}, 16),
                                  ("ao_16", {"type": "envlight", "occlusion": "ao", "ao_samples": 16}, 16)):
            img = np.array(mi.render(mi.load_dict(ec.torus_scene(bsdf, integ, size, spp)[0]()), seed=9))
            row[f"relmse_{label}"], row[f"se_{label}"] = ec.masked_relmse_se(img, ref, mask, ref2)
        out[name] = row
    out["figure"] = "relMSE* over the torus (noise-corrected, two reference seeds), standard error"
    return out


def _glasses(quick: bool) -> dict:
    import mitsuba as mi
    size = (48, 48) if quick else (64, 64)
    ref_spp = 512 if quick else 2048
    th = (0.08,) if quick else (0.02, 0.05, 0.08, 0.15, 0.25)
    angles = (0, 45) if quick else (0, 15, 30, 45, 60, 75)
    rows = []
    for t in th:
        for ang in angles:
            job = _render(ec.lens_scene(t, ang, {"type": "path", "max_depth": 16}, size, ref_spp),
                          ref_spp, size)
            ref, ref2 = _noise(job)
            mask = ec.coverage_mask(ec.lens_scene(t, ang, PATH, size, 1)[0], size)
            row = {"thickness": t, "view_angle": ang}
            for g in ("refract", "thin"):
                img = np.array(mi.render(mi.load_dict(ec.lens_scene(t, ang, {"type": "envlight", "glass": g},
                                                                     size, 16)[0]()), seed=2))
                row[f"relmse_{g}"], row[f"se_{g}"] = ec.masked_relmse_se(img, ref, mask, ref2)
            rows.append(row)
    return {"lens": "radius 1, radii of curvature 4 (both surfaces), eta 1.5; thickness "
                    "relative to the lens radius",
            "figure": "relMSE* over the lens (noise-corrected, two reference seeds), standard error",
            "rows": rows}


def _build(quick: bool) -> dict:
    from mi_gems.env import lut, maps as emaps, source
    env = source.from_exr(ec.SKY, report=False)
    lut._lut_cached.cache_clear()            # the split-sum table too, not just the maps
    res = 128 if quick else 256
    m = emaps.build_maps(env, resolution=res, cache=False, memory=False)
    info = {k: v for k, v in m.info.items() if k.endswith("_s")}
    return {"environment": env.describe(), "levels": m.levels, "resolution": m.resolution,
            "samples": m.samples, **info}


def _extra(quick: bool) -> dict:
    out = {}
    for name, fn in (("build", _build), ("irradiance", _irradiance), ("fp16", _fp16),
                     ("spheres", _spheres), ("speed", _speed), ("occlusion", _occlusion),
                     ("glasses", _glasses)):
        t0 = time.perf_counter()
        out[name] = fn(quick)
        out[name]["wall_s"] = time.perf_counter() - t0
    return out


def cases():
    full, quick = (256, 256), (128, 128)
    ref = _render(ec.sphere_scene(CURVE_BSDF, PATH, full, 4096), 4096, full)
    ref_q = _render(ec.sphere_scene(CURVE_BSDF, PATH, quick, 1024), 1024, quick)
    return [Case(
        name="envlight",
        description="Prefiltered environment lighting (RH2001 SH9 or cosine-convolved map "
                    "irradiance, Karis 2013 GGX levels and split-sum table, fp16 maps) on a "
                    "rough gold sphere under the fp16 sky of timbury_env.xml, against path "
                    "tracing with the same envmap; extra: every material and roughness, "
                    "irradiance, fp16, speed, self-occlusion and refractive glasses.",
        reference=ref, quick_reference=ref_q,
        points=_curve_points(full, (1, 4, 16), (1, 4, 16, 64, 256, 1024)),
        quick_points=_curve_points(quick, (1, 4), (1, 4, 16, 64)),
        extra=_extra)]
