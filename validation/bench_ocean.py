"""Clear Sailing's ocean: per-frame cost of the `gerstner` shape.

* ``update_ms``: setting ``time`` through ``mi.traverse`` on the shape alone (vertices and
  analytic normals of the 150^2 grid, bbox) -- the issue's target is <= 10 ms;
* ``scene_update_ms`` / ``bvh_rebuild_ms``: the same through the scene's parameters, which
  adds the acceleration-structure rebuild (reported apart);
* ``kernels_compiled_over_frames``: JIT kernels compiled over N animated frames (time
  update + a small render each) after the first -- the target is 0;
* ``projected_grid_ms``: recomputing Johanson's projected grid for a moved camera;
* ``height_at_ms``: the floating-body query (64 points, 12 fixed-point iterations);
* ``foam_step_ms``: one step of the foam law on the default 256^2 patch (45 waves);
* ``realtime_maps_ms``: rebuilding ``ocean_water``'s realtime reflection maps (the 2-D copy
  of the ship, path traced, and its depth map from the sun), what a moving boat costs
  per frame.

The update figures are taken with foam off and traced reflections (the shape alone).
"""
from __future__ import annotations

import time

import numpy as np

from mi_gems.bench import benchmark


def _median_ms(fn, n):
    import drjit as dr
    ts = []
    for i in range(n):
        t0 = time.perf_counter()
        fn(i)
        dr.sync_thread()
        ts.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(ts))


@benchmark("ocean_gerstner_update")
def bench_gerstner(quick: bool = False) -> dict:
    import drjit as dr
    import mitsuba as mi
    from mi_gems.paths import SCENES_DIR
    from mi_gems.render import kernel_stats
    from mi_gems.ocean.waves import height_at

    frames = 20 if quick else 100
    scene = mi.load_file(str(SCENES_DIR / "clear_sailing.xml"), width=32, height=18, spp=1,
                         resolution=150, foam="false", reflection="traced", fog="false")
    ocean = [s for s in scene.shapes() if s.id() == "ocean"][0]
    sp = mi.traverse(scene)
    op = mi.traverse(ocean)

    def shape_update(i):
        op["time"] = 20.0 + 0.04 * i
        op.update()

    def scene_update(i):
        sp["ocean.time"] = 30.0 + 0.04 * i
        sp.update()

    shape_update(0)                                   # warm: first frame compiles
    scene_update(0)
    upd = _median_ms(shape_update, 10 if quick else 30)
    scn = _median_ms(scene_update, 5 if quick else 15)

    mi.render(scene, spp=1)                           # warm the render kernel
    with kernel_stats() as ks:
        for i in range(frames):
            sp["ocean.time"] = 40.0 + i / 30.0
            sp.update()
            mi.render(scene, spp=1)
        dr.sync_thread()

    sensor = scene.sensors()[0]
    sparams = mi.traverse(sensor)
    T = mi.ScalarTransform4f

    def move(i):
        sparams["to_world"] = T().look_at(origin=[0.1 * i, -20, 5], target=[0, 40, 0],
                                          up=[0, 0, 1])
        sparams.update()
        ocean.set_camera(sensor)
    grid_ms = _median_ms(move, 5 if quick else 20)

    waves = ocean.waves
    rng = np.random.default_rng(0)
    px, py = rng.uniform(-5, 5, 64), rng.uniform(-5, 5, 64)
    height_at(waves, px, py, 1.0)
    h_ms = _median_ms(lambda i: height_at(waves, px, py, 1.0 + i * 0.03), 10 if quick else 50)

    from mi_gems.ocean.foam import FoamField
    ff = FoamField(waves)
    ff.step(1.0)
    foam_ms = _median_ms(lambda i: ff.step(1.0 + i / 15.0), 5 if quick else 20)
    rt = mi.load_file(str(SCENES_DIR / "clear_sailing.xml"), width=32, height=18, spp=1,
                      foam="false", fog="false")
    sea = [s for s in rt.shapes() if s.id() == "ocean"][0]
    bsdf = sea.bsdf()
    bsdf.refresh_maps(sea, force=True)
    maps_ms = _median_ms(lambda i: bsdf.refresh_maps(sea, force=True), 3 if quick else 10)

    return {"resolution": 150, "waves": len(waves), "update_ms": upd,
            "foam_step_ms_256x256": foam_ms, "realtime_maps_ms": maps_ms,
            "update_target_ms": 10.0, "update_ok": upd <= 10.0,
            "scene_update_ms": scn, "bvh_rebuild_ms": max(scn - upd, 0.0),
            "frames": frames, "kernels_compiled_over_frames": ks.compiled,
            "kernels_launched_over_frames": ks.launched,
            "projected_grid_ms": grid_ms, "height_at_ms_64_points": h_ms}
