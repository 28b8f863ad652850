"""Soft shadows (issue 16): depth maps, PCF / PCSS, depth bias, the shadowmap emitter under
osm_path, texture-space diffusion (UV raster, stretch, blur, seams, overlaps) and the
stability cases.  Physical assertions against ray-traced or analytic visibility."""
import gc
import math

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from mi_gems.params import ParamError
from mi_gems.shadow import Light, ShadowMapError
from mi_gems.shadow.depth import Bias, build_depth_map, caster_points
from mi_gems.shadow.diffusion import TextureBlur, gaussian_profile, skin_profile
from mi_gems.shadow.taps import grid, poisson_disc
from mi_gems.shadow.tsd import TSDError
from mi_gems.shadow.uvraster import UVRaster, seam_edges


def P3(a):
    a = np.asarray(a, np.float32).reshape(-1, 3)
    return mi.Point3f(*(mi.Float(np.ascontiguousarray(a[:, k])) for k in range(3)))


def occluder_map(resolution=256, kind="spot"):
    """A 1 x 1 square at z = 1 lit from (0, 0, 3); receivers on z = 0."""
    sc = mi.load_dict({"type": "scene", "occ": {"type": "rectangle",
                       "to_world": mi.ScalarTransform4f().translate([0, 0, 1]).scale(0.5)}})
    light = Light(kind, position=(0, 0, 3), direction=(0, 0, -1))
    return sc, build_depth_map(sc, light, caster_points(sc.shapes()), resolution)


def disc_visibility(x, a):
    """Exact visible fraction of a disc light of radius a at z = 3 from (x, ., 0), the
    square's edge x = 0.5 at z = 1 hiding x_light < 1.5 - 2x."""
    c = np.clip((1.5 - 2 * x) / a, -1, 1)
    return (np.arccos(c) - c * np.sqrt(1 - c * c)) / np.pi


def test_tap_patterns():
    p = poisson_disc(16)
    assert p.shape == (16, 2) and np.all(np.sum(p * p, 1) <= 1 + 1e-12)
    d = np.sqrt(((p[:, None] - p[None]) ** 2).sum(-1)) + np.eye(16) * 9
    assert d.min() > 0.8 / math.sqrt(16)          # well spread
    g = grid(9)
    assert np.allclose(np.sort(np.unique(g[:, 0])), [-2 / 3, 0, 2 / 3])


def test_hard_lookup_matches_ray_traced_shadow():
    sc, dm = occluder_map()
    assert dm.projection.kind == "persp"
    rng = np.random.default_rng(0)
    pts = np.c_[rng.uniform(-1.2, 1.2, (4000, 2)), np.zeros(4000)]
    v = np.array(dm.hard(P3(pts), mi.Vector3f(0, 0, 1)))
    exact = np.max(np.abs(pts[:, :2]), 1) > 0.75          # shadow of the square: |x|, |y| < 0.75
    far = np.abs(np.max(np.abs(pts[:, :2]), 1) - 0.75) > 0.02
    assert np.mean((v > 0.5) == exact) > 0.99
    assert np.all((v > 0.5)[far] == exact[far])


def test_pcss_penumbra_matches_the_disc_light():
    """PCSS of a disc of radius 0.2 against the exact visible fraction across an edge."""
    _, dm = occluder_map(512)
    x = np.linspace(0.6, 0.9, 31)
    p = P3(np.c_[x, np.full_like(x, 0.1), np.zeros_like(x)])
    v = np.array(dm.pcss(p, mi.Vector3f(0, 0, 1), 0.2, n_taps=64, blocker_taps=16, rotate=False))
    ex = disc_visibility(x, 0.2)
    assert np.max(np.abs(v - ex)) < 0.08 and np.mean(np.abs(v - ex)) < 0.03
    # the penumbra widens with the light: a 4x smaller light is 4x sharper
    v2 = np.array(dm.pcss(p, mi.Vector3f(0, 0, 1), 0.05, n_taps=64, rotate=False))
    assert np.sum((v2 > 0.05) & (v2 < 0.95)) < 0.5 * np.sum((v > 0.05) & (v < 0.95))


def test_pcf_radius_zero_is_hard_and_wider_radius_is_softer():
    _, dm = occluder_map()
    x = np.linspace(0.5, 1.0, 101)
    p = P3(np.c_[x, np.zeros_like(x), np.zeros_like(x)])
    n = mi.Vector3f(0, 0, 1)
    h = np.array(dm.hard(p, n))
    np.testing.assert_allclose(np.array(dm.pcf(p, n, 0.0, n_taps=16)), h, atol=1e-6)
    soft = [np.sum((np.array(dm.pcf(p, n, r, n_taps=32, rotate=False)) > 0.02) &
                   (np.array(dm.pcf(p, n, r, n_taps=32, rotate=False)) < 0.98)) for r in (2, 8)]
    assert soft[1] > 2 * soft[0] > 0
    # the filter is a weighted mean of comparisons: in [0, 1], monotone across the edge
    v = np.array(dm.pcf(p, n, 8.0, n_taps=64, rotate=False))
    assert np.all((v >= 0) & (v <= 1)) and np.all(np.diff(v) >= -0.05)


@pytest.mark.parametrize("kind", ["point", "directional"])
def test_cube_and_ortho_maps_match_ray_tracing(kind):
    """A point light among casters (cube map) and a directional light (orthographic)."""
    shapes = {f"b{i}": {"type": "sphere", "radius": 0.15, "center": c}
              for i, c in enumerate([(0.6, 0, 0), (-0.6, 0.1, 0), (0, 0.6, 0.2), (0, -0.5, -0.3),
                                     (0.1, 0, 0.7), (0, 0.1, -0.7)])}
    shapes["floor"] = {"type": "rectangle", "to_world": mi.ScalarTransform4f().translate([0, 0, -1.2]).scale(3)}
    sc = mi.load_dict({"type": "scene", **shapes})
    o = np.zeros(3)
    light = Light("point", position=tuple(o)) if kind == "point" else \
        Light("directional", direction=(0.3, 0.2, -1.0))
    dm = build_depth_map(sc, light, caster_points(sc.shapes()), 256)
    assert dm.projection.kind == ("cube" if kind == "point" else "ortho")
    rng = np.random.default_rng(1)
    pts = np.c_[rng.uniform(-2.5, 2.5, (3000, 2)), np.full(3000, -1.2 + 1e-4)]
    v = np.array(dm.hard(P3(pts), mi.Vector3f(0, 0, 1)))
    d = (o[None] - pts) if kind == "point" else np.tile(-np.asarray(light.direction), (len(pts), 1))
    dist = np.linalg.norm(d, axis=1)
    ray = mi.Ray3f(P3(pts), mi.Vector3f(*(mi.Float((d[:, k] / dist).astype(np.float32)) for k in range(3))))
    if kind == "point":
        ray.maxt = mi.Float((dist * 0.999).astype(np.float32))
    ray.o += ray.d * 1e-4
    lit = ~np.array(sc.ray_test(ray))
    assert np.all(np.isfinite(v))
    assert np.mean((v > 0.5) == lit) > 0.97
    # PCF over a cube-face edge: finite, in [0, 1]
    pv = np.array(dm.pcf(P3(pts), mi.Vector3f(0, 0, 1), 6.0))
    assert np.all(np.isfinite(pv)) and pv.min() >= 0 and pv.max() <= 1


def test_depth_bias_acne_and_peter_panning():
    """No bias: acne on a bare plane; the default bias: none.  A slope-scaled bias over a
    wide PCF filter pushes the shadow off its caster; the receiver-plane bias does not."""
    from mi_gems.validation.soft_measure import acne, peter_panning
    assert acne(60.0, Bias(0.0, 0.0, receiver_plane=False))["lit_fraction"] < 0.2
    assert acne(60.0, Bias())["lit_fraction"] == 1.0
    assert acne(60.0, Bias(), "pcf")["lit_fraction"] == 1.0
    slope = peter_panning(20.0, Bias(0.5, 3.0, receiver_plane=False), "pcf")
    plane = peter_panning(20.0, Bias(), "pcf")
    assert plane["gap"] is not None and plane["gap_texels"] < 4.0
    # None: the shadow is lost altogether over its exact length (the worst peter-panning)
    assert slope["gap"] is None or slope["gap_texels"] > 4.0


# ------------------------------------------------------------------------- the emitter
def _scene(filt="hard", integrator="osm_path", shadows="maps", **extra):
    em = {"type": "shadowmap", "filter": filt, "resolution": 256, **extra,
          "light": {"type": "spot", "cutoff_angle": 40.0, "intensity": 4.0,
                    "to_world": mi.ScalarTransform4f().look_at([0.6, -0.4, 2.0], [0, 0, 0], [0, 0, 1])}}
    integ = {"type": integrator, "max_depth": 2}
    if integrator == "osm_path":
        integ["shadows"] = shadows
    return mi.load_dict({
        "type": "scene", "integrator": integ, "key": em,
        "sensor": {"type": "perspective", "fov": 40,
                   "to_world": mi.ScalarTransform4f().look_at([0, -2.2, 1.6], [0, 0, 0], [0, 0, 1]),
                   "film": {"type": "hdrfilm", "width": 40, "height": 32},
                   "sampler": {"type": "independent", "sample_count": 16}},
        "ball": {"type": "sphere", "radius": 0.3, "center": [0, 0, 0.3]},
        "floor": {"type": "rectangle", "to_world": mi.ScalarTransform4f().scale(1.5)}})


def test_emitter_hard_map_matches_ray_traced_shadows():
    a = np.array(mi.render(_scene("hard"), seed=1))
    b = np.array(mi.render(_scene("hard", shadows="rays"), seed=1))
    assert np.all(np.isfinite(a))
    # same light, same samples: the images differ only where the map's edge differs
    diff = np.abs(a - b).mean(-1)
    assert np.mean(diff > 0.05 * b.max()) < 0.03
    assert abs(a.mean() - b.mean()) < 0.01 * b.mean()


def test_emitter_pcf_softens_and_conserves_the_lit_area():
    hard = np.array(mi.render(_scene("hard"), seed=2)).mean(-1)
    pcf = np.array(mi.render(_scene("pcf", radius=6.0, taps=16), seed=2)).mean(-1)
    lit = hard > 0.5 * hard.max()
    # far from edges the same; the mean changes little (a filter moves light across the edge)
    assert abs(pcf.mean() - hard.mean()) < 0.05 * hard.mean()
    levels = lambda im: np.mean((im > 0.1 * hard.max()) & (im < 0.9 * hard.max()))   # noqa: E731
    assert levels(pcf) > levels(hard)
    assert lit.any()


def _render_error(scene) -> str | None:
    """The one-line message of a render's error (Mitsuba wraps it; one_line finds it)."""
    from mi_gems.errors import one_line
    try:
        mi.render(scene)
    except Exception as err:
        return one_line(err)
    return None


def test_emitter_needs_osm_path():
    sc = _scene("pcf", integrator="path")
    msg = _render_error(sc)
    assert msg == ("shadowmap: emitter 'key' needs the osm_path integrator "
                   "(<integrator type=\"osm_path\">): another integrator would ignore its maps")
    del sc
    gc.collect()


def test_bad_parameters_are_one_line():
    for kw, what in [({"taps": 0}, "taps"), ({"taps": 8, "pattern": "grid"}, "taps"),
                     ({"radius": -1.0}, "radius"), ({"filter": "soft"}, "filter")]:
        with pytest.raises(Exception) as e:
            mi.load_dict({"type": "shadowmap", **kw, "light": {"type": "point"}})
        msg = str(e.value).strip().splitlines()[-1]
        assert "shadowmap" in msg and what in msg
    with pytest.raises(Exception, match="spot, point or directional"):
        mi.load_dict({"type": "shadowmap", "light": {"type": "constant"}})


def test_light_inside_geometry_is_dark_outside_and_finite():
    """A point light inside a closed sphere: a cube map; outside the sphere, no light."""
    sc = mi.load_dict({
        "type": "scene", "integrator": {"type": "osm_path", "max_depth": 2},
        "key": {"type": "shadowmap", "filter": "pcss", "light_radius": 0.05, "resolution": 64,
                "light": {"type": "point", "position": [0, 0, 0.5], "intensity": 5.0}},
        "sensor": {"type": "perspective", "to_world": mi.ScalarTransform4f().look_at([0, -3, 2], [0, 0, 0], [0, 0, 1]),
                   "film": {"type": "hdrfilm", "width": 24, "height": 16},
                   "sampler": {"type": "independent", "sample_count": 4}},
        "shell": {"type": "sphere", "radius": 0.3, "center": [0, 0, 0.5]},
        "floor": {"type": "rectangle", "to_world": mi.ScalarTransform4f().scale(2)}})
    img = np.array(mi.render(sc))
    em = sc.emitters()[0]
    assert em.depth_map.projection.kind == "cube"
    assert np.all(np.isfinite(img)) and img.max() < 1e-6


# ------------------------------------------------------------------ texture space
def _quad_mesh(uv_scale=(1.0, 1.0), size=(2.0, 1.0), n=8, overlap=False, uvs=True):
    """A flat grid mesh of ``size`` with UVs u = x / size * uv_scale."""
    xs, ys = np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1)
    X, Y = np.meshgrid(xs, ys)
    V = np.c_[X.ravel() * size[0], Y.ravel() * size[1], np.zeros(X.size)]
    UV = np.c_[X.ravel() * uv_scale[0], Y.ravel() * uv_scale[1]]
    if overlap:
        UV = np.c_[1.0 - np.abs(2.0 * X.ravel() - 1.0), Y.ravel()]     # folded: halves overlap
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    F = np.r_[np.c_[a, b, c], np.c_[a, c, d]]
    m = mi.Mesh("grid", len(V), len(F), has_vertex_texcoords=uvs)
    p = mi.traverse(m)
    p["vertex_positions"] = mi.Float(V.astype(np.float32).ravel())
    p["faces"] = mi.UInt32(F.astype(np.uint32).ravel())
    if uvs:
        p["vertex_texcoords"] = mi.Float(UV.astype(np.float32).ravel())
    p.update()
    return m, F, V, UV


def test_uv_raster_covers_and_interpolates():
    _, F, V, UV = _quad_mesh()
    r = UVRaster(F, UV, 64)
    assert r.coverage == 1.0 and r.overlap_fraction == 0.0
    pts = r.interpolate(V)
    uv = r.texel_uv()[r.covered]
    np.testing.assert_allclose(pts[:, 0], uv[:, 0] * 2.0, atol=1e-9)
    np.testing.assert_allclose(pts[:, 1], uv[:, 1], atol=1e-9)
    # the nearest covered texel of every gutter texel (half the texture unused)
    r2 = UVRaster(F, UV * 0.5, 64)
    near = r2.nearest[~r2.covered]
    assert r2.covered[near].all() and abs(r2.coverage - 0.25) < 0.02


def test_overlapping_uvs_are_detected_and_reported():
    m, F, V, UV = _quad_mesh(overlap=True)
    r = UVRaster(F, UV, 64)
    assert r.overlap_fraction > 0.8
    from mi_gems.shadow.tsd import TextureShadow
    warned = []
    TextureShadow(m, 64, gaussian_profile(0.01), warn=warned.append)
    assert warned and "overlapping UVs" in warned[0]


def test_mesh_without_uvs_is_a_clear_error():
    from mi_gems.shadow.tsd import TextureShadow
    m, *_ = _quad_mesh(uvs=False)
    with pytest.raises(TSDError, match=r"shadowmap: parameter 'tsd': mesh .* has no UV"):
        TextureShadow(m, 64, gaussian_profile(0.01))
    sph = mi.load_dict({"type": "sphere"})
    with pytest.raises(TSDError, match="not a mesh"):
        TextureShadow(sph, 64, gaussian_profile(0.01))


def _impulse_moments(seams="dilate", stretch=True, profile=None, T=128):
    """World-space variances (along x, y) of a blurred impulse at the texture's centre, on
    a 2 x 1 mesh whose UVs squeeze x by 2 (stretch 2 along u)."""
    _, F, V, UV = _quad_mesh()
    r = UVRaster(F, UV, T)
    J = np.array([2.0, 1.0])               # |dP/du|, |dP/dv|
    su = np.full(r.n_covered, J[0])
    sv = np.full(r.n_covered, J[1])
    prof = profile or gaussian_profile(0.05)
    blur = TextureBlur(r, su, sv, prof, seams, stretch)
    sig = np.zeros(T * T, np.float32)
    sig[(T // 2) * T + T // 2] = 1.0
    rgb, _ = blur.blur(mi.Float(sig))
    img = np.array(rgb[0]).reshape(T, T)
    uv = r.texel_uv().reshape(T, T, 2)
    x, y = uv[..., 0] * 2.0, uv[..., 1]
    w = img / img.sum()
    mx, my = (w * x).sum(), (w * y).sum()
    return (w * (x - mx) ** 2).sum(), (w * (y - my) ** 2).sum(), rgb


def test_stretch_map_makes_the_blur_uniform_on_the_surface():
    vx, vy, _ = _impulse_moments()
    assert vx == pytest.approx(0.05 ** 2, rel=0.15) and vy == pytest.approx(0.05 ** 2, rel=0.15)
    vx0, vy0, _ = _impulse_moments(stretch=False)
    # without it the blur is uniform in UV: twice as wide along x (u) as along y, in the world
    assert vx0 / vy0 > 2.5


def test_skin_profile_per_channel_variances_and_conservation():
    prof = skin_profile(10.0)                 # 1 unit = 10 mm: the Gaussians span texels
    assert np.allclose(np.sum(prof.weights, 0), 1.0, atol=1e-9)
    T = 128
    vx, vy, rgb = _impulse_moments(profile=prof, T=T)
    imgs = [np.array(c).reshape(T, T) for c in rgb]
    uv = np.stack(np.meshgrid((np.arange(T) + 0.5) / T, (np.arange(T) + 0.5) / T), -1)
    x = uv[..., 0] * 2.0
    for c in range(3):
        w = imgs[c] / imgs[c].sum()
        mx = (w * x).sum()
        var = (w * (x - mx) ** 2).sum()
        expect = float(np.sum(np.asarray(prof.weights)[:, c] * np.asarray(prof.variances)))
        assert var == pytest.approx(expect, rel=0.2), c
        assert imgs[c].sum() == pytest.approx(1.0, rel=1e-3)        # a blur conserves the signal
    # red diffuses furthest (d'Eon's weights)
    assert np.sum(np.asarray(prof.weights)[:, 0] * prof.variances) > \
        np.sum(np.asarray(prof.weights)[:, 2] * prof.variances)


def test_seam_modes_at_an_island_border():
    """A constant lit texture: 'none' darkens the border (the gutter is black), 'dilate' and
    'normalize' keep it lit."""
    _, F, V, UV = _quad_mesh()
    T = 64
    r = UVRaster(F, UV * 0.5 + 0.25, T)            # one island in the middle, a gutter around
    su, sv = np.full(r.n_covered, 4.0), np.full(r.n_covered, 2.0)
    sig = mi.Float(r.covered.astype(np.float32))
    out = {}
    for mode in ("none", "dilate", "normalize"):
        rgb, _ = TextureBlur(r, su, sv, gaussian_profile(0.05), mode).blur(sig)
        out[mode] = np.array(rgb[0])[r.covered]
    assert out["none"].min() < 0.7
    assert out["dilate"].min() > 0.99 and out["normalize"].min() > 0.99


def test_seam_edges_of_a_cylinder():
    """A tube unwrapped with a seam: the seam edges are those along the cut."""
    n, rings = 8, 4
    ang = 2 * np.pi * np.arange(n + 1) / n             # n + 1 columns: the seam duplicates one
    z = np.linspace(0, 1, rings + 1)
    A, Z = np.meshgrid(ang, z)
    V = np.c_[np.cos(A).ravel(), np.sin(A).ravel(), Z.ravel()]
    idx = np.arange((n + 1) * (rings + 1)).reshape(rings + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    F = np.r_[np.c_[a, b, c], np.c_[a, c, d]]
    se = seam_edges(F, V)
    assert len(se) == 2 * rings                    # both sides of the cut, every ring
    cols = np.unique(idx.ravel()[np.isin(idx.ravel(), se.ravel())] % (n + 1))
    assert set(cols) == {0, n}


def test_tsd_in_the_bundled_scene_renders_finite_and_bounded():
    from mi_gems.render import load_scene, render
    kw = dict(size=(48, 30), spp=2, level="2", resolution="128")
    tsd = render(load_scene("soft_shadows.xml", shadows="tsd", tsd_resolution="128", **kw), spp=2)
    assert np.all(np.isfinite(tsd)) and tsd.min() >= 0
    unshadowed = render(load_scene("soft_shadows.xml", shadows="pcf", bias="1000", **kw), spp=2)
    assert tsd.mean() <= unshadowed.mean() * 1.001
    sc = load_scene("soft_shadows.xml", shadows="tsd", tsd_resolution="128", **kw)
    render(sc, spp=1)
    stats = sc.emitters()[0].tsd_stats["arm"]
    assert stats["overlap_fraction"] == 0.0 and stats["seam_edges"] > 0


def test_unknown_tsd_shape_is_named():
    msg = _render_error(_scene("pcf", tsd="nothere"))
    assert msg.startswith("shadowmap: parameter 'tsd' names no shape of the scene: nothere")
    gc.collect()
