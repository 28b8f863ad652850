"""Validation of the opacity shadow maps (`osm` emitter) against ray-traced hair shadows.

* **Reference A** (what the maps estimate): ``nalu_hair_osm.xml`` with
  ``hair_shadows=rays`` and ``max_depth=2``: direct light only, the spot's shadow rays
  traced against the real curves (a fibre does not shadow itself), many samples per
  pixel so that every pixel's visibility fraction converges.
* **Approximation**: the same scene with ``hair_shadows=maps``: the hair's occlusion
  comes from the maps, swept over slices 4-64 (uniform) and 1-8 (deep) x resolution
  128-512.  Each timed run rebuilds the maps: the time is build + render.
  The ray-traced render at lower spp is a family of its own, so that "equal error" can
  be read off the error-versus-time plot.
* **Reference B** (appearance): full multiple scattering (``max_depth=32``) with the same
  fibre BSDF and ray-traced shadows; :func:`extra` reports how far A and the OSM are from
  it, and the ``kappa`` (light transmitted through fibres) that brings the OSM closest.
* **Noise-free error of the maps** (``same_seed_vs_A`` in the extra figures): OSM and A
  rendered with the same seed, so that only the shadow term differs (:func:`_same_seed`);
  ``converged_vs_A`` and the sweep compare independent seeds, so they include the Monte
  Carlo noise of both images.

* **Anchor** (``anchor_vs_mitsuba_path``): A and B are ``osm_path`` renders, so they are
  checked against Mitsuba's own ``path`` on the same scene with the spot unwrapped
  (:func:`mitsuba_path_scene`; ``tests/test_osm_integrator.py`` keeps a small version).

Figures: ``mi-gems validate --case osm`` (``--quick`` for the small sweep); each set of
extra figures alone: ``python -m mi_gems.validation.case_osm same_seed vs_B anchor ...``
(:data:`FIGURES`).

Measured (issue 11; the bundled head of :data:`mi_gems.hair.strands.BUNDLED`, 96², maps
512², FLIP against A):

=====================  ==========================  =======================
maps                   same seed, 1024 / 4096 spp  other seed, 1024 spp
=====================  ==========================  =======================
uniform, 16 slices     0.0628 / 0.0632             0.0671
deep, 4 layers         0.0528 / 0.0529             0.0577
deep, 2 layers         0.0655 / 0.0657             0.0692
A against A (2 seeds)  0.0247 / 0.0149             0.0246
=====================  ==========================  =======================

(``same_seed``, ``converged``).  What is left at the same seed is the maps' bias: uniform
8 / 16 / 20 / 24 / 32 / 64 slices give 0.082 / 0.063 / 0.057 / 0.054 / 0.052 / 0.050
(``uniform_slices``).  Issue 5's head (grown by a second, removed grower: curlier strands,
a random step at every point) gave 0.052 for uniform-16 and 0.0365 for deep-4 at 4096 spp;
the combed strands of the one grower (parallel neighbours, whose shadows are correlated,
not Poisson) are harder for the maps: with ``curl`` = 0.35 instead of 0.12 deep-4 gives
0.0497 (development measurement).

Reference B (1024 spp, ``vs_B``): A is at 0.740 of B's brightness, relMSE* 0.0355 (± 0.0001);
the deep 4-layer maps at kappa = 1 / 0.5 / 0.25 / 0.1: 0.0334 / 0.0242 / **0.0207** / 0.0244
(best kappa 0.25, mean ratio 0.85).  Anchor (``anchor``, 64², 1024 spp): ``osm_path`` with
``shadows=rays`` against Mitsuba's ``path``: mean ratio 1.00045 at max_depth 2 (relMSE
1.80e-4 against 1.73e-4 between two seeds of ``path``) and 0.99901 at max_depth 32
(2.51e-3 against 2.55e-3): the same estimator, up to noise.
"""
from __future__ import annotations

import os

import numpy as np

from mi_gems.validate import Case, Point, Render

SCENE = "nalu_hair_osm.xml"
SIZE = (96, 96)
QUICK_SIZE = (64, 64)
REF_SPP, QUICK_REF_SPP = 1024, 128
SPP = 256
QUICK_SPP = 32


def _scene_params(**kw):
    p = {"max_depth": 2, "hair_shadows": "maps"}
    p.update(kw)
    return p


_LAST: dict = {}


def _osm_job(size, spp, seed=3, **params):
    """A callable job: the maps are rebuilt on every call, so the measured time is
    build + render.  One loaded scene is kept at a time (maps can be large)."""
    key = (tuple(size), spp, tuple(sorted(params.items())))

    def job():
        from mi_gems.render import load_scene, render
        if _LAST.get("key") != key:
            _LAST.clear()
            _LAST.update(key=key, scene=load_scene(SCENE, size=size, spp=spp, **_scene_params(**params)))
        scene = _LAST["scene"]
        for e in scene.emitters():
            if hasattr(e, "invalidate_maps"):
                e.invalidate_maps()
        return render(scene, spp=spp, seed=seed)
    return job


def _point(layout, slices, res, size, spp, family=None):
    return Point(family=family or f"osm_{layout}_r{res}", label=f"{layout} S={slices} R={res}",
                 x={"slices": slices, "resolution": res, "layout": layout},
                 job=_osm_job(size, spp, slices=slices, resolution=res, layout=layout))


def _rays(spp, size):
    return Point(family="ray_traced", label=f"rays spp={spp}", x={"spp": spp},
                 job=Render(SCENE, spp=spp, size=size, params=_scene_params(hair_shadows="rays"),
                            seed=7))


def cases():
    full = []
    for res in (128, 256, 512):
        for s in (4, 8, 16, 32, 64):
            full.append(_point("uniform", s, res, SIZE, SPP))
        for s in (1, 2, 4, 8):
            full.append(_point("deep", s, res, SIZE, SPP))
    full += [_rays(s, SIZE) for s in (16, 64, 256)]
    quick = [_point("uniform", 16, 512, QUICK_SIZE, QUICK_SPP),
             _point("uniform", 4, 512, QUICK_SIZE, QUICK_SPP),
             _point("deep", 4, 512, QUICK_SIZE, QUICK_SPP),
             _rays(QUICK_SPP, QUICK_SIZE)]
    ref = Render(SCENE, spp=REF_SPP, size=SIZE, params=_scene_params(hair_shadows="rays"))
    qref = Render(SCENE, spp=QUICK_REF_SPP, size=QUICK_SIZE, params=_scene_params(hair_shadows="rays"))
    return [Case(name="osm", description="Opacity shadow maps (uniform, deep) against ray-traced "
                 "fibre shadows (reference A) on the blond head lit by a spot; best kappa against "
                 "full multiple scattering (reference B) in the extra figures.",
                 reference=ref, quick_reference=qref, points=full, quick_points=quick,
                 extra=extra, x_axis="time")]


def mitsuba_path_scene(size, spp, max_depth):
    """The bundled scene for Mitsuba's own ``path``: the spot unwrapped from ``osm``, the
    integrator ``path``; everything else (camera, curves, BSDFs, light) as loaded from the
    same XML.  Reference A is ``osm_path`` with ``shadows=rays`` on the original: the two
    must agree (``tests/test_osm_integrator.py``, ``anchor_vs_mitsuba_path`` below)."""
    import re

    import mitsuba as mi
    from mi_gems.paths import SCENES_DIR, scene_path
    xml = open(scene_path(SCENE)).read()
    xml = xml.replace('<integrator type="osm_path">', '<integrator type="path">')
    xml = re.sub(r'\s*<(string|float) name="(shadows|multiple_scattering|d_f|d_b|fibre_count)"[^>]*/>', "", xml)   # osm_path only
    xml, n = re.subn(r'<emitter type="osm"[^>]*>.*?(<emitter type="spot">.*?</emitter>)\s*</emitter>',
                     r"\1", xml, flags=re.S)
    if n != 1 or 'type="osm' in xml:
        raise RuntimeError(f"case_osm: could not unwrap the spot of {SCENE} for Mitsuba's path")
    hair = os.path.join(SCENES_DIR, "data", "nalu_osm_hair.txt")
    return mi.load_string(xml, spp=str(spp), width=str(size[0]), height=str(size[1]),
                          max_depth=str(max_depth), hair_file=hair)


def _render(size, spp, seed=0, **params):
    from mi_gems.render import load_scene, render
    return render(load_scene(SCENE, size=size, spp=spp, **_scene_params(**params)), spp=spp, seed=seed)


def extra(quick: bool) -> dict:
    """Reference B (multiple scattering) against A and the OSM, the best kappa, the maps'
    noise-free error against A, and A against Mitsuba's own ``path``."""
    size = QUICK_SIZE if quick else SIZE
    out = vs_B(size, 64 if quick else 1024, QUICK_SPP if quick else SPP,
               (1.0, 0.5, 0.25, 0.1) if quick else KAPPAS)
    out["same_seed_vs_A"] = _same_seed(size, QUICK_REF_SPP if quick else (REF_SPP, 4 * REF_SPP))
    if not quick:
        out["converged_spp"] = REF_SPP
        out["converged_vs_A"] = converged_vs_A(size, REF_SPP)
        out["anchor_vs_mitsuba_path"] = anchor(QUICK_SIZE, REF_SPP)
    return out


KAPPAS = (1.0, 0.7, 0.5, 0.35, 0.25, 0.15, 0.1, 0.05)


def vs_B(size, spp_b, spp, kappas=KAPPAS) -> dict:
    """Reference B (``max_depth=32``, ray-traced shadows) against A and against the deep
    4-layer maps at each ``kappa``: relMSE against B, and relMSE* (against the noise-free
    B, from two B renders; with its standard error); ``best_kappa_vs_B`` minimises relMSE*."""
    from mi_gems import metrics
    B = _render(size, spp_b, seed=11, hair_shadows="rays", max_depth=32)
    B2 = _render(size, spp_b, seed=21, hair_shadows="rays", max_depth=32)
    A = _render(size, spp_b, seed=12, hair_shadows="rays")

    def row(img):
        c, se = metrics.relmse_corrected(img, B, B2)
        return {"relmse": metrics.relmse(img, B), "relmse_corrected": c, "relmse_corrected_se": se,
                "flip": metrics.flip(img, B)[0], "mean_ratio": float(img.mean() / B.mean())}

    out = {"B_spp": spp_b,
           "B_noise": {"relmse": metrics.relmse(B2, B), "flip": metrics.flip(B2, B)[0]},
           "A_vs_B": row(A)}
    rows = {}
    for k in kappas:
        rows[f"{k:g}"] = row(_render(size, spp, seed=13, kappa=k, layout="deep", slices=4,
                                     resolution=512))
    best = min(rows, key=lambda k: rows[k]["relmse_corrected"])
    out.update({"osm_deep4_vs_B_by_kappa": rows, "best_kappa_vs_B": float(best),
                "osm_kappa1_vs_B_flip": rows["1"]["flip"] if "1" in rows else None})
    return out


def converged_vs_A(size, spp) -> dict:
    """The maps against A with independent seeds, everything at ``spp`` (noise included)."""
    from mi_gems import metrics
    A1 = _render(size, spp, seed=31, hair_shadows="rays")
    A2 = _render(size, spp, seed=32, hair_shadows="rays")
    conv = {"A_noise": {"flip": metrics.flip(A2, A1)[0], "relmse": metrics.relmse(A2, A1)}}
    for name, kw in (("uniform16", {}), ("deep4", dict(layout="deep", slices=4)),
                     ("deep2", dict(layout="deep", slices=2))):
        img = _render(size, spp, seed=33, **kw)
        conv[name] = {"flip": metrics.flip(img, A1)[0], "relmse": metrics.relmse(img, A1)}
    return conv


def anchor(size, spp, depths=(2, 32)) -> dict:
    """Reference A / B (``osm_path``, ``shadows=rays``) against Mitsuba's ``path`` on the
    same scene, spot unwrapped (:func:`mitsuba_path_scene`): mean ratio, relMSE between
    the two, and relMSE between two seeds of ``path`` (the noise level)."""
    import mitsuba as mi
    from mi_gems import metrics
    from mi_gems.render import load_scene, render
    out = {}
    for md in depths:
        sc = load_scene(SCENE, size=size, spp=spp, **_scene_params(hair_shadows="rays", max_depth=md))
        ours = render(sc, spp=spp, seed=51)
        # the same samples with fibre_self_shadow: how much a fibre's own shadow would matter
        selfsh = np.array(mi.render(sc, spp=spp, seed=51, integrator=mi.load_dict(
            {"type": "osm_path", "max_depth": md, "shadows": "rays", "fibre_self_shadow": True})))
        theirs = mitsuba_path_scene(size, spp, md)
        t1, t2 = render(theirs, spp=spp, seed=52), render(theirs, spp=spp, seed=53)
        out[f"max_depth={md}"] = {"mean_ratio": float(ours.mean() / t1.mean()),
                                  "relmse": metrics.relmse(ours, t1),
                                  "path_noise_relmse": metrics.relmse(t2, t1),
                                  "self_shadow_mean_ratio": float(selfsh.mean() / ours.mean())}
    return {"size": list(size), "spp": spp, **out}


SAME_SEED_LAYOUTS = (("uniform16", {}), ("deep4", dict(layout="deep", slices=4)),
                     ("deep2", dict(layout="deep", slices=2)))


def _same_seed(size, spps, layouts=SAME_SEED_LAYOUTS) -> dict:
    """The maps' own error, noise-free: each OSM image is rendered with the *same seed* as
    its reference A, so that both draw the same camera, BSDF and light samples (``osm_path``
    consumes the sampler identically with ``hair_shadows`` = maps or rays) and only the
    hair's shadow term differs.  What is left of the FLIP / relMSE is the bias of the maps
    (plus a residual from the shading noise that FLIP's nonlinearity keeps, which shrinks
    with spp: hence several spp).  ``A_noise`` is A against A at another seed, for scale."""
    from mi_gems import metrics
    out = {}
    for spp in (spps if isinstance(spps, tuple) else (spps,)):
        A = _render(size, spp, seed=41, hair_shadows="rays")
        A2 = _render(size, spp, seed=42, hair_shadows="rays")
        row = {"A_noise": {"flip": metrics.flip(A2, A)[0], "relmse": metrics.relmse(A2, A)}}
        for name, kw in layouts:
            img = _render(size, spp, seed=41, **kw)
            row[name] = {"flip": metrics.flip(img, A)[0], "relmse": metrics.relmse(img, A),
                         "mean_ratio": float(img.mean() / A.mean())}
        out[f"spp={spp}"] = row
    return out


def uniform_slices(size=SIZE, spp=REF_SPP, slices=(8, 16, 20, 24, 32, 64)) -> dict:
    """Same-seed error of uniform maps against the slice count (the slab width's bias)."""
    layouts = tuple((f"uniform{n}", dict(slices=n)) for n in slices)
    return _same_seed(size, spp, layouts)


#: figure sets that ``python -m mi_gems.validation.case_osm NAME ...`` prints as JSON
FIGURES = {
    "same_seed": lambda: _same_seed(SIZE, (REF_SPP, 4 * REF_SPP)),
    "same_seed_1024": lambda: _same_seed(SIZE, REF_SPP),
    "uniform_slices": lambda: uniform_slices(),
    "vs_B": lambda: vs_B(SIZE, REF_SPP, SPP),
    "converged": lambda: converged_vs_A(SIZE, REF_SPP),
    "anchor": lambda: anchor(QUICK_SIZE, REF_SPP),
    "resolutions": lambda: _same_seed(SIZE, REF_SPP, tuple(
        (f"deep4_r{r}", dict(layout="deep", slices=4, resolution=r)) for r in (256, 512, 1024))),
}


if __name__ == "__main__":
    import json
    import sys

    import mi_gems  # noqa: F401  (variant, plugins)
    names = sys.argv[1:] or sorted(FIGURES)
    bad = [n for n in names if n not in FIGURES]
    if bad:
        sys.exit(f"case_osm: unknown figure set(s) {', '.join(bad)} (known: {', '.join(sorted(FIGURES))})")
    print(json.dumps({n: FIGURES[n]() for n in names}, indent=1))
