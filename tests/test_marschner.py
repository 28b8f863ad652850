"""marschner BSDF: lobe maths, highlights, furnace, sampling (chi2), stress, parameters."""
import math

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from mi_gems.hair import marschner as mm
from mi_gems.hair import marschner_sampler as ms
from mi_gems.hair import marschner_solver as mso
from mi_gems.validation.ref_fibre_bruteforce import N_bruteforce
from mi_gems.hair import params as hp
from mi_gems.params import ParamError

BLOND = hp.BLOND_SIGMA_A
DARK = hp.DARK_SIGMA_A


def _dirs(theta, phi):
    theta, phi = np.broadcast_arrays(np.asarray(theta, float), np.asarray(phi, float))
    return mi.Vector3f(np.cos(theta) * np.cos(phi), np.sin(theta), np.cos(theta) * np.sin(phi))


def _sphere(n, rng):
    v = rng.normal(size=(3, n))
    return mi.Vector3f(v / np.linalg.norm(v, axis=0))


# ----------------------------------------------------------------- azimuthal term
def test_NR_matches_closed_form():
    prm = hp.resolve({})
    phi = np.linspace(-math.pi, math.pi, 401)[:-1]
    for td in (0.0, 0.4, -1.0, 1.45):
        n = np.array(mm.N(0, td, mi.Float(phi), prm))
        # independent: F at gamma = |phi|/2 with numpy Fresnel, jacobian cos(phi/2)/4
        eta = 1.55
        ep = math.sqrt(eta ** 2 - math.sin(td) ** 2) / math.cos(td)
        epp = eta ** 2 * math.cos(td) / math.sqrt(eta ** 2 - math.sin(td) ** 2)
        g = np.abs(phi) / 2
        def rs(n_):
            st = np.sin(g) / n_; ct = np.sqrt(np.maximum(1 - st ** 2, 0))
            return np.where(st >= 1, 1.0, ((np.cos(g) - n_ * ct) / (np.cos(g) + n_ * ct)) ** 2)
        def rp(n_):
            st = np.sin(g) / n_; ct = np.sqrt(np.maximum(1 - st ** 2, 0))
            return np.where(st >= 1, 1.0, ((n_ * np.cos(g) - ct) / (n_ * np.cos(g) + ct)) ** 2)
        ref = 0.5 * (rs(ep) + rp(epp)) * np.cos(phi / 2) / 4
        assert np.allclose(n[0], ref, rtol=2e-4, atol=1e-7)
        assert np.allclose(n[0], n[2])            # no absorption in R


def _bin_average_N(p, td, edges, prm, sub=24):
    x = (edges[:-1, None] + (np.arange(sub) + 0.5) / sub * np.diff(edges)[:, None]).ravel()
    n = np.array(mm.N(p, td, mi.Float(x), prm, caustic_on=False))
    return n.reshape(3, -1, sub).mean(-1).T


@pytest.mark.parametrize("p", [1, 2])
@pytest.mark.parametrize("td", [0.0, 0.5, -0.9])
def test_TT_TRT_roots_vs_bruteforce(p, td):
    """The root solvers against brute-force h-integration of the same phi(h) (no roots
    solved): the closed-form cubic roots reproduce the cubic phi, the Newton-polished roots
    (solver="exact") the exact phi.  (The model against the truth: test_marschner_trace.)"""
    prm = hp.resolve({"sigma_a": BLOND})
    edges = np.linspace(-math.pi, math.pi, 121)
    rel = (0.5 * (edges[1:] + edges[:-1]) + math.pi) % (2 * math.pi) - math.pi
    x = (edges[:-1, None] + (np.arange(24) + 0.5) / 24 * np.diff(edges)[:, None]).ravel()
    for solver, exact in (("cubic", False), ("exact", True)):
        ours = np.array(mm.N(p, td, mi.Float(x), prm, caustic_on=False, solver=solver)).reshape(3, -1, 24).mean(-1).T
        bf = N_bruteforce(p, td, edges, prm, n_h=1_000_000, exact=exact)
        # away from the TRT fold (integrable singularity, bin averages need the exact edge)
        smooth = bf[:, 0] > 0.02 * bf[:, 0].max()
        if p == 2:
            phic = float(np.array(mm.caustic(mi.Float(td), prm, solver=solver)[0])[0])
            smooth &= np.abs(np.abs(rel) - abs(phic)) > 0.12
        err = np.abs(ours[smooth, 0] - bf[smooth, 0]) / bf[smooth, 0]
        assert np.median(err) < 2e-3 and np.percentile(err, 90) < 0.02, (solver, np.median(err))


def test_cubic_solver_double_roots():
    rng = np.random.default_rng(3)
    P = -rng.uniform(0.05, 5.0, 200000)
    Q0 = 2.0 * np.sqrt((-P / 3.0) ** 3)               # D = 0 exactly: double root
    Q = Q0 * (1.0 + rng.choice([-1, 1], P.size) * 10.0 ** rng.uniform(-9, -1, P.size))
    Q *= rng.choice([-1, 1], P.size)
    xs, vs = mso.solve_depressed_cubic(mi.Float(P), mi.Float(Q))
    for x, v in zip(xs, vs):
        x, v = np.array(x, float), np.broadcast_to(np.array(v), P.shape)
        assert np.all(np.isfinite(x))
        r = np.abs(x ** 3 + P * x + Q) / (1.0 + np.abs(Q) + np.abs(P * x))
        assert np.max(r[v]) < 5e-5
    # at least one real root everywhere, three exactly where D < 0 (by margin)
    D = Q ** 2 / 4 + P ** 3 / 27
    three = np.broadcast_to(np.array(vs[1]), P.shape)
    far = np.abs(D) > 1e-4 * (Q ** 2 / 4)
    assert np.all(three[far] == (D[far] < 0))


def test_caustic_position_and_fade():
    prm = hp.resolve({})
    # exact fold: h_c = sqrt((4 - eta'^2)/3) (parentheses!), cubic fold close to it
    td = mi.Float(0.0)
    _, hc_exact, _, t = mm.caustic(td, prm, solver="exact")
    assert abs(float(hc_exact[0]) - math.sqrt((4 - 1.55 ** 2) / 3)) < 1e-5 and float(t[0]) == 1.0
    _, hc_cubic, _, _ = mm.caustic(td, prm)
    assert abs(float(hc_cubic[0]) - float(hc_exact[0])) < 0.1
    # theta_d such that eta' crosses 2: t fades from 1 to 0 over caustic_fade, phi_c -> 0
    tds = np.radians(np.linspace(0, 89, 400))
    phic, hc, dh, t = (np.array(x) for x in mm.caustic(mi.Float(tds), prm))
    ep = np.array(mm.bravais(1.55, mi.Float(tds))[0])
    assert np.all(t[ep < 2] == 1) and np.all(t[ep > 2.3 + 1e-3] == 0)
    assert np.all(np.diff(t) <= 1e-6)
    assert abs(phic[np.argmin(np.abs(ep - 2))]) < 0.05
    # N_TRT bounded through the fold (suppression cancels the cubic's singularity)
    phi = np.linspace(-math.pi, math.pi, 20001)
    for tdv in (0.0, 0.3, 0.6):
        n = np.array(mm.N(2, tdv, mi.Float(phi), prm))
        assert np.all(np.isfinite(n)) and n.max() < 2.0


# ----------------------------------------------------------------- highlights
def _count_peaks(y):
    y = np.asarray(y)
    thr = 0.03 * y.max()
    return int(np.sum((y[1:-1] > y[:-2]) & (y[1:-1] >= y[2:]) & (y[1:-1] > thr)))


def test_highlights_blond_vs_dark():
    ti = math.radians(30)
    to = np.radians(np.linspace(-89, 89, 713))
    # beta = 5 deg (Table 1 range 5-10): R (sd 2 beta in theta_o) and TRT (sd 4 beta) are
    # 2 (alpha_TRT - alpha_R) = 5 |alpha| apart in theta_o
    for sigma, expect_front in ((BLOND, 2), (DARK, 1)):
        prm = hp.resolve({"sigma_a": sigma, "beta": 5.0})
        wi = _dirs(np.full_like(to, ti), 0.0)
        back = np.array(mm.eval_local(wi, _dirs(to, 0.0), prm))[1]      # phi = 0
        front = np.array(mm.eval_local(wi, _dirs(to, math.pi), prm))[1]  # phi = pi
        assert _count_peaks(back) == expect_front
        pk = to[np.argmax(back)]
        # R peak at theta_o = -theta_i + 2 alpha_R
        assert abs(pk - (-ti + 2 * prm.alpha_r)) < math.radians(3)
        if sigma is BLOND:
            assert _count_peaks(front) >= 1 and front.max() > 0.5 * back.max()
        else:
            assert front.max() < 0.2 * back.max()


# ----------------------------------------------------------------- furnace
def albedo_quadrature(prm, theta_i, n_t=128, n_p=256):
    """Directional albedo int eval dw_o (rgb) by a product rule: Gauss-Legendre over theta_o
    (dw = cos theta_o dtheta_o dphi), midpoints over phi -- independent of the sampler."""
    x, w = np.polynomial.legendre.leggauss(n_t)
    to, wt = x * math.pi / 2, w * math.pi / 2
    ph = (np.arange(n_p) + 0.5) / n_p * 2 * math.pi - math.pi
    T, P = np.meshgrid(to, ph, indexing="ij")
    wi = _dirs(np.array([theta_i]), np.array([0.3]))
    v = np.array(mm.eval_local(wi, _dirs(T.ravel(), P.ravel() + 0.3), prm)).reshape(3, n_t, n_p)
    return (v * (np.cos(T) * wt[:, None])[None]).sum((1, 2)) * (2 * math.pi / n_p)


FURNACE_THETAS = (0.0, 15.0, 30.0, 45.0, 60.0, 70.0, 80.0, 85.0, 89.0)


@pytest.mark.parametrize("sigma", [(0.0, 0.0, 0.0), BLOND, DARK], ids=["clear", "blond", "dark"])
def test_white_furnace_energy_conserving(sigma):
    """energy_conserving (the default): the fibre never reflects more than it receives, at
    every theta_i from 0 to 89 deg; without absorption the R + TT albedo is the smooth
    fibre's R + TT energy (the traced fibre's, up to the Bravais-Fresnel error), and the
    importance-sampling estimator (E[weight]) agrees with the quadrature."""
    from mi_gems.validation import ref_fibre_trace as rt
    prm = hp.resolve({"sigma_a": sigma})
    for t in FURNACE_THETAS:
        ti = math.radians(t)
        a = albedo_quadrature(prm, ti)
        assert np.all(a <= 1.0 + 1e-3), (t, a)           # quadrature error of the rule < 1e-3
        if sigma == (0.0, 0.0, 0.0) and t <= 45:
            a_rtt = albedo_quadrature(prm.with_(lobes=(0, 1)), ti)[1]
            e = sum(rt.lobe_energy(p, ti, 50_000, eta=1.55)[1] for p in (0, 1))
            assert abs(a_rtt - e) < 0.01, (t, a_rtt, e)
        if t in (0.0, 60.0, 89.0):
            n = 200_000
            rng = np.random.default_rng(5)
            wi = _dirs(np.full(n, ti), np.full(n, 0.3))
            _, _, w, _, _ = ms.sample_local(wi, mi.Float(rng.random(n)), mi.Point2f(rng.random((2, n))), prm)
            w = np.array(w)
            assert np.allclose(w.mean(1), a, rtol=0.02, atol=3 * w.std(1).max() / math.sqrt(n)), (t, w.mean(1), a)


FUZZ_CORNERS = [
    {"eta": 1.2, "beta": 0.5, "alpha": -20.0, "glint": 5.0, "caustic_limit": 1.0, "caustic_width": 25.0},
    {"eta": 3.0, "beta": 30.0, "alpha": 20.0, "glint": 5.0, "caustic_limit": 1.0, "caustic_width": 10.0},
    {"eta": 1.55, "beta": 30.0, "alpha": -20.0, "glint": 5.0, "caustic_limit": 1.0, "eccentricity": 0.85},
    {"eta": 2.0, "beta": 2.0, "alpha": 10.0, "glint": 2.0, "eccentricity": 0.9},
]


@pytest.mark.parametrize("corner", FUZZ_CORNERS, ids=["eta1.2-narrow", "eta3-wide", "ecc-glint5", "eta2-ecc"])
def test_white_furnace_fuzz_corners(corner):
    """Albedo <= 1 at the corners of the fuzz grid (no absorption, the strongest glint, the
    widest and narrowest lobes, the most shifted, elliptical fibres), theta_i 0..89 deg."""
    prm = hp.resolve({"sigma_a": (0.0, 0.0, 0.0), **corner})
    for t in (0.0, 45.0, 80.0, 89.0):
        # a 1 deg wide R lobe needs a fine rule where its albedo is close to 1
        n_t = 1024 if corner["beta"] < 1.0 and t < 60 else 128
        a = albedo_quadrature(prm, math.radians(t), n_t=n_t)
        assert np.all(a <= 1.0 + 1e-3), (corner, t, a)


def test_paper_model_creates_energy():
    """energy_conserving=false is the paper's S (with M_p / 2): it reflects more than it
    receives at 60 deg (measured 1.053), and a strong glint adds more; the same parameters
    energy conserving stay below 1."""
    paper = hp.resolve({"sigma_a": (0.0, 0.0, 0.0), "energy_conserving": False})
    a60 = albedo_quadrature(paper, math.radians(60))[1]
    assert 1.03 < a60 < 1.08, a60
    glint = hp.resolve({"sigma_a": (0.0, 0.0, 0.0), "energy_conserving": False, "glint": 5.0, "caustic_limit": 1.0})
    assert albedo_quadrature(glint, 0.0)[1] > 1.2
    conserving = hp.resolve({"sigma_a": (0.0, 0.0, 0.0), "glint": 5.0, "caustic_limit": 1.0})
    assert albedo_quadrature(conserving, 0.0)[1] <= 1.0
    with pytest.raises(ParamError, match="normalize"):           # the printed M_p (area 2) is not conserving
        hp.resolve({"normalize": False})


# ----------------------------------------------------------------- sampling
from mi_gems.hair.chi2 import spherical_chi2  # noqa: E402

#: Mitsuba's SphericalDomain at res 201, as its test_hair.py tests `hair`, up to 0.99 pi/2
CHI2_THETAS = (0.0, 45.0, 80.0, 89.0)
CHI2_SAMPLES = 400_000


def _rgb(s):
    return {"type": "rgb", "value": list(s)}


@pytest.mark.parametrize("hair", ["blond", "dark"])
def test_chi2_spherical_domain_up_to_grazing(hair):
    """mitsuba.chi2 (BSDFAdapter, ChiSquareTest, SphericalDomain, res 201), wi = (cos theta_i,
    sin theta_i, 0), beta 10 and 20 deg, theta_i up to 89 deg; and no sample is lost (the
    histogram holds every sample: each one is a valid direction)."""
    sigma = (0.2, 0.3, 0.5) if hair == "blond" else DARK
    runs = [(b, t) for b in (10.0, 20.0) for t in CHI2_THETAS]
    fails = []
    for beta, ti in runs:
        r = spherical_chi2("marschner", {"beta": beta, "sigma_a": _rgb(sigma)}, ti, CHI2_SAMPLES,
                           test_count=len(runs))
        assert r["histogram_sum"] > 1.0 - 1e-6, (beta, ti, r["histogram_sum"])
        if not r["passed"]:
            fails.append((beta, ti, r["p_value"]))
    assert not fails, fails


@pytest.mark.parametrize("extra", [{"solver": "exact"}, {"energy_conserving": False}, {"eccentricity": 0.85},
                                   {"beta": 2.0, "lobes": "r,trt"}, {"eta": 2.6}],
                         ids=["exact", "paper", "eccentric", "narrow", "eta2.6"])
def test_chi2_variants(extra):
    """The same test for the exact solver (sampled with its own phi), the paper's model,
    an elliptical fibre, narrow lobes and a high index.  (A 4 deg wide R lobe is narrower
    than a cell at grazing angles: the harness's own quadrature then needs ires = 16.)"""
    runs = (0.0, 60.0, 89.0)
    ires = 16 if extra.get("beta", 10.0) < 5.0 else 4
    for ti in runs:
        r = spherical_chi2("marschner", {"sigma_a": _rgb(BLOND), **extra}, ti, 300_000, ires=ires,
                           test_count=len(runs))
        assert r["passed"], (extra, ti, r["p_value"], r["messages"][-300:])


def _weights(prm, n, rng, wi=None):
    wi = _sphere(n, rng) if wi is None else wi
    wo, pdf, w, lobe, valid = ms.sample_local(wi, mi.Float(rng.random(n)), mi.Point2f(rng.random((2, n))), prm)
    return wi, wo, np.array(pdf), np.array(w)


def test_sample_weights_bounded_and_consistent():
    rng = np.random.default_rng(11)
    worst = 0.0
    for sigma in (BLOND, DARK, (0, 0, 0)):
        for beta in (2.0, 7.5, 20.0):
            prm = hp.resolve({"sigma_a": sigma, "beta": beta})
            wi, wo, pdf, w = _weights(prm, 100000, rng)
            assert np.all(np.isfinite(w)) and np.all(w >= 0)
            worst = max(worst, float(w.max()))
            v, p = ms.eval_pdf_local(wi, wo, prm)
            v, p = np.array(v), np.array(p)
            ok = pdf > 0
            # sample() evaluates at the sampled angles, pdf() re-derives them from wo:
            # equal up to float32 conditioning of asin at the fibre's poles
            rel = np.abs(p[ok] - pdf[ok]) / pdf[ok]
            assert np.percentile(rel, 99.9) < 1e-4 and rel.max() < 1e-2
            assert np.allclose(v[:, ok] / p[ok], w[:, ok], rtol=2e-2, atol=1e-3)
            wrel = np.abs(v[:, ok] / p[ok] - w[:, ok]) / np.maximum(w[:, ok], 1e-6)
            assert np.percentile(wrel, 99.9) < 1e-4
            assert ok.all()                                   # every sample is a valid direction
    print(f"largest sample weight: {worst:.3f}")
    assert worst < 100.0


# ----------------------------------------------------------------- stress
def _stress_dirs(n, rng):
    k = n // 6
    special = []
    th = np.concatenate([np.full(k, math.pi / 2), np.full(k, -math.pi / 2), rng.uniform(-1.6, 1.6, n - 2 * k)])
    ph = rng.choice([0.0, math.pi, -math.pi, 1e-8], n)
    ph = np.where(rng.random(n) < 0.5, ph, rng.uniform(-4, 4, n))
    v = np.stack([np.cos(th) * np.cos(ph), np.sin(th), np.cos(th) * np.sin(ph)])
    v[:, : k // 2] = [[0], [1], [0]]          # exactly along the fibre
    v[:, k // 2: k] = [[0], [-1], [0]]
    special.append(v)
    return mi.Vector3f(rng.permutation(v.T).T.astype(np.float32))


STRESS_SETS = [
    {}, {"sigma_a": (0, 0, 0)}, {"sigma_a": (1e4, 1e4, 1e4)}, {"beta": 0.5},
    {"eccentricity": 0.85}, {"eta": 3.0}, {"eta": 1.2}, {"normalize": False, "energy_conserving": False, "beta": 30},
    {"eccentricity": 0.85, "beta": 0.5, "sigma_a": (0, 0, 0), "eta": 2.2},
]


@pytest.mark.parametrize("extra", STRESS_SETS)
def test_stress_no_nan(extra):
    n = 10 ** 6 // len(STRESS_SETS) * 2
    rng = np.random.default_rng(len(str(extra)))
    prm = hp.resolve(extra)
    wi, wo = _stress_dirs(n, rng), _stress_dirs(n, rng)
    v, p = ms.eval_pdf_local(wi, wo, prm)
    v, p = np.array(v), np.array(p)
    assert np.all(np.isfinite(v)) and np.all(v >= 0) and np.all(np.isfinite(p)) and np.all(p >= 0)
    _, wo2, pdf2, w2 = _weights(prm, n, rng, wi)
    assert np.all(np.isfinite(np.array(wo2))) and np.all(np.isfinite(pdf2)) and np.all(np.isfinite(w2))


def test_stress_sweep_eta_prime_crossing_two():
    """theta_d sweep through eta' = 2 on a dense phi grid: N finite, continuous in theta_d."""
    prm = hp.resolve({})
    tds = np.radians(np.linspace(-89.9, 89.9, 721))
    phi = np.linspace(-math.pi, math.pi, 721)
    T, P = np.meshgrid(tds, phi, indexing="ij")
    for p in (0, 1, 2):
        n = np.array(mm.N(p, mi.Float(T.ravel()), mi.Float(P.ravel()), prm)).reshape(3, *T.shape)
        assert np.all(np.isfinite(n)) and np.all(n >= 0)
    # energy of TRT continuous across eta' = 2 (no jump from the caustic switch)
    e = n[1].sum(1)
    jump = np.abs(np.diff(e)) / e.max()
    assert jump.max() < 0.05


hyp = pytest.importorskip("hypothesis")
from hypothesis import given, settings, strategies as st  # noqa: E402


@settings(max_examples=30, deadline=None)
@given(eta=st.floats(1.2, 3.0), beta=st.floats(0.5, 30), alpha=st.floats(-20, 20),
       ecc=st.floats(0.85, 1.0), sig=st.floats(0, 1e4), kg=st.floats(0.5, 5),
       wc=st.floats(10, 25), ti=st.floats(-math.pi / 2, math.pi / 2), to=st.floats(-math.pi / 2, math.pi / 2),
       ph=st.floats(-10, 10), norm=st.booleans())
def test_hypothesis_finite(eta, beta, alpha, ecc, sig, kg, wc, ti, to, ph, norm):
    # opaque values: one kernel for every example (no recompilation)
    prm = hp.resolve({"eta": eta, "beta": beta, "alpha": alpha, "eccentricity": ecc, "sigma_a": (sig,) * 3,
                      "glint": kg, "caustic_width": wc, "normalize": norm,
                      "energy_conserving": norm}).opaque()
    prm.use_eccentricity = True
    wi = _dirs(np.array([ti]), np.array([0.1]))
    wo = _dirs(np.array([to]), np.array([0.1 + ph]))
    v, p = ms.eval_pdf_local(wi, wo, prm)
    assert np.all(np.isfinite(np.array(v))) and np.all(np.array(v) >= 0)
    assert np.all(np.isfinite(np.array(p))) and np.all(np.array(p) >= 0)
    _, _, w, _, _ = ms.sample_local(wi, mi.Float(0.37), mi.Point2f(0.61, 0.12), prm)
    assert np.all(np.isfinite(np.array(w)))


# ----------------------------------------------------------------- parameters
@pytest.mark.parametrize("bad, name", [
    ({"eta": 0.5}, "eta"), ({"beta": 0.0}, "beta"), ({"eccentricity": 0.5}, "eccentricity"),
    ({"glint": 9.0}, "glint"), ({"caustic_width": 40.0}, "caustic_width"), ({"lobes": "r,xx"}, "lobes"),
    ({"sigma_a": {"type": "rgb", "value": [0.1, 0.2, 0.3]}, "eumelanin": 1.0}, "sigma_a"),
    ({"eumelanin": 1.0, "melanin": 0.5}, "sigma_a"), ({"melanin": 1.5}, "melanin"), ({"foo": 1.0}, "foo"),
])
def test_parameter_errors(bad, name):
    with pytest.raises(Exception) as e:
        mi.load_dict(dict(type="marschner", **bad))
    msg = str(e.value)
    assert f"marschner: parameter '{name}'" in msg


def test_absorption_mappings_and_defaults():
    prm = hp.resolve({"eumelanin": 1.3, "pheomelanin": 0.2})
    assert np.allclose(prm.sigma_a, [1.3 * 0.419 + 0.2 * 0.187, 1.3 * 0.697 + 0.2 * 0.4, 1.3 * 1.37 + 0.2 * 1.05])
    prm = hp.resolve({"melanin": 0.5, "melanin_redness": 0.25})
    q = -math.log(0.5)
    assert np.allclose(prm.sigma_a, [q * (0.75 * 0.506 + 0.25 * 0.343), q * (0.75 * 0.841 + 0.25 * 0.733),
                                     q * (0.75 * 1.653 + 0.25 * 1.924)])
    prm = hp.resolve({"alpha": -6.0, "beta": 8.0})
    assert np.allclose([prm.alpha_tt, prm.alpha_trt, prm.beta_tt, prm.beta_trt],
                       np.radians([3.0, 9.0, 4.0, 16.0]))
    # lobes: a disabled lobe contributes nothing
    wi, wo = _dirs(np.array([0.3]), np.array([0.0])), _dirs(np.array([-0.2]), np.array([3.0]))
    full = np.array(mm.eval_local(wi, wo, hp.resolve({})))
    parts = sum(np.array(mm.eval_local(wi, wo, hp.resolve({"lobes": l}))) for l in ("r", "tt", "trt"))
    assert np.allclose(full, parts, rtol=1e-5)


def test_traverse_updates_without_error():
    b = mi.load_dict({"type": "marschner"})
    si = dr.zeros(mi.SurfaceInteraction3f, 1)
    si.wi = dr.normalize(mi.Vector3f(0.3, 0.4, 0.8))
    wo = dr.normalize(mi.Vector3f(-0.3, -0.2, 0.9))
    v0 = np.array(b.eval(mi.BSDFContext(), si, wo))
    params = mi.traverse(b)
    for key in ("eta", "beta", "alpha", "sigma_a", "glint", "eccentricity"):
        assert key in params
    params["sigma_a"] = mi.Color3f(2.0, 3.0, 4.0)
    params.update()
    v1 = np.array(b.eval(mi.BSDFContext(), si, wo))
    assert np.all(v1 < v0 + 1e-7) and not np.allclose(v0, v1)
    params["eta"] = 5.0
    with pytest.raises(Exception, match="eta"):
        params.update()


def test_eval_on_bare_interaction_matches_model():
    b = mi.load_dict({"type": "marschner", "sigma_a": {"type": "rgb", "value": list(BLOND)}})
    rng = np.random.default_rng(2)
    n = 5000
    si = dr.zeros(mi.SurfaceInteraction3f, n)
    si.wi = _sphere(n, rng)
    si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
    wo = _sphere(n, rng)
    v = np.array(b.eval(mi.BSDFContext(), si, wo))
    ref = np.array(mm.eval_local(si.wi, wo, hp.resolve({"sigma_a": BLOND})))
    assert np.allclose(v, ref, rtol=1e-5, atol=1e-7)
    v2, p2 = b.eval_pdf(mi.BSDFContext(), si, wo)
    assert np.allclose(np.array(v2), v, rtol=1e-6) and np.allclose(np.array(p2), np.array(b.pdf(mi.BSDFContext(), si, wo)))


@pytest.mark.parametrize("plugin", ["marschner", "marschner_table"])
def test_rejected_traverse_update_is_not_kept(plugin):
    """A traverse update out of range raises, keeps the last accepted value, and later
    updates through the same SceneParameters still take effect."""
    b = mi.load_dict({"type": plugin, **({"resolution": 16} if plugin == "marschner_table" else {})})
    p = mi.traverse(b)
    p["eta"] = 0.5
    with pytest.raises(Exception, match=f"{plugin}: parameter 'eta' = 0.5 is out of range"):
        p.update()
    assert b.state.values()["eta"] == pytest.approx(1.55)
    p["eta"] = 1.7
    p.update()
    assert b.state.values()["eta"] == pytest.approx(1.7)


# ----------------------------------------------------------------- lobes too weak to compute
def test_lobe_threshold_drops_only_what_it_may():
    """lobe_threshold (default 1e-4): dark hair does not compute TRT (its largest albedo is
    6e-6 of R's smallest); blond computes every lobe.  The bound holds: the dropped lobe's
    albedo (independent quadrature of eval with that lobe alone) stays below threshold x
    R's albedo at every theta_i, and the BSDF with and without the lobe differ by no more."""
    dark = mi.load_dict({"type": "marschner", "sigma_a": _rgb(DARK)})
    blond = mi.load_dict({"type": "marschner", "sigma_a": _rgb(BLOND)})
    assert dark.lobes == (0, 1) and blond.lobes == (0, 1, 2)
    assert mi.load_dict({"type": "marschner", "sigma_a": _rgb(DARK), "lobe_threshold": 0.0}).lobes == (0, 1, 2)
    b = dark.state.bounds
    assert b["TRT_max"] <= 0.5e-4 * b["R_min"] < b["TT_max"]
    trt = hp.resolve({"sigma_a": DARK, "lobes": "trt"})
    r = hp.resolve({"sigma_a": DARK, "lobes": "r"})
    for t in (0.0, 30.0, 60.0, 85.0):
        a_trt = albedo_quadrature(trt, math.radians(t)).max()
        a_r = albedo_quadrature(r, math.radians(t)).min()
        assert a_trt <= 1e-4 * a_r, (t, a_trt, a_r)
    # updating the absorption through mi.traverse re-decides (and a lighter hair gets TRT back)
    p = mi.traverse(dark)
    p["sigma_a"] = mi.Color3f(*BLOND)
    p.update()
    assert dark.lobes == (0, 1, 2)
