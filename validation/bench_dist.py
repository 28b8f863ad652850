"""Benchmark of mi_gems.dist (issue 19): nalu_swim frames serially and on a 2-worker
LocalCluster (wall times, how the frames were split), and the scaling model for 1,000
frames on 16 and 64 workers from the measured per-frame time and transfer sizes."""
from __future__ import annotations

from mi_gems.bench import benchmark


@benchmark("dist_animate")
def bench_dist_animate(quick: bool = False) -> dict:
    try:
        import distributed  # noqa: F401
    except ImportError:
        return {"skipped": "dask[distributed] is not installed (pip install -e '.[dask]')"}
    from mi_gems.dist.scaling import measure, model
    m = measure(frames=4 if quick else 12, workers=2, size=(64, 64) if quick else (128, 128),
                spp=2 if quick else 8)
    return {"measured": m, "model_1000_frames": model(m)}
