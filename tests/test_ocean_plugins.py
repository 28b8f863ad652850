"""The `gerstner` shape, the projected grid and the `ocean_water` BSDF."""
import math

import numpy as np
import pytest

import mi_gems  # noqa: F401
import drjit as dr
import mitsuba as mi

from mi_gems.params import ParamError
from mi_gems.paths import SCENES_DIR
from mi_gems.ocean import grid as Gd
from mi_gems.ocean import water as Wt
from mi_gems.ocean.waves import Waves, displace, normal

from test_ocean_waves import brute_force

#: mi.load_dict wraps a plugin's ParamError in a RuntimeError carrying its message
LOAD_ERR = (ParamError, RuntimeError)


def load_sea(**kw):
    """A small uniform sea; ``antialias`` off so that every vertex is the exact sum."""
    d = {"type": "gerstner", "resolution": 24, "size": 60.0, "wave_count": 12, "seed": 3,
         "antialias": False}
    d.update(kw)
    return mi.load_dict(d)


def mesh_arrays(sh):
    p = mi.traverse(sh)
    V = np.array(p["vertex_positions"]).reshape(-1, 3)
    N = np.array(p["vertex_normals"]).reshape(-1, 3)
    F = np.array(p["faces"]).reshape(-1, 3)
    return V, N, F


def test_vertices_and_normals_are_the_gerstner_sum():
    sh = load_sea(time=4.5)
    V, N, F = mesh_arrays(sh)
    w = Waves.generate(12, 12.0, 0.0, 30.0, 0.01, 0.6, 3)
    x0, y0 = Gd.uniform_grid(60.0, 24)
    Pr = brute_force(w, x0, y0, 4.5)[0]
    assert np.abs(V - Pr).max() < 1e-4                       # float32 kernel vs float64
    assert np.abs(N - normal(w, x0, y0, 4.5)).max() < 1e-4
    # grid spans [-size/2, size/2]^2 before displacement, 24 x 24 vertices
    assert V.shape == (576, 3) and F.shape == (2 * 23 * 23, 3)
    # geometric normals of the faces point up (the water medium lies below)
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    assert np.all(np.cross(b - a, c - a)[:, 2] > 0)


def test_analytic_normals_beat_face_averaged_ones():
    """Against the exact normal of the surface (mi_gems.ocean.waves.normal at the base
    point): at the vertices the analytic normals are exact where Mitsuba's recomputed
    (face-averaged) ones are off by degrees, and inside the triangles their interpolation
    is closer to the exact normal too."""
    sh = load_sea(resolution=32, size=80.0, steepness=0.9, amplitude_ratio=0.02, time=1.0)
    V, N, F = mesh_arrays(sh)
    sh.recompute_vertex_normals()
    Nf = np.array(sh.vertex_normals_buffer()).reshape(-1, 3)
    w = Waves.generate(12, 12.0, 0.0, 30.0, 0.02, 0.9, 3)
    x0, y0 = Gd.uniform_grid(80.0, 32)

    def angle(a, b):
        return np.degrees(np.arccos(np.clip(np.sum(a * b, 1), -1, 1)))
    exact_v = normal(w, x0, y0, 1.0)
    assert angle(N, exact_v).max() < 0.05
    assert angle(Nf, exact_v).mean() > 2.0
    # random points inside random triangles: barycentric interpolation of both normal sets
    rng = np.random.default_rng(0)
    tri = rng.integers(0, F.shape[0], 4000)
    b = rng.random((4000, 2))
    b[b.sum(1) > 1] = 1 - b[b.sum(1) > 1]
    bary = np.stack([1 - b.sum(1), b[:, 0], b[:, 1]], 1)
    idx = F[tri]
    exact = normal(w, np.sum(bary * x0[idx], 1), np.sum(bary * y0[idx], 1), 1.0)

    def interp(Nv):
        n = np.sum(bary[..., None] * Nv[idx], 1)
        return n / np.linalg.norm(n, axis=1, keepdims=True)
    e_analytic, e_faces = angle(interp(N), exact), angle(interp(Nf), exact)
    assert e_analytic.mean() < 0.7 * e_faces.mean(), (e_analytic.mean(), e_faces.mean())


def test_time_update_recompiles_nothing_and_moves_the_waves():
    sh = load_sea(time=0.0)
    p = mi.traverse(sh)
    V0 = np.array(p["vertex_positions"]).copy()
    p["time"] = 1.0
    p.update()                                   # first frame: may compile
    compiled = []
    for i in range(5):
        with dr.scoped_set_flag(dr.JitFlag.KernelHistory):
            p["time"] = 2.0 + 0.7 * i
            p.update()
            hist = dr.kernel_history()
        compiled += [k for k in hist if k["type"] == dr.KernelType.JIT and not k["cache_hit"]]
        assert sum(k["type"] == dr.KernelType.JIT for k in hist) >= 1
    assert compiled == []
    V1 = np.array(p["vertex_positions"])
    w = Waves.generate(12, 12.0, 0.0, 30.0, 0.01, 0.6, 3)
    x0, y0 = Gd.uniform_grid(60.0, 24)
    assert np.abs(V1.reshape(-1, 3) - brute_force(w, x0, y0, 2.0 + 0.7 * 4)[0]).max() < 1e-4
    assert np.abs(V1 - V0).max() > 0.05


def test_large_time_through_traverse_keeps_frame_accuracy():
    """t = 1e6 s + 1/30 s set through mi.traverse: float32 would quantise t to 1/16 s."""
    sh = load_sea(time=1.0e6)
    p = mi.traverse(sh)
    w = Waves.generate(12, 12.0, 0.0, 30.0, 0.01, 0.6, 3)
    x0, y0 = Gd.uniform_grid(60.0, 24)
    for t in (1.0e6 + 1.0 / 30.0, 1.0e6 + 2.0 / 30.0):
        p["time"] = t
        p.update()
        V = np.array(p["vertex_positions"]).reshape(-1, 3)
        assert np.abs(V - brute_force(w, x0, y0, t)[0]).max() < 2e-4


def test_to_world_must_be_rigid():
    T = mi.ScalarTransform4f
    with pytest.raises(LOAD_ERR, match="gerstner: parameter 'to_world' must be rigid"):
        load_sea(to_world=T().scale([2.0, 2.0, 1.0]))
    with pytest.raises(LOAD_ERR, match="rigid"):
        load_sea(to_world=T().scale([1.0, 1.0, -1.0]))
    rot = T().translate([5.0, -3.0, 2.0]) @ T().rotate([0, 0, 1], 30.0)
    V, N, _ = mesh_arrays(load_sea(to_world=rot, time=2.0))
    Vl, Nl, _ = mesh_arrays(load_sea(time=2.0))
    m = np.array(rot.matrix, dtype=np.float64)
    assert np.abs(V - (Vl @ m[:3, :3].T + m[:3, 3])).max() < 1e-4
    assert np.abs(N - Nl @ m[:3, :3].T).max() < 1e-5


def test_bad_parameters_raise_one_line_errors(tmp_path):
    with pytest.raises(LOAD_ERR, match=r"'steepness' = 1.5 is out of range \[0, 1\]"):
        load_sea(steepness=1.5)
    f = tmp_path / "bad.csv"
    f.write_text("amplitude,wavelength,direction_deg,steepness,phase\n1,2,3,4\n")
    with pytest.raises(LOAD_ERR, match="line 2"):
        load_sea(waves_file=str(f))
    with pytest.raises(LOAD_ERR, match="needs the camera"):
        load_sea(tessellation="projected")


# ---------------------------------------------------------------------------------------
# projected grid
# ---------------------------------------------------------------------------------------
def cast(cam: Gd.Camera, V, F, n=24):
    """Per-pixel ray casts of an n x n image against the mesh (hit mask, hit points)."""
    mesh = mi.Mesh("m", V.shape[0], F.shape[0])
    p = mi.traverse(mesh)
    p["vertex_positions"] = mi.Float(V.astype(np.float32).ravel())
    p["faces"] = mi.UInt32(F.astype(np.uint32).ravel())
    p.update()
    scene = mi.load_dict({"type": "scene", "m": mesh})
    s = (np.arange(n) + 0.5) / n * 2 - 1
    sx, sy = [a.ravel() for a in np.meshgrid(s, s)]
    d = (cam.forward[None] + sx[:, None] * cam.tan_half_x * cam.right[None]
         + sy[:, None] * cam.tan_half_y * cam.up[None])
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    ray = mi.Ray3f(mi.Point3f(*[mi.Float(np.full(n * n, c, np.float32)) for c in cam.origin]),
                   mi.Vector3f(*[mi.Float(d[:, i].astype(np.float32)) for i in range(3)]))
    si = scene.ray_intersect(ray)
    return np.array(si.is_valid()), np.array(si.t), d


def exact_hits(w, cam, d, t_max=1500.0):
    """Independent ray / exact-surface intersection by marching (height field in x, y)."""
    ts = np.linspace(0.05, t_max, 6000)
    hit = np.zeros(d.shape[0], bool)
    for j in range(0, len(ts), 1500):            # a few vectorised chunks of samples
        tt = ts[j:j + 1500]
        P = cam.origin[None, None] + tt[None, :, None] * d[:, None]
        from mi_gems.ocean.waves import height_at
        h, _ = height_at(w, P[..., 0], P[..., 1], 0.0, iterations=8)
        hit |= np.any(P[..., 2] < h, axis=1)
    return hit


def test_projected_grid_covers_the_visible_sea_finer_in_front():
    w = Waves.generate(20, 12.0, 0.0, 30.0, 0.01, 0.6, 1)
    cam = Gd.Camera.look_at([0, 0, 4.0], [0, 50, 0.0], fov_x=60, aspect=1.0, far=2000)
    H = w.max_height()
    x0, y0 = Gd.projected_grid(cam, 64, -H, H, w.max_horizontal(), 1500.0)
    P, _, _ = displace(w, x0, y0, 0.0)
    F = Gd.grid_faces(64)
    hit, t, d = cast(cam, P, F)
    ref = exact_hits(w, cam, d)
    # every pixel that sees the sea (below the horizon, within range) hits the grid
    assert np.mean(hit == ref) > 0.97
    assert np.all(hit[ref & (d[:, 2] < -0.05)])
    # spacing grows with distance: foreground rows much finer than far rows
    X = x0.reshape(64, 64)
    Y = y0.reshape(64, 64)
    step = np.hypot(np.diff(X, axis=0), np.diff(Y, axis=0)).mean(axis=1)
    assert step[-1] > 20 * step[0]
    # a uniform grid of the same vertex count wastes vertices outside the frustum
    xu, yu = Gd.uniform_grid(400.0, 64)
    v = np.stack([xu, yu, 0 * xu], 1) - cam.origin
    inside = (np.abs(v @ cam.right) <= cam.tan_half_x * (v @ cam.forward)) & (v @ cam.forward > 0)
    assert inside.mean() < 0.5


def test_projected_grid_special_cameras():
    w = Waves.generate(20, 12.0, 0.0, 30.0, 0.01, 0.6, 1)
    H = w.max_height()
    # looking straight up from above: no sea in view -> None
    up = Gd.Camera.look_at([0, 0, 20.0], [0, 0.1, 100.0], fov_x=40, far=1000)
    assert Gd.projected_grid(up, 16, -H, H) is None
    # looking at the horizon: finite grid, bounded by max_distance
    hz = Gd.Camera.look_at([0, 0, 3.0], [0, 100, 3.0], fov_x=60, far=1e5)
    x0, y0 = Gd.projected_grid(hz, 16, -H, H, w.max_horizontal(), 800.0)
    assert np.all(np.isfinite(x0)) and np.hypot(x0, y0).max() < 800.0 * 1.2 + 10
    # camera below the displaced surface looking up at it: the grid is above it
    uw = Gd.Camera.look_at([0, 0, -2.0], [0, 30, 10.0], fov_x=60, far=500)
    res = Gd.projected_grid(uw, 32, -H, H, w.max_horizontal(), 400.0)
    assert res is not None
    P, _, _ = displace(w, *res, 0.0)
    hit, t, d = cast(uw, P, Gd.grid_faces(32))
    assert hit[d[:, 2] > 0.05].mean() > 0.95       # upward rays meet the sea from below
    # straight down (no heading: the projector takes the camera's up vector)
    nd = Gd.Camera.look_at([0, 0, 30.0], [0, 0, 0.0], up=[0, 1, 0], fov_x=50, far=500)
    x0, y0 = Gd.projected_grid(nd, 16, -H, H)
    half = 30.0 * math.tan(math.radians(25.0))
    assert np.all(np.isfinite(x0)) and np.abs(x0).max() > half and np.abs(x0).max() < 2 * half
    # camera inside the slab looking down steeply
    dn = Gd.Camera.look_at([0, 0, 1.0], [0, 1.0, -10.0], fov_x=70, far=500)
    x0, y0 = Gd.projected_grid(dn, 16, -H, H)
    assert np.all(np.isfinite(x0)) and np.all(np.isfinite(y0))


def test_bundled_scenes_load_and_expose_time_and_ship():
    for name in ("clear_sailing.xml", "clear_sailing_reference.xml"):
        s = mi.load_file(str(SCENES_DIR / name), width=16, height=9, spp=1)
        p = mi.traverse(s)
        assert "ocean.time" in p and "ship.to_world" in p
        img = np.array(mi.render(s, spp=1))
        assert np.all(np.isfinite(img)) and img.mean() > 0


# ---------------------------------------------------------------------------------------
# ocean_water BSDF
# ---------------------------------------------------------------------------------------
def test_fresnel_terms():
    c = mi.Float(np.linspace(0, 1, 101))
    ex = np.array(Wt.fresnel_exact(c))
    s5 = np.array(Wt.fresnel(c, "schlick", 5.0))
    f0 = ((1.333 - 1) / 2.333) ** 2
    assert s5[-1] == pytest.approx(f0, abs=1e-7) and s5[0] == pytest.approx(1.0)
    assert ex[-1] == pytest.approx(f0, rel=1e-4) and ex[0] == pytest.approx(1.0, abs=1e-5)
    assert np.abs(s5 - ex).max() < 0.06               # Schlick-5 is close to exact
    # independent exact Fresnel (Fresnel equations, unpolarised)
    ci = np.linspace(0.01, 1, 50)
    st = np.sqrt(1 - ci ** 2) / 1.333
    ct = np.sqrt(1 - st ** 2)
    rs = (ci - 1.333 * ct) / (ci + 1.333 * ct)
    rp = (1.333 * ci - ct) / (1.333 * ci + ct)
    assert np.abs(np.array(Wt.fresnel_exact(mi.Float(ci))) - 0.5 * (rs ** 2 + rp ** 2)).max() < 1e-5
    # lower exponents raise F at mid angles (brighter reflections from above)
    assert np.all(np.array(Wt.fresnel(c, "schlick", 3.0))[1:-1] > s5[1:-1])


def _si(wi):
    si = dr.zeros(mi.SurfaceInteraction3f)
    si.wi = mi.Vector3f(*wi)
    si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
    si.n = mi.Normal3f(0, 0, 1)
    return si


@pytest.mark.parametrize("cfg", [dict(glossy_weight=1.0, shininess=30.0),
                                 dict(glossy_weight=1.0, shininess=5.0, fresnel="exact")])
def test_ocean_water_sampling_chi2(cfg):
    from mitsuba.chi2 import ChiSquareTest, BSDFAdapter, SphericalDomain
    d = {"type": "ocean_water", "upwelling": [0.3, 0.4, 0.5], **cfg}
    wi = [math.sin(0.8), 0.0, math.cos(0.8)]
    sample, pdf = BSDFAdapter("ocean_water", d, wi=wi)
    test = ChiSquareTest(domain=SphericalDomain(), sample_func=sample, pdf_func=pdf,
                         sample_dim=3, sample_count=200000, res=32)
    assert test.run()


def _albedo_quadrature(cos_o, rho, g, shininess, eta=1.333, n_theta=1200, n_phi=600):
    """Directional albedo of ocean_water written out independently (numpy midpoint
    quadrature over the hemisphere, Schlick-5 Fresnel by hand):
    F_o (1 - g) + F_o g int_{H+} (n+1)/(2 pi) max(0, wo.r)^n + (1 - F_o) rho int (1 - F_i) cos/pi."""
    f0 = ((eta - 1) / (eta + 1)) ** 2
    schlick = lambda c: f0 + (1 - f0) * (1 - np.clip(c, 0, 1)) ** 5
    th = (np.arange(n_theta) + 0.5) / n_theta * (np.pi / 2)
    ph = (np.arange(n_phi) + 0.5) / n_phi * (2 * np.pi)
    T, P = np.meshgrid(th, ph, indexing="ij")
    dw = np.sin(T) * (np.pi / 2 / n_theta) * (2 * np.pi / n_phi)
    wo = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], -1)
    sin_o = math.sqrt(1 - cos_o ** 2)
    r = np.array([-sin_o, 0.0, cos_o])              # mirror of wi = (sin_o, 0, cos_o)
    ca = np.maximum(wo @ r, 0.0)
    lobe = (shininess + 1) / (2 * np.pi) * ca ** shininess
    Fo = schlick(cos_o)
    up = np.sum((1 - schlick(np.cos(T))) * np.cos(T) / np.pi * dw)
    return Fo * (1 - g) + Fo * g * np.sum(lobe * dw) + (1 - Fo) * rho * up


def test_ocean_water_weights_furnace_and_reciprocity():
    rng = np.random.default_rng(0)
    n = 100000
    for cos_o in (0.95, 0.5, 0.1):
        wi = [math.sqrt(1 - cos_o ** 2), 0.0, cos_o]
        for rho in (0.0, 0.3, 1.0):
            b = mi.load_dict({"type": "ocean_water", "upwelling": [rho] * 3,
                              "glossy_weight": 0.3, "shininess": 50.0})
            si = _si(wi)
            bs, w = b.sample(mi.BSDFContext(), si, mi.Float(rng.random(n)),
                             mi.Point2f(rng.random(n), rng.random(n)))
            wr = np.array(w)[0]
            albedo, stderr = float(wr.mean()), float(wr.std() / math.sqrt(n))
            expected = _albedo_quadrature(cos_o, rho, g=0.3, shininess=50.0)
            assert albedo <= 1.0 + 1e-3
            assert abs(albedo - expected) < 4 * stderr + 1e-3, (cos_o, rho, albedo, expected)
            # smooth samples: weight = eval / pdf
            wo = bs.wo
            smooth = np.array(bs.sampled_type) != int(mi.BSDFFlags.DeltaReflection)
            f, pdf = b.eval_pdf(mi.BSDFContext(), si, wo)
            ratio = np.array(f)[0] / np.maximum(np.array(pdf), 1e-30)
            ok = smooth & (np.array(pdf) > 1e-6)
            assert np.allclose(np.array(w)[0][ok], ratio[ok], rtol=1e-3, atol=1e-6)
    # the up-welling lobe is reciprocal: f(wi, wo) cos_o = f(wo, wi) cos_i
    b = mi.load_dict({"type": "ocean_water", "upwelling": [0.5, 0.5, 0.5]})
    a1, a2 = rng.random((2, 500)) * [[1.4], [1.4]]
    v1 = np.stack([np.sin(a1), 0 * a1, np.cos(a1)], 1)
    v2 = np.stack([np.sin(a2) * np.cos(2.0), np.sin(a2) * np.sin(2.0), np.cos(a2)], 1)
    def ev(x, y):
        si = _si([mi.Float(x[:, i]) for i in range(3)])
        return np.array(b.eval(mi.BSDFContext(), si, mi.Vector3f(*[mi.Float(y[:, i]) for i in range(3)])))[0]
    assert np.allclose(ev(v1, v2) * v1[:, 2], ev(v2, v1) * v2[:, 2], rtol=1e-4, atol=1e-7)


def test_ocean_water_exponent_traverse_no_recompile_and_no_nan():
    b = mi.load_dict({"type": "ocean_water"})
    p = mi.traverse(b)
    si = _si([0.6, 0.0, 0.8])
    wo = mi.Vector3f(-0.3, 0.1, 0.95)
    vals = []
    for i, e in enumerate((5.0, 4.0, 3.0)):
        p["exponent"] = e
        p.update()
        with dr.scoped_set_flag(dr.JitFlag.KernelHistory):
            bs, w = b.sample(mi.BSDFContext(), si, mi.Float(0.0), mi.Point2f(0.5, 0.5))
            vals.append(float(np.array(w)[0][0]))
            h = dr.kernel_history()
        if i > 0:
            assert all(k["cache_hit"] for k in h if k["type"] == dr.KernelType.JIT)
    assert vals[0] < vals[1] < vals[2]        # mirror weight F grows as the exponent drops
    # degenerate inputs: grazing, below the surface, zero vectors -> finite
    for wi in ([0, 0, 1], [1, 0, 0], [0, 0, -1], [0, 0, 0]):
        si = _si(wi)
        bs, w = b.sample(mi.BSDFContext(), si, mi.Float(0.3), mi.Point2f(0.2, 0.7))
        f, pdf = b.eval_pdf(mi.BSDFContext(), si, wo)
        assert np.all(np.isfinite(np.array(w))) and np.all(np.isfinite(np.array(f)))
        assert np.all(np.isfinite(np.array(pdf)))


def test_height_at_world_lies_on_the_mesh():
    """The floating-body query (issue 8 uses it) returns the mesh's own surface."""
    T = mi.ScalarTransform4f
    rot = T().translate([3.0, -7.0, 1.5]) @ T().rotate([0, 0, 1], -40.0)
    sh = load_sea(to_world=rot, time=6.0, steepness=0.9)
    V, N, _ = mesh_arrays(sh)
    inner = np.abs(V[:, 0] - 3) ** 2 + np.abs(V[:, 1] + 7) ** 2 < 20 ** 2
    h, n = sh.height_at_world(V[inner, 0], V[inner, 1], iterations=40)
    assert np.abs(h - V[inner, 2]).max() < 2e-3
    assert np.abs(n - N[inner]).max() < 2e-3
    tilted = load_sea(to_world=T().rotate([1, 0, 0], 10.0))
    with pytest.raises(ValueError, match="tilts"):
        tilted.height_at_world(0.0, 0.0)


# ---------------------------------------------------------------------------------------
# anti-aliasing filter and a moving camera
# ---------------------------------------------------------------------------------------
def test_antialias_removes_waves_the_grid_cannot_carry(tmp_path):
    """Grid step 1 m: a 1.5 m wave (phase step 4.2 > pi) is removed; a 20 m wave (0.31)
    and a 3 m wave at 45 degrees (2.09 cos 45 = 1.48 < pi/2) are kept whole."""
    f = tmp_path / "w.csv"
    f.write_text("amplitude,wavelength,direction_deg,steepness,phase\n"
                 "0.5,20,0,0.5,0.3\n0.05,1.5,90,0.5,1.0\n0.1,3,45,0.5,2.0\n")
    d = {"type": "gerstner", "resolution": 41, "size": 40.0, "waves_file": str(f), "time": 1.0}
    V_on = mesh_arrays(mi.load_dict(d))[0]
    V_off = mesh_arrays(mi.load_dict({**d, "antialias": False}))[0]
    w = Waves.from_csv(f)
    x0, y0 = Gd.uniform_grid(40.0, 41)
    P_long = displace(w.subset(1), x0, y0, 1.0)[0]
    P_two = displace(Waves(w.amplitude[[0, 2]], w.wavelength[[0, 2]], w.direction[[0, 2]],
                           w.steepness[[0, 2]], w.phase[[0, 2]]), x0, y0, 1.0)[0]
    assert np.abs(V_off - displace(w, x0, y0, 1.0)[0]).max() < 1e-4
    inner = (np.abs(x0) < 19) & (np.abs(y0) < 19)     # central differences: 1 m steps
    # the filtered surface is exactly the sum of the two carried waves
    assert np.abs(V_on - P_two)[inner].max() < 1e-3
    assert np.abs(V_on - P_long)[inner].max() > 0.05        # the 3 m wave is still there
    assert np.abs(V_off - V_on)[inner].max() > 0.04         # the 1.5 m wave was removed


def _chain(e) -> str:
    """The messages of an exception and its causes (mi.render wraps a plugin's error)."""
    out = []
    while e is not None:
        out.append(str(e))
        e = e.__cause__ or e.__context__
    return " | ".join(out)


def _scene_with_projected_sea(yaw_deg=0.0):
    T = mi.ScalarTransform4f
    o = [0.0, 0.0, 4.0]
    a = math.radians(yaw_deg)
    return {"type": "scene", "integrator": {"type": "path", "max_depth": 2},
            "camera": {"type": "perspective", "fov": 60.0, "far_clip": 5000.0,
                       "to_world": T().look_at(origin=o, target=[40 * math.sin(a), 40 * math.cos(a), 0],
                                               up=[0, 0, 1]),
                       "film": {"type": "hdrfilm", "width": 24, "height": 16}},
            "sky": {"type": "constant"},
            "ocean": {"type": "gerstner", "wind_speed": 8.0, "resolution": 48,
                      "tessellation": "projected", "max_distance": 3000.0,
                      "sensor": {"type": "ref", "id": "camera"},
                      "bsdf": {"type": "ocean_water", "upwelling": 0.0}}}


def test_projected_grid_follows_the_camera():
    """The camera moves through mi.traverse: the grid follows at params.update(), whether
    or not the sea's own parameters change in the same update, in either order."""
    from mi_gems.validation.case_ocean import primary_hits
    scene = mi.load_dict(_scene_with_projected_sea())
    params = mi.traverse(scene)
    w, h = 24, 16
    below = np.repeat(np.arange(h), w) > h // 2 + 1      # pixels below the horizon
    assert primary_hits(scene)[0][below].all()
    T = mi.ScalarTransform4f

    def look(a):
        return T().look_at(origin=[0, 0, 4.0], target=[40 * math.sin(a), 40 * math.cos(a), 0],
                           up=[0, 0, 1])
    # turn by 120 degrees: the old grid lies outside the new view ...
    sea = [s for s in scene.shapes() if s.id() == "ocean"][0]
    old_x0 = np.array(sea.x0).copy()
    params["camera.to_world"] = look(2.1)
    params.update()
    assert np.abs(np.array(sea.x0) - old_x0).max() > 1.0      # ... and was rebuilt
    assert primary_hits(scene)[0][below].all()
    # camera and time in one update, in both orders
    for k, (first, second) in enumerate((("camera.to_world", "ocean.time"),
                                         ("ocean.time", "camera.to_world"))):
        vals = {"camera.to_world": look(-1.0 - k), "ocean.time": 0.5 + k}
        params[first] = vals[first]
        params[second] = vals[second]
        params.update()
        assert not sea.camera_moved()
        assert primary_hits(scene)[0][below].all()
    assert np.all(np.isfinite(np.array(mi.render(scene, spp=1))))


@pytest.mark.parametrize("cfg", [dict(roughness=0.25), dict(roughness=0.15, fresnel="exact"),
                                 dict(roughness=0.2, glossy_weight=0.5, shininess=20.0)])
def test_ocean_water_rough_reflection_sampling_chi2(cfg):
    """The rough (Beckmann) reflection that carries the unresolved waves' slopes."""
    from mitsuba.chi2 import ChiSquareTest, BSDFAdapter, SphericalDomain
    d = {"type": "ocean_water", "upwelling": [0.3, 0.4, 0.5], **cfg}
    for theta in (0.3, 1.2):
        sample, pdf = BSDFAdapter("ocean_water", d, wi=[math.sin(theta), 0.0, math.cos(theta)])
        test = ChiSquareTest(domain=SphericalDomain(), sample_func=sample, pdf_func=pdf,
                             sample_dim=3, sample_count=200000, res=32)
        assert test.run()


def test_rough_reflection_albedo_against_quadrature():
    """Directional albedo with roughness: the microfacet lobe written out independently
    (Beckmann D, Smith G1 of Walter et al. 2007, Schlick-5 by hand), numpy quadrature."""
    alpha, cos_o = 0.3, 0.6
    b = mi.load_dict({"type": "ocean_water", "upwelling": 0.0, "roughness": alpha})
    n = 200000
    rng = np.random.default_rng(2)
    si = _si([math.sqrt(1 - cos_o ** 2), 0.0, cos_o])
    _, w = b.sample(mi.BSDFContext(), si, mi.Float(rng.random(n)),
                    mi.Point2f(rng.random(n), rng.random(n)))
    wr = np.array(w)[0]
    f0 = (0.333 / 2.333) ** 2
    th = (np.arange(1500) + 0.5) / 1500 * (np.pi / 2)
    ph = (np.arange(800) + 0.5) / 800 * 2 * np.pi
    T, P = np.meshgrid(th, ph, indexing="ij")
    dw = np.sin(T) * (np.pi / 2 / 1500) * (2 * np.pi / 800)
    wo = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], -1)
    wi = np.array([math.sqrt(1 - cos_o ** 2), 0.0, cos_o])
    m = wo + wi
    m /= np.linalg.norm(m, axis=-1, keepdims=True)
    tan2 = (1 - m[..., 2] ** 2) / m[..., 2] ** 2
    D = np.exp(-tan2 / alpha ** 2) / (np.pi * alpha ** 2 * m[..., 2] ** 4)

    def g1(v):
        tan_t = np.sqrt(np.maximum(1 - v[..., 2] ** 2, 0)) / v[..., 2]
        a = 1 / (alpha * tan_t)
        return np.where(a < 1.6, (3.535 * a + 2.181 * a * a) / (1 + 2.276 * a + 2.577 * a * a), 1.0)
    G = g1(wo) * g1(np.broadcast_to(wi, wo.shape))
    Fm = f0 + (1 - f0) * (1 - np.clip(wo @ wi * 0 + np.sum(wi * m, -1), 0, 1)) ** 5
    albedo = np.sum(Fm * D * G / (4 * cos_o) * dw)
    assert float(wr.mean()) == pytest.approx(float(albedo), abs=float(4 * wr.std() / math.sqrt(n) + 2e-3))


def test_horizon_has_no_spikes_gaps_or_aliased_blotches():
    """The issue 7 sea (45 hand-made waves, 5 to 24 m long) seen to the horizon: the sea's
    top edge is the horizon row in every column and no pixel below it misses the sea;
    with the anti-aliasing the shading normals just below the horizon change smoothly,
    where point-sampled waves tilt them at random from pixel to pixel (the 'row of
    spikes')."""
    from mi_gems.validation.case_ocean_sea import horizon_band_normals, horizon_profile
    T = mi.ScalarTransform4f

    def scene(aa):
        return mi.load_dict({
            "type": "scene", "integrator": {"type": "path", "max_depth": 3},
            "camera": {"type": "perspective", "id": "camera", "fov": 60.0, "far_clip": 1e5,
                       "to_world": T().look_at([0, -20, 5], [0, 40, 0], [0, 0, 1]),
                       "film": {"type": "hdrfilm", "width": 192, "height": 108}},
            "ocean": {"type": "gerstner", "id": "ocean", "tessellation": "projected",
                      "waves_file": str(SCENES_DIR / "data" / "clear_sailing_waves.csv"),
                      "resolution": 150, "max_distance": 20000.0, "bound_sigmas": 4.0,
                      "time": 12.5, "antialias": aa, "sensor": {"type": "ref", "id": "camera"}}})
    band = {}
    for aa in (True, False):
        sc = scene(aa)
        prof = horizon_profile(sc)
        assert prof["columns_with_spikes"] == 0 and prof["columns_with_gaps"] == 0
        assert prof["holes_below_horizon_px"] == 0
        band[aa] = horizon_band_normals(sc)
    # resolved (lateral) waves still tilt the normals there, smoothly; aliased ones jump
    # from pixel to pixel (measured: 1.6 against 5.0 degrees)
    on, off = band[True], band[False]
    assert on["pixel_to_pixel_tilt_change_deg"] < 0.5 * off["pixel_to_pixel_tilt_change_deg"], band
    assert on["mean_tilt_deg"] < 0.6 * off["mean_tilt_deg"], band
