"""The envlight integrator: furnaces, the scene's own materials against path tracing, glass,
delta lights, visibility, bad environments and bad parameters (small sizes, llvm_ad_rgb)."""
import math

import numpy as np
import pytest

import mitsuba as mi

from mi_gems import metrics
from mi_gems.params import ParamError

FAST = {"resolution": 64, "samples": 256, "cache": False}


def _scene(bsdf, integrator, env=None, size=24, spp=4, shape=None, extra=None):
    d = {"type": "scene", "integrator": integrator,
         "sensor": {"type": "orthographic",
                    "to_world": mi.ScalarTransform4f().look_at(origin=[0.4, 0.9, 3], target=[0, 0, 0],
                                                               up=[0, 1, 0]).scale([1.05, 1.05, 1]),
                    "film": {"type": "hdrfilm", "width": size, "height": size,
                             "rfilter": {"type": "box"}},
                    "sampler": {"type": "independent", "sample_count": spp}},
         "shape": shape if shape is not None else {"type": "sphere", "bsdf": bsdf}}
    if env is not None:
        d["env"] = env
    if extra:
        d.update(extra)
    return mi.load_dict(d)


def _sky():
    from mi_gems.env.sky import timbury_env_sky
    return {"type": "envmap", "bitmap": mi.Bitmap(timbury_env_sky(128, sun_ratio=40.0))}


def _render(scene, seed=0):
    return np.array(mi.render(scene, seed=seed), dtype=np.float64)


def _disk():
    r = np.hypot(*np.meshgrid(np.linspace(-1.05, 1.05, 24), np.linspace(-1.05, 1.05, 24)))
    return r < 0.9


# ------------------------------------------------------------------ furnaces
@pytest.mark.parametrize("diffuse", ["sh9", "map"])
def test_diffuse_furnace(diffuse):
    """Constant environment L = 1, Lambertian albedo 0.5: exactly 0.5 everywhere."""
    sc = _scene({"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.5}},
                {"type": "envlight", "diffuse": diffuse, **FAST},
                env={"type": "constant", "radiance": {"type": "rgb", "value": 1.0}})
    img = _render(sc)
    assert np.allclose(img[_disk()], 0.5, rtol=2e-3)


def test_sh9_and_map_irradiance_differ_and_map_is_closer_to_the_exact_convolution():
    """Under the sky (not a constant: there both are exact) the two ``diffuse`` modes must
    render a Lambertian sphere differently -- SH9 rings ~1-2 % around the horizon, the
    cosine-convolved map is within a fraction of a percent -- against ρ/π E(n) with E the
    exact cosine convolution of Mitsuba's own ``envmap`` (independent of mi_gems.env) at
    each pixel's normal."""
    from mi_gems.env.sky import timbury_env_sky
    from mi_gems.validation.case_envlight import exact_irradiance
    N, rho = 32, 0.5
    bsdf = {"type": "diffuse", "reflectance": {"type": "rgb", "value": rho}}
    imgs = {d: _render(_scene(bsdf, {"type": "envlight", "diffuse": d, **FAST}, _sky(), size=N,
                              spp=16)) for d in ("sh9", "map")}
    sc = _scene(bsdf, {"type": "envlight", **FAST}, _sky(), size=N, spp=1)
    j, i = np.meshgrid(np.arange(N), np.arange(N), indexing="ij")
    pos = mi.Point2f(mi.Float(((i.ravel() + 0.5) / N).astype(np.float32)),
                     mi.Float(((j.ravel() + 0.5) / N).astype(np.float32)))
    ray, _ = sc.sensors()[0].sample_ray(0.0, 0.5, pos, mi.Point2f(0.5))
    si = sc.ray_intersect(ray)
    n = np.array(si.n).T.reshape(N, N, 3)
    r = np.hypot(*np.meshgrid(np.linspace(-1.05, 1.05, N), np.linspace(-1.05, 1.05, N)))
    inner = np.array(si.is_valid()).reshape(N, N) & (r < 0.7)
    exact = rho / math.pi * exact_irradiance(timbury_env_sky(128, sun_ratio=40.0), n[inner], (512, 256))
    err = {d: float((np.abs(im[inner] - exact) / exact).mean()) for d, im in imgs.items()}
    assert not np.array_equal(imgs["sh9"], imgs["map"])
    assert err["map"] < 0.005, err
    assert err["sh9"] > 3.0 * err["map"], err


def test_glass_furnace():
    """Under a constant environment a glass surface passes everything: R + T = 1 (refract
    and thin shell alike)."""
    for glass in ("refract", "thin"):
        sc = _scene({"type": "dielectric", "int_ior": 1.5}, {"type": "envlight", "glass": glass, **FAST},
                    env={"type": "constant", "radiance": {"type": "rgb", "value": 2.0}})
        assert np.allclose(_render(sc)[_disk()], 2.0, rtol=2e-3), glass


# ------------------------------------------------------------------ against path tracing
@pytest.mark.parametrize("bsdf,tol", [
    ({"type": "roughconductor", "distribution": "ggx", "alpha": 0.3, "material": "Au"}, 0.005),
    ({"type": "roughplastic", "distribution": "ggx", "alpha": 0.2,
      "diffuse_reflectance": {"type": "rgb", "value": [0.5, 0.2, 0.1]}}, 0.003),
    ({"type": "diffuse", "reflectance": {"type": "checkerboard",
                                        "color0": {"type": "rgb", "value": [0.8, 0.6, 0.3]},
                                        "color1": {"type": "rgb", "value": [0.1, 0.2, 0.6]}}}, 0.003),
    ({"type": "twosided", "b": {"type": "roughconductor", "distribution": "ggx", "alpha": 0.5,
                                "material": "Cu"}}, 0.005),
], ids=["roughconductor", "roughplastic", "textured_diffuse", "twosided"])
def test_materials_match_path_tracing_under_the_sky(bsdf, tol):
    """The scene's own Mitsuba materials, read by envlight, against path (256 spp) on a sphere
    under a sky with a 40x sun: relMSE over the disk inside 64° of the view direction, and
    the mean colour inside 30° within 5 % per channel (relMSE's ε = 0.01 alone would let a
    10 % bias through at these radiance levels); the furnace test below holds the materials
    to 1.5 %."""
    ref = _render(_scene(bsdf, {"type": "path"}, _sky(), spp=256))
    img = _render(_scene(bsdf, {"type": "envlight", **FAST}, _sky(), spp=4))
    m = _disk()
    assert metrics.relmse(img[m][None], ref[m][None]) < tol
    r = np.hypot(*np.meshgrid(np.linspace(-1.05, 1.05, 24), np.linspace(-1.05, 1.05, 24)))
    c = r < 0.5
    assert np.allclose(img[c].mean(0), ref[c].mean(0), rtol=0.05)


@pytest.mark.parametrize("bsdf,tol", [
    ({"type": "roughconductor", "distribution": "ggx", "alpha": 0.3, "material": "Au"}, 0.015),
    ({"type": "roughconductor", "distribution": "ggx", "alpha": 0.3,
      "eta": {"type": "bitmap", "raw": True, "bitmap": mi.Bitmap(
          np.tile(np.array([0.2, 0.4, 1.4], np.float32), (2, 2, 1)))},
      "k": {"type": "rgb", "value": [3.6, 2.4, 1.8]}}, 0.05),
    ({"type": "roughconductor", "distribution": "ggx", "eta": 0.0, "k": 1e4,
      "alpha": {"type": "checkerboard", "color0": {"type": "rgb", "value": 0.05},
                "color1": {"type": "rgb", "value": 0.6}},
      "specular_reflectance": {"type": "rgb", "value": [0.9, 0.7, 0.5]}}, 0.015),
    ({"type": "roughplastic", "distribution": "ggx", "alpha": 0.2,
      "diffuse_reflectance": {"type": "rgb", "value": [0.5, 0.2, 0.1]}}, 0.015),
    ({"type": "plastic", "diffuse_reflectance": {"type": "rgb", "value": [0.1, 0.4, 0.2]}}, 0.015),
    ({"type": "principled", "base_color": {"type": "rgb", "value": [0.5, 0.2, 0.1]},
      "roughness": 0.5, "metallic": 0.4, "spec_tint": 0.3}, 0.015),
    ({"type": "twosided", "b": {"type": "roughplastic", "distribution": "ggx", "alpha": 0.4}}, 0.015),
], ids=["roughconductor", "textured_eta_schlick", "textured_alpha", "roughplastic", "plastic", "principled", "twosided"])
def test_material_furnace_against_path(bsdf, tol):
    """Under a constant environment split-sum is exact up to its tables and the diffuse
    lobe's separability: the BSDF's albedo for each view direction.  envlight reads the
    material, path (1024 spp) integrates it: the mean colour per ring of view angle agrees
    within 1.5 % -- 5 % for a conductor with a *textured* index, shaded with Schlick's
    F0·A + B (its blue channel, η = 1.4, k = 1.8, is 3-4 % off at grazing)."""
    env = {"type": "constant", "radiance": {"type": "rgb", "value": 1.0}}
    ref = _render(_scene(bsdf, {"type": "path"}, env, spp=1024))
    img = _render(_scene(bsdf, {"type": "envlight", **FAST}, env, spp=4))
    r = np.hypot(*np.meshgrid(np.linspace(-1.05, 1.05, 24), np.linspace(-1.05, 1.05, 24)))
    for lo, hi in ((0.0, 0.5), (0.5, 0.8), (0.8, 0.95)):
        ring = (r >= lo) & (r < hi)
        assert np.allclose(img[ring].mean(0), ref[ring].mean(0), rtol=tol), (lo, hi)


def test_delta_lights_are_added_as_direct_does():
    """A point light and no environment: envlight's direct term equals Mitsuba's direct."""
    bsdf = {"type": "roughplastic", "distribution": "ggx", "alpha": 0.3}
    light = {"light": {"type": "point", "position": [1.5, 2.5, 2.0],
                       "intensity": {"type": "rgb", "value": 8.0}}}
    with pytest.warns(RuntimeWarning, match="no environment emitter"):
        img = _render(_scene(bsdf, {"type": "envlight", **FAST}, extra=light, spp=16))
    ref = _render(_scene(bsdf, {"type": "direct"}, extra=light, spp=16))
    assert img.mean() > 0.01 and abs(img.mean() / ref.mean() - 1) < 0.01


def test_ambient_occlusion_darkens_what_is_hidden():
    """A small sphere inside a bowl-like torus: ignoring visibility over-lights the inner
    faces, AO rays cut it (and both stay finite and non-negative)."""
    from mi_gems.env import shapes
    mesh = shapes.to_mitsuba("t", *shapes.torus_mesh(1.0, 0.45, 48, 24))
    mesh.set_bsdf(mi.load_dict({"type": "diffuse"}))
    env = {"type": "constant", "radiance": {"type": "rgb", "value": 1.0}}
    none = _render(_scene(None, {"type": "envlight", **FAST}, env, shape=mesh, spp=4))
    ao = _render(_scene(None, {"type": "envlight", "occlusion": "ao", "ao_samples": 8, **FAST},
                        env, shape=mesh, spp=4))
    ref = _render(_scene(None, {"type": "path"}, env, shape=mesh, spp=128))
    mask = none[..., 0] < 0.999          # the torus, not the background
    assert np.all(np.isfinite(ao)) and ao.min() >= 0
    assert ao[mask].mean() < none[mask].mean()
    assert metrics.relmse(ao[mask][None], ref[mask][None]) < metrics.relmse(none[mask][None], ref[mask][None])


# ------------------------------------------------------------------ robustness
def test_bad_environments_give_finite_images_and_clear_warnings():
    bsdf = {"type": "roughconductor", "distribution": "ggx", "alpha": 0.2}
    img = np.ones((8, 16, 3), np.float32)
    img[1, 2] = np.nan
    img[3, 4] = np.inf
    with pytest.warns(RuntimeWarning, match="3 NaN, 3 Inf and 0 negative texel values"):
        out = _render(_scene(bsdf, {"type": "envlight", **FAST},
                             {"type": "envmap", "bitmap": mi.Bitmap(img)}))
    assert np.all(np.isfinite(out))
    with pytest.warns(RuntimeWarning, match="is black"):
        out = _render(_scene(bsdf, {"type": "envlight", **FAST},
                             {"type": "envmap", "bitmap": mi.Bitmap(np.zeros((4, 8, 3), np.float32))}))
    assert np.all(np.isfinite(out)) and not np.any(out)
    one = _render(_scene({"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.5}},
                         {"type": "envlight", **FAST},
                         {"type": "envmap", "bitmap": mi.Bitmap(np.full((1, 1, 3), 3.0, np.float32))}))
    assert np.allclose(one[_disk()], 1.5, rtol=3e-3)


@pytest.mark.parametrize("alpha", [0.0, 1e-6, 1.0, 3.0])
def test_extreme_roughness_is_finite(alpha):
    bsdf = {"type": "roughconductor", "distribution": "ggx", "alpha": alpha, "material": "Al"} \
        if alpha > 0 else {"type": "conductor", "material": "Al"}
    out = _render(_scene(bsdf, {"type": "envlight", **FAST}, _sky()))
    assert np.all(np.isfinite(out)) and out.min() >= 0 and out.max() > 0


def test_faces_turned_away():
    """One-sided BSDFs are black from behind (as in Mitsuba), twosided ones are lit; a
    shading normal facing away from the viewer stays finite."""
    rect = lambda b: {"type": "rectangle", "bsdf": b,
                      "to_world": mi.ScalarTransform4f().rotate([0, 1, 0], 180)}
    env = {"type": "constant", "radiance": {"type": "rgb", "value": 1.0}}
    d = {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.5}}
    one = _render(_scene(None, {"type": "envlight", "hide_emitters": True, **FAST}, env,
                         shape=rect(d)))
    two = _render(_scene(None, {"type": "envlight", "hide_emitters": True, **FAST}, env,
                         shape=rect({"type": "twosided", "b": d})))
    assert np.all(np.isfinite(one)) and one.max() == 0.0
    assert np.allclose(two[8:16, 8:16], 0.5, rtol=3e-3)
    # a mesh whose vertex normals point away from the viewer (and one tilted to grazing)
    from mi_gems.env import shapes
    V = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], np.float32)
    F = np.array([[0, 1, 2], [0, 2, 3]])
    for nrm in ([0.0, 0.0, -1.0], [0.0, 0.985, 0.17]):
        mesh = shapes.to_mitsuba("m", V, np.tile(np.array(nrm, np.float32), (4, 1)), F)
        mesh.set_bsdf(mi.load_dict({"type": "roughconductor", "distribution": "ggx", "alpha": 0.1}))
        out = _render(_scene(None, {"type": "envlight", **FAST}, _sky(), shape=mesh))
        assert np.all(np.isfinite(out)) and out.min() >= 0


@pytest.mark.parametrize("props,msg", [
    ({"levels": 1}, "envlight: parameter 'levels' = 1 is out of range [2, 16]"),
    ({"diffuse": "sh4"}, "envlight: parameter 'diffuse' = 'sh4' is not one of 'sh9', 'map'"),
    ({"ao_distance": 0.0}, "envlight: parameter 'ao_distance' = 0 must be -1"),
    ({"resolution": 2}, "envlight: parameter 'resolution' = 2 is out of range [8, 4096]"),
    ({"glasses": "thin"}, "envlight: parameter 'glasses' is unknown"),
])
def test_bad_parameters_are_one_line(props, msg):
    from mi_gems.errors import one_line
    with pytest.raises(Exception) as e:
        mi.load_dict({"type": "envlight", **props})
    assert msg in one_line(e.value)


def test_no_recompilation_between_frames():
    """Frames 2 and 3 launch kernels with the same hashes (nothing baked per frame)."""
    import drjit as dr
    sc = _scene({"type": "roughplastic", "distribution": "ggx", "alpha": 0.2},
                {"type": "envlight", **FAST}, _sky())
    hashes = []
    for i in range(3):
        dr.set_flag(dr.JitFlag.KernelHistory, True)
        dr.kernel_history_clear()
        mi.render(sc, seed=i)
        dr.sync_thread()
        hashes.append(sorted(k["hash"] for k in dr.kernel_history() if "hash" in k))
        dr.set_flag(dr.JitFlag.KernelHistory, False)
    assert hashes[1] == hashes[2]
