"""The validation harness: run time against error, for every approximation.

A :class:`Case` pairs an approximation with its ground-truth reference on the same
scene, optionally over a sweep of the approximation's parameters (:class:`Point`).
For every point the harness records

* the warm wall time (after one warm-up run) and, apart, the first run's time and the
  kernel-compilation time (Dr.Jit's kernel history),
* the error against the reference: relMSE, RMSE, mean FLIP (HDR-FLIP for HDR cases,
  LDR-FLIP for display-referred ones) and mean CIEDE2000,
* the error against the noise-free truth: a noisy reference (a :class:`Render`, or a
  :class:`Computed` that is not deterministic) is computed twice with independent seeds,
  r1 and r2, and the noise-corrected relMSE* = mean[w (a - r1)(a - r2) - ...] is reported
  with its standard error (:func:`mi_gems.metrics.relmse_corrected`, which defines it);
* whether that error can be read: a relMSE is flagged *below noise* when relMSE* is not
  significantly above zero (relMSE* < ``SIGNIFICANCE`` standard errors), a FLIP when it
  is not above the FLIP between r1 and r2 (FLIP has no noise correction: this is the
  floor two renders of the truth already reach);
* the case's ranking: every pair of points is compared through the difference of their
  relMSE* and its standard error (:func:`mi_gems.metrics.relmse_difference`: the shared
  reference noise cancels); a pair closer than ``SIGNIFICANCE`` standard errors cannot
  be ordered (two identical images are listed apart, as a tie).

References are cached on disk (:mod:`mi_gems.refcache`): every key covers the whole
source of mi_gems, its plugins and validation cases, the Mitsuba and Dr.Jit versions and
the variant, and for renders the scene and every file it references, spp, size,
parameters, seed and post-process, so a re-run renders no reference twice and an edit of
any maths module renders them again.  The cache is safe with concurrent writers.

Output (:mod:`mi_gems.report`): ``results.json``, ``report.html`` and a terminal table.
"""
from __future__ import annotations

import gc
import importlib
import inspect
import itertools
import os
import pkgutil
import time
import traceback
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from . import io as mio
from . import metrics
from .refcache import STATS, ReferenceCache, computed_key, render_key
from .render import load_scene, render, timed
from .report import jsonable, summary_table, write_report

__all__ = ["Case", "Render", "Computed", "Point", "discover_cases", "run_cases", "run_case",
           "reference_image", "summary_table", "STATS", "SIGNIFICANCE"]

#: a figure counts as above the noise (and a pair of points as ordered) beyond this many
#: standard errors
SIGNIFICANCE = 2.0
_jsonable = jsonable          # bench.py and older callers


# ----------------------------------------------------------------------------------------
# Jobs
# ----------------------------------------------------------------------------------------
@dataclass
class Render:
    """Render a scene: ``scene`` is a scenes_xml/ file name, a path, or a callable that
    returns a ``mi.load_dict`` dict (then ``key`` must identify its content)."""
    scene: Any
    spp: int
    size: tuple[int, int] | None = None
    params: dict = field(default_factory=dict)
    seed: int = 0
    key: str | None = None
    post: Callable[[np.ndarray], np.ndarray] | None = None

    deterministic = False

    def with_seed(self, seed: int) -> "Render":
        return replace(self, params=dict(self.params), seed=int(seed))

    def load(self):
        return load_scene(self.scene, size=self.size, spp=self.spp, **self.params)

    def run_loaded(self, scene) -> np.ndarray:
        img = render(scene, spp=self.spp, seed=self.seed)
        return self.post(img) if self.post is not None else img

    def compute(self) -> np.ndarray:
        return self.run_loaded(self.load())

    def cache_key(self) -> str:
        return render_key(self.scene, self.spp, self.size, self.params, self.seed, self.key,
                          getattr(self.post, "__qualname__", None))


@dataclass
class Computed:
    """A reference or approximation that is computed, not rendered.

    ``deterministic=True``: ``fn()`` returns the image and has no noise.  Otherwise
    ``fn(seed=...)`` must use its seed (the harness computes it a second time with another
    seed to measure its noise); ``key`` identifies the computation for the cache (the
    source of mi_gems is added to it)."""
    fn: Callable[..., np.ndarray]
    key: str
    deterministic: bool = True
    seed: int = 0

    def __post_init__(self):
        if not self.deterministic and not _takes_seed(self.fn):
            raise TypeError(f"Computed({self.key!r}): a non-deterministic computation must "
                            f"take a 'seed' argument, fn(seed=...), so that its second "
                            f"reference is independent")

    def with_seed(self, seed: int) -> "Computed":
        return replace(self, seed=int(seed))

    def compute(self) -> np.ndarray:
        return self.fn() if self.deterministic else self.fn(seed=self.seed)

    def cache_key(self) -> str:
        return computed_key(self.key, None if self.deterministic else self.seed)


def _takes_seed(fn) -> bool:
    try:
        ps = inspect.signature(fn).parameters.values()
    except (TypeError, ValueError):
        return False
    return any(p.name == "seed" or p.kind is p.VAR_KEYWORD for p in ps)


@dataclass
class Point:
    """One approximation setting: ``job`` is a Render, a Computed or a callable -> image."""
    family: str
    label: str
    job: Any
    x: dict = field(default_factory=dict)


@dataclass
class Case:
    name: str
    description: str
    reference: Any                     # Render or Computed
    points: Sequence[Point] = ()
    quick_points: Sequence[Point] | None = None
    quick_reference: Any = None
    hdr: bool = True
    repeats: int = 1
    extra: Callable[[bool], dict] | None = None
    x_axis: str = "time"               # what the plot puts on x: "time" or a key of Point.x

    def select(self, quick: bool):
        ref = self.quick_reference if (quick and self.quick_reference is not None) else self.reference
        pts = self.quick_points if (quick and self.quick_points is not None) else self.points
        return ref, list(pts)


# ----------------------------------------------------------------------------------------
# Running
# ----------------------------------------------------------------------------------------
def _job_image(job, repeats: int = 1) -> tuple[np.ndarray, dict]:
    """Run an approximation job with warm-up; return (image, timing dict).  Afterwards
    the job lets go of what it loaded (``release()``, when it has one) and the garbage is
    collected: a scene left alive keeps its plugins in every later kernel's virtual calls,
    which slows the points measured after it (seen: 0.15 s renders timed at 2-5 s)."""
    try:
        return _run_job(job, repeats)
    finally:
        release = getattr(job, "release", None)
        if callable(release):
            release()
        gc.collect()


def _run_job(job, repeats: int):
    if isinstance(job, Render):
        t0 = time.perf_counter()
        scene = job.load()
        load_s = time.perf_counter() - t0
        img, warm, first, ks = timed(lambda: job.run_loaded(scene), repeats)
        return img, {"time_s": warm, "first_s": first, "load_s": load_s,
                     "compile_ms": ks.compile_ms, "kernels_compiled": ks.compiled}
    fn = job.compute if isinstance(job, Computed) else job
    img, warm, first, ks = timed(fn, repeats)
    return mio.to_numpy(img), {"time_s": warm, "first_s": first, "load_s": 0.0,
                               "compile_ms": ks.compile_ms, "kernels_compiled": ks.compiled}


def is_noisy(ref) -> bool:
    """Whether a reference has Monte Carlo noise (then it is computed twice)."""
    return isinstance(ref, Render) or (isinstance(ref, Computed) and not ref.deterministic)


def reference_image(ref, seed_offset: int = 0, log=print, cache: ReferenceCache | None = None):
    """(image, metadata) of a reference, from the cache when possible (computed and cached
    otherwise; with several concurrent callers, one computes and the others wait)."""
    job = ref.with_seed(ref.seed + seed_offset) if (seed_offset and is_noisy(ref)) else ref
    cache = cache or ReferenceCache()
    img, meta = cache.get_or_compute(job.cache_key(), job.compute)
    return np.asarray(img, dtype=np.float32), meta


def discover_cases(names: Sequence[str] | None = None) -> tuple[list[Case], dict[str, str]]:
    """Import every ``mi_gems.validation.case_*`` module; return (cases, import errors)."""
    pkg = importlib.import_module("mi_gems.validation")
    cases, errors = [], {}
    for m in sorted(pkgutil.iter_modules(pkg.__path__), key=lambda m: m.name):
        if not m.name.startswith("case_"):
            continue
        modname = f"{pkg.__name__}.{m.name}"
        try:
            mod = importlib.import_module(modname)
            cases.extend(mod.cases())
        except Exception as e:
            errors[modname] = f"{type(e).__name__}: {e}"
    if names:
        known = {c.name for c in cases}
        unknown = [n for n in names if n not in known]
        if unknown:
            from .errors import UserError
            broken = "; ".join(f"{m} failed to load ({e})" for m, e in sorted(errors.items()))
            raise UserError(f"unknown validation case(s) {', '.join(unknown)}; "
                            f"available: {', '.join(sorted(known)) or 'none'}"
                            + (f"; {broken}" if broken else ""))
        cases = [c for c in cases if c.name in names]
    return cases, errors


def _noise(r1, r2, hdr) -> dict:
    """The reference's own error: half the relMSE between two independent renders (the
    variance of one), and the FLIP between them (the floor of FLIP figures)."""
    return {"relmse": 0.5 * metrics.relmse(r2, r1),
            "rmse": metrics.rmse(r2, r1) / np.sqrt(2.0),
            "flip": metrics.flip(r2, r1, hdr=hdr)[0],
            "ciede2000": metrics.ciede2000(r2, r1)}


def _ranking(points: list[dict], images: list[np.ndarray], r1, r2) -> dict:
    """Every pair of points ordered by relMSE*, with the significance of the order."""
    order = sorted(range(len(points)), key=lambda i: points[i]["relmse_corrected"])
    pairs, unresolved, identical = 0, [], []
    for i, j in itertools.combinations(range(len(points)), 2):
        d, se = metrics.relmse_difference(images[i], images[j], r1, r2)
        pairs += 1
        if np.array_equal(images[i], images[j]):          # a tie, not noise
            identical.append({"a": points[i]["label"], "a_family": points[i]["family"],
                              "b": points[j]["label"], "b_family": points[j]["family"]})
        elif abs(d) <= SIGNIFICANCE * se:
            unresolved.append({"a": points[i]["label"], "a_family": points[i]["family"],
                               "b": points[j]["label"], "b_family": points[j]["family"],
                               "difference": d, "se": se})
    return {"order": [f"{points[i]['family']} {points[i]['label']}" for i in order],
            "pairs": pairs, "resolved": pairs - len(unresolved), "unresolved": unresolved,
            "identical": identical, "readable": not unresolved}


def run_case(case: Case, quick: bool, out: Path, log=print, done: dict | None = None) -> dict:
    """One case's results.  ``done`` (:mod:`mi_gems.dist`): its images computed elsewhere,
    ``{"refs": [(image, metadata), (image2, metadata2) if noisy], "points": [(image,
    timing), ...]}``; without it they are computed here."""
    ref, points = case.select(quick)
    cdir = out / case.name
    cdir.mkdir(parents=True, exist_ok=True)
    res: dict[str, Any] = {"name": case.name, "description": case.description, "hdr": case.hdr,
                           "x_axis": case.x_axis, "points": [],
                           "significance": SIGNIFICANCE}
    ref_img, ref_meta = reference_image(ref, log=log) if done is None else done["refs"][0]
    res["reference"] = dict(ref_meta)
    res["reference"]["summary"] = _describe(ref)
    noisy = is_noisy(ref)
    if noisy:
        ref2, _ = reference_image(ref, seed_offset=1, log=log) if done is None else done["refs"][1]
        res["noise"] = _noise(ref_img, ref2, case.hdr)
    else:
        ref2 = ref_img
        res["noise"] = {"relmse": 0.0, "rmse": 0.0, "flip": 0.0, "ciede2000": 0.0}
    res["reference"]["noisy"] = noisy
    mio.write_png(cdir / "reference.png", ref_img)
    images = []
    for i, pt in enumerate(points):
        if done is None:
            log(f"  {case.name}: {pt.family} {pt.label}")
            img, timing = _job_image(pt.job, case.repeats)
        else:
            img, timing = done["points"][i]
        img = np.asarray(img, dtype=np.float32)
        m = metrics.all_metrics(img, ref_img, hdr=case.hdr)
        emap = m.pop("_flip_map")
        if noisy:
            m["relmse_corrected"], m["relmse_corrected_se"] = metrics.relmse_corrected(
                img, ref_img, ref2)
        else:
            m["relmse_corrected"], m["relmse_corrected_se"] = m["relmse"], 0.0
        flags = []
        if noisy and m["relmse_corrected"] <= SIGNIFICANCE * m["relmse_corrected_se"]:
            flags.append("relmse")
        if noisy and m["flip"] <= res["noise"]["flip"]:
            flags.append("flip")
        stem = f"p{i:02d}"
        mio.write_png(cdir / f"{stem}.png", img)
        _save_flip_map(cdir / f"{stem}_flip.png", emap)
        res["points"].append({"family": pt.family, "label": pt.label, "x": pt.x, **timing, **m,
                              "below_noise": flags, "image": f"{case.name}/{stem}.png",
                              "flip_map": f"{case.name}/{stem}_flip.png"})
        images.append(img)
    if len(images) > 1:
        res["ranking"] = _ranking(res["points"], images, ref_img, ref2)
    if case.extra is not None:
        res["extra"] = jsonable(case.extra(quick))
    return res


def _describe(job) -> str:
    if isinstance(job, Render):
        s = job.scene if isinstance(job.scene, (str, os.PathLike)) else (job.key or "scene")
        return f"{s} spp={job.spp} size={job.size} params={job.params}"
    return getattr(job, "key", str(job))


def _save_flip_map(path: Path, emap: np.ndarray):
    import matplotlib
    matplotlib.use("Agg")
    rgb = matplotlib.colormaps["magma"](np.clip(emap, 0, 1))[..., :3]
    mio.write_png(path, rgb, encoded=True)


def run_cases(names: Sequence[str] | None = None, quick: bool = False,
              out: str | os.PathLike = "report", log=print, compute=None) -> dict:
    """Run the validation cases, write results.json + report.html under ``out``.

    ``compute(cases, quick) -> fetch`` (:mod:`mi_gems.dist`) computes the cases' images
    elsewhere; ``fetch(case)`` returns a case's ``done`` images for :func:`run_case`."""
    import mitsuba as mi
    import drjit as dr
    import mi_gems
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cases, import_errors = discover_cases(names)
    fetch = compute(cases, quick) if compute is not None else None
    results = {"mi_gems": mi_gems.__version__, "mitsuba": mi.__version__, "drjit": dr.__version__,
               "variant": mi.variant(), "quick": quick, "date": time.strftime("%Y-%m-%d %H:%M:%S"),
               "significance": SIGNIFICANCE, "cases": [], "errors": dict(import_errors)}
    for case in cases:
        log(f"case {case.name}")
        t0 = time.perf_counter()
        try:
            r = run_case(case, quick, out, log=log,
                         done=None if fetch is None else fetch(case))
            r["wall_s"] = time.perf_counter() - t0
            results["cases"].append(r)
        except Exception as e:
            results["errors"][case.name] = f"{type(e).__name__}: {e}"
            log(traceback.format_exc())
    results = jsonable(results)
    write_report(results, out)
    return results
