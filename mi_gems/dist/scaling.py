"""Measured figures of :mod:`mi_gems.dist` and the scaling model built on them.

:func:`measure` renders the same ``nalu_swim`` frames serially and on an embedded
``LocalCluster`` and returns both wall times, how the frames were split over the workers,
the per-frame render and simulation times and the bytes every frame moves (its geometry
file in, its EXR + PNG out).  :func:`model` predicts the wall time of a long sequence on W
workers from them:

    T(W) = t_start + max(N t_sim,  ceil(N / W) (t_frame + t_io)) + t_frame

* ``t_start``: cluster start, scene load and first-frame kernel compilation on a worker
  (paid once, in parallel on every worker);
* ``N t_sim``: the client steps the simulation sequentially (frames are submitted as they
  are stepped, so stepping and rendering overlap: the slower of the two bounds T);
  ``t_sim`` is measured with nothing else running (on a cluster the client has its own
  cores); beside two workers on this 2-core machine it is measured too, for comparison;
* ``t_frame``: steady per-frame render time of one worker (as measured here: one core
  each, two workers sharing this 2-core machine), ``t_io`` = (geometry + frame
  bytes) / bandwidth of the shared file system; Dask's scheduling cost (about 1 ms per
  task) is added to ``t_io``;
* ``+ t_frame``: the last frame rendered after the last step.

``mi-gems bench dist_animate`` runs both (``validation/bench_dist.py``).
"""
from __future__ import annotations

import math
import os
import shutil
import statistics
import tempfile
import time

__all__ = ["measure", "model"]


def _simulate_only(frames, out, anim, spp, size) -> tuple[float, float]:
    """Seconds per frame the client spends stepping and writing geometry (nothing else
    running), and then the warm render time per frame of those geometries in this process
    (all its threads): the steady serial cost of a frame is their sum."""
    import statistics as st
    from ..render import render
    from ..sim.sequence import prepare
    from .animate import GeometryRecorder, apply_geometry, geometry_path
    path, seq, todo, overrides, _ = prepare("nalu_swim.xml", frames, 24, out, anim, spp, size)
    rec = GeometryRecorder(seq.params)
    t0 = time.perf_counter()
    for f in todo:
        seq.advance_to(f)
        seq.apply()
        rec.write(geometry_path(out, f))
    sim = (time.perf_counter() - t0) / len(todo)
    times = []
    for f in todo:
        t0 = time.perf_counter()
        apply_geometry(seq.params, geometry_path(out, f))
        render(seq.scene, spp=spp, seed=f)
        times.append(time.perf_counter() - t0)
    return sim, st.median(times[1:] or times)


def measure(frames: int = 8, workers: int = 2, size=(128, 128), spp: int = 8,
            anim: str | None = None) -> dict:
    """Serial and ``workers``-worker wall times of ``frames`` nalu_swim frames, and what
    the model needs (see the module docstring)."""
    from ..sim.sequence import animate
    from .animate import animate as animate_dask
    from .cluster import connect
    root = tempfile.mkdtemp(prefix="mi_gems_dist_")
    kw = dict(anim=anim, spp=spp, size=size, progress=False)
    try:
        t0 = time.perf_counter()
        animate("nalu_swim.xml", frames, 24, os.path.join(root, "serial"), **kw)
        serial_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        with connect(workers) as c:
            start_s = time.perf_counter() - t0
            s = animate_dask("nalu_swim.xml", frames, 24, os.path.join(root, "dask"),
                             client=c, **kw)
            dask_s = time.perf_counter() - t0
        sim_s, render_serial = _simulate_only(frames, os.path.join(root, "sim"), anim, spp, size)
    finally:
        shutil.rmtree(root, ignore_errors=True)
    tasks = s["tasks"]
    by_pid: dict = {}
    for t in tasks:
        by_pid.setdefault(t["pid"], []).append(t)
    firsts = {min(ts, key=lambda t: t["frame"])["frame"] for ts in by_pid.values()}
    steady = [t["render_s"] for t in tasks if t["frame"] not in firsts] or \
             [t["render_s"] for t in tasks]
    first = [t["render_s"] + t["load_s"] for t in tasks if t["frame"] in firsts]
    serial_frame = sim_s + render_serial
    worker_frame = statistics.median(steady)
    return {"frames": frames, "workers": workers, "size": list(size), "spp": spp,
            "serial_wall_s": serial_s, "dask_wall_s": dask_s, "speedup": serial_s / dask_s,
            "cluster_start_s": start_s,
            "frames_per_worker": sorted(len(v) for v in by_pid.values()),
            "serial_s_per_frame_steady": serial_frame,
            "serial_render_s_per_frame_steady": render_serial,
            "render_s_per_frame_steady": worker_frame,
            "steady_throughput_ratio": workers * serial_frame / worker_frame,
            "first_frame_s": statistics.median(first),
            "simulate_s_per_frame": sim_s,
            "simulate_s_per_frame_beside_workers": s["simulate_s"] / max(1, s["rendered"]),
            "geometry_bytes_per_frame": statistics.median(t["geometry_bytes"] for t in tasks),
            "frame_bytes_per_frame": statistics.median(t["frame_bytes"] for t in tasks),
            "cpu_cores": os.cpu_count()}


def model(m: dict, n_frames: int = 1000, workers=(16, 64), bandwidth: float = 100e6,
          start_s: float = 10.0, task_overhead_s: float = 1e-3) -> dict:
    """Predicted wall time of ``n_frames`` on each worker count (see the module docstring);
    ``bandwidth`` in bytes/s of the shared file system per worker (100 MB/s: 1 GbE),
    ``start_s``: cluster start (workers spawned in parallel)."""
    t_frame = m["render_s_per_frame_steady"]
    t_io = (m["geometry_bytes_per_frame"] + m["frame_bytes_per_frame"]) / bandwidth \
        + task_overhead_s
    t_sim = m["simulate_s_per_frame"]
    t_first = start_s + max(0.0, m["first_frame_s"] - t_frame)      # start + load + compile
    out = {"n_frames": n_frames, "bandwidth_bytes_s": bandwidth, "t_frame_s": t_frame,
           "t_io_s": t_io, "t_sim_s": t_sim, "t_start_s": t_first,
           "serial_s": n_frames * (t_frame + t_sim)}
    for w in workers:
        render = math.ceil(n_frames / w) * (t_frame + t_io)
        total = t_first + max(n_frames * t_sim, render) + t_frame
        out[f"workers_{w}"] = {"wall_s": total, "speedup": out["serial_s"] / total,
                               "bound": "simulation (client)" if n_frames * t_sim > render
                               else "rendering", "efficiency": out["serial_s"] / total / w}
    return out
