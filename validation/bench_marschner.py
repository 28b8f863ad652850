"""Benchmark: render time of nalu_hair.xml with ``marschner`` against Mitsuba's C++ ``hair``.

Both BSDFs render the same scene at equal spp in one process.  Each scene is loaded and
rendered once (kernel compilation, measured through Dr.Jit's kernel history), then timed
over interleaved warm runs (hair, marschner, hair, ...) with distinct seeds so that the
shared machine's load affects both alike; the median and the minimum are reported
(``ratio`` from medians, ``ratio_min`` from the fastest runs), in wall time and in process
CPU time (``ratio_cpu``: the CPU seconds of this process, far less sensitive to other
processes on a shared machine than wall time).  Both bundled heads, blond and dark (on the
dark one ``marschner`` does not compute TRT: ``lobe_threshold``).
Goal: ``ratio <= 1`` on both (issue 13).  Compilation: ``*_compile_ms`` is codegen +
LLVM backend of the kernels new to the process (a kernel found in Dr.Jit's disk cache,
~/.drjit, costs codegen only: ``*_from_disk_cache``); ``*_ir_ops`` is the size of the
largest (megakernel) IR, the per-sample cost independent of the machine's load.
"""
from __future__ import annotations

import time

import numpy as np

from mi_gems.bench import benchmark
from mi_gems.render import Timer, kernel_stats, load_scene, render  # noqa: F401


def _compare(scene_name: str, size, spp: int, repeats: int, extra_types=()):
    types = ("hair", "marschner") + tuple(extra_types)
    scenes, out = {}, {}
    # Load every scene before the first render: each loaded BSDF joins the megakernel of
    # every scene, so a scene loaded later would force the others to recompile mid-timing.
    for t in types:
        scenes[t] = load_scene(scene_name, size=size, spp=spp, bsdf_type=t)
    for t in types:
        with kernel_stats() as ks, Timer() as tf:
            render(scenes[t], spp=spp, seed=0)
        out[f"{t}_first_s"] = tf.s
        out[f"{t}_compile_ms"] = ks.new_compile_ms
        out[f"{t}_kernels_compiled"] = ks.compiled
        # codegen (IR -> LLVM) is paid even when the backend object comes from the disk cache
        out[f"{t}_codegen_ms"] = ks.codegen_ms
        out[f"{t}_backend_ms"] = ks.backend_ms
        out[f"{t}_from_disk_cache"] = ks.from_disk
        out[f"{t}_ir_ops"] = ks.max_ops
    times = {t: [] for t in types}
    cpu = {t: [] for t in types}
    for r in range(repeats):
        for t in types:
            c0 = time.process_time()
            with kernel_stats() as ks, Timer() as tm:
                render(scenes[t], spp=spp, seed=1 + r)
            cpu[t].append(time.process_time() - c0)
            times[t].append(tm.s)
            out[f"{t}_recompiled"] = out.get(f"{t}_recompiled", 0) + ks.compiled
    for t in types:
        out[f"{t}_s"] = float(np.median(times[t]))
        out[f"{t}_min_s"] = float(np.min(times[t]))
        out[f"{t}_cpu_s"] = float(np.min(cpu[t]))
    out["ratio"] = out["marschner_s"] / out["hair_s"]
    # the fastest run of each is the least disturbed by other processes on a shared machine
    out["ratio_min"] = out["marschner_min_s"] / out["hair_min_s"]
    out["ratio_cpu"] = out["marschner_cpu_s"] / out["hair_cpu_s"]
    hair_bsdf = [s for s in scenes["marschner"].shapes() if s.id() == "hair"][0].bsdf()
    out["marschner_lobes"] = [("r", "tt", "trt")[p] for p in hair_bsdf.lobes]
    out["size"], out["spp"], out["repeats"] = list(size), spp, repeats
    return out


@benchmark("marschner_vs_hair")
def bench_marschner(quick: bool = False) -> dict:
    size, spp, rep = ((64, 64), 8, 3) if quick else ((128, 128), 32, 7)
    res = _compare("nalu_hair.xml", size, spp, rep)
    dark = _compare("nalu_hair_dark.xml", size, spp, rep)
    res.update({f"dark_{k}": v for k, v in dark.items()
                if k.endswith("_s") or k.startswith("ratio") or k == "marschner_lobes"})
    res["goal"] = "ratio <= 1 on blond and dark (marschner no slower than hair)"
    return res
