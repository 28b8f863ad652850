"""The `osm` emitter and the `osm_path` integrator: maps against ray-traced fibre shadows,
rebuilds, the error under another integrator, moving non-hair geometry, and the ray-traced
reference against Mitsuba's own `path`."""
import gc
import re

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from mi_gems.hair.curvefile import write_curves
from mi_gems.params import ParamError


@pytest.fixture(scope="module")
def tuft(tmp_path_factory):
    rng = np.random.default_rng(1)
    strands = []
    for i in range(400):
        x, z = rng.uniform(-0.25, 0.25, 2)
        ys = np.linspace(0.6, 0.15, 6)
        strands.append(np.stack([x + 0.03 * np.sin(ys * 9 + i), ys, z + 0.03 * np.cos(ys * 7 + i)], 1))
    path = tmp_path_factory.mktemp("osm") / "tuft.txt"
    write_curves(path, strands, 0.002)      # thin against the map texels (Poisson regime)
    return str(path)


SPOT = {"type": "spot", "cutoff_angle": 35.0, "intensity": 10.0,
        "to_world": mi.ScalarTransform4f().look_at([0.5, 1.5, 0.5], [0, 0.3, 0], [0, 1, 0])}


def scene_dict(light, hair, integrator="osm_path", res=32, spp=8, max_depth=2, floor=True):
    d = {"type": "scene", "integrator": {"type": integrator, "max_depth": max_depth},
         "sensor": {"type": "perspective", "fov": 40,
                    "to_world": mi.ScalarTransform4f().look_at([0, 0.5, 2.2], [0, 0.3, 0], [0, 1, 0]),
                    "film": {"type": "hdrfilm", "width": res, "height": res},
                    "sampler": {"type": "independent", "sample_count": spp}},
         "light": light}
    if hair:
        d["hair"] = {"type": "linearcurve", "filename": hair, "bsdf": {"type": "hair"}}
    if floor:
        d["floor"] = {"type": "rectangle", "bsdf": {"type": "diffuse"},
                      "to_world": mi.ScalarTransform4f().rotate([1, 0, 0], -90)}
    return d


def test_osm_path_matches_path_without_hair():
    """Independent check of the integrator: no hair -> same estimator as Mitsuba's path."""
    d = scene_dict({"type": "osm", "l": dict(SPOT)}, None, spp=64, max_depth=4)
    d["ball"] = {"type": "sphere", "radius": 0.15, "center": [0, 0.3, 0], "bsdf": {"type": "diffuse"}}
    sc = mi.load_dict(d)
    a = np.array(mi.render(sc, seed=1))
    assert sc.emitters()[0].maps is None and sc.emitters()[0].builds == 0   # nothing to build
    d["integrator"] = {"type": "path", "max_depth": 4}
    d["light"] = dict(SPOT)
    b = np.array(mi.render(mi.load_dict(d), seed=2))
    assert abs(a.mean() - b.mean()) < 0.03 * b.mean()
    assert np.abs(a - b).mean() < 0.1 * b.mean()


def test_osm_emitter_against_ray_traced_fibre_shadows(tuft):
    """The osm render of the lit tuft against reference A (ray-traced fibre occlusion)."""
    from mi_gems import metrics
    ref = np.array(mi.render(mi.load_dict(scene_dict(dict(SPOT), tuft, spp=32)), seed=3))
    s = mi.load_dict(scene_dict({"type": "osm", "resolution": 128, "l": dict(SPOT)}, tuft, spp=32))
    img = np.array(mi.render(s, seed=3))
    em = s.emitters()[0]
    assert em.builds == 1 and np.all(np.isfinite(img))
    assert abs(img.mean() - ref.mean()) < 0.05 * ref.mean()
    assert metrics.flip(img, ref)[0] < 0.12
    # kappa = 0: the hair casts no shadow at all, so the image gets brighter
    params = mi.traverse(s)
    params["light.kappa"] = 0.0
    params.update()
    bright = np.array(mi.render(s, seed=3))
    assert bright.mean() > 1.1 * img.mean()
    assert em.builds == 1                              # kappa needs no rebuild
    with pytest.raises(ParamError, match="kappa"):
        params["light.kappa"] = -1.0
        params.update()


def test_maps_rebuild_when_hair_or_light_change(tuft):
    s = mi.load_dict(scene_dict({"type": "osm", "resolution": 64, "slices": 8, "l": dict(SPOT)},
                                tuft, spp=2, res=16))
    em = s.emitters()[0]
    mi.render(s)
    mi.render(s)
    assert em.builds == 1
    before = em.maps.numpy_maps().copy()
    params = mi.traverse(s)
    cp = np.array(params["hair.control_points"]).reshape(-1, 4)
    cp[:, 0] += 0.05                                   # the hair moves
    params["hair.control_points"] = mi.Float(cp.ravel())
    params.update()
    mi.render(s)
    assert em.builds == 2
    assert not np.allclose(em.maps.numpy_maps(), before)
    params["light.emitter.to_world"] = mi.ScalarTransform4f().look_at([-0.5, 1.5, 0.5], [0, 0.3, 0], [0, 1, 0])
    params.update()
    mi.render(s)
    assert em.builds == 3


def test_no_strands_in_the_cone(tuft):
    """A spot lighting the floor beside the tuft, no strand in its cone: the maps change
    nothing.  The lit floor renders exactly as with ray-traced shadows (same seed, so the
    same samples), even with an extinction of 1000."""
    beside = dict(SPOT, cutoff_angle=10.0,
                  to_world=mi.ScalarTransform4f().look_at([0.5, 1.0, 0.5], [0.5, 0.0, 0.5], [0, 0, 1]))

    def img(shadows, kappa=1.0):
        d = scene_dict({"type": "osm", "resolution": 32, "kappa": kappa, "l": dict(beside)}, tuft, spp=8)
        d["integrator"]["shadows"] = shadows
        s = mi.load_dict(d)
        out = np.array(mi.render(s, seed=0))
        return out, s.emitters()[0]

    rays, _ = img("rays")
    maps, em = img("maps")
    dense, _ = img("maps", kappa=1000.0)
    assert em.builds == 1 and not em.maps.empty          # the hair is there, mapped
    lit = rays.max(-1) > 0.05
    assert lit.sum() > 20                                 # the lit floor is in view
    np.testing.assert_allclose(maps, rays, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(dense, rays, rtol=1e-5, atol=1e-6)


def test_directional_and_point_nested(tuft):
    for light in ({"type": "directional", "direction": [-0.3, -1.0, -0.2], "irradiance": 2.0},
                  {"type": "point", "position": [0.3, 1.2, 0.6], "intensity": 3.0}):
        ref = np.array(mi.render(mi.load_dict(scene_dict(dict(light), tuft, spp=16)), seed=1))
        img = np.array(mi.render(mi.load_dict(scene_dict({"type": "osm", "resolution": 128,
                                                          "l": dict(light)}, tuft, spp=16)), seed=1))
        assert np.all(np.isfinite(img))
        assert abs(img.mean() - ref.mean()) < 0.06 * ref.mean(), light["type"]


def test_emitter_bad_parameters(tuft):
    for extra, name in (({"slices": 0}, "slices"), ({"layout": "x"}, "layout"),
                        ({"kappa": -2.0}, "kappa"), ({"lod": 2.0}, "lod"),
                        ({"resolution": 1}, "resolution"), ({"bogus": 1}, "bogus")):
        with pytest.raises(Exception, match=name):
            mi.load_dict(scene_dict(dict({"type": "osm", "l": dict(SPOT)}, **extra), tuft))
    with pytest.raises(Exception, match="nested emitter"):
        mi.load_dict(scene_dict({"type": "osm"}, tuft))
    with pytest.raises(Exception, match="not a spot"):
        mi.load_dict(scene_dict({"type": "osm", "l": {"type": "constant"}}, tuft))
    s = mi.load_dict(scene_dict({"type": "osm", "hair": "nope", "l": dict(SPOT)}, tuft, res=8, spp=1))
    with pytest.raises(Exception) as err:
        mi.render(s)
    chain, e = [], err.value
    while e is not None:
        chain.append(str(e))
        e = e.__cause__ or e.__context__
    assert any("'hair' names no shape" in m and "nope" in m for m in chain)


def test_animated_hair_compiles_no_new_kernels(tuft):
    """Frame after frame (hair moving, maps rebuilt), Dr.Jit reuses the same kernels."""
    from mi_gems.render import kernel_stats
    s = mi.load_dict(scene_dict({"type": "osm", "resolution": 32, "slices": 4, "layout": "deep",
                                 "l": dict(SPOT)}, tuft, spp=1, res=8))
    params = mi.traverse(s)
    cp0 = mi.Float(params["hair.control_points"])
    is_x = dr.arange(mi.UInt32, dr.width(cp0)) % 4 == 0

    def frame(i):
        # the hair moves as a simulator would push it: a Dr.Jit array computed per frame
        # (numpy uploads map host memory of arbitrary alignment, a kernel variant of its own)
        params["hair.control_points"] = cp0 + dr.select(is_x, dr.opaque(mi.Float, 0.01 * i), 0.0)
        params.update()
        return np.array(mi.render(s, seed=i))

    # Warm-up: on a cold kernel cache (full suite, fresh ~/.drjit) one more kernel variant
    # was seen compiling at frame 2 -- the same effect the curve updater of
    # mi_gems.sim shows at its first one or two updates; from then on nothing compiles.
    for i in range(4):
        frame(i)
    with kernel_stats() as ks:
        img = frame(4)
        frame(5)
        frame(6)
    assert s.emitters()[0].builds == 7
    assert ks.launched > 0 and ks.compiled == 0, ks.as_dict()
    assert np.all(np.isfinite(img))


def test_point_light_inside_the_hair_renders_sensibly(tuft):
    """Light inside the tuft (cube map): finite, between the ray-traced shadows and no hair
    shadow at all.  Fibres near a point light are wide against the texels, where the
    Poisson model under-shadows (documented in mi_gems.hair.osm)."""
    light = {"type": "point", "position": [0.0, 0.4, 0.0], "intensity": 0.5}
    ref = np.array(mi.render(mi.load_dict(scene_dict(dict(light), tuft, spp=16)), seed=1))
    s = mi.load_dict(scene_dict({"type": "osm", "resolution": 64, "l": dict(light)}, tuft, spp=16))
    img = np.array(mi.render(s, seed=1))
    assert s.emitters()[0].maps.proj.kind == "cube"
    params = mi.traverse(s)
    params["light.kappa"] = 0.0
    params.update()
    unshadowed = np.array(mi.render(s, seed=1))
    assert np.all(np.isfinite(img))
    assert ref.mean() * 0.97 < img.mean() < unshadowed.mean()


def test_same_seed_isolates_the_shadow_term(tmp_path):
    """The validation case's noise-free measure: with the same seed, ``hair_shadows=maps``
    and ``rays`` draw the same shading samples, so where the hair casts no shadow (straight
    strands side by side facing the light, their shadows beyond the floor) the two renders
    agree far more closely than two seeds of the ray-traced render: only T differs."""
    path = tmp_path / "one.txt"
    ys = np.linspace(0.55, 0.2, 8)
    write_curves(path, [np.stack([np.full_like(ys, x), ys, np.zeros_like(ys)], 1)
                        for x in (-0.2, -0.1, 0.0, 0.1, 0.2)], 0.008)     # side by side
    light = {"type": "spot", "cutoff_angle": 35.0, "intensity": 10.0,
             "to_world": mi.ScalarTransform4f().look_at([0.0, 0.4, 2.0], [0, 0.35, 0], [0, 1, 0])}

    def img(shadows, seed):
        d = scene_dict({"type": "osm", "resolution": 64, "l": dict(light)}, str(path), spp=16)
        d["integrator"]["shadows"] = shadows
        return np.array(mi.render(mi.load_dict(d), seed=seed))

    a5, a6, m5 = img("rays", 5), img("rays", 6), img("maps", 5)
    noise = np.abs(a6 - a5).mean()
    bare = np.array(mi.render(mi.load_dict(scene_dict(dict(light), None, spp=16)), seed=5))
    assert (np.abs(bare - a5).max(-1) > 1e-3).sum() > 20          # the strands are in view
    assert noise > 0 and np.all(np.isfinite(m5))
    assert np.abs(m5 - a5).mean() < 0.05 * noise


# -- another integrator: an error, not a silent no-op ---------------------------------------
def test_osm_under_another_integrator_is_an_error(tuft):
    """Under ``path`` the maps would be ignored: the first render raises one line naming the
    plugin, the emitter and ``osm_path`` (the CLI prints it as is)."""
    from mi_gems.errors import one_line
    d = scene_dict({"type": "osm", "resolution": 32, "l": dict(SPOT)}, tuft, integrator="path",
                   spp=1, res=8)
    d["light"] = {"type": "osm", "id": "key", "resolution": 32, "l": dict(SPOT)}
    sc = mi.load_dict(d)
    msg = None
    try:
        mi.render(sc)
    except Exception as err:      # Mitsuba wraps it; one_line finds the message
        msg = one_line(err)
        del err
    assert msg is not None
    assert msg == ("osm: emitter 'key' needs the osm_path integrator "
                   "(<integrator type=\"osm_path\">): another integrator would ignore its maps")
    del sc
    gc.collect()
    # the same scene under osm_path renders, and afterwards so does any other scene
    d["integrator"] = {"type": "osm_path", "max_depth": 2}
    ok = mi.load_dict(d)
    assert np.all(np.isfinite(np.array(mi.render(ok))))
    plain = scene_dict(dict(SPOT), tuft, integrator="path", spp=1, res=8)
    assert np.array(mi.render(mi.load_dict(plain))).max() > 0


# -- non-hair geometry moving through mi.traverse ----------------------------------------------
def _with_box(tuft, x, z):
    d = scene_dict({"type": "osm", "resolution": 64, "slices": 8, "l": dict(SPOT)}, tuft, spp=4)
    d["box"] = {"type": "cube", "bsdf": {"type": "diffuse"},
                "to_world": mi.ScalarTransform4f().translate([x, 0.9, z]).scale(0.1)}
    return mi.load_dict(d, optimize=False)     # optimize=True would merge the box's mesh


def test_osm_under_another_integrator_is_an_error_at_load(tuft):
    """Through mi_gems.render.load_scene (mi-gems render / validate / bench) the same line
    comes at load, before anything is rendered; under osm_path the scene loads."""
    from mi_gems.errors import one_line
    from mi_gems.render import load_scene
    from mi_gems.shadow import ShadowMapError
    d = scene_dict({"type": "osm", "id": "key", "resolution": 32, "l": dict(SPOT)}, tuft,
                   integrator="path", spp=1, res=8)
    msg = None
    try:
        load_scene(d)
    except ShadowMapError as err:
        msg = one_line(err)
        del err
    gc.collect()
    assert msg == ("osm: emitter 'key' needs the osm_path integrator "
                   "(<integrator type=\"osm_path\">): another integrator would ignore its maps")
    # the refused scene does not break a later render of another scene under path
    plain = scene_dict(dict(SPOT), tuft, integrator="path", spp=1, res=8)
    assert np.array(mi.render(load_scene(plain))).max() > 0
    d["integrator"] = {"type": "osm_path", "max_depth": 2}
    sc = load_scene(d)
    assert np.all(np.isfinite(np.array(mi.render(sc))))


def test_moving_non_hair_geometry_moves_its_shadow(tuft):
    """The maps stand in for the hair only: a box between the spot and the floor casts a
    ray-traced shadow.  After moving it through mi.traverse the image is the one of a scene
    loaded with the box where it now is (same seed): its shadow moved with it.  Moving the
    hair rebuilds the maps but not the non-hair shadow scene."""
    s = _with_box(tuft, 0.25, 0.3)
    before = np.array(mi.render(s, seed=5))
    integ = s.integrator()
    assert integ.shadow_scenes.builds == 1
    mi.render(s, seed=5)
    assert integ.shadow_scenes.builds == 1                       # nothing moved: nothing rebuilt
    params = mi.traverse(s)
    v = np.array(params["box.vertex_positions"]).reshape(-1, 3) + [-0.6, 0.0, -0.2]
    params["box.vertex_positions"] = mi.Float(v.ravel().astype(np.float32))
    params.update()
    moved = np.array(mi.render(s, seed=5))
    fresh = np.array(mi.render(_with_box(tuft, -0.35, 0.1), seed=5))
    assert np.abs(moved - before).max() > 0.1                    # the shadow did move
    np.testing.assert_allclose(moved, fresh, rtol=1e-4, atol=1e-5)
    assert integ.shadow_scenes.builds == 2
    # the hair moves: the maps are rebuilt, the non-hair shadow scene is not
    cp = params["hair.control_points"]
    params["hair.control_points"] = cp + dr.select(dr.arange(mi.UInt32, dr.width(cp)) % 4 == 0, 0.01, 0.0)
    params.update()
    mi.render(s, seed=5)
    assert s.emitters()[0].builds == 2 and integ.shadow_scenes.builds == 2


# -- reference A is Mitsuba's path ------------------------------------------------------------
@pytest.mark.parametrize("max_depth,size,spp", [(2, 32, 128), (32, 24, 64)])
def test_ray_traced_reference_is_mitsubas_path(max_depth, size, spp):
    """``osm_path`` with ``shadows=rays`` (references A and B) against Mitsuba's own ``path``
    on the bundled scene with the spot unwrapped: the same image up to Monte Carlo noise.
    Each is rendered twice (independent seeds); with ō, t̄ the two means and o1 - o2,
    t1 - t2 the differences, E[(ō - t̄)²] = (E[(o1 - o2)²] + E[(t1 - t2)²]) / 4 + bias², so
    the ratio of the two sides is 1 for an unbiased match (per pixel, relMSE-weighted), and
    the mean brightness agrees within 4 standard errors."""
    from mi_gems.render import load_scene, render
    from mi_gems.validation.case_osm import mitsuba_path_scene
    ours = load_scene("nalu_hair_osm.xml", size=(size, size), spp=spp, hair_shadows="rays",
                      max_depth=max_depth)
    theirs = mitsuba_path_scene((size, size), spp, max_depth)
    assert theirs.integrator().class_name() == "PathIntegrator"
    assert not any(getattr(e, "is_shadow_map_emitter", False) for e in theirs.emitters())
    o1, o2 = render(ours, spp=spp, seed=1), render(ours, spp=spp, seed=2)
    t1, t2 = render(theirs, spp=spp, seed=3), render(theirs, spp=spp, seed=4)
    o, t = (o1 + o2) / 2, (t1 + t2) / 2
    w = 1.0 / (t * t + 1e-2)
    excess = np.mean((o - t) ** 2 * w) / np.mean(((o1 - o2) ** 2 + (t1 - t2) ** 2) / 4 * w)
    assert 0.75 < excess < 1.3, excess
    d = (o - t).mean(-1).ravel()
    se = np.sqrt(np.mean(((o1 - o2) ** 2 + (t1 - t2) ** 2).mean(-1)) / 4 / d.size)
    assert abs(d.mean()) < 4 * se + 1e-6, (o.mean() / t.mean(), se / t.mean())
    assert o.mean() > 0.01 and abs(o.mean() / t.mean() - 1) < 0.02
