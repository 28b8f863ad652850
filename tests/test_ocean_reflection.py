"""The boat's reflections in ocean_water (mi_gems.ocean.reflection): the sun's depth map,
the 2-D copy against the traced mirror, stale maps, no recompilation as the boat moves."""
import math

import numpy as np
import pytest

import mi_gems  # noqa: F401
import drjit as dr
import mitsuba as mi

from mi_gems.ocean import reflection as Rf

T = mi.ScalarTransform4f


def test_sun_depth_map_agrees_with_shadow_rays():
    box = mi.load_dict({"type": "cube", "to_world": T().translate([6, 30, 1.2]) @ T().scale([2, 6, 2])})
    sc = Rf.occluder_scene(box)
    s = np.array([0.12, 0.99, 0.49])
    s /= np.linalg.norm(s)
    sm = Rf.SunShadowMap(256)
    sm.build(sc, s, 0.0)
    rng = np.random.default_rng(1)
    P = np.stack([rng.uniform(0, 12, 4000), rng.uniform(0, 40, 4000), rng.uniform(-1, 1, 4000)], 1)
    p = mi.Point3f(*[mi.Float(P[:, k]) for k in range(3)])
    vis = np.array(sm.visibility_dr(p))
    hit = np.array(sc.ray_test(mi.Ray3f(p, mi.Vector3f(*[float(c) for c in s]))))
    inside_box = (np.abs(P[:, 0] - 6) < 2) & (np.abs(P[:, 1] - 30) < 6) & (P[:, 2] > -0.8)
    ok = ~inside_box
    assert np.mean((vis[ok] > 0.5) == ~hit[ok]) > 0.99
    assert hit[ok].mean() > 0.05                       # the sample sees the shadow


def _scene(reflection, occlusion=True, wind=None, ship_z=0.0, spp=4, size=(40, 24)):
    sg = {"type": "shapegroup", "hull": {
        "type": "cube", "to_world": T().translate([0, 0, 1.0]) @ T().scale([2, 5, 1.5]),
        "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.7, 0.2, 0.1]}}}}
    sea = {"type": "gerstner", "resolution": 64, "tessellation": "projected",
           "max_distance": 3000.0, "sensor": {"type": "ref", "id": "camera"},
           "bsdf": {"type": "ocean_water", "fresnel": "exact", "upwelling": 0.0,
                    "reflection": reflection, "occlusion": occlusion,
                    "occluder": {"type": "ref", "id": "ship"},
                    "occluder_geometry": {"type": "ref", "id": "ship_geometry"},
                    "environment": {"type": "ref", "id": "sky"}}}
    if wind is None:                                 # a flat, smooth sea: an exact mirror
        sea.update({"amplitude_ratio": 0.0, "antialias": False})
    else:
        sea["wind_speed"] = wind
    return mi.load_dict({
        "type": "scene", "integrator": {"type": "path", "max_depth": 4},
        "camera": {"type": "perspective", "id": "camera", "fov": 40.0, "far_clip": 1e4,
                   "to_world": T().look_at([0, -30, 4], [0, 0, 1.5], [0, 0, 1]),
                   "sampler": {"type": "independent", "sample_count": spp},
                   "film": {"type": "hdrfilm", "width": size[0], "height": size[1],
                            "rfilter": {"type": "box"}}},
        "sky": {"type": "sunsky", "id": "sky", "sun_direction": [0.3, -0.5, 0.6], "sun_scale": 0.0},
        "ship_geometry": {**sg, "id": "ship_geometry"},
        "ship": {"type": "instance", "id": "ship", "shapegroup": {"type": "ref", "id": "ship_geometry"},
                 "to_world": T().translate([0, 0, ship_z])},
        "ocean": sea})


def _reflection_rows(img):
    """The lower half of the image: the sea with the ship's reflection."""
    return img[img.shape[0] // 2 + 2:, :, :3]


def test_two_d_copy_is_the_mirror_of_a_flat_sea():
    """On a flat, smooth sea the 2-D copy seen along the reflected rays is the planar
    reflection: realtime matches the traced mirror, and without occlusion it does not."""
    from mi_gems import metrics
    ref = _reflection_rows(np.array(mi.render(_scene("traced"), spp=64)))
    rt = _reflection_rows(np.array(mi.render(_scene("realtime"), spp=64)))
    naive = _reflection_rows(np.array(mi.render(_scene("realtime", occlusion=False), spp=64)))
    e_rt, e_naive = metrics.relmse(rt, ref), metrics.relmse(naive, ref)
    assert e_rt < 0.02, e_rt
    assert e_naive > 10 * e_rt, (e_rt, e_naive)


def test_moving_ship_recompiles_nothing_and_the_maps_follow():
    import gc
    gc.collect()        # scenes of earlier tests still alive would be recorded in the calls
    scene = _scene("realtime", wind=6.0)
    params = mi.traverse(scene)
    bsdf = [s for s in scene.shapes() if s.id() == "ocean"][0].bsdf()
    frames = []
    for i in range(5):
        params["ship.to_world"] = T().translate([0.05 * i, 0.0, 0.02 * i])
        params["ocean.time"] = 1.0 + 0.1 * i
        with dr.scoped_set_flag(dr.JitFlag.KernelHistory):
            dr.kernel_history_clear()
            params.update()
            mi.render(scene, spp=1)
            dr.sync_thread()
            hist = dr.kernel_history()
        # kernels not in memory yet, but for the one-element kernel in which Mitsuba itself
        # uploads the new transform written through mi.traverse (its literals change)
        frames.append([k["operation_count"] for k in hist if k["type"] == dr.KernelType.JIT
                       and (not k["cache_hit"] or k["cache_disk"]) and k["size"] > 1])
    assert all(f == [] for f in frames[2:]), frames
    # the ship alone moves (the sea is not touched): the maps follow it at the update
    centre = bsdf._maps["billboard"].frame[0].copy()
    params["ship.to_world"] = T().translate([3.0, 0.0, 0.0])
    params.update()
    assert bsdf._maps["billboard"].frame[0][0] == pytest.approx(centre[0] + 3.0 - 0.2, abs=1e-3)
    assert np.all(np.isfinite(np.array(mi.render(scene, spp=1))))


def test_realtime_needs_its_objects():
    from mi_gems.params import ParamError
    with pytest.raises((ParamError, RuntimeError), match="needs the sky"):
        mi.load_dict({"type": "ocean_water", "reflection": "realtime"})
    with pytest.raises((ParamError, RuntimeError), match="occluder_geometry"):
        sg = mi.load_dict({"type": "shapegroup", "a": {"type": "cube"}})
        inst = mi.load_dict({"type": "instance", "shapegroup": sg})
        mi.load_dict({"type": "ocean_water", "reflection": "realtime", "occluder": inst,
                      "environment": {"type": "constant"}})
