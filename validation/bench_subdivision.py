"""Benchmark ``subdivision_retessellate``: re-tessellating a ~1,000-face control mesh
(the arm, 16 segments, 4 rings per span: 848 quads) for the timbury_arm camera at
960x672, max_error_px = 1, after the control points moved.  Target: <= 100 ms.

``retessellate_s`` is the wall-clock median; ``retessellate_cpu_s`` the median CPU time of
this process (``time.process_time``), the steadier figure on a loaded machine (it counts
every thread of the process, so BLAS threads add to it rather than hide in it)."""
from __future__ import annotations

import time

import numpy as np

from mi_gems.bench import benchmark


@benchmark("subdivision_retessellate")
def bench(quick: bool = False) -> dict:
    from mi_gems.geometry.models import arm
    from mi_gems.geometry.surface import Surface
    from mi_gems.geometry.tessellate import tessellate
    from mi_gems.geometry.screen import ScreenCamera
    m = arm(16, 4)
    t0 = time.perf_counter()
    s = Surface(m.points.shape[0], m.face_sizes, m.face_verts, face_uvs=m.face_uvs, depth=6)
    build = time.perf_counter() - t0
    cam = ScreenCamera.look_at([0.40, -1.05, 0.30], [0.36, 0, 0.10], [0, 0, 1], 42, 960, 672)
    ts, cs = [], []
    T = None
    for k in range(3 if quick else 9):
        t0, c0 = time.perf_counter(), time.process_time()
        T = tessellate(s, s.frame(m.points * (1 + 1e-3 * k)), cam, max_error_px=1.0)
        ts.append(time.perf_counter() - t0)
        cs.append(time.process_time() - c0)
    med = float(np.median(ts[1:]))
    cpu = float(np.median(cs[1:]))
    return {"control_faces": m.n_faces, "triangles": int(T.triangles.shape[0]),
            "max_edge_error_px": T.stats.get("verified_max_error_px"),
            "verify_passes": T.stats.get("verify_passes"),
            "topology_build_s": build, "retessellate_s": med, "retessellate_cpu_s": cpu,
            "target_s": 0.1, "met": med <= 0.1, "met_cpu": cpu <= 0.1}
