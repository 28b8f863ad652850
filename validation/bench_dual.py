"""Benchmark: dual scattering against path tracing at equal error, on the densest head.

The head of 20,000 strands grown at a real head's optical depth
(:func:`mi_gems.validation.case_dual.head_file`), the blond marschner fibre; path tracing
(reference B's estimator, max_depth 32) and dual scattering from deep opacity maps (maps
rebuilt on every run: time = build + render) in one process, warm kernels.  B's relMSE*
against its converged render (cached, shared with ``mi-gems validate --case
hair_multiple_scattering``) gives its error-versus-time law c / spp; the speed-up is B's
time to reach dual scattering's relMSE* divided by dual scattering's time
(:func:`mi_gems.validation.case_dual.equal_error_speedup`).  Targets: >= 20x (issue 13);
the paper claims 100x.
"""
from __future__ import annotations

from mi_gems.bench import benchmark

TARGET, PAPER = 20.0, 100.0


@benchmark("dual_vs_path")
def bench_dual(quick: bool = False) -> dict:
    from .case_dual import DENSITIES, density_sweep
    n = DENSITIES[-1]
    res = density_sweep(quick, densities=(n,))
    row = res["heads"][str(n)]
    best = row["dual_maps"]["best"]
    out = {"strands": n, "size": res["size"], "B_spp_reference": res["B_spp"],
           "speedup_equal_relmse": best["speedup"],
           "speedup_equal_relmse_render_only": best["speedup_render_only"],
           "maps_build_s": row["dual_maps"]["build_s"], "dual_spp": best["spp"],
           "dual_relmse_corrected": best["relmse_corrected"],
           "B_time_at_equal_error_s": best["B_time_at_equal_error_s"],
           "target": TARGET, "paper": PAPER, "met": bool(best["speedup"] >= TARGET)}
    bp = row["dual_maps_paths"]["best"]
    out["paths_speedup_equal_relmse"] = bp["speedup"]
    out["paths_speedup_equal_relmse_render_only"] = bp["speedup_render_only"]
    out["paths_dual_relmse_corrected"] = bp["relmse_corrected"]
    if "dual_rays_spp16" in row:
        out["dual_rays_speedup"] = row["dual_rays_spp16"]["speedup"]
    out["met"] = bool(max(best["speedup"], bp["speedup"]) >= TARGET)
    out["detail"] = row
    return out
