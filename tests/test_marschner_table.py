"""marschner_table: the lookup-table Marschner against the full model, its tables,
mip chain, border clamping, parameter validation, traverse rebuilds, sampling (chi2)."""
import math

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from mi_gems.hair import table as T
from mi_gems.hair.params import BLOND_SIGMA_A, DARK_SIGMA_A
from mi_gems.params import ParamError

FRAME = None


def _bsdf(kind="marschner_table", **kw):
    d = {"type": kind}
    for k, v in kw.items():
        d[k] = mi.ScalarColor3d(*v) if k == "sigma_a" else v
    return mi.load_dict(d)


def _rand_dirs(rng, n):
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    return v


def _si(wi):
    si = dr.zeros(mi.SurfaceInteraction3f, dr.width(wi))
    si.wi = wi
    si.sh_frame = mi.Frame3f(mi.Vector3f(1, 0, 0), mi.Vector3f(0, 1, 0), mi.Vector3f(0, 0, 1))
    return si


def _V(a):
    return mi.Vector3f(np.ascontiguousarray(a.T, dtype=np.float32))


def _lobe_error(bt, bm, n=200_000, seed=1):
    rng = np.random.default_rng(seed)
    wi, wo = _V(_rand_dirs(rng, n)), _V(_rand_dirs(rng, n))
    ctx = mi.BSDFContext()
    a = np.array(mi.luminance(bt.eval(ctx, _si(wi), wo)))
    b = np.array(mi.luminance(bm.eval(ctx, _si(wi), wo)))
    m = b > 1e-2 * np.percentile(b, 99)
    rel = np.abs(a - b)[m] / b[m]
    return rel.mean(), np.percentile(rel, 99)


@pytest.mark.parametrize("sigma,tol,tol99", [(BLOND_SIGMA_A, 0.02, 0.25), (DARK_SIGMA_A, 0.02, 0.25)], ids=["blond", "dark"])
def test_eval_matches_marschner_and_converges(sigma, tol, tol99):
    bm = _bsdf("marschner", sigma_a=sigma)
    errs = {r: _lobe_error(_bsdf(resolution=r, sigma_a=sigma, mipmap=False), bm) for r in (32, 128, 256)}
    mean128, p99_128 = errs[128]
    # about one percent at the default resolution (measured over 10^6 pairs: mean 1.0 % blond
    # and dark, 99th percentile 10.7 % / 18.2 %: python -m mi_gems.validation.case_marschner_table lobe_errors)
    assert mean128 < tol, errs
    assert p99_128 < tol99, errs
    # the table converges to the full model as the resolution grows
    assert errs[256][0] < errs[128][0] < errs[32][0], errs


def test_lobes_separately_match():
    """Each lobe alone (R; TT; TRT with its caustic) tabulates the same lobe of marschner."""
    for lobes in ("r", "tt", "trt"):
        e, _ = _lobe_error(_bsdf(resolution=128, lobes=lobes, mipmap=False),
                           _bsdf("marschner", lobes=lobes), n=100_000)
        assert e < 0.05, (lobes, e)


def test_nalu_compat_reuses_n_tt():
    full = _bsdf(resolution=64)
    compat = _bsdf(resolution=64, nalu_compat=True)
    assert full.tables.n_trt and full.tables.n.channels == 8
    assert not compat.tables.n_trt and compat.tables.n.channels == 4
    rng = np.random.default_rng(3)
    wi, wo = _V(_rand_dirs(rng, 20000)), _V(_rand_dirs(rng, 20000))
    # the compat evaluation is the full one with N_TRT replaced by N_TT
    t = full.tables
    swapped = T.LobeTables(m=t.m, n=t.n, n_trt=False, resolution=t.resolution, lobes=t.lobes,
                           nalu_compat=True, mipmap=t.mipmap, n_at_theta_i=t.n_at_theta_i)
    a = np.array(compat.tables.eval(wi, wo))
    b = np.array(swapped.eval(wi, wo))
    assert np.allclose(a, b, rtol=1e-5, atol=1e-7)
    # ...and it is measurably different from the full model (the demo's cost)
    c = np.array(t.eval(wi, wo))
    assert np.abs(a - c).sum() / np.abs(c).sum() > 1e-3


def test_texels_are_prefiltered_box_averages():
    """A texel stores the mean of the lobe over its footprint, not a point sample."""
    beta = math.radians(1.0)

    def m_fn(p, ti, to):
        th = 0.5 * (ti + to)
        return dr.exp(-0.5 * dr.square(th / beta)) / (beta * math.sqrt(2 * math.pi))

    res = 16
    tab = T.build_m_table(m_fn, res, sub=64)
    # row of sin theta_o = centre texel, integrate the exact function over one texel numerically
    i, j = res // 2, res // 2
    s = np.linspace(-1 + 2 * j / res, -1 + 2 * (j + 1) / res, 401)
    so = np.linspace(-1 + 2 * i / res, -1 + 2 * (i + 1) / res, 401)
    S, SO = np.meshgrid(s, so)
    th = 0.5 * (np.arcsin(S) + np.arcsin(SO))
    exact = np.exp(-0.5 * (th / beta) ** 2) / (beta * math.sqrt(2 * math.pi))
    assert tab[i, j, 0] == pytest.approx(exact.mean(), rel=0.02)
    # a point sample at the texel centre would be far off for this narrow lobe
    c = 0.5 * (np.arcsin(s.mean()) + np.arcsin(so.mean()))
    point = np.exp(-0.5 * (c / beta) ** 2) / (beta * math.sqrt(2 * math.pi))
    assert abs(point - exact.mean()) > 0.2 * exact.mean()


def test_mip_chain_is_box_filter_and_preserves_mean():
    rng = np.random.default_rng(0)
    for r in (16, 17, 100):
        lv0 = rng.random((r, r, 3)).astype(np.float32)
        levels = T.mip_levels(lv0, True)
        assert levels[-1].shape[:2] == (1, 1)
        for lv in levels:
            assert np.allclose(lv.mean(axis=(0, 1)), lv0.mean(axis=(0, 1)), rtol=1e-5)
    lv0 = rng.random((16, 16, 1))
    l1 = T.mip_levels(lv0, True)[1]
    assert np.allclose(l1[2, 3, 0], lv0[4:6, 6:8, 0].mean())


def test_lookup_clamps_at_borders_and_never_bleeds_between_levels():
    r = 16
    lv0 = np.zeros((r, r, 1), np.float32)
    lv0[:, 0] = 1.0                         # left column 1, rest 0
    lv0[0, :] += 2.0                        # top row +2
    atlas = T.MipAtlas(T.mip_levels(lv0, True))
    u = mi.Float([-5.0, -0.01, 0.0, 0.5 / r, 0.5, 1.0, 7.0])
    v = mi.Float([0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5])
    a = np.array(atlas.lookup(u, v)[0])
    assert np.allclose(a[:4], 1.0, atol=1e-5) and np.allclose(a[5:], 0.0, atol=1e-5)
    v2 = mi.Float([-3.0] * 7)
    b = np.array(atlas.lookup(u, v2)[0])
    assert np.allclose(b[:4], 3.0, atol=1e-5) and np.allclose(b[5:], 2.0, atol=1e-5)
    # every level: lookups outside [0, 1] return that level's edge texels, whatever is next to it
    for k, lv in enumerate(atlas.levels_np):
        s = lv.shape[0]
        for uu, vv, (yy, xx) in ((-1.0, -1.0, (0, 0)), (2.0, 2.0, (s - 1, s - 1)),
                                 (2.0, -1.0, (0, s - 1)), (-1.0, 2.0, (s - 1, 0))):
            val = np.array(atlas.lookup(mi.Float(uu), mi.Float(vv), mi.Float(float(k)))[0])[0]
            assert val == pytest.approx(lv[yy, xx, 0], rel=1e-5, abs=1e-6), (k, uu, vv)


def test_mip_level_follows_ray_footprint():
    b = _bsdf(resolution=128, beta=1.0)
    bn = _bsdf(resolution=128, beta=1.0, mipmap=False)
    rng = np.random.default_rng(4)
    n = 20000
    wi, wo = _V(_rand_dirs(rng, n)), _V(_rand_dirs(rng, n))
    ctx = mi.BSDFContext()
    si = _si(wi)
    # no ray differentials: level 0, identical to the table without mip chain
    e0, e1 = np.array(b.eval(ctx, si, wo)), np.array(bn.eval(ctx, si, wo))
    assert np.abs(e0 - e1).max() <= 1e-4 * np.abs(e1).max(), np.abs(e0 - e1).max() / np.abs(e1).max()
    # a pixel footprint of 0.002 at distance 0.05: 0.04 rad = 2.56 texels -> level log2(2.56)
    si.dp_du = mi.Vector3f(0.1, 0.0, 0.0)
    si.duv_dx = mi.Vector2f(0.02, 0.0)
    si.t = mi.Float(0.05)
    lvl = np.array(T.footprint_level(si, 128))
    assert np.allclose(lvl, math.log2(2.56), rtol=1e-5)
    a = np.array(b.eval(ctx, si, wo))
    ref = np.array(b.tables.eval(wi, wo, mi.Float(math.log2(2.56))))
    assert np.allclose(a, ref, rtol=1e-5, atol=1e-9)
    # the prefiltered levels blur the narrow R lobe: a visibly different, smoother result
    a0 = np.array(bn.eval(ctx, si, wo))
    assert np.abs(a - a0).sum() > 1e-3 * np.abs(a0).sum()


@pytest.mark.parametrize("res", [8, 15, 1025, 4096])
def test_bad_resolution_is_a_clear_error(res):
    with pytest.raises(Exception) as e:
        _bsdf(resolution=res)
    msg = str(e.value)
    assert "marschner_table" in msg and "resolution" in msg and "[16, 1024]" in msg


def test_shared_parameter_validation():
    with pytest.raises(Exception) as e:
        _bsdf(eta=0.5)
    assert "marschner_table: parameter 'eta'" in str(e.value)
    with pytest.raises(Exception) as e:
        _bsdf(bogus=1.0)
    assert "bogus" in str(e.value)


def test_traverse_rebuilds_only_affected_tables():
    b = _bsdf(resolution=32, mipmap=False)
    assert b.build_count == {"m": 1, "n": 1}
    params = mi.traverse(b)
    params.update()                                       # nothing changed -> no rebuild
    assert b.build_count == {"m": 1, "n": 1}
    params["alpha"] = mi.Float(-7.5)                      # same value -> no rebuild
    params.update()
    assert b.build_count == {"m": 1, "n": 1}
    params["sigma_a"] = mi.Color3f(1.0, 1.5, 2.0)         # absorption -> N (and sampling) only
    params.update()
    assert b.build_count == {"m": 1, "n": 2}
    params["beta"] = mi.Float(10.0)                       # longitudinal width -> M only
    params.update()
    assert b.build_count == {"m": 2, "n": 2}
    # the rebuilt BSDF equals one loaded with those parameters
    fresh = _bsdf(resolution=32, mipmap=False, sigma_a=(1.0, 1.5, 2.0), beta=10.0,
                  beta_tt=3.75, beta_trt=15.0)
    rng = np.random.default_rng(5)
    wi, wo = _V(_rand_dirs(rng, 5000)), _V(_rand_dirs(rng, 5000))
    ctx = mi.BSDFContext()
    a = np.array(b.eval(ctx, _si(wi), wo))
    c = np.array(fresh.eval(ctx, _si(wi), wo))
    assert np.allclose(a, c, rtol=1e-4, atol=1e-6)
    # dark hair: TRT falls below lobe_threshold -> not computed; every table is rebuilt without it
    params["sigma_a"] = mi.Color3f(*DARK_SIGMA_A)
    params.update()
    assert b.lobes == (0, 1) and not b.tables.n_trt and b.build_count == {"m": 3, "n": 3}
    with pytest.raises(Exception):
        params["eta"] = mi.Float(5.0)
        params.update()


def _stress_dirs(rng, n):
    d = _rand_dirs(rng, n)
    k = n // 8
    d[:k] = [0, 1, 0]                                   # along the fibre
    d[k:2 * k] = [0, -1, 0]
    d[2 * k:3 * k, 1] = np.sign(d[2 * k:3 * k, 1]) * (1 - 1e-7)
    d[3 * k:4 * k] = [1, 0, 0]                          # phi = 0 / pi with the other set
    return d / np.linalg.norm(d, axis=1, keepdims=True)


@pytest.mark.parametrize("kw", [
    dict(), dict(sigma_a=(0.0, 0.0, 0.0)), dict(sigma_a=(1e4, 1e4, 1e4)), dict(beta=0.5),
    dict(eccentricity=0.85), dict(eta=1.9), dict(eta=2.1, alpha=20.0, beta=30.0),
    dict(normalize=False, energy_conserving=False, nalu_compat=True), dict(lobes="trt", glint=5.0),
], ids=lambda kw: ",".join(f"{k}={v}" for k, v in kw.items()) or "default")
def test_stress_no_nan_or_inf(kw):
    b = _bsdf(resolution=16, **kw)
    rng = np.random.default_rng(7)
    n = 200_000
    wi = _stress_dirs(rng, n)
    wo = np.concatenate([_stress_dirs(rng, n // 2), -wi[n // 2:] * [1, 1, 1]])
    wo[3 * n // 8:n // 2] = [-1, 0, 0]
    wi[-10:] = np.nan                                   # garbage in: no NaN out, no stray gather
    wo[-20:-10] = [np.inf, 0, 0]
    wo[-30:-20] = 0.0
    si = _si(_V(wi))
    ctx = mi.BSDFContext()
    v, p = b.eval_pdf(ctx, si, _V(wo))
    assert np.all(np.isfinite(np.array(v))) and np.all(np.array(v) >= 0)
    assert np.all(np.isfinite(np.array(p))) and np.all(np.array(p) >= 0)
    u = rng.random((3, n)).astype(np.float32)
    u[0, :100] = 0.0
    u[1:, 100:200] = 1.0 - 1e-7
    bs, w = b.sample(ctx, si, mi.Float(u[0]), mi.Point2f(u[1], u[2]))
    w = np.array(w)
    assert np.all(np.isfinite(w)) and np.all(np.isfinite(np.array(bs.pdf)))
    assert np.all(np.isfinite(np.array(bs.wo)))


def test_sample_weight_is_eval_over_pdf_and_bounded():
    b = _bsdf(resolution=64)
    rng = np.random.default_rng(2)
    n = 100_000
    si = _si(_V(_rand_dirs(rng, n)))
    ctx = mi.BSDFContext()
    u = rng.random((3, n)).astype(np.float32)
    bs, w = b.sample(ctx, si, mi.Float(u[0]), mi.Point2f(u[1], u[2]))
    v, p = b.eval_pdf(ctx, si, bs.wo)
    ok = np.array(bs.pdf) > 0
    w, v, p = np.array(w)[:, ok], np.array(v)[:, ok], np.array(p)[ok]
    # the same density from sample() and pdf() (float rounding at grazing angles aside)
    agree = np.isclose(p, np.array(bs.pdf)[ok], rtol=1e-3)
    assert agree.mean() > 0.9995, agree.mean()
    assert np.allclose(w[:, agree], (v / p)[:, agree], rtol=2e-3, atol=1e-6)
    assert w.max() < 20.0, w.max()


@pytest.mark.parametrize("ti", [0.0, 60.0, 89.0])
def test_sampling_estimates_the_tabulated_albedo(ti):
    """E[weight] of table sampling = the integral of the table's eval (a quadrature,
    independent of the sampler), and both stay <= 1 (energy conserving)."""
    b = _bsdf(resolution=64, mipmap=False)
    ctx = mi.BSDFContext()
    t = math.radians(ti)
    x, wq = np.polynomial.legendre.leggauss(256)
    to, wt = x * math.pi / 2, wq * math.pi / 2
    ph = (np.arange(512) + 0.5) / 512 * 2 * math.pi - math.pi
    T, P = np.meshgrid(to, ph, indexing="ij")
    wo = np.stack([np.cos(T) * np.cos(P), np.sin(T), np.cos(T) * np.sin(P)], -1).reshape(-1, 3)
    wi1 = np.array([[math.cos(t), math.sin(t), 0.0]])
    v = np.array(b.eval(ctx, _si(_V(np.repeat(wi1, len(wo), 0))), _V(wo))).reshape(3, *T.shape)
    albedo = (v * (np.cos(T) * wt[:, None])[None]).sum((1, 2)) * (2 * math.pi / 512)
    n = 400_000
    rng = np.random.default_rng(8)
    u = rng.random((3, n)).astype(np.float32)
    bs, w = b.sample(ctx, _si(_V(np.repeat(wi1, n, 0))), mi.Float(u[0]), mi.Point2f(u[1], u[2]))
    w = np.array(w)
    assert np.all(np.array(bs.pdf) > 0)                       # no sample lost, even at 89 deg
    assert np.all(albedo <= 1.0 + 1e-3), albedo
    assert np.allclose(w.mean(1), albedo, rtol=0.01, atol=4 * w.std(1).max() / math.sqrt(n)), (w.mean(1), albedo)


def test_nalu_compat_samples_its_own_lobes():
    """nalu_compat evaluates TRT with N_TT: its sampler picks TRT with N_TT's energy too
    (before: TRT drawn with TRT's own, ~20x smaller, energy on blond hair: weights of 21),
    so weights stay bounded; and the demo's simplification creates energy, as documented
    (blond albedo ~1.37 at theta_i = 0: E[weight], unbiased, against the plain table's < 1)."""
    ctx = mi.BSDFContext()
    n = 200_000
    rng = np.random.default_rng(4)
    means = {}
    for compat in (True, False):
        b = _bsdf(nalu_compat=compat, sigma_a=BLOND_SIGMA_A)
        for ti in (0.0, 30.0):
            t = math.radians(ti)
            wi = np.repeat([[math.cos(t) * math.cos(0.4), math.sin(t), math.cos(t) * math.sin(0.4)]], n, 0)
            u = rng.random((3, n)).astype(np.float32)
            bs, w = b.sample(ctx, _si(_V(wi)), mi.Float(u[0]), mi.Point2f(u[1], u[2]))
            w = np.array(w)
            assert np.all(np.isfinite(w)) and w.max() < 8.0, (compat, ti, w.max())
            means[compat, ti] = w.mean(1)
    assert means[True, 0.0][0] > 1.2 and means[False, 0.0][0] < 1.0, means


from mi_gems.hair.chi2 import spherical_chi2  # noqa: E402


@pytest.mark.parametrize("hair", ["blond", "dark"])
def test_chi2_spherical_domain_up_to_grazing(hair):
    """mitsuba.chi2 (BSDFAdapter, ChiSquareTest, SphericalDomain, res 201) as for marschner:
    beta 10 and 20 deg, theta_i up to 89 deg, wi = (cos theta_i, sin theta_i, 0)."""
    sigma = [0.2, 0.3, 0.5] if hair == "blond" else list(DARK_SIGMA_A)
    runs = [(b, t) for b in (10.0, 20.0) for t in (0.0, 45.0, 80.0, 89.0)]
    fails = []
    for beta, ti in runs:
        r = spherical_chi2("marschner_table", {"beta": beta, "resolution": 32,
                                               "sigma_a": {"type": "rgb", "value": sigma}},
                           ti, 400_000, test_count=len(runs))
        assert r["histogram_sum"] > 1.0 - 1e-5, (beta, ti, r["histogram_sum"])
        if not r["passed"]:
            fails.append((beta, ti, r["p_value"]))
    assert not fails, fails


def test_chi2_eccentric_narrow_and_single_lobes():
    """Single lobes and narrow ones leave directions where the 32^2 table's lobe is exactly 0
    although the Gaussian theta proposal reaches them (up to 2.6 % of the samples, unbiased):
    BSDFAdapter would count those as lost, so here every sample with pdf > 0 counts."""
    runs = (30.0, 89.0)
    for extra in ({"eccentricity": 0.85}, {"beta": 2.0, "lobes": "r,trt"}, {"eta": 2.6}, {"lobes": "tt"},
                  {"energy_conserving": False}):
        ires = 16 if extra.get("beta", 10.0) < 5.0 else 4
        for ti in runs:
            r = spherical_chi2("marschner_table", {"resolution": 32, **extra}, ti, 300_000, ires=ires,
                               test_count=len(runs), count_zero_weights=True)
            assert r["passed"], (extra, ti, r["p_value"])
