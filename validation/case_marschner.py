"""Validation of the ``marschner`` BSDF.

Cases
-----
``marschner_vs_hair``
    A MODEL DIFFERENCE, not an error against the truth: on the same blond hair
    (nalu_hair.xml) the reference is ``marschner`` itself at 1024 spp, and the points are
    Mitsuba's ``hair`` (Chiang et al. 2016: energy conserving, near field, p >= 3 lobes,
    logistic azimuthal roughness) and ``marschner`` at low spp.  The ``hair`` family's
    error floor is how far Chiang's model is from Marschner's; it says nothing about which
    is right.  What anchors the family: (1) the ``marschner`` points fall to the
    reference's own noise (the harness estimates it from a second seed), so the reference
    is a converged render of the model; (2) the model itself is checked, lobe by lobe,
    against the traced fibre of :mod:`mi_gems.validation.ref_fibre_trace` (``extra``:
    ``fibre_trace``), which shares no code with it.
``marschner_vs_hair_dark``
    The same on dark hair (only R survives the absorption; the models agree more closely).
``marschner_cubic``
    Images of the paper's cubic phi(p, gamma) versus the exact phi(p, h) (the cubic's roots
    polished by Newton steps, ``solver="exact"``): reference ``exact`` at high spp, points
    ``cubic`` -- the image-space cost of the cubic approximation.

``extra`` (of ``marschner_vs_hair``) reports the lobe-level figures: the model against the
traced fibre (exact roots and the paper's cubic, R/TT/TRT, with and without absorption,
theta_d 0 / 0.5 / 1 rad, and the polarisation-exact tracer), the elliptical caustic against a
traced ellipse, the white-furnace albedo against theta_i (independent quadrature; energy
conserving and the paper's S), the fraction of lost samples against theta_i, the largest
sample weight, a chi2 sweep with Mitsuba's SphericalDomain up to 89 deg, and a stress sweep.
Run alone: ``python -m mi_gems.validation.case_marschner [--quick]`` (prints the JSON).
"""
from __future__ import annotations

import math
import re

import numpy as np

from mi_gems.io import atomic_path
from mi_gems.paths import SCENES_DIR, cache_dir
from mi_gems.validate import Case, Point, Render

SCENE = "nalu_hair.xml"
DARK = "nalu_hair_dark.xml"


def _solver_scene() -> str:
    """nalu_hair.xml with the hair BSDF fixed to marschner and a $solver default (written
    to the cache folder; the bundled XML stays the single source of the scene)."""
    text = (SCENES_DIR / SCENE).read_text()
    text = text.replace('<bsdf type="$bsdf_type" id="hair_bsdf">',
                        '<bsdf type="marschner" id="hair_bsdf">\n        <string name="solver" value="$solver"/>')
    text = text.replace('<default name="bsdf_type" value="marschner"/>',
                        '<default name="solver" value="cubic"/>')
    text = re.sub(r'value="data/', f'value="{SCENES_DIR.as_posix()}/data/', text)
    path = cache_dir() / "nalu_hair_solver.xml"
    if not path.is_file() or path.read_text() != text:
        with atomic_path(path) as tmp:
            with open(tmp, "w") as f:
                f.write(text)
    return str(path)


def _appearance_case(name, scene, desc, quick):
    full, small = (128, 128), (48, 48)

    def pts(size, spps, hair_spps):
        out = [Point(family="hair (Chiang 2016)", label=f"spp={s}", x={"spp": s},
                     job=Render(scene, spp=s, size=size, params={"bsdf_type": "hair"}))
               for s in hair_spps]
        out += [Point(family="marschner", label=f"spp={s}", x={"spp": s},
                      job=Render(scene, spp=s, size=size, params={"bsdf_type": "marschner"}))
                for s in spps]
        return out

    return Case(name=name, description=desc,
                reference=Render(scene, spp=1024, size=full, params={"bsdf_type": "marschner"}),
                quick_reference=Render(scene, spp=256, size=small, params={"bsdf_type": "marschner"}),
                points=pts(full, (4, 16, 64), (4, 16, 64, 256)),
                quick_points=pts(small, (8,), (16,)),
                extra=_extra if name == "marschner_vs_hair" else None)


def cases():
    solver = _solver_scene()
    full, small = (128, 128), (48, 48)
    cubic = Case(
        name="marschner_cubic",
        description="marschner with the paper's cubic phi(p, gamma) against the exact phi(p, h) "
                    "(Newton-polished roots, solver=exact) on nalu_hair.xml: the image-space "
                    "cost of the cubic approximation.",
        reference=Render(solver, spp=1024, size=full, params={"solver": "exact"}),
        quick_reference=Render(solver, spp=128, size=small, params={"solver": "exact"}),
        points=[Point(family="cubic", label=f"spp={s}", x={"spp": s},
                      job=Render(solver, spp=s, size=full, params={"solver": "cubic"})) for s in (16, 64, 256)]
        + [Point(family="exact", label=f"spp={s}", x={"spp": s},
                 job=Render(solver, spp=s, size=full, params={"solver": "exact"})) for s in (16, 64)],
        quick_points=[Point(family="cubic", label="spp=32", x={"spp": 32},
                            job=Render(solver, spp=32, size=small, params={"solver": "cubic"}))],
    )
    return [
        _appearance_case("marschner_vs_hair", SCENE,
                         "A model difference, not an error: Mitsuba's hair (Chiang 2016) against marschner "
                         "itself at 1024 spp (the reference) on the blond Nalu hair. The hair family's floor is "
                         "how far Chiang's model is from Marschner's; the marschner family falls to the "
                         "reference's noise (a converged render), and the model is checked lobe by lobe against "
                         "a traced fibre that shares no code with it (extra: fibre_trace).", False),
        _appearance_case("marschner_vs_hair_dark", DARK,
                         "The same model difference on dark hair (R dominates): marschner at 1024 spp is "
                         "the reference, not the truth.", False),
        cubic,
    ]


# ---------------------------------------------------------------------- lobe figures
def fibre_trace(n_rays: int = 400_000, thetas_d=(0.0, 0.5, 1.0)) -> dict:
    """Marschner's N_p (exact roots, and the paper's cubic) against the traced fibre: relative
    error per phi bin (median, 90th percentile over bins with >= 2 % of the peak, TRT folds
    excluded) and lobe energies, circular fibre, clear and blond; plus the energies of the
    polarisation-exact tracer (Jones) against the per-interface unpolarised one."""
    from mi_gems.hair import params as hp
    from mi_gems.validation import ref_fibre_trace as rt
    out = {}
    for hair, sig in (("clear", (0.0, 0.0, 0.0)), ("blond", hp.BLOND_SIGMA_A)):
        for p, name in ((0, "R"), (1, "TT"), (2, "TRT")):
            for td in thetas_d:
                r = rt.compare(p, td, {"sigma_a": sig}, n_rays=n_rays)
                out[f"{hair} {name} theta_d={td:g}"] = {
                    "exact_median_rel": r["exact"]["median_rel"], "exact_p90_rel": r["exact"]["p90_rel"],
                    "cubic_median_rel": r["cubic"]["median_rel"], "cubic_p90_rel": r["cubic"]["p90_rel"],
                    "energy_traced_g": r["energy_traced"][1], "bins": r["bins_compared"]}
    pol = {}
    for p in (0, 1, 2):
        for td in thetas_d:
            e_mean = float(rt.lobe_energy(p, td, n_rays // 4, eta=1.55)[1])
            e_jones = float(rt.lobe_energy(p, td, n_rays // 4, eta=1.55, polarisation="jones")[1])
            pol[f"p={p} theta_d={td:g}"] = {"mean": e_mean, "jones": e_jones, "jones_over_mean": e_jones / e_mean}
    out["polarisation (energies, clear)"] = pol
    return out


def elliptical_caustic(n_rays: int = 400_000) -> dict:
    """Position of the TRT caustic (deg) of a traced elliptical fibre (axis ratio a along the
    light for phi = 0) against eta*(phi_h) of [M03] 4.4, theta_d = 0."""
    import mitsuba as mi
    from mi_gems.hair import marschner as mm
    from mi_gems.hair import params as hp
    from mi_gems.validation import ref_fibre_trace as rt
    edges = np.linspace(-math.pi, math.pi, 721)
    mid = np.degrees(0.5 * (edges[1:] + edges[:-1]))
    prm = hp.resolve({})
    out = {}
    for a in (0.95, 0.9, 0.85):
        for ph in (0.0, 45.0, 90.0):
            n = rt.N_traced(2, 0.0, edges, n_rays, eta=1.55, eccentricity=a, phi_i=math.radians(ph))[:, 1]
            traced = [float(mid[np.argmax(np.where((mid > 0) & (mid < 90), n, 0))]),
                      float(-mid[np.argmax(np.where((mid < 0) & (mid > -90), n, 0))])]
            es = float(np.array(mm.eta_eccentric(1.55, a, mi.Float(math.radians(ph))))[0])
            model = math.degrees(float(np.array(mm.caustic(mi.Float(0.0), prm.with_(eta=es), solver="exact")[0])[0]))
            out[f"a={a:g} light at {ph:g} deg from the minor axis"] = {
                "traced_caustics_deg": traced, "model_eta_star": es, "model_caustic_deg": model}
    return out


def albedo(prm, theta_i: float, n_t: int = 512, n_p: int = 1024) -> np.ndarray:
    """Directional albedo (rgb) by a product quadrature (Gauss-Legendre in theta_o, midpoints
    in phi) of eval: independent of the sampler."""
    import mitsuba as mi
    from mi_gems.hair import marschner as mm
    x, w = np.polynomial.legendre.leggauss(n_t)
    to, wt = x * math.pi / 2, w * math.pi / 2
    ph = (np.arange(n_p) + 0.5) / n_p * 2 * math.pi - math.pi
    T, P = np.meshgrid(to, ph, indexing="ij")
    wi = mi.Vector3f(math.cos(theta_i), math.sin(theta_i), 0.0)
    wo = mi.Vector3f(np.cos(T).ravel() * np.cos(P).ravel(), np.sin(T).ravel(), np.cos(T).ravel() * np.sin(P).ravel())
    v = np.array(mm.eval_local(wi, wo, prm)).reshape(3, n_t, n_p)
    return (v * (np.cos(T) * wt[:, None])[None]).sum((1, 2)) * (2 * math.pi / n_p)


def furnace(thetas=(0, 15, 30, 45, 60, 70, 80, 85, 89), n_t: int = 512, n_p: int = 1024) -> dict:
    """Directional albedo (largest channel) against theta_i: energy conserving (the default)
    and the paper's S (``energy_conserving=false``), clear / blond / dark hair, and the paper's
    S with a strong glint (k_G = 5, caustic_limit 1) -- the parameter sets of the fuzz grid
    where the model creates the most energy."""
    from mi_gems.hair import params as hp
    sets = {"clear": {"sigma_a": (0.0, 0.0, 0.0)}, "blond": {}, "dark": {"sigma_a": hp.DARK_SIGMA_A},
            "clear glint=5": {"sigma_a": (0.0, 0.0, 0.0), "glint": 5.0, "caustic_limit": 1.0},
            "clear alpha=-20 beta=30": {"sigma_a": (0.0, 0.0, 0.0), "alpha": -20.0, "beta": 30.0}}
    out = {}
    for mode, ec in (("energy_conserving", True), ("paper", False)):
        for name, kw in sets.items():
            prm = hp.resolve({**kw, "energy_conserving": ec})
            out[f"{mode} {name}"] = {f"{t}deg": float(albedo(prm, math.radians(t), n_t, n_p).max()) for t in thetas}
    return out


def lost_fraction(n: int = 1_000_000, thetas=(0, 30, 45, 60, 70, 80, 85, 89)) -> dict:
    """Fraction of sample() calls that return no direction, against theta_i (beta 10 and 20
    deg, sigma_a (0.2, 0.3, 0.5)).  Before the truncated theta_o sampler (main at 84ffb60):
    beta 10: 0.24 % at 0 deg, 5.6 % at 60, 34 % at 80, 49 % at 89; beta 20: 1.7 % at 0, 50 % at 89."""
    import mitsuba as mi
    from mi_gems.hair import marschner_sampler as ms
    from mi_gems.hair import params as hp
    out = {}
    for beta in (10.0, 20.0):
        prm = hp.resolve({"beta": beta, "sigma_a": (0.2, 0.3, 0.5)})
        rng = np.random.default_rng(1)
        row = {}
        for t in thetas:
            ti = math.radians(t)
            wi = mi.Vector3f(math.cos(ti), math.sin(ti), 0.0)
            _, _, _, _, valid = ms.sample_local(wi, mi.Float(rng.random(n).astype(np.float32)),
                                                mi.Point2f(rng.random((2, n)).astype(np.float32)), prm)
            row[f"{t}deg"] = 1.0 - float(np.array(valid).mean())
        out[f"beta={beta:g}"] = row
    return out


def weights_and_stress(n_per_set: int, chunk: int = 1_000_000) -> dict:
    """Largest sample weight over random wi; NaN/Inf count over degenerate pairs."""
    import mitsuba as mi
    from mi_gems.hair import marschner_sampler as ms
    from mi_gems.hair import params as hp
    sets = [{}, {"sigma_a": (0, 0, 0)}, {"sigma_a": (1e4,) * 3}, {"beta": 0.5}, {"eccentricity": 0.85},
            {"eta": 3.0}, {"eta": 1.2}, {"normalize": False, "energy_conserving": False, "beta": 30.0},
            {"sigma_a": hp.DARK_SIGMA_A}, {"solver": "exact"}]
    rng = np.random.default_rng(1)

    def dirs(k):
        th = rng.uniform(-math.pi / 2, math.pi / 2, k)
        sel = rng.random(k)
        th = np.where(sel < 0.05, math.pi / 2, np.where(sel < 0.1, -math.pi / 2, th))
        ph = np.where(rng.random(k) < 0.2, rng.choice([0.0, math.pi], k), rng.uniform(-math.pi, math.pi, k))
        return mi.Vector3f(np.cos(th) * np.cos(ph), np.sin(th), np.cos(th) * np.sin(ph))

    worst, bad, total = {}, 0, 0
    for s in sets:
        s = dict(s)
        solver = s.pop("solver", "cubic")
        prm = hp.resolve(s)
        wmax = 0.0
        for _ in range(max(1, n_per_set // chunk)):
            k = min(chunk, n_per_set)
            wi, wo = dirs(k), dirs(k)
            v, p = ms.eval_pdf_local(wi, wo, prm, solver=solver)
            _, _, w, _, _ = ms.sample_local(wi, mi.Float(rng.random(k)), mi.Point2f(rng.random((2, k))), prm, solver)
            v, p, w = np.array(v), np.array(p), np.array(w)
            bad += int((~np.isfinite(v)).sum() + (~np.isfinite(p)).sum() + (~np.isfinite(w)).sum())
            total += k
            wmax = max(wmax, float(w.max()))
        worst[str(s if solver == "cubic" else {**s, "solver": solver}) or "default"] = wmax
    return {"largest_weight_per_set": worst, "largest_weight": max(worst.values()),
            "nonfinite_values": bad, "pairs": total}


def chi2_sweep(bsdf_type: str = "marschner", n: int = 1_000_000, betas=(5.0, 10.0, 20.0),
               thetas=(0.0, 30.0, 45.0, 60.0, 70.0, 80.0, 85.0, 89.0), extra_params: dict | None = None) -> dict:
    """Mitsuba's own chi2 (BSDFAdapter, SphericalDomain, res 201) over beta x theta_i x
    blond/dark, wi = (cos theta_i, sin theta_i, 0); each test at the 1 % level.  Lobes
    narrower than beta = 8 deg get ires = 16 (the harness's own trapezoid quadrature of the
    pdf, 4 points per cell side by default, misses up to 0.1 % of a 10 deg wide lobe near
    the fibre's poles: measured at beta = 5 deg, theta_i = 89 deg)."""
    from mi_gems.hair import params as hp
    from mi_gems.hair.chi2 import spherical_chi2
    runs = []
    for beta in betas:
        for name, sig in (("blond", (0.2, 0.3, 0.5)), ("dark", hp.DARK_SIGMA_A)):
            for ti in thetas:
                r = spherical_chi2(bsdf_type, {"beta": beta, "sigma_a": {"type": "rgb", "value": list(sig)},
                                               **(extra_params or {})}, ti, n, ires=16 if beta < 8.0 else 4)
                runs.append({"beta": beta, "hair": name, "theta_i": ti, "ires": 16 if beta < 8.0 else 4,
                             "passed": r["passed"],
                             "p_value": r["p_value"], "histogram_sum": r["histogram_sum"]})
    return {"passed": sum(r["passed"] for r in runs), "total": len(runs),
            "min_p_value": min(r["p_value"] for r in runs if r["p_value"] is not None),
            "min_histogram_sum": min(r["histogram_sum"] for r in runs), "runs": runs}


def appearance(quick: bool) -> dict:
    """How hair (Chiang 2016) differs from marschner on the bundled scenes: ratios of the
    mean and of the 99th-percentile luminance (highlights), and the mean chromaticity."""
    from mi_gems.render import load_scene, render
    size, spp = ((48, 48), 32) if quick else ((128, 128), 256)
    out = {}
    for scene in (SCENE, DARK):
        stats = {}
        for t in ("marschner", "hair"):
            img = render(load_scene(scene, size=size, spp=spp, bsdf_type=t), spp=spp)
            lum = img @ np.array([0.2126, 0.7152, 0.0722])
            stats[t] = {"mean_rgb": [float(x) for x in img.reshape(-1, 3).mean(0)],
                        "p99_luminance": float(np.percentile(lum, 99)), "mean_luminance": float(lum.mean())}
        m, h = stats["marschner"], stats["hair"]
        out[scene] = {**stats, "hair_over_marschner_mean": h["mean_luminance"] / m["mean_luminance"],
                      "hair_over_marschner_p99": h["p99_luminance"] / m["p99_luminance"]}
    return out


def _extra(quick: bool) -> dict:
    if quick:
        return {"appearance": appearance(True),
                "fibre_trace": fibre_trace(100_000, (0.0, 0.5)),
                "furnace_albedo": furnace(thetas=(0, 45, 60, 89), n_t=256, n_p=512),
                "lost_fraction": lost_fraction(200_000, (0, 60, 89)),
                "sampling": weights_and_stress(200_000, chunk=200_000),
                "chi2": chi2_sweep(n=200_000, betas=(10.0,), thetas=(0.0, 80.0, 89.0))}
    return {"appearance": appearance(False),
            "fibre_trace": fibre_trace(),
            "elliptical_caustic": elliptical_caustic(),
            "furnace_albedo": furnace(),
            "lost_fraction": lost_fraction(),
            "sampling": weights_and_stress(10 ** 7),
            "chi2": chi2_sweep(),
            "chi2_exact_solver": chi2_sweep(betas=(10.0,), extra_params={"solver": "exact"})}


if __name__ == "__main__":
    import json
    import sys

    import mi_gems  # noqa: F401
    what = [a for a in sys.argv[1:] if not a.startswith("--")]
    quick = "--quick" in sys.argv
    figs = {"fibre_trace": lambda: fibre_trace(100_000 if quick else 400_000),
            "elliptical_caustic": elliptical_caustic, "furnace": furnace, "lost_fraction": lost_fraction,
            "chi2": lambda: chi2_sweep(n=200_000 if quick else 1_000_000),
            "chi2_beta5": lambda: {b: chi2_sweep(b, n=1_000_000, betas=(5.0,))
                                   for b in ("marschner", "marschner_table")},
            "weights": lambda: weights_and_stress(10 ** 6 if quick else 10 ** 7)}
    out = {k: f() for k, f in figs.items() if not what or k in what} if what else _extra(quick)
    print(json.dumps(out, indent=1))
