"""Clear Sailing's water shading against a path-traced water body, calibrated apart.

``ocean_water`` has two free constants: the up-welling body reflectance rho and the
Schlick exponent p.  Both are fitted on *calibration* views and the shading is reported
on *held-out* views and times, so that no figure is measured on the images it was
fitted to:

* rho: flat water seen from the zenith against Mitsuba's ``dielectric`` over the
  reference's scattering water medium (:func:`calibrated_upwelling`, one division per
  channel, :func:`mi_gems.ocean.water.upwelling_from_calibration`);
* p: the exponent of (1, 2, 3, 4, 5, 6, 8) with the least relMSE summed over the
  calibration views -- view elevations 20 and 45 degrees at t = 40 s
  (:func:`calibrated_exponent`; cases ``ocean_calibration_eNN`` show them);
* held out: elevations 10, 30 and 60 degrees at t = 12.5 s (cases ``ocean_shading_eNN``):
  every exponent and the exact Fresnel factor against ``clear_sailing_reference.xml``;
  ``extra`` names the calibrated exponent, its held-out error and rank, and the
  exponent that would have been best on the held-out view itself.

Both scenes are the bundled ones with the sky only (``sun_scale=0``: a sunlit water
body would need caustic paths through the dielectric the reference cannot sample), no
foam, path-traced reflections.
"""
from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import numpy as np

from mi_gems.validate import Case, Point, Render

EXPONENTS = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0)
QUICK_EXPONENTS = (3.0, 5.0)
CAL_VIEWS, CAL_TIME = (20.0, 45.0), 40.0
EVAL_VIEWS, EVAL_TIME = (10.0, 30.0, 60.0), 12.5
SIZE, QSIZE = (128, 72), (48, 27)
REF_SPP, QREF_SPP = 1024, 64
SPP, QSPP = 64, 8


def source_digest(*parts) -> str:
    """Cache key of a calibration or computed figure: the whole mi_gems source
    (:func:`mi_gems.refcache.source_key`), the two Clear Sailing scenes' bytes and
    ``parts``."""
    import re
    from mi_gems.paths import SCENES_DIR
    from mi_gems.refcache import source_key
    scenes = []
    for n in ("clear_sailing.xml", "clear_sailing_reference.xml"):
        text = (SCENES_DIR / n).read_text()
        # the calibrated defaults are written into the scene from these calibrations:
        # leave them out of the key, or pasting them would invalidate what produced them
        text = re.sub(r'<default name="(upwelling|exponent)" value="[^"]*"/>', "", text)
        scenes.append(hashlib.sha256(text.encode()).hexdigest())
    return source_key("ocean", *scenes, *map(str, parts))[:16]


# ---------------------------------------------------------------------------------------
# rho: flat water seen from the zenith
# ---------------------------------------------------------------------------------------
_CAL: dict = {}


def calibrated_upwelling() -> tuple:
    """rho (r, g, b) matching the reference water body, from flat water seen from above.

    Uses the reference scene's own sky and water medium objects; cached on disk by the
    content of the scenes and the ocean sources.
    """
    import mitsuba as mi
    from mi_gems.paths import SCENES_DIR, cache_dir
    from mi_gems import io as mio
    from mi_gems.render import render
    from mi_gems.ocean.water import upwelling_from_calibration
    src = SCENES_DIR / "clear_sailing_reference.xml"
    digest = "rho-" + source_digest()
    if digest in _CAL:
        return _CAL[digest]
    path = cache_dir() / f"ocean_upwelling_{digest}.json"
    if path.is_file():
        try:
            _CAL[digest] = tuple(json.loads(path.read_text())["rho"])
            return _CAL[digest]
        except (OSError, ValueError, KeyError):
            pass
    ref = mi.load_file(str(src), width=4, height=4, spp=1, sun_scale="0", resolution="2",
                       tessellation="uniform", foam="false")
    sky = ref.emitters()[0]
    ocean = [s for s in ref.shapes() if s.id() == "ocean"][0]
    medium = ocean.interior_medium()
    T = mi.ScalarTransform4f

    def flat(bsdf, interior=None, integrator="path", spp=256):
        sea = {"type": "gerstner", "resolution": 2, "size": 2000.0, "amplitude_ratio": 0.0,
               "bsdf": bsdf}
        if interior is not None:
            sea["interior"] = interior
        return mi.load_dict({
            "type": "scene", "integrator": {"type": integrator, "max_depth": 64,
                                            "rr_depth": 16},
            "camera": {"type": "perspective", "fov": 10.0,
                       "to_world": T().look_at(origin=[0, 0, 10], target=[0, 0, 0],
                                               up=[0, 1, 0]),
                       "sampler": {"type": "independent", "sample_count": spp},
                       "film": {"type": "hdrfilm", "width": 8, "height": 8,
                                "rfilter": {"type": "box"}}},
            "sky": sky, "sea": sea})
    L_ref = render(flat({"type": "dielectric", "int_ior": 1.333, "ext_ior": 1.0}, medium,
                        "volpath", 2048), seed=11)
    L0 = render(flat({"type": "ocean_water", "fresnel": "exact", "upwelling": 0.0}), seed=12)
    L1 = render(flat({"type": "ocean_water", "fresnel": "exact", "upwelling": 1.0},
                     spp=1024), seed=13)
    rho = tuple(float(v) for v in upwelling_from_calibration(L_ref, L0, L1))
    with mio.atomic_path(path) as tmp:
        Path(tmp).write_text(json.dumps({"rho": rho}))
    _CAL[digest] = rho
    return rho


def _rho_text(rho) -> str:
    return f"{rho[0]:.6g}, {rho[1]:.6g}, {rho[2]:.6g}"


class _WaterRender(Render):
    """Render of clear_sailing.xml whose up-welling rho is the calibrated one (the last
    image is kept for the case's ``extra`` table)."""

    def run_loaded(self, scene):
        img = super().run_loaded(scene)
        self.__dict__["_last"] = img
        return img

    def load(self):
        from mi_gems.render import load_scene
        return load_scene(self.scene, size=self.size, spp=self.spp,
                          upwelling=_rho_text(calibrated_upwelling()), **self.params)


def view_params(elev_deg: float, t: float) -> dict:
    """Camera 5 m above the sea looking ``elev_deg`` below the horizon, sky only."""
    cam_z = 5.0
    return {"cam_z": cam_z, "target_y": -20.0 + cam_z / math.tan(math.radians(elev_deg)),
            "sun_scale": 0, "time": t, "foam": "false"}


def _reference(elev, t, quick):
    return Render("clear_sailing_reference.xml", spp=QREF_SPP if quick else REF_SPP,
                  size=QSIZE if quick else SIZE, params=view_params(elev, t))


def _points(elev, t, quick):
    vp = {**view_params(elev, t), "reflection": "traced", "fog": "false"}
    size, spp = (QSIZE, QSPP) if quick else (SIZE, SPP)
    pts = [Point(family="schlick", label=f"p={e:g}", x={"exponent": e},
                 job=_WaterRender("clear_sailing.xml", spp=spp, size=size,
                                  params={**vp, "fresnel": "schlick", "exponent": e}))
           for e in (QUICK_EXPONENTS if quick else EXPONENTS)]
    pts.append(Point(family="exact", label="exact", x={"exponent": float("nan")},
                     job=_WaterRender("clear_sailing.xml", spp=spp, size=size,
                                      params={**vp, "fresnel": "exact"})))
    return pts


def _rows(ref, pts):
    from mi_gems import metrics
    from mi_gems.validate import reference_image
    ref_img, _ = reference_image(ref, log=lambda *a: None)
    rows = []
    for pt in pts:
        img = pt.job.__dict__.get("_last")
        if img is None:
            img = pt.job.run_loaded(pt.job.load())
        rows.append({"label": pt.label, "exponent": pt.x["exponent"],
                     "relmse": metrics.relmse(img, ref_img),
                     "flip": metrics.flip(img, ref_img, hdr=True)[0],
                     "mean_ratio": float(img[..., :3].mean() / max(ref_img[..., :3].mean(),
                                                                   1e-12))})
    return rows


# ---------------------------------------------------------------------------------------
# p: least relMSE over the calibration views
# ---------------------------------------------------------------------------------------
def calibrated_exponent(quick: bool = False) -> dict:
    """{"exponent": p, "per_exponent": {p: summed relMSE}, "views", "time"} on the
    calibration views (cached on disk with the sources' digest)."""
    from mi_gems.paths import cache_dir
    from mi_gems import io as mio
    digest = f"p-{source_digest()}-{int(quick)}"
    if digest in _CAL:
        return _CAL[digest]
    path = cache_dir() / f"ocean_exponent_{digest}.json"
    if path.is_file():
        try:
            _CAL[digest] = json.loads(path.read_text())
            return _CAL[digest]
        except (OSError, ValueError):
            pass
    total: dict = {}
    for elev in CAL_VIEWS:
        pts = [p for p in _points(elev, CAL_TIME, quick) if p.family == "schlick"]
        for r in _rows(_reference(elev, CAL_TIME, quick), pts):
            total[r["exponent"]] = total.get(r["exponent"], 0.0) + r["relmse"]
    best = min(total, key=total.get)
    out = {"exponent": best, "per_exponent_relmse_sum": {f"{k:g}": v for k, v in total.items()},
           "views_deg": list(CAL_VIEWS), "time_s": CAL_TIME,
           "upwelling_rho": list(calibrated_upwelling())}
    with mio.atomic_path(path) as tmp:
        Path(tmp).write_text(json.dumps(out))
    _CAL[digest] = out
    return out


def _held_out_extra(elev, ref_full, ref_quick, pts_full, pts_quick):
    def extra(quick: bool) -> dict:
        rows = _rows(ref_quick if quick else ref_full, pts_quick if quick else pts_full)
        cal = calibrated_exponent(quick)
        sch = sorted([r for r in rows if r["label"] != "exact"], key=lambda r: r["relmse"])
        chosen = [r for r in sch if r["exponent"] == cal["exponent"]]
        return {"view_elevation_deg": elev, "time_s": EVAL_TIME,
                "calibration": cal,
                "calibrated_exponent": cal["exponent"],
                "calibrated_exponent_relmse": chosen[0]["relmse"] if chosen else None,
                "calibrated_exponent_rank": (sch.index(chosen[0]) + 1) if chosen else None,
                "best_exponent_on_this_view_relmse": sch[0]["exponent"],
                "best_exponent_on_this_view_flip": min(sch, key=lambda r: r["flip"])["exponent"],
                "rows": rows}
    return extra


def cases():
    out = []
    for elev in CAL_VIEWS:
        out.append(Case(
            name=f"ocean_calibration_e{int(elev):02d}",
            description=f"CALIBRATION view ({elev:g} deg below the horizon, t = {CAL_TIME:g} s): "
                        f"ocean_water over the Schlick exponent against dielectric water over "
                        f"a scattering medium (volpath), sky only.  The exponent with the least "
                        f"relMSE summed over the calibration views is used everywhere else; "
                        f"these views are never reported as results.",
            reference=_reference(elev, CAL_TIME, False),
            quick_reference=_reference(elev, CAL_TIME, True),
            points=[p for p in _points(elev, CAL_TIME, False) if p.family == "schlick"],
            quick_points=[p for p in _points(elev, CAL_TIME, True) if p.family == "schlick"],
            x_axis="exponent", extra=lambda quick: calibrated_exponent(quick)))
    for elev in EVAL_VIEWS:
        r_full, r_quick = _reference(elev, EVAL_TIME, False), _reference(elev, EVAL_TIME, True)
        p_full, p_quick = _points(elev, EVAL_TIME, False), _points(elev, EVAL_TIME, True)
        out.append(Case(
            name=f"ocean_shading_e{int(elev):02d}",
            description=f"HELD-OUT view ({elev:g} deg below the horizon, t = {EVAL_TIME:g} s): "
                        f"ocean_water (Schlick exponent sweep, exact Fresnel) vs dielectric "
                        f"water over a scattering medium (volpath), sky only; rho calibrated "
                        f"at the zenith and p on the calibration views (extra: the calibrated "
                        f"p's error and rank here).",
            reference=r_full, quick_reference=r_quick, points=p_full, quick_points=p_quick,
            x_axis="exponent", extra=_held_out_extra(elev, r_full, r_quick, p_full, p_quick)))
    return out
