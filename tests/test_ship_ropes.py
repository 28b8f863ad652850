"""Phone-wire ropes (mi_gems.ship.phonewire, the phonewire BSDF): Persson's clamp, exact
expected coverage against the analytic silhouette of a wire at any distance, lower
noise than the unclamped wire, unbiased for every split, re-clamped when the camera
moves without recompiling; the rigging's catenaries against the independent reference
of mi_gems.sim.reference; swaying ropes stay pinned."""
import math

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from mi_gems.hair.curvefile import write_curves
from mi_gems.ship import phonewire as PW

T = mi.ScalarTransform4f
W, H, FOV = 64, 48, 60.0


def test_clamp_formula_is_persson():
    # Persson: pixel size at depth w = w tan(fov_y / 2) / (H / 2); with min_pixel_width 1
    # the clamped radius is half of it
    h = PW.pixel_radius_per_depth(FOV, W, 1.0)
    fov_y = 2 * math.atan(math.tan(math.radians(FOV) / 2) * H / W)
    for w in (1.0, 37.0, 900.0):
        assert h * w == pytest.approx(0.5 * w * math.tan(fov_y / 2) / (H / 2), rel=1e-12)
    r = np.array([0.01, 0.01, 0.5, 0.0])
    d = np.array([1.0, 400.0, 400.0, -5.0])
    rc = PW.clamp_radius(r, d, h)
    a = PW.wire_opacity(r, d, h)
    assert np.all(rc >= r) and np.all((a > 0) | (r == 0)) and np.all(a <= 1)
    assert np.allclose(a * rc, r)                        # expected coverage 2 r_c a = 2 r
    assert np.all(np.isfinite(a)) and PW.wire_opacity(0.01, 50.0, 0.0) == 1.0
    with pytest.raises(ValueError):
        PW.pixel_radius_per_depth(200.0, W)


def _wire_scene(tmp_path, d, length_frac=0.4, elev=0.0, bsdf=None, kind="linearcurve",
                radius=0.01, n=12, name="w.txt", rows=None, integrator="path"):
    xs = np.linspace(-length_frac * d, length_frac * d, n) / 2
    pts = np.array([np.stack([xs, np.full_like(xs, d), np.full_like(xs, e * d)], 1)
                    for e in (rows or (elev,))])
    f = write_curves(tmp_path / name, pts, radius)
    black = {"type": "diffuse", "reflectance": 0.0}
    return mi.load_dict({
        "type": "scene", "integrator": {"type": integrator, "max_depth": 3},
        "sensor": {"type": "perspective", "fov": FOV,
                   "to_world": T().look_at(origin=[0, 0, 0], target=[0, 1, 0], up=[0, 0, 1]),
                   "film": {"type": "hdrfilm", "width": W, "height": H, "rfilter": {"type": "box"}},
                   "sampler": {"type": "independent"}},
        "env": {"type": "constant", "radiance": 1.0},
        "wire": {"type": kind, "filename": str(f), "bsdf": bsdf or black}})


def _analytic_coverage(d, length_frac, elev, radius=0.01):
    """Pixel area of a straight wire across the view at depth d, height elev d (pinhole):
    image length f L / d and width 2 r f / D * (1 + (z/d)^2) (D the distance, the tilt of
    the image plane), f = (W / 2) / tan(fov / 2)."""
    f = (W / 2) / math.tan(math.radians(FOV) / 2)
    length = f * length_frac
    D = d * math.sqrt(1 + elev * elev)
    width = 2 * radius * f / D * (1 + elev * elev)
    return length * width


@pytest.mark.parametrize("d,elev", [(30.0, 0.0), (120.0, 0.25), (480.0, -0.2)])
def test_expected_coverage_is_the_true_wires_at_every_distance(tmp_path, d, elev):
    pw_bsdf = {"type": "phonewire", "material": {"type": "diffuse", "reflectance": 0.0}}
    scene = _wire_scene(tmp_path, d, 0.4, elev, pw_bsdf)
    wires = PW.PhoneWires(scene)
    wires.update()
    r = np.array(mi.traverse(scene)["wire.control_points"]).reshape(-1, 4)[:12, 3]
    h = PW.pixel_radius_per_depth(FOV, W)
    assert np.allclose(r, np.maximum(0.01, h * d), rtol=1e-5)   # clamped: sub-pixel at all d
    img = np.array(mi.render(scene, spp=1024, seed=1))[..., 0]
    cov = float((1 - img).sum())
    truth = _analytic_coverage(d, 0.4, elev)
    assert cov == pytest.approx(truth, rel=0.025), (cov, truth)


def test_short_distant_wire_ends_do_not_add_coverage(tmp_path):
    # 12 px long, 0.02 px wide: the widened caps alone would add pi / (2 * 12) = 13 %
    d = 400.0
    scene = _wire_scene(tmp_path, d, 0.2, 0.0, {"type": "phonewire", "material": {"type": "diffuse",
                                                                                "reflectance": 0.0}})
    PW.PhoneWires(scene).update()
    cov = float((1 - np.array(mi.render(scene, spp=512, seed=2))[..., 0]).sum())
    assert cov == pytest.approx(_analytic_coverage(d, 0.2, 0.0), rel=0.03)


def test_clamped_wire_is_far_less_noisy_than_the_true_one(tmp_path):
    d = 200.0
    true = _wire_scene(tmp_path, d, 0.4, 0.0)
    clamped = _wire_scene(tmp_path, d, 0.4, 0.0, {"type": "phonewire", "material": {
        "type": "diffuse", "reflectance": 0.0}}, name="w2.txt")
    PW.PhoneWires(clamped).update()
    truth = _analytic_coverage(d, 0.4, 0.0)
    err = {}
    for k, sc in (("true", true), ("clamped", clamped)):
        covs = [float((1 - np.array(mi.render(sc, spp=4, seed=s))[..., 0]).sum()) for s in range(8)]
        err[k] = np.sqrt(np.mean((np.array(covs) - truth) ** 2)) / truth
    # the unclamped wire is hit by ~1 % of the samples: its coverage is a lottery at 4 spp
    assert err["clamped"] < 0.2 * err["true"], err
    assert err["clamped"] < 0.15


@pytest.mark.parametrize("split", [1.0, 2.0, 8.0])
def test_unbiased_for_every_split(tmp_path, split):
    # grey convex wires under a constant sky reflect rho L: they take cov (1 - rho) away.
    # volpath: its shadow rays see the widened wires' 1 - alpha (path's are opaque to them,
    # which darkens wires that see other wires by their widened silhouettes, ~1 % here)
    d, rho = 60.0, 0.5
    bsdf = {"type": "phonewire", "split": split, "material": {"type": "diffuse", "reflectance": rho}}
    scene = _wire_scene(tmp_path, d, 1.0, 0.0, bsdf, n=4, rows=(-0.3, -0.15, 0.0, 0.15, 0.3),
                        integrator="volpath")
    PW.PhoneWires(scene).update()
    # split = 1 is Mitsuba's stochastic mask: a Bernoulli coverage, ~5 % noise per 1024 spp
    runs = 4 if split == 1.0 else 1
    lost = np.mean([float((1 - np.array(mi.render(scene, spp=1024, seed=3 + k))[..., 0]).sum())
                    for k in range(runs)])
    truth = sum(_analytic_coverage(d, 1.0, e) for e in (-0.3, -0.15, 0.0, 0.15, 0.3))
    assert lost == pytest.approx(truth * (1 - rho), rel=0.06 if split == 1.0 else 0.025)


def test_bspline_ropes_and_camera_moves_without_recompiling(tmp_path):
    from mi_gems.render import kernel_stats
    scene = _wire_scene(tmp_path, 80.0, 0.4, 0.0, {"type": "phonewire", "material": {
        "type": "diffuse", "reflectance": 0.3}}, kind="bsplinecurve")
    params = mi.traverse(scene)
    wires = PW.PhoneWires(scene, params)
    key = "sensor.to_world"
    poses = [T().look_at(origin=[0, -z, 0], target=[0, 1, 0], up=[0, 0, 1]) for z in (0, 20, 40, 60)]
    radii = []
    for k, M in enumerate(poses):
        if k == 2:
            ks = kernel_stats()
            stats = ks.__enter__()
        params[key] = M
        params.update()
        wires.update()
        radii.append(np.array(params["wire.control_points"]).reshape(-1, 4)[0, 3])
        img = np.array(mi.render(scene, spp=2, seed=k))
    ks.__exit__(None, None, None)
    assert stats.compiled == 0, stats
    assert np.all(np.diff(radii) > 0)              # farther camera: wider clamped ropes
    assert np.all(np.isfinite(img))
    wires.release()
    assert np.array(params["wire.control_points"]).reshape(-1, 4)[0, 3] == pytest.approx(0.01)


def test_load_scene_clamps_and_a_second_updater_keeps_true_radii(tmp_path):
    from mi_gems.render import load_scene
    xs = np.linspace(-20, 20, 6)       # the default sensor looks along +z
    f = write_curves(tmp_path / "x.txt", np.stack([xs, 0 * xs, np.full_like(xs, 100.0)], 1)[None], 0.01)
    scene = load_scene({"type": "scene", "sensor": {"type": "perspective", "fov": FOV,
                        "film": {"type": "hdrfilm", "width": W, "height": H}},
                        "w": {"type": "linearcurve", "filename": str(f),
                              "bsdf": {"type": "phonewire", "material": {"type": "diffuse"}}}})
    p = mi.traverse(scene)
    r = np.array(p["w.control_points"]).reshape(-1, 4)[:6, 3]
    assert np.all(r > 0.05)                                     # clamped at load
    again = PW.PhoneWires(scene, p)
    assert np.allclose(np.array(again.shapes["w"]["true"]).reshape(-1, 4)[:6, 3], 0.01)


def test_mixed_radii_in_one_shape_are_refused(tmp_path):
    pts = np.stack([np.linspace(0, 1, 4), np.ones(4), np.zeros(4), [0.01, 0.01, 0.02, 0.02]], 1)[None]
    f = write_curves(tmp_path / "m.txt", pts)
    scene = mi.load_dict({"type": "scene", "w": {"type": "linearcurve", "filename": str(f),
                          "bsdf": {"type": "phonewire", "material": {"type": "diffuse"}}}})
    with pytest.raises(ValueError, match="own shape"):
        PW.PhoneWires(scene)
    with pytest.raises(Exception, match="phonewire"):
        mi.load_dict({"type": "phonewire"})


# ---------------------------------------------------------------------------------------
# rigging geometry
# ---------------------------------------------------------------------------------------
def test_catenary_against_the_reference_sag():
    from mi_gems.ship.rigging import catenary
    from mi_gems.sim.reference import catenary_sag, chain_equilibrium
    for span, slack in ((10.0, 0.01), (25.0, 0.002), (3.0, 0.1)):
        p = catenary([[0, 0, 5]], [[span, 0, 5]], slack, 401)[0]
        assert 5 - p[:, 2].min() == pytest.approx(catenary_sag(span, span * (1 + slack)), rel=1e-4)
    # independent of the closed form: the exact equilibrium of a discrete chain of 400
    # equal links (its catenary limit; measured 3e-6 at 400 links, 8e-7 at 800), level
    # and inclined (largest drop below the chord)
    for a, b, slack in (([0, 0, 5], [10, 0, 5], 0.01), ([0, 0, 0], [6, 8, -7], 0.004),
                        ([0, 0, 0], [3, 0, 0], 0.1)):
        a, b = np.array(a, float), np.array(b, float)
        L = (1 + slack) * np.linalg.norm(b - a)
        chain = np.asarray(chain_equilibrium(a, b, np.full(400, L / 400)))
        p = catenary([a], [b], slack, 2001)[0]

        def drop(q):
            t = (q[:, :2] - a[:2]) @ (b - a)[:2] / ((b - a)[:2] @ (b - a)[:2])
            return (a[2] + t * (b - a)[2] - q[:, 2]).max()
        assert drop(p) == pytest.approx(drop(chain), rel=2e-5)
    # inclined, any azimuth: ends exact, length (1 + slack) |b - a|
    a = np.array([[1.0, 2.0, 20.0], [0, 0, 0], [5, 5, 5]])
    b = np.array([[4.0, -3.0, 3.0], [0.0, 0.0, 9.0], [6, 5, 5]])
    s = np.array([0.004, 0.01, 0.0])
    p = catenary(a, b, s, 2001)
    assert np.allclose(p[:, 0], a) and np.allclose(p[:, -1], b, atol=1e-9)
    L = np.linalg.norm(np.diff(p, axis=1), axis=2).sum(axis=1)
    assert np.allclose(L[[0, 2]], ((1 + s) * np.linalg.norm(b - a, axis=1))[[0, 2]], rtol=1e-5)
    # a vertical rope has no catenary: the straight segment
    assert np.all(np.isfinite(p)) and np.allclose(p[1, :, :2], 0.0)


def test_rigging_of_the_ship():
    from mi_gems.ship import Ship
    from mi_gems.ship.rigging import RADII
    ship = Ship()
    rg = ship.rigging
    c = rg.count()
    assert c["standing"] >= 60 and c["ratlines"] >= 100 and c["running"] >= 20
    assert set(c) == set(RADII)
    kinds = {r.kind for rs in rg.ropes.values() for r in rs}
    assert {"shroud", "stay", "backstay", "ratline", "halyard", "lift", "brace"} <= kinds
    # shrouds end at the ship's sides, stays on the centreline; symmetric rigging
    for r in rg.ropes["standing"]:
        if r.kind == "stay":
            assert abs(r.a[0]) < 1e-9 and abs(r.b[0]) < 1e-9
    pts = np.concatenate([v.reshape(-1, 3) for v in rg.strands.values()])
    assert np.allclose(np.sort(pts[:, 0]), np.sort(-pts[:, 0]), atol=1e-9)
    # every rope hangs below its chord (gravity), by about the sag of its slack s,
    # L sqrt(3 s / 8) (small-sag parabola), never more
    for cls, v in rg.strands.items():
        chord = v[:, :1] + np.linspace(0, 1, v.shape[1])[None, :, None] * (v[:, -1:] - v[:, :1])
        assert (chord - v)[..., 2].min() > -1e-9
        e = v[:, -1] - v[:, 0]
        L = np.linalg.norm(e, axis=1)
        u = e / L[:, None]
        rel = v - v[:, :1]
        perp = np.linalg.norm(rel - np.einsum("spk,sk->sp", rel, u)[..., None] * u[:, None], axis=2)
        slack = np.array([r.slack for r in rg.ropes[cls]])
        assert np.all(perp.max(axis=1) <= 1.05 * L * np.sqrt(3 * slack / 8) + 1e-9), cls


@pytest.mark.parametrize("dt", [1 / 240, 1 / 30, 1 / 15])
def test_swaying_ropes_stay_pinned_to_the_rolling_ship(dt):
    from mi_gems.ship import Ship
    from mi_gems.ship.rigging import RopeSim
    from mi_gems.sim.boat import rotation_xyz
    from mi_gems.sim.particles import SolverParams
    strands = Ship().rigging.strands["running"]
    sim = RopeSim(strands, SolverParams(iterations=20, damping=0.02, frame="head", tethers=False,
                                        wind=(0.0, 9.0, 0.0), wind_drag=0.3))
    moved = 0.0
    for k in range(int(1.0 / dt)):
        t = k * dt
        M = np.eye(4)
        M[:3, :3] = rotation_xyz(0.0, 0.12 * math.sin(2 * math.pi * t / 5.0), 0.6)
        M[:3, 3] = [10.0, 60.0, 0.5 * math.sin(2 * math.pi * t / 7.0)]
        sim.step(dt, M)
        loc = sim.local()
        assert np.all(np.isfinite(loc))
        moved = max(moved, float(np.abs(loc - strands).max()))
    assert np.allclose(loc[:, 0], strands[:, 0], atol=1e-9) and np.allclose(loc[:, -1], strands[:, -1], atol=1e-9)
    seg = np.linalg.norm(np.diff(loc, axis=1), axis=2)
    rest = np.linalg.norm(np.diff(strands, axis=1), axis=2)
    assert np.abs(seg / rest - 1).max() < 0.02
    assert 0.01 < moved < 3.0                 # it sways, within reason
