"""Benchmark: envlight against path tracing to the same relMSE (issue 15: ≥ 20× less time).

A rough gold sphere (GGX α = 0.2) under the fp16 sky of timbury_env.xml at 256×256: path
tracing's relMSE-against-time curve (1-256 spp; quick: 1-64) and envlight at 1 and 4 spp,
all in one process with warm kernels; the ratio is the time path tracing needs for
envlight's relMSE* over envlight's time (relMSE*: the harness's noise-corrected error
against the truth, from two reference seeds).  The prefiltering time (once per environment, cached on disk) is reported apart.
"""
from __future__ import annotations

from mi_gems.bench import benchmark


@benchmark("envlight_vs_path")
def bench_envlight(quick: bool = False) -> dict:
    from mi_gems.env import maps as emaps, source
    from mi_gems.validate import Render, reference_image
    from mi_gems.validation import envlight_common as ec
    from mi_gems.validation.case_envlight import CURVE_BSDF
    size = (256, 256)
    ref_spp = 1024 if quick else 4096
    make, key = ec.sphere_scene(CURVE_BSDF, {"type": "path"}, size, ref_spp)
    ref, _ = reference_image(Render(make, spp=ref_spp, size=size, key=key), log=lambda *a: None)
    ref2, _ = reference_image(Render(make, spp=ref_spp, size=size, key=key, seed=1), log=lambda *a: None)
    r = ec.speed_ratio(ec.sphere_scene(CURVE_BSDF, {"type": "path"}, size, 1)[0],
                       ec.sphere_scene(CURVE_BSDF, {"type": "envlight"}, size, 1)[0], ref, ref2,
                       path_spp=(1, 4, 16, 64) if quick else (1, 2, 4, 8, 16, 32, 64, 128, 256),
                       env_spp=(1, 4))
    m = emaps.build_maps(source.from_exr(ec.SKY, report=False), cache=False, memory=False)
    return {"speed_ratio": r["speed_ratio"], "target": 20.0, "met": r["speed_ratio"] >= 20.0,
            "envlight": r["envlight"], "path_curve": r["path_curve"],
            "prefilter_build_s": m.info["build_s"], "size": list(size)}
