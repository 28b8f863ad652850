"""Benchmark: multi-tap shadow maps (PCF, PCSS) against path-tracing the area light, to the
same FLIP, in one process (``mi-gems bench soft_shadows_vs_area``).

On ``soft_shadows.xml`` (the case's size): the path-traced disc light (Mitsuba's
``path``, the reference's estimator) is timed at 1-64 spp and its FLIP against the
converged reference (:func:`mi_gems.validation.case_soft_shadows.area_reference`, from
the cache) gives an error-against-time curve; each shadow-map setting -- PCF 16 taps
(radius 4 texels), PCSS 16 + 16 taps -- is timed at 1, 4 and 16 spp with its depth map
rebuilt every frame (``frame``) and built once (``static``), and placed on that curve: the
ratio is the path tracer's time to reach the same FLIP over the shadow map's.  Every job
is warmed up, then all are timed in turn, ``repeats`` rounds, keeping each one's fastest
run (the rounds share the machine's load).  Target (issue 16): PCF 16 taps at FLIP <=
0.05 and a ratio >= 10.
"""
from __future__ import annotations

import time


from mi_gems.bench import benchmark
from mi_gems.validation.bench_osm import _interp_time


def _place(flip, curve_flip, curve_t):
    """Path tracer's time at ``flip`` on its curve, and how it was found."""
    t = _interp_time(flip, curve_flip, curve_t)
    if t is not None:
        return t, "interpolated"
    if flip >= max(curve_flip):
        return float(min(curve_t)), "path tracing is already better at its fewest spp (upper bound)"
    return None, "below the path tracer's best measured FLIP (it needs more spp than measured)"


@benchmark("soft_shadows_vs_area")
def bench_soft_shadows(quick: bool = False) -> dict:
    from mi_gems import metrics
    from mi_gems.render import load_scene, render
    from mi_gems.validate import reference_image
    from mi_gems.validation.case_soft_shadows import SCENE, area_reference
    job = area_reference(quick)
    size = job.size
    ref, _ = reference_image(job)
    area_spp = (1, 2, 4, 8, 16) if quick else (1, 2, 4, 8, 16, 32, 64)
    sm_spp = (1, 4) if quick else (1, 4, 16)
    repeats = 2 if quick else 3
    area = load_scene(SCENE, size=size, spp=1, shadows="area")
    settings = {"pcf16": {"filter": "pcf", "taps": "16"},
                "pcss16": {"filter": "pcss", "taps": "16"}}
    jobs = {}
    for s in area_spp:
        jobs[("area", s)] = lambda s=s: render(area, spp=s, seed=1000 + s)
    emitters = {}
    for name, p in settings.items():
        sc = load_scene(SCENE, size=size, spp=1, shadows="pcf", **p)
        em = sc.emitters()[0]
        emitters[name] = em
        for s in sm_spp:
            def frame(sc=sc, em=em, s=s):
                em.invalidate_maps()                # rebuilt every frame: build + render
                return render(sc, spp=s, seed=2000 + s)
            jobs[(name, "frame", s)] = frame
            jobs[(name, "static", s)] = lambda sc=sc, s=s: render(sc, spp=s, seed=2000 + s)
    images, best = {}, {}
    # warm-up (kernels, first build), the shadow-map scenes first: Dr.Jit traces the emitters
    # of every live scene in each render, and a shadowmap emitter that osm_path has not yet
    # prepared refuses to be sampled outside osm_path (mi_gems.shadow.emitter)
    for k in sorted(jobs, key=lambda k: k[0] == "area"):
        images[k] = jobs[k]()
    for _ in range(repeats):
        for k, fn in jobs.items():
            t0 = time.perf_counter()
            images[k] = fn()
            best[k] = min(best.get(k, float("inf")), time.perf_counter() - t0)
    curve = {"spp": list(area_spp), "time_s": [best[("area", s)] for s in area_spp],
             "flip": [metrics.flip(images[("area", s)], ref)[0] for s in area_spp],
             "relmse": [metrics.relmse(images[("area", s)], ref) for s in area_spp]}
    out = {"size": list(size), "reference_spp": job.spp, "repeats": repeats,
           "path_area": curve, "shadow_maps": [],
           "note": "times measured in one process on a shared 2-core machine under load (best "
                   "of the rounds); FLIP against the converged area-light reference"}
    for name in settings:
        em = emitters[name]
        for mode in ("frame", "static"):
            for s in sm_spp:
                img, t = images[(name, mode, s)], best[(name, mode, s)]
                f = metrics.flip(img, ref)[0]
                t_path, how = _place(f, curve["flip"], curve["time_s"])
                out["shadow_maps"].append({
                    "setting": name, "map": mode, "spp": s, "time_s": t, "flip": f,
                    "relmse": metrics.relmse(img, ref), "map_build_s": em.depth_map.build_time_s,
                    "path_time_at_equal_flip_s": t_path, "how": how,
                    "speedup_at_equal_flip": (t_path / t) if t_path else None,
                    "speedup_at_equal_spp": (best[("area", s)] / t) if ("area", s) in best else None})
    pcf = [r for r in out["shadow_maps"] if r["setting"] == "pcf16" and r["map"] == "frame"]
    ok = [r for r in pcf if r["flip"] <= 0.05]
    sp = [r["speedup_at_equal_flip"] for r in ok if r["speedup_at_equal_flip"]]
    out["pcf16_best_flip"] = float(min(r["flip"] for r in pcf))
    out["pcf16_best_speedup_at_equal_flip"] = max(sp) if sp else None
    allsp = [r["speedup_at_equal_flip"] for r in out["shadow_maps"] if r["speedup_at_equal_flip"]]
    out["best_speedup_at_equal_flip"] = max(allsp) if allsp else None
    out["target"] = {"flip": 0.05, "speedup": 10.0,
                     "met": bool(ok and sp and max(sp) >= 10.0)}
    return out
