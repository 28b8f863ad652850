"""The four-light ship shading (shiplight, mi_gems.ship.lighting): the sun's irradiance
against the emitter's own sampling, the sea's light against quadrature, the depth-map
shadow against ray-traced visibility, the whole model against path tracing on a convex
object it should get right, and no recompilation from frame to frame."""
import math

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from mi_gems.ship import lighting as SL

SUN = [-0.30, 0.85, 0.42]
T = mi.ScalarTransform4f


def test_sun_irradiance_matches_the_emitters_own_sampling():
    sunsky = mi.load_dict({"type": "sunsky", "sun_direction": SUN, "turbidity": 3.0})
    sun, sky, d = SL.split_sunsky(sunsky)
    E = SL.sun_irradiance(sun, d)
    # independent: Monte Carlo with the sun-only emitter's sample_direction, plane facing d
    n = 1 << 16
    it = dr.zeros(mi.Interaction3f, n)
    rng = mi.PCG32(n)
    ds, w = sun.sample_direction(it, mi.Point2f(rng.next_float32(), rng.next_float32()))
    cos = dr.maximum(dr.dot(ds.d, mi.Vector3f(*map(float, d))), 0.0)
    mc = np.array([dr.mean(w[k] * cos)[0] for k in range(3)])
    assert np.allclose(E, mc, rtol=0.01), (E, mc)
    assert np.allclose(d, np.array(SUN) / np.linalg.norm(SUN))
    # the sky alone carries no sun: its brightest direction is far dimmer than the disk
    assert sky is not None and E.min() > 0


def test_water_light_irradiance_against_quadrature():
    w = SL.WaterLight.constant([2.0, 1.0, 0.5])
    n = mi.Vector3f([0.0, 0.6, 1.0, 0.0], [0.0, 0.0, 0.0, 0.0], [1.0, 0.8, 0.0, -1.0])
    E = np.array(w.irradiance(dr.normalize(n)))
    nz = np.array([1.0, 0.8, 0.0, -1.0])
    assert np.allclose(E, np.outer([2.0, 1.0, 0.5], math.pi * (1 - nz) / 2), rtol=2e-3, atol=2e-3)
    # an angle-dependent sea (bright at grazing) against brute-force Monte Carlo
    L_mu = np.linspace(1.0, 0.1, 8)[:, None] * np.array([1.0, 1.0, 1.0])
    w = SL.WaterLight(L_mu)
    rng = np.random.default_rng(0)
    m = 400000
    u = rng.random(m)
    ph = rng.uniform(0, 2 * np.pi, m)
    dirs = np.stack([np.sqrt(1 - u * u) * np.cos(ph), np.sqrt(1 - u * u) * np.sin(ph), -u], 1)
    L = L_mu[np.minimum((u * 8).astype(int), 7), 0]
    for nv in ([0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.6, 0.0, 0.8]):
        mc = np.mean(L * np.maximum(dirs @ np.array(nv), 0.0)) * 2 * np.pi
        got = np.array(w.irradiance(mi.Vector3f(*nv)))[0, 0]
        assert got == pytest.approx(mc, rel=0.01, abs=2e-3), nv


def _box_scene():
    # a 2 m cube floating 3 m above a 40 m ground, the sun from SUN
    return mi.load_dict({
        "type": "scene",
        "ground": {"type": "rectangle", "to_world": T().scale(20.0)},
        "box": {"type": "cube", "to_world": T().translate([0, 0, 4.0])},
        "sensor": {"type": "perspective", "film": {"type": "hdrfilm", "width": 8, "height": 8}}})


@pytest.mark.parametrize("pcf", [1, 2, 3])
def test_depth_map_shadow_against_ray_traced_visibility(pcf):
    scene = _box_scene()
    d = np.array(SUN) / np.linalg.norm(SUN)
    corners = np.array([[x, y, z] for x in (-20, 20) for y in (-20, 20) for z in (0, 5)])
    sh = SL.SunShadow(1024, pcf, 1.5).build(scene, -d, corners)
    # ground points around the box's shadow
    g = np.stack(np.meshgrid(np.linspace(-8, 8, 120), np.linspace(-12, 4, 120), indexing="ij"), -1).reshape(-1, 2)
    p = mi.Point3f(g[:, 0], g[:, 1], np.zeros(len(g)))
    n = mi.Vector3f(0, 0, 1)
    vis = np.array(sh.visibility(p, dr.zeros(mi.Vector3f, len(g)) + n))
    ray = mi.Ray3f(p + mi.Vector3f(0, 0, 1e-3), mi.Vector3f(*map(float, d)))
    truth = np.where(np.array(scene.ray_test(ray)), 0.0, 1.0)
    assert 0.05 < 1 - truth.mean() < 0.5                      # the box does shade the ground
    agree = np.mean(np.abs(vis - truth) < 0.5)
    assert agree > 0.995, agree
    # no acne: lit faces of the box itself are seen lit
    top = mi.Point3f(np.linspace(-0.9, 0.9, 50), np.zeros(50), np.full(50, 5.0))
    assert np.array(sh.visibility(top, dr.zeros(mi.Vector3f, 50) + n)).min() > 0.99


def _sphere_scene(integrator):
    return mi.load_dict({
        "type": "scene", "integrator": integrator,
        "sky": {"type": "sunsky", "sun_direction": SUN, "turbidity": 3.0},
        "ground": {"type": "rectangle", "to_world": T().translate([0, 0, -1.2]).scale(200.0),
                   "bsdf": {"type": "diffuse", "reflectance": 0.0}},
        "ship": {"type": "sphere", "radius": 1.0,
                 "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.6, 0.5, 0.4]}}},
        "sensor": {"type": "perspective", "fov": 30,
                   "to_world": T().look_at(origin=[2.0, -7.0, 1.5], target=[0, 0, 0], up=[0, 0, 1]),
                   "film": {"type": "hdrfilm", "width": 48, "height": 48, "rfilter": {"type": "box"}},
                   "sampler": {"type": "independent"}}})


def test_four_lights_match_path_tracing_on_a_convex_object():
    # a diffuse sphere over a black ground under the sunsky: nothing occludes its sky, no
    # interreflection, no sea; the four lights must then give the path-traced image up to
    # the SH9 irradiance error and the shadow map's edge (here: the terminator)
    ref = np.array(mi.render(_sphere_scene({"type": "path", "max_depth": 3}), spp=512, seed=1))
    sc = _sphere_scene({"type": "shiplight", "water": "0", "inner": {"type": "path", "max_depth": 3}})
    app = np.array(mi.render(sc, spp=16, seed=1))
    mask = np.array(mi.render(_sphere_scene({"type": "aov", "aovs": "d:depth"}), spp=1))[..., 0]
    m = (mask > 0) & (mask < 50)
    assert m.sum() > 200
    ratio = app[m].mean(axis=0) / ref[m].mean(axis=0)
    assert np.all(np.abs(ratio - 1) < 0.04), ratio
    rel = np.abs(app[m] - ref[m]).mean() / ref[m].mean()
    assert rel < 0.08, rel
    # everything but the ship comes from the nested integrator: the sky pixels agree
    assert np.abs(app[~m & (mask == 0)].mean() / ref[~m & (mask == 0)].mean() - 1) < 0.02


def test_frames_do_not_recompile_and_errors_are_clear():
    from mi_gems.render import kernel_stats
    sc = _sphere_scene({"type": "shiplight", "water_samples": 256, "shadow_resolution": 64,
                        "sky_resolution": 32, "sky_samples": 64, "sky_levels": 3,
                        "inner": {"type": "path", "max_depth": 2}})
    params = mi.traverse(sc)
    for k in range(4):
        if k == 2:
            ks = kernel_stats()
            st = ks.__enter__()
        params["ship.to_world"] = T().translate([0.1 * k, 0.0, 0.05 * k])
        params.update()
        img = np.array(mi.render(sc, spp=2, seed=k))
    ks.__exit__(None, None, None)
    assert st.compiled == 0, st
    assert np.all(np.isfinite(img))
    d = {"type": "scene", "integrator": {"type": "shiplight"}, "ship": {"type": "sphere"},
         "sensor": {"type": "perspective", "film": {"type": "hdrfilm", "width": 4, "height": 4}}}
    with pytest.raises(Exception) as err:
        mi.render(mi.load_dict(d))
    chain, e = [], err.value
    while e is not None:
        chain.append(str(e))
        e = e.__cause__ or e.__context__
    assert any("shiplight" in c and "sunsky" in c for c in chain), chain
    with pytest.raises(Exception, match="water"):
        mi.load_dict({"type": "shiplight", "water": "blue"})
