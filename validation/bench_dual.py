"""Benchmark: dual scattering against path tracing at equal error, on the densest head.

The head of 20,000 strands grown at a real head's optical depth
(:func:`mi_gems.validation.case_dual.head_file`), the blond marschner fibre; path tracing
(reference B's estimator, max_depth 32) and dual scattering from deep opacity maps in one
process, warm kernels, the fastest of a few runs.  B's relMSE* against its converged render
(cached, shared with ``mi-gems validate --case hair_multiple_scattering``) gives its
error-versus-time law c / spp; the speed-up is B's time to reach dual scattering's relMSE*
divided by dual scattering's time (:func:`mi_gems.validation.case_dual.equal_error_speedup`),
for one image (the maps' build + the render) and for the render alone (the limit of large
images: the build does not grow with the image), with the default maps (512², all strands)
and cheaper ones (:data:`~mi_gems.validation.case_dual.CHEAP_MAPS`), max_depth 2 and with
deeper paths.  Targets: >= 20x (issue 13); the paper claims 100x.
"""
from __future__ import annotations

from mi_gems.bench import benchmark

TARGET, PAPER = 20.0, 100.0
FAMILIES = ("dual_maps", "dual_maps_paths", "dual_cheap_maps", "dual_cheap_maps_paths")


@benchmark("dual_vs_path")
def bench_dual(quick: bool = False) -> dict:
    from .case_dual import DENSITIES, density_sweep
    n = DENSITIES[-1]
    res = density_sweep(quick, densities=(n,), cheap_maps=True)
    row = res["heads"][str(n)]
    out = {"strands": n, "size": res["size"], "B_spp_reference": res["B_spp"], "target": TARGET,
           "paper": PAPER}
    for fam in FAMILIES:
        b = row[fam]["best"]
        out[fam] = {"speedup_equal_relmse": b["speedup"], "speedup_render_only": b["speedup_render_only"],
                    "spp": b["spp"], "relmse_corrected": b["relmse_corrected"],
                    "maps_build_s": row[fam]["build_s"]}
    best = max(FAMILIES, key=lambda f: out[f]["speedup_equal_relmse"])
    out["best"] = best
    out["speedup_equal_relmse"] = out[best]["speedup_equal_relmse"]
    out["speedup_render_only"] = max(out[f]["speedup_render_only"] for f in FAMILIES)
    out["met"] = bool(out["speedup_equal_relmse"] >= TARGET)
    if "dual_rays_spp16" in row:
        out["dual_rays_speedup"] = row["dual_rays_spp16"]["speedup"]
    out["detail"] = row
    return out
