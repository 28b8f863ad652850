"""Validation of dual scattering (``osm_path`` with ``multiple_scattering="dual"``) against
path tracing.

* **Reference B**: ``nalu_hair_osm.xml`` with the ``marschner`` fibre, ``hair_shadows=rays``
  and ``max_depth=32``: every path, the real curves, the same fibre BSDF.
* **Families** (relMSE against time, in the report): B itself at increasing spp; single
  scattering (reference A's estimator, ``max_depth=2``); opacity maps with a lowered kappa
  (the best an OSM can do against B, issue 5); dual scattering with the fibres in front
  counted in the deep opacity maps (``dual_maps``, what a real-time renderer does; its
  time includes building the maps) or by shadow rays through the curves (``dual_rays``, the
  paper's offline variant: the difference between the two is the maps' error, the rest the
  model's); dual scattering with deeper paths (``dual_maps_paths``: light that skin and
  backdrop reflect traced, hair-to-hair paths replaced by dual scattering).
* **Cases**: ``hair_multiple_scattering`` (the bundled blond head) and
  ``hair_multiple_scattering_dark`` (the same head with dark fibres, eumelanin 8).
* **Extra figures** (full run): the speed-up at equal relMSE* against strand density
  (1k-20k strands grown by :mod:`mi_gems.hair.strands` at the fibre radius that gives
  20k strands a real head's optical depth), the effect of d_f and d_b, dark hair's added
  light, the table build time, and the slab check of the model in its own setting
  (``python -m mi_gems.validation.case_dual slab``).

Equal-error speed-up: B is unbiased, so its relMSE* falls as c / spp; c is fitted on B's
own points, B's time per sample measured in the same process, and the speed-up of an
approximation with error e in time t is (c / e) t_per_spp / t.  Dual scattering's time is
split into the maps' build (fixed: it does not grow with the image) and the render; the
speed-up is given for one image (build + render) and for the render alone (the limit of
large images).  Times are the fastest of a few runs (the machine is shared).

Figures: ``mi-gems validate --case hair_multiple_scattering --case
hair_multiple_scattering_dark`` (``--quick`` for the small version); each extra figure also
alone: ``python -m mi_gems.validation.case_dual NAME`` (``slab``, ``density``, ``large``,
``factors``, ``tables``, ``dark``).
"""
from __future__ import annotations

import sys
import time

import numpy as np

from mi_gems.validate import Case, Point, Render

from .case_osm import _osm_job

SCENE = "nalu_hair_osm.xml"
BLOND = {"bsdf_type": "marschner", "eumelanin": 0.2, "pheomelanin": 0.25}
DARK = {"bsdf_type": "marschner", "eumelanin": 8.0, "pheomelanin": 0.0}
SIZE, QUICK_SIZE = (64, 64), (40, 40)
B_SPP, QUICK_B_SPP = 2048, 192
B_POINTS, QUICK_B_POINTS = (16, 64, 256), (16, 64)
DEEP = {"layout": "deep", "slices": 4}
#: heads of the density sweep (strands) and their fibre radius: 20k strands at a real
#: head's optical depth (mi_gems.hair.strands.density_radius)
DENSITIES = (1000, 2500, 5000, 10000, 20000)
DENSITY_SIZE, DENSITY_B_SPP = (48, 48), 1024
#: cheaper maps for the speed-up on the densest head (osm parameters)
CHEAP_MAPS = {"resolution": 256, "lod": 0.5}


def _b(hair, **kw):
    return {**hair, "max_depth": 32, "hair_shadows": "rays", **kw}


def _single(hair, **kw):
    return {**hair, "max_depth": 2, "hair_shadows": "rays", **kw}


def _dual(hair, mode="maps", **kw):
    p = {**hair, "max_depth": 2, "hair_shadows": mode, "multiple_scattering": "dual", **kw}
    return {**DEEP, **p} if mode == "maps" else p


def _render_point(family, label, params, spp, size, seed=7, x=None):
    return Point(family=family, label=label, x=x or {"spp": spp},
                 job=Render(SCENE, spp=spp, size=size, params=params, seed=seed))


def _maps_point(family, label, params, spp, size, x=None):
    """Maps rebuilt on every timed run: time = build + render."""
    return Point(family=family, label=label, x=x or {"spp": spp},
                 job=_osm_job(size, spp, seed=9, **params))


def _points(hair, quick):
    size = QUICK_SIZE if quick else SIZE
    if quick:
        return [_render_point("path_B", f"B spp={s}", _b(hair), s, size) for s in QUICK_B_POINTS] + [
            _render_point("single", "single spp=16", _single(hair), 16, size),
            _maps_point("osm_kappa", "osm kappa=0.25 spp=16", {**hair, **DEEP, "kappa": 0.25}, 16, size),
            _maps_point("dual_maps", "dual maps spp=16", _dual(hair), 16, size)]
    pts = [_render_point("path_B", f"B spp={s}", _b(hair), s, size) for s in B_POINTS]
    pts += [_render_point("single", f"single spp={s}", _single(hair), s, size) for s in (16, 64)]
    pts += [_maps_point("osm_kappa", f"osm kappa={k:g}", {**hair, **DEEP, "kappa": k}, 64, size,
                        x={"kappa": k}) for k in (0.15, 0.25, 0.4)]
    pts += [_maps_point("dual_maps", f"dual maps spp={s}", _dual(hair), s, size) for s in (8, 16, 64)]
    pts += [_render_point("dual_rays", f"dual rays spp={s}", _dual(hair, "rays"), s, size) for s in (16, 64)]
    pts += [_maps_point("dual_maps_paths", "dual maps + paths spp=64", _dual(hair, max_depth=32), 64, size)]
    return pts


def cases():
    out = []
    for name, hair, what in (("hair_multiple_scattering", BLOND, "the bundled blond head"),
                             ("hair_multiple_scattering_dark", DARK, "the same head, dark fibres")):
        ref = Render(SCENE, spp=B_SPP, size=SIZE, params=_b(hair))
        qref = Render(SCENE, spp=QUICK_B_SPP, size=QUICK_SIZE, params=_b(hair))
        out.append(Case(
            name=name, description=f"Dual scattering (Zinke et al. 2008) against path tracing "
            f"(reference B, max_depth 32) on {what} (marschner fibres): B at increasing spp, "
            f"single scattering, opacity maps with a lowered kappa, dual scattering from the deep "
            f"opacity maps and from shadow rays.",
            reference=ref, quick_reference=qref, points=_points(hair, False),
            quick_points=_points(hair, True), x_axis="time",
            extra=(lambda quick, hair=hair: extra(quick, hair))))
    return out


# ----------------------------------------------------------------------------------------
# Extra figures
# ----------------------------------------------------------------------------------------
def _refs(params, size, spp, scene=SCENE):
    """Two independent B renders (cached by the harness)."""
    from mi_gems.validate import reference_image
    job = Render(scene, spp=spp, size=size, params=params)
    return reference_image(job, log=lambda *a: None)[0], reference_image(job, 1, log=lambda *a: None)[0]


def _errors(img, r1, r2) -> dict:
    from mi_gems import metrics
    e, se = metrics.relmse_corrected(img, r1, r2)
    m = 0.5 * (r1 + r2)
    return {"relmse_corrected": e, "relmse_corrected_se": se, "relmse": metrics.relmse(img, r1),
            "flip": metrics.flip(img, r1)[0], "mean_ratio": float(img.mean() / m.mean())}


def _timed(job, repeats: int = 1):
    """(image, seconds): one warm-up run, then the fastest of ``repeats`` runs (on a shared
    machine the fastest run is the least disturbed one)."""
    from mi_gems.render import Timer
    img = job()
    best = float("inf")
    for _ in range(max(1, repeats)):
        with Timer() as t:
            img = job()
        best = min(best, t.s)
    return np.asarray(img, np.float32), best


def equal_error_speedup(b_points, err, t) -> dict:
    """B's equal-error time for an error ``err`` reached in ``t`` seconds: ``b_points`` are
    (spp, relMSE*, seconds) of B renders; relMSE* = c / spp is fitted (median of
    relMSE* spp), the time per sample from the largest render."""
    spp, e, tb = (np.asarray(x, float) for x in zip(*b_points))
    ok = e > 0
    c = float(np.median(e[ok] * spp[ok])) if ok.any() else float("nan")
    per_spp = float(tb[-1] / spp[-1])
    spp_eq = c / err if err > 0 else float("inf")
    return {"B_c": c, "B_s_per_spp": per_spp, "B_spp_at_equal_error": spp_eq,
            "B_time_at_equal_error_s": spp_eq * per_spp, "speedup": spp_eq * per_spp / t}


def _dual_split(hair, size, spps, r1, r2, bp, repeats, **kw):
    """Dual scattering from the maps: the maps' build time apart (rebuilt ``repeats`` times),
    then renders with built maps at each spp; the equal-error speed-up with the build
    (one image: build + render) and without it (the render alone: what an animation's or a
    large image's render costs beyond a fixed build)."""
    from mi_gems.render import Timer, load_scene, render
    sc = load_scene(SCENE, size=size, spp=spps[0], **_dual(hair, **kw))
    render(sc, spp=1, seed=1)
    em, integ = sc.emitters()[0], sc.integrator()
    build = float("inf")
    for _ in range(max(2, repeats)):
        em.invalidate_maps()
        with Timer() as t:
            integ.prepare_scene(sc)
        build = min(build, t.s)
    out = {"build_s": build, "samples": em.maps.stats.get("samples")}
    best = None
    for spp in spps:
        img, t = _timed(lambda spp=spp: render(sc, spp=spp, seed=60 + spp), repeats)
        e = _errors(img, r1, r2)
        err = max(e["relmse_corrected"], 1e-12)
        s = equal_error_speedup(bp, err, build + t)
        s_r = equal_error_speedup(bp, err, t)["speedup"]
        out[f"spp{spp}"] = {**e, "render_s": t, "time_s": build + t, **s, "speedup_render_only": s_r}
        if best is None or s["speedup"] > best["speedup"]:
            best = {"spp": spp, **s, "speedup_render_only": s_r, "relmse_corrected": e["relmse_corrected"]}
    out["best"] = best
    return out


def head_file(n: int) -> str:
    """The density sweep's head of ``n`` strands (grown once into the cache folder)."""
    from mi_gems.hair import strands
    base = {k: v for k, v in strands.BUNDLED["nalu_osm_hair.txt"].items()
            if k not in ("n_strands", "fibre_radius")}
    return strands.cached_head(n, strands.density_radius(DENSITIES[-1]), **base)


def density_sweep(quick: bool = False, densities=None, size=None, b_spp=None, b_points=None,
                  cheap_maps: bool = False) -> dict:
    """Per head: B at a few spp and dual scattering from the maps (build apart) against a
    converged B; the equal-error speed-up of dual scattering over path tracing (on the
    densest head also dual scattering counted by shadow rays, and single scattering).
    ``cheap_maps``: also maps of :data:`CHEAP_MAPS` (a quarter of the texels, half the
    strands splatted: a quarter of the build)."""
    from mi_gems.hair import strands
    dens = densities or ((1000, 5000) if quick else DENSITIES)
    size = size or ((32, 32) if quick else DENSITY_SIZE)
    b_spp = b_spp or (128 if quick else DENSITY_B_SPP)
    b_points = b_points or ((8, 32) if quick else (16, 64, 256))
    dual_spp = (4, 8) if quick else (2, 4, 8, 16)
    repeats = 1 if quick else 2
    out = {"size": list(size), "B_spp": b_spp, "fibre_radius": strands.density_radius(DENSITIES[-1]),
           "heads": {}}
    for n in dens:
        hair = {**BLOND, "hair_file": head_file(n)}
        r1, r2 = _refs(_b(hair), size, b_spp)
        row = {"strands": n, "strands_per_cm2": n / (strands.scalp_area(0.1) * 1e4)}
        bp = []
        for spp in b_points:
            img, t = _timed(Render(SCENE, spp=spp, size=size, params=_b(hair), seed=50 + spp).compute,
                            repeats if spp < 256 else 1)
            e = _errors(img, r1, r2)
            bp.append((spp, e["relmse_corrected"], t))
            row[f"B_spp{spp}"] = {**e, "time_s": t}
        row["dual_maps"] = _dual_split(hair, size, dual_spp, r1, r2, bp, repeats)
        # deeper paths: light from skin and backdrop traced, hair to hair by dual scattering
        row["dual_maps_paths"] = _dual_split(hair, size, dual_spp, r1, r2, bp, repeats, max_depth=32)
        if cheap_maps:
            row["dual_cheap_maps"] = _dual_split(hair, size, dual_spp, r1, r2, bp, repeats, **CHEAP_MAPS)
            row["dual_cheap_maps_paths"] = _dual_split(hair, size, dual_spp, r1, r2, bp, repeats,
                                                       max_depth=32, **CHEAP_MAPS)
        if n == dens[-1]:
            img, t = _timed(Render(SCENE, spp=16, size=size, params=_dual(hair, "rays"), seed=70).compute)
            e = _errors(img, r1, r2)
            row["dual_rays_spp16"] = {**e, "time_s": t, **equal_error_speedup(
                bp, max(e["relmse_corrected"], 1e-12), t)}
            img, t = _timed(Render(SCENE, spp=64, size=size, params=_single(hair), seed=71).compute)
            row["single_spp64"] = {**_errors(img, r1, r2), "time_s": t}
        out["heads"][str(n)] = row
    return out


def densest_large() -> dict:
    """The densest head at 128 x 128: the maps' fixed build weighs less against the render."""
    return density_sweep(False, densities=(DENSITIES[-1],), size=(128, 128), b_spp=512,
                         b_points=(16, 64), cheap_maps=True)


def density_factors(quick: bool = False, hair=None) -> dict:
    """relMSE* and brightness of dual scattering (maps) for d_f, d_b in 0.5-1 (one at a time,
    the other at 0.7), and with the paper's count model a_f^n instead of the Poisson mean."""
    hair = hair or BLOND
    size = QUICK_SIZE if quick else SIZE
    r1, r2 = _refs(_b(hair), size, QUICK_B_SPP if quick else B_SPP)
    spp = 16 if quick else 64
    out = {}
    vals = (0.5, 0.7, 1.0) if quick else (0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
    for name in ("d_f", "d_b"):
        for v in vals:
            img, _ = _timed(_osm_job(size, spp, seed=80, **_dual(hair, **{name: v})))
            out[f"{name}={v:g}"] = _errors(img, r1, r2)
    # the maps' expected count: Poisson (default) against the paper's a_f^n
    img, _ = _timed(_osm_job(size, spp, seed=80, **_dual(hair, fibre_count="mean")))
    out["fibre_count=mean"] = _errors(img, r1, r2)
    return out


def dark_light(quick: bool = False) -> dict:
    """Dark hair: how much light single scattering, B and dual scattering hold; dual must not
    add light that B does not have."""
    size = QUICK_SIZE if quick else SIZE
    r1, r2 = _refs(_b(DARK), size, QUICK_B_SPP if quick else B_SPP)
    spp = 16 if quick else 64
    A, _ = _timed(Render(SCENE, spp=spp, size=size, params=_single(DARK), seed=90).compute)
    out = {"single": _errors(A, r1, r2)}
    for mode in ("maps", "rays"):
        img, _ = _timed(_osm_job(size, spp, seed=90, **_dual(DARK, mode)) if mode == "maps" else
                        Render(SCENE, spp=spp, size=size, params=_dual(DARK, mode), seed=90).compute)
        out[f"dual_{mode}"] = _errors(img, r1, r2)
        # light added over single scattering, as a fraction of what B adds
        b = 0.5 * (r1 + r2)
        out[f"dual_{mode}"]["added_over_B_added"] = float((img.mean() - A.mean()) / max(b.mean() - A.mean(), 1e-12))
    return out


def table_build() -> dict:
    """Build time of the tables (warm kernels) for blond and dark fibres."""
    from mi_gems.hair.dual_tables import build_dual_tables
    from mi_gems.hair.params import BLOND_SIGMA_A, DARK_SIGMA_A, FibreState, resolve
    out = {}
    for name, sa in (("blond", BLOND_SIGMA_A), ("dark", DARK_SIGMA_A)):
        prm = FibreState("dual", resolve({"sigma_a": sa})).params()
        build_dual_tables(prm)                       # compile
        ts = [build_dual_tables(prm).stats["build_time_s"] for _ in range(3)]
        out[name] = {"build_time_s": float(np.median(ts)), "evaluations": build_dual_tables(prm).stats["evaluations"]}
    return out


def extra(quick: bool, hair=None) -> dict:
    hair = hair or BLOND
    out = {"tables": table_build()}
    if hair is DARK:
        out["dark_light"] = dark_light(quick)
        return out
    if not quick:
        out["density_factors"] = density_factors(False)
        out["density_sweep"] = density_sweep(False)
        out["densest_large"] = densest_large()
        out["slab"] = slab()
    return out


# ----------------------------------------------------------------------------------------
# The model in its own setting: a slab of parallel fibres
# ----------------------------------------------------------------------------------------
SLABS = {"blond": dict(), "thick": dict(H=200.0), "dense": dict(frac=0.3),
         "light": dict(sigma_a=(0.02, 0.05, 0.1)), "dark": dict(sigma_a=(3.4, 5.6, 11.0))}


def _slab_scene(H=60.0, frac=0.1, sigma_a=(0.15, 0.25, 0.45), seed=1, **integ):
    """Straight fibres of radius 1 along x, at random (y, z) in a slab H thick and 1500 wide
    (area fraction ``frac``), lit from above by a directional light, seen from above by an
    orthographic camera over its middle (far from the edges)."""
    import os
    import mitsuba as mi
    from mi_gems.hair.curvefile import write_curves
    from mi_gems.paths import cache_dir
    rng = np.random.default_rng(seed)
    W = L = 1500.0
    n = int(frac / np.pi * H * W)
    y, z = rng.uniform(-W / 2, W / 2, n), rng.uniform(-H, 0, n)
    xs = np.linspace(-L / 2, L / 2, 6)
    pts = np.stack([np.broadcast_to(xs, (n, 6)), np.repeat(y[:, None], 6, 1), np.repeat(z[:, None], 6, 1)], -1)
    f = os.path.join(cache_dir(), "hair", f"slab_{H:g}_{frac:g}_{seed}.txt")
    if not os.path.exists(f):
        os.makedirs(os.path.dirname(f), exist_ok=True)
        write_curves(f, pts, 1.0)
    cam = mi.ScalarTransform4f().look_at([0, 0, 500], [0, 0, 0], [0, 1, 0]) @ mi.ScalarTransform4f().scale([100, 100, 1])
    return mi.load_dict({
        "type": "scene", "integrator": {"type": "osm_path", "shadows": "rays", **integ},
        "cam": {"type": "orthographic", "to_world": cam,
                "film": {"type": "hdrfilm", "width": 24, "height": 24, "rfilter": {"type": "box"},
                         "pixel_format": "rgb"}, "sampler": {"type": "independent"}},
        "hair": {"type": "linearcurve", "filename": f,
                 "bsdf": {"type": "marschner", "sigma_a": mi.ScalarColor3f(*sigma_a)}},
        "light": {"type": "directional", "direction": [-0.3, -0.2, -1.0], "irradiance": 1.0}})


def slab(spp_ref: int = 1024, spp: int = 128) -> dict:
    """Mean brightness against path tracing (depth 100) of single scattering and dual
    scattering in [Z08]'s own setting, for blond, thick, dense, lighter and dark slabs."""
    import mitsuba as mi
    from mi_gems.refcache import ReferenceCache, source_key
    cache = ReferenceCache()
    out = {}
    for name, kw in SLABS.items():
        key = source_key("dual_slab", name, spp_ref)
        B, _ = cache.get_or_compute(key, lambda kw=kw: np.array(mi.render(
            _slab_scene(**kw, max_depth=100, rr_depth=50), spp=spp_ref, seed=1)))
        B = np.asarray(B)
        row = {}
        for label, integ in (("single", {"max_depth": 2}),
                             ("dual", {"max_depth": 2, "multiple_scattering": "dual"})):
            img = np.array(mi.render(_slab_scene(**kw, **integ), spp=spp, seed=2))
            row[label] = [round(float(x), 4) for x in img.mean(axis=(0, 1)) / B.mean(axis=(0, 1))]
        out[name] = row
    return out


if __name__ == "__main__":      # python -m mi_gems.validation.case_dual NAME
    import json
    import mi_gems  # noqa: F401
    fns = {"slab": slab, "density": density_sweep, "large": densest_large, "factors": density_factors,
           "tables": table_build, "dark": dark_light}
    for name in sys.argv[1:] or ["tables"]:
        t0 = time.perf_counter()
        print(name, json.dumps(fns[name](), indent=1), f"({time.perf_counter() - t0:.0f} s)")
