"""marschner_table (Nalu's lookup-table Marschner) against the full `marschner` model.

Image error (FLIP, relMSE...) against `marschner` on nalu_hair.xml (blond) and
nalu_hair_dark.xml (dark), swept over the table resolution, with and without
`nalu_compat` and `mipmap`; the report plots error against render time per family.
Case.extra adds the lobe-level error: mean and 99th-percentile relative error of eval
against marschner over random direction pairs, per resolution, blond and dark.

The bundled scenes pass only `sigma_a` to the hair BSDF, so the table's own parameters
are set in derived copies of the scenes written (atomically) to the cache folder.
"""
from __future__ import annotations

import hashlib
import re
from pathlib import Path

import numpy as np

from mi_gems.validate import Case, Point, Render

SCENES = {"blond": "nalu_hair.xml", "dark": "nalu_hair_dark.xml"}


#: emitter sampling only: the image then depends on the BSDF through eval() alone, and two
#: BSDFs rendered with the same seed see the same paths (their difference is not noise)
DIRECT_EQUAL = ('<integrator type="direct"><integer name="emitter_samples" value="1"/>'
                '<integer name="bsdf_samples" value="0"/></integrator>')


def _variant_scene(scene: str, integrator: str | None = None, hair_bsdf: str | None = None,
                   **bsdf_params) -> str:
    """A copy of a bundled scene whose hair BSDF gets extra parameters (absolute data
    paths); ``integrator`` replaces the scene's integrator element, ``hair_bsdf`` the
    hair's whole BSDF element (e.g. a diffuse one: the cost floor of the benchmark)."""
    from mi_gems.io import atomic_path
    from mi_gems.paths import cache_dir, scene_path
    src = Path(scene_path(scene))
    text = src.read_text()
    text = re.sub(r'(<string name="filename" value=")(?!/)([^"$]+)"',
                  lambda m: f'{m.group(1)}{(src.parent / m.group(2)).resolve()}"', text)
    extra = "".join(
        f'<boolean name="{k}" value="{str(v).lower()}"/>' if isinstance(v, bool)
        else f'<integer name="{k}" value="{v}"/>' for k, v in sorted(bsdf_params.items()))
    text = text.replace('<rgb name="sigma_a" value="$sigma_a"/>',
                        '<rgb name="sigma_a" value="$sigma_a"/>' + extra, 1)
    if integrator is not None:
        text = re.sub(r"<integrator.*?</integrator>", integrator, text, count=1, flags=re.S)
    if hair_bsdf is not None:
        text = re.sub(r'<bsdf type="\$bsdf_type" id="hair_bsdf">.*?</bsdf>', hair_bsdf, text,
                      count=1, flags=re.S)
    tag = "_".join(f"{k}{int(v) if isinstance(v, bool) else v}" for k, v in sorted(bsdf_params.items()))
    for extra_xml in (integrator, hair_bsdf):
        if extra_xml is not None:
            tag += "_" + hashlib.sha256(extra_xml.encode()).hexdigest()[:8]
    out = Path(cache_dir()) / "marschner_table_scenes" / f"{src.stem}__{tag}.xml"
    out.parent.mkdir(parents=True, exist_ok=True)
    if not bsdf_params and integrator is None and hair_bsdf is None:
        return str(src)
    if not out.exists() or out.read_text() != text:
        with atomic_path(out) as tmp:
            Path(tmp).write_text(text)
    return str(out)


def _points(hair: str, size, spp, sweep, integrator=None):
    pts = []
    for fam, res_list, kw in sweep:
        for r in res_list:
            path = _variant_scene(SCENES[hair], integrator=integrator, resolution=r, **kw)
            pts.append(Point(family=f"{hair} {fam}", label=f"res={r}", x={"resolution": r},
                             job=Render(path, spp=spp, size=size, params={"bsdf_type": "marschner_table"})))
    return pts


FULL_SWEEP = [("table", (16, 32, 64, 128, 256, 512), {"nalu_compat": False, "mipmap": True}),
              ("table no-mip", (32, 128, 512), {"nalu_compat": False, "mipmap": False}),
              ("nalu_compat", (32, 128, 512), {"nalu_compat": True, "mipmap": True})]
#: path-traced images carry Monte Carlo noise: a shorter sweep (the equal-sample cases
#: below give the clean error-versus-resolution curve)
PATH_SWEEP = [("table", (16, 64, 128, 512), {"nalu_compat": False, "mipmap": True}),
              ("table no-mip", (128,), {"nalu_compat": False, "mipmap": False}),
              ("nalu_compat", (128,), {"nalu_compat": True, "mipmap": True})]
#: res 32 and 128 differ by less than the 16-spp noise of a path-traced point (the
#: equal-sample case orders them); nalu_compat differs by far more, so the quick ranking
#: can order it against the others
QUICK_SWEEP = [("table", (32, 128), {"nalu_compat": False, "mipmap": True}),
               ("nalu_compat", (128,), {"nalu_compat": True, "mipmap": True})]


def lobe_errors(resolutions=(16, 32, 64, 128, 256, 512), n_pairs=1_000_000, seed=0) -> dict:
    """Mean / 99th-percentile relative error of eval(marschner_table) against
    eval(marschner) (luminance) over n_pairs uniform random (wi, wo) pairs, restricted to
    where the reference value matters (>= 1 % of its 99th percentile)."""
    import drjit as dr
    import mitsuba as mi
    from mi_gems.hair.params import BLOND_SIGMA_A, DARK_SIGMA_A
    rng = np.random.default_rng(seed)

    def dirs():
        v = rng.normal(size=(n_pairs, 3))
        v /= np.linalg.norm(v, axis=1, keepdims=True)
        return mi.Vector3f(np.ascontiguousarray(v.T, dtype=np.float32))

    wi, wo = dirs(), dirs()
    si = dr.zeros(mi.SurfaceInteraction3f, n_pairs)
    si.wi = wi
    si.sh_frame = mi.Frame3f(mi.Vector3f(1, 0, 0), mi.Vector3f(0, 1, 0), mi.Vector3f(0, 0, 1))
    ctx = mi.BSDFContext()
    out = {}
    for hair, sigma in (("blond", BLOND_SIGMA_A), ("dark", DARK_SIGMA_A)):
        ref = mi.load_dict({"type": "marschner", "sigma_a": mi.ScalarColor3d(*sigma)})
        b = np.array(mi.luminance(ref.eval(ctx, si, wo)))
        mask = b >= 1e-2 * np.percentile(b, 99)
        for r in resolutions:
            for compat in (False, True):
                t = mi.load_dict({"type": "marschner_table", "resolution": r, "nalu_compat": compat,
                                  "mipmap": False, "sigma_a": mi.ScalarColor3d(*sigma)})
                a = np.array(mi.luminance(t.eval(ctx, si, wo)))
                rel = np.abs(a - b)[mask] / b[mask]
                key = f"{hair} res={r}" + (" nalu_compat" if compat else "")
                out[key] = {"mean_rel": float(rel.mean()), "p99_rel": float(np.percentile(rel, 99)),
                            "pairs": int(n_pairs), "pairs_counted": int(mask.sum()),
                            "build_s": t.build_seconds()}
    return out


def chi2(quick: bool = False) -> dict:
    """Mitsuba's chi2 (SphericalDomain, res 201) of the table's sampling, beta x theta_i up to
    89 deg x blond/dark (the sweep of ``case_marschner.chi2_sweep``), default resolution."""
    from mi_gems.validation.case_marschner import chi2_sweep
    if quick:
        return chi2_sweep("marschner_table", n=200_000, betas=(10.0,), thetas=(0.0, 80.0, 89.0))
    return chi2_sweep("marschner_table")


def zero_valued_samples(n: int = 200_000) -> dict:
    """Fraction of table samples (pdf > 0) whose value is exactly 0 -- directions where the
    tabulated lobe vanishes although the Gaussian-like theta proposal reaches them (unbiased,
    but Mitsuba's BSDFAdapter counts them as lost) -- worst over theta_i in {0, 30, 60, 70, 80,
    89, -89} deg, and the largest sample weight."""
    import math

    import drjit as dr
    import mitsuba as mi
    out = {}
    for res in (32, 128):
        for lobes in ("tt", "r,tt,trt"):
            for beta in (2.0, 7.5):
                b = mi.load_dict({"type": "marschner_table", "resolution": res, "lobes": lobes, "beta": beta})
                rng = np.random.default_rng(0)
                zmax, wmax = 0.0, 0.0
                for t in (0, 30, 60, 70, 80, 89, -89):
                    t = math.radians(t)
                    si = dr.zeros(mi.SurfaceInteraction3f, n)
                    si.wi = mi.Vector3f(math.cos(t) * math.cos(0.4), math.sin(t), math.cos(t) * math.sin(0.4))
                    u = rng.random((3, n)).astype(np.float32)
                    bs, w = b.sample(mi.BSDFContext(), si, mi.Float(u[0]), mi.Point2f(u[1], u[2]))
                    w, pdf = np.array(w), np.array(bs.pdf)
                    zmax = max(zmax, float(((w.max(0) == 0) & (pdf > 0)).mean()))
                    wmax = max(wmax, float(w.max()))
                out[f"res={res} lobes={lobes} beta={beta:g}"] = {"zero_valued": zmax, "largest_weight": wmax}
    return out


def _extra(quick: bool) -> dict:
    if quick:
        return {"lobe_errors": lobe_errors(resolutions=(32, 128), n_pairs=100_000), "chi2": chi2(True)}
    return {"lobe_errors": lobe_errors(), "chi2": chi2(), "zero_valued_samples": zero_valued_samples()}


def _source_digest(scene_file: str) -> str:
    """Identifies an equal-sample reference: scene, strands, and the marschner sources."""
    import mi_gems.hair.frames as frames
    import mi_gems.hair.marschner as marschner
    import mi_gems.hair.params as params
    import mi_gems.plugins.marschner as plugin
    h = hashlib.sha256()
    text = Path(scene_file).read_text()
    h.update(text.encode())
    for m in re.finditer(r'<string name="filename" value="([^"]+)"', text):
        f = Path(m.group(1))
        if f.is_file():
            h.update(f.read_bytes())
    for mod in (marschner, params, frames, plugin):
        h.update(Path(mod.__file__).read_bytes())
    return h.hexdigest()[:16]


def _equal_sample_case(hair: str, quick_sizes: bool):
    """Equal-sample comparison: direct lighting by emitter sampling, same seed for both
    BSDFs, so the image difference is the table's eval error alone (no Monte Carlo noise)."""
    from mi_gems.validate import Computed
    size, spp = (128, 128), 16
    qsize = (64, 64)

    def ref_job(sz):
        path = _variant_scene(SCENES[hair], integrator=DIRECT_EQUAL)
        job = Render(path, spp=spp, size=sz, params={"bsdf_type": "marschner"}, seed=0)
        key = f"marschner_table_eq|{hair}|{sz}|{spp}|{_source_digest(path)}"
        return Computed(lambda: job.run_loaded(job.load()), key, deterministic=True)

    sweep = FULL_SWEEP
    qsweep = [("table", (32, 128), {"nalu_compat": False, "mipmap": True}),
              ("nalu_compat", (128,), {"nalu_compat": True, "mipmap": True})]
    return Case(
        name=f"marschner_table_eq_{hair}",
        description=f"Equal-sample comparison on {SCENES[hair]} ({hair}): direct lighting by "
                    f"emitter sampling only, the same seed for marschner and marschner_table, "
                    f"so the error is the table's evaluation error, free of Monte Carlo noise.",
        reference=ref_job(size), quick_reference=ref_job(qsize),
        points=_points(hair, size, spp, sweep, DIRECT_EQUAL),
        quick_points=_points(hair, qsize, spp, qsweep, DIRECT_EQUAL) if hair == "blond" else
        _points(hair, qsize, spp, qsweep[:1], DIRECT_EQUAL)[1:],
        extra=_extra if hair == "blond" else None,      # lobe-level errors, blond and dark
    )


def cases():
    full_size, quick_size = (128, 128), (64, 64)
    out = []
    for hair in ("blond", "dark"):
        out.append(Case(
            name=f"marschner_table_{hair}",
            description=f"Nalu's lookup-table Marschner (marschner_table) against the full model "
                        f"(marschner) on {SCENES[hair]} ({hair}), swept over the table resolution, "
                        f"with and without nalu_compat (N_TRT ~= N_TT) and mipmap.  Path-traced: "
                        f"the points' own Monte Carlo noise (relMSE* ~0.04 at 16 spp, 64x64) is far "
                        f"above the table's error at res >= 32 (relMSE 2.7e-4 at res 32, 4.4e-6 at "
                        f"res 128: mi-gems validate --quick --case marschner_table_eq_blond), so this "
                        f"case cannot order the "
                        f"resolutions; it orders nalu_compat (relMSE 0.11 in the equal-sample case, "
                        f"relMSE* 2.9 here: N_TRT ~= N_TT gives blond hair an albedo of 1.37, and "
                        f"the gain compounds over the bounces) against them. The equal-sample cases (marschner_table_eq_*) give the "
                        f"noise-free ordering.",
            reference=Render(SCENES[hair], spp=1024, size=full_size, params={"bsdf_type": "marschner"}),
            quick_reference=Render(SCENES[hair], spp=128, size=quick_size, params={"bsdf_type": "marschner"}),
            points=_points(hair, full_size, 128, PATH_SWEEP),
            quick_points=_points(hair, quick_size, 16, QUICK_SWEEP) if hair == "blond" else
            _points(hair, quick_size, 16, [("table", (128,), {"nalu_compat": False, "mipmap": True})]),
        ))
    out += [_equal_sample_case("blond", True), _equal_sample_case("dark", True)]
    return out


if __name__ == "__main__":
    import json
    import sys

    import mi_gems  # noqa: F401
    quick = "--quick" in sys.argv
    what = [a for a in sys.argv[1:] if not a.startswith("--")] or ["lobe_errors", "chi2"]
    figs = {"lobe_errors": lambda: lobe_errors(resolutions=(32, 128), n_pairs=100_000) if quick else lobe_errors(),
            "chi2": lambda: chi2(quick), "zero_valued": zero_valued_samples}
    print(json.dumps({k: figs[k]() for k in what}, indent=1))
