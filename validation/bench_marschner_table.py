"""Benchmark: marschner_table against marschner and Mitsuba's C++ hair.

* render time of nalu_hair.xml at equal spp, one process, warm kernels (wall and process
  CPU seconds: the CPU time is robust to other processes sharing the machine), with a
  cost floor -- the same scene with a diffuse BSDF on the hair -- that shows how much of
  the render is the hair BSDF at all (curve intersection dominates);
* the shading overhead t(BSDF) - t(diffuse) (CPU, same scene, spp and seeds) of each hair
  BSDF, and its ratio to hair's (goal for marschner_table: <= 0.5, issue 13), blond and
  dark, at the scenes' max_depth 6 and at max_depth 2 (one bounce: the BSDF's own cost,
  less of the difference in where its sampled rays go: a far-field fibre BSDF sends more
  of them into the hair than hair's near-field R lobe);
* the BSDF alone: eval, eval_pdf and sample per call inside one symbolic loop (the
  megakernel form a render uses, minus the tracing);
* table build time at 128^2 (first load, and a rebuild through mi.traverse).

Reading the overhead: it is measured at EQUAL spp, so it mixes the BSDF's own cost with where
its sampled rays go.  The table samples N_R with its Fresnel factor (lower variance: on dark
hair, theta_i = 0, weight std 0.011 against marschner's 0.074) and so sends more rays forward
into the hair (55 % of samples at |phi| > pi/2, marschner 30 %), whose paths then cost more.
Measured 16 Dec 2026 under load (full run, CPU): table overhead / hair's 1.16 (blond, max_depth
6), 4.5 (dark) against the goal 0.5 -- missed; per call the table's eval is 0.44x marschner's,
its sample 0.71x, but 1.10x hair's (C++).
"""
from __future__ import annotations

import time

from mi_gems.bench import benchmark

FLOOR_BSDF = '<bsdf type="diffuse" id="hair_bsdf"><rgb name="reflectance" value="0.5"/></bsdf>'


def _clock(fn, repeats: int) -> dict:
    fn()                                                     # warm-up: traces and compiles
    wall, cpu = [], []
    for k in range(repeats):
        c0, t0 = time.process_time(), time.perf_counter()
        fn(k + 1)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return {"wall_s": min(wall), "cpu_s": min(cpu)}


def _render_times(size, spp: int, repeats: int, scene: str = "nalu_hair.xml", max_depth: int = 6) -> dict:
    from mi_gems.render import load_scene, render
    from mi_gems.validation.case_marschner_table import _variant_scene
    scenes = {name: load_scene(scene, size=size, spp=spp, bsdf_type=name, max_depth=max_depth)
              for name in ("marschner_table", "marschner", "hair")}
    scenes["floor (diffuse hair)"] = load_scene(_variant_scene(scene, hair_bsdf=FLOOR_BSDF),
                                                size=size, spp=spp, max_depth=max_depth)
    for s in scenes.values():                               # compile everything first
        render(s, spp=spp, seed=0)
    runs = {name: {"wall": [], "cpu": []} for name in scenes}
    for k in range(repeats):                                # interleaved: the load hits all alike
        for name, s in scenes.items():
            c0, t0 = time.process_time(), time.perf_counter()
            render(s, spp=spp, seed=k + 1)
            runs[name]["wall"].append(time.perf_counter() - t0)
            runs[name]["cpu"].append(time.process_time() - c0)
    return {name: {"wall_s": min(r["wall"]), "cpu_s": min(r["cpu"])} for name, r in runs.items()}


def _overheads(r: dict) -> dict:
    f = r["floor (diffuse hair)"]["cpu_s"]
    ov = {name: r[name]["cpu_s"] - f for name in ("marschner_table", "marschner", "hair")}
    return {"overhead_cpu_s": ov,
            "table_overhead_vs_hair": ov["marschner_table"] / ov["hair"],
            "marschner_overhead_vs_hair": ov["marschner"] / ov["hair"],
            "table_render_vs_hair": r["marschner_table"]["cpu_s"] / r["hair"]["cpu_s"]}


def _bsdf_times(lanes: int, iters: int, repeats: int) -> dict:
    """CPU nanoseconds per BSDF call inside one symbolic loop (a megakernel, as in a
    render, without the ray tracing): each of ``lanes`` lanes calls the BSDF ``iters``
    times on fresh random directions.  ``marschner_table+footprint`` gives the shading
    point non-zero uv partials, so the trilinear mip lookup is exercised (camera rays)."""
    import drjit as dr
    import mitsuba as mi
    import numpy as np
    rng = np.random.default_rng(0)
    v = rng.normal(size=(lanes, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    wi = mi.Vector3f(np.ascontiguousarray(v.T, dtype=np.float32))
    ctx = mi.BSDFContext()

    def make_si(footprint):
        si = dr.zeros(mi.SurfaceInteraction3f, lanes)
        si.wi = wi
        si.sh_frame = mi.Frame3f(mi.Vector3f(1, 0, 0), mi.Vector3f(0, 1, 0), mi.Vector3f(0, 0, 1))
        if footprint:
            si.dp_du = mi.Vector3f(dr.opaque(mi.Float, 0.1), 0.0, 0.0)
            si.duv_dx = mi.Vector2f(dr.opaque(mi.Float, 0.02), 0.0)
            si.t = dr.opaque(mi.Float, 0.05)
        return si

    def per_call(b, op, footprint=False):
        si = make_si(footprint)

        def body(i, acc, r):
            u = mi.Point2f(r.next_float32(), r.next_float32())
            wo = mi.warp.square_to_uniform_sphere(u)
            if op == "eval":
                val = b.eval(ctx, si, wo)
            elif op == "eval_pdf":
                val, p = b.eval_pdf(ctx, si, wo)
                val = val + p
            else:
                bs, val = b.sample(ctx, si, r.next_float32(), u)
                val = val + bs.pdf
            return i + 1, acc + val, r

        def run(seed=0):
            r = mi.PCG32(lanes, dr.arange(mi.UInt64, lanes) + seed)
            _, acc, _ = dr.while_loop((mi.UInt32(0), mi.Color3f(0.0), r), lambda i, a, r: i < iters, body)
            dr.eval(acc)
            dr.sync_thread()

        t = _clock(run, repeats)
        return {k: v * 1e9 / (lanes * iters) for k, v in t.items()}

    bsdfs = {name: mi.load_dict({"type": name}) for name in ("marschner_table", "marschner", "hair")}
    out = {}
    for op in ("eval", "eval_pdf", "sample"):
        out[op] = {name: per_call(b, op) for name, b in bsdfs.items()}
        out[op]["marschner_table+footprint"] = per_call(bsdfs["marschner_table"], op, True)
    return out


def _build_times(resolution: int = 128) -> dict:
    import mitsuba as mi
    t0 = time.perf_counter()
    b = mi.load_dict({"type": "marschner_table", "resolution": resolution})
    first = time.perf_counter() - t0
    parts_first = b.build_seconds()
    p = mi.traverse(b)                 # a rebuild through traverse (absorption and widths)
    p["sigma_a"] = mi.Color3f(0.2, 0.3, 0.5)
    p["beta"] = mi.Float(8.0)
    t0 = time.perf_counter()
    p.update()
    rebuild = time.perf_counter() - t0
    return {"resolution": resolution, "first_load_s": first, "first_parts_s": parts_first,
            "rebuild_s": rebuild, "rebuild_parts_s": b.build_seconds()}


@benchmark("marschner_table")
def bench_marschner_table(quick: bool = False) -> dict:
    size, spp, reps = ((64, 64), 8, 2) if quick else ((128, 128), 32, 5)
    out = {"scene": "nalu_hair.xml", "size": list(size), "spp": spp}
    out["build"] = _build_times(128)
    r = out["render"] = _render_times(size, spp, reps)
    out["shading_overhead"] = {"blond max_depth=6": _overheads(r)}
    for scene, hair in (("nalu_hair_dark.xml", "dark"), ("nalu_hair.xml", "blond")):
        for md in ((2, 6) if hair == "dark" else (2,)):
            out["shading_overhead"][f"{hair} max_depth={md}"] = _overheads(_render_times(size, spp, reps, scene, md))
    t, m, h, f = (r[k]["cpu_s"] for k in ("marschner_table", "marschner", "hair", "floor (diffuse hair)"))
    out["render_ratio_vs_marschner_cpu"] = t / m
    out["render_ratio_vs_hair_cpu"] = t / h
    out["render_ratio_vs_marschner_wall"] = r["marschner_table"]["wall_s"] / r["marschner"]["wall_s"]
    out["render_ratio_vs_hair_wall"] = r["marschner_table"]["wall_s"] / r["hair"]["wall_s"]
    out["floor_ratio_vs_marschner_cpu"] = f / m   # the best any hair BSDF could do
    b = out["bsdf_ns_per_call"] = _bsdf_times(1 << 14 if quick else 1 << 16, 32 if quick else 64, reps)
    for op in ("eval", "eval_pdf", "sample"):
        t = b[op]["marschner_table"]["cpu_s"]
        out[f"bsdf_{op}_ratio_vs_marschner_cpu"] = t / b[op]["marschner"]["cpu_s"]
        out[f"bsdf_{op}_ratio_vs_hair_cpu"] = t / b[op]["hair"]["cpu_s"]
    out["targets"] = {"render_ratio_vs_marschner": 0.7, "render_ratio_vs_hair": 0.7, "build_128_s": 0.5,
                      "table_overhead_vs_hair": 0.5}
    return out
