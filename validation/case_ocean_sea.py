"""Clear Sailing's sea (issue 17): the boat's reflections, foam, and the whole frame.

* ``ocean_reflection``: the talk's real-time reflections -- sky looked up along the
  mirror direction (one hashed microfacet normal per surface point) through the 2-D copy
  of the ship, the sun's glitter hidden by the ship's depth map from the sun
  (``ocean_water reflection=realtime``, time includes rebuilding both maps) -- and the
  same lobes path traced (``reflection=traced``), against Mitsuba's ``roughdielectric``
  over water that absorbs everything it refracts (``clear_sailing_reference.xml
  water_albedo=0``, volpath): the reflection alone.  A 5 m/s sea, the sun behind the
  ship so that its shadow falls across the glitter, no foam, exact Fresnel.  Families:
  realtime over spp, the copy's and the depth map's resolutions, realtime without
  occlusion (the naive look), traced over spp.  ``extra``: the same errors in the window
  around the ship and its reflection.
* ``ocean_foam``: foam has no physical reference; the "reference" is the whitecap
  coverage of Monahan & O'Muircheartaigh 1980, W = 3.84e-6 U^3.41, at 4 ... 20 m/s, and
  the points are the foam of :mod:`mi_gems.ocean.foam` on Pierson-Moskowitz seas of the
  same winds (whitecap fraction = area with foam > 1/2; also the mean opacity), each a
  1 x N "image" of coverages.  ``extra``: the table (3 seeds x 3 times per wind).
* ``ocean_frame``: ``clear_sailing.xml`` at its defaults beside its path-traced
  reference ``clear_sailing_reference.xml`` (same waves, foam and ship): the frame a user
  sees.  The reference has no marine haze (the ``fog`` stage has its own case against
  ``volpath``, case ``fog``), so the measured points turn it off; one point keeps it, to
  show the frame as shipped.  ``extra``: the horizon row (per image column, the first row that sees the sea
  against the row where rays turn below the horizon: spikes above, gaps below, holes)
  with and without the grid's anti-aliasing, and the share of the projected grid's
  vertices that land in view with Johanson's uniform rows and with ours.
"""
from __future__ import annotations

import math
import time

import numpy as np

from mi_gems.validate import Case, Computed, Point, Render

CAMERA_XY = (0.0, -20.0)            # clear_sailing.xml's camera position (x, y)
SUN_ELEVATION = 26.0                 # degrees, as in the bundled scene


def _ship_xy() -> tuple:
    """The ship's position (x, y) in clear_sailing.xml (its instance's translation)."""
    import re
    from mi_gems.paths import SCENES_DIR
    text = (SCENES_DIR / "clear_sailing.xml").read_text()
    m = re.search(r'<shape type="instance" id="ship">.*?<translate([^/]*)/>', text, re.S)
    vals = dict(re.findall(r'(\w)="([-\d.eE+]+)"', m.group(1))) if m else {}
    return float(vals.get("x", 0.0)), float(vals.get("y", 40.0))


def sun_behind_ship() -> dict:
    """The sun straight behind the ship as the camera sees it, SUN_ELEVATION up: its
    reflection (the glitter) runs towards the camera through the ship's shadow."""
    sx, sy = _ship_xy()
    d = np.array([sx - CAMERA_XY[0], sy - CAMERA_XY[1]])
    d /= np.linalg.norm(d)
    z = math.tan(math.radians(SUN_ELEVATION))
    return {"sun_x": round(float(d[0]), 4), "sun_y": round(float(d[1]), 4), "sun_z": round(z, 4)}


REFLECTION = {"wind_speed": 5, "foam": "false", "time": 12.5, **sun_behind_ship()}
WATER_ONLY_REFLECTS = {"fresnel": "exact", "upwelling": 0, "fog": "false"}
WINDS = (4.0, 6.0, 8.0, 10.0, 12.0, 15.0, 20.0)
QUICK_WINDS = (6.0, 10.0, 15.0)


# ---------------------------------------------------------------------------------------
# reflections
# ---------------------------------------------------------------------------------------
class _MapsRender(Render):
    """A render of clear_sailing.xml whose timed run rebuilds the realtime reflection maps
    first (what every frame of a moving boat pays)."""

    def run_loaded(self, scene):
        ocean = [s for s in scene.shapes() if s.id() == "ocean"][0]
        bsdf = ocean.bsdf()
        if getattr(bsdf, "realtime", False):
            bsdf.refresh_maps(ocean, force=True)
        return super().run_loaded(scene)


def _reflection_points(size, spps, quick):
    base = {**REFLECTION, **WATER_ONLY_REFLECTS}
    pts = []
    for spp in spps:
        pts.append(Point("realtime", f"spp={spp}", _MapsRender(
            "clear_sailing.xml", spp=spp, size=size, params={**base, "reflection": "realtime"}),
            {"spp": spp}))
    mid = spps[len(spps) // 2]
    if not quick:
        for bb, sm in ((32, 64), (64, 128), (256, 512)):
            pts.append(Point("realtime_maps", f"copy {bb}, depth {sm}, spp={mid}", _MapsRender(
                "clear_sailing.xml", spp=mid, size=size,
                params={**base, "reflection": "realtime", "billboard_resolution": bb,
                        "shadow_resolution": sm}), {"billboard": bb, "shadow": sm}))
    pts.append(Point("realtime_no_occlusion", f"spp={mid}", _MapsRender(
        "clear_sailing.xml", spp=mid, size=size,
        params={**base, "reflection": "realtime", "occlusion": "false"}), {"spp": mid}))
    for spp in spps:
        pts.append(Point("traced", f"spp={spp}", Render(
            "clear_sailing.xml", spp=spp, size=size, params={**base, "reflection": "traced"}),
            {"spp": spp}))
    return pts


def _project(scene, points: np.ndarray) -> np.ndarray:
    """Pixel coordinates (x, y) of world points in the scene's sensor (pinhole)."""
    from mi_gems.ocean.grid import camera_from_sensor
    sensor = scene.sensors()[0]
    cam = camera_from_sensor(sensor)
    w, h = [int(v) for v in sensor.film().crop_size()]
    d = points - cam.origin
    z = d @ cam.forward
    sx = (d @ cam.right) / z / cam.tan_half_x      # +1 at the right edge
    sy = (d @ cam.up) / z / cam.tan_half_y         # +1 at the top
    return np.stack([(1 - sx) * 0.5 * w, (1 - sy) * 0.5 * h], 1)


def _ship_window(scene) -> tuple:
    """(y0, y1, x0, x1): the ship and its mirror image in the sea, in pixels."""
    ship = [s for s in scene.shapes() if s.id() == "ship"][0]
    b = ship.bbox()
    lo = np.array(b.min, np.float64).reshape(-1)[:3]
    hi = np.array(b.max, np.float64).reshape(-1)[:3]
    c = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                  for z in (lo[2], hi[2], -hi[2] - 1.0)])
    px = _project(scene, c)
    w, h = [int(v) for v in scene.sensors()[0].film().crop_size()]
    x0, x1 = px[:, 0].min(), px[:, 0].max()
    y0, y1 = px[:, 1].min(), px[:, 1].max()
    pad = 0.25 * (x1 - x0)
    return (int(max(0, y0 - pad)), int(min(h, y1 + 2 * pad)),
            int(max(0, x0 - pad)), int(min(w, x1 + pad)))


def _reflection_extra(ref_full, ref_quick, pts_full, pts_quick):
    def extra(quick: bool) -> dict:
        import drjit as dr
        from mi_gems import metrics
        from mi_gems.render import load_scene
        from mi_gems.validate import reference_image
        ref = ref_quick if quick else ref_full
        ref_img, _ = reference_image(ref, log=lambda *a: None)
        ref2, _ = reference_image(ref, seed_offset=1, log=lambda *a: None)
        scene = ref.load()
        y0, y1, x0, x1 = _ship_window(scene)
        win = np.s_[y0:y1, x0:x1]
        out = {"window_px": [y0, y1, x0, x1],
               "reference_noise_relmse_window": 0.5 * metrics.relmse(ref2[win], ref_img[win]),
               "rows": []}
        for pt in (pts_quick if quick else pts_full):
            sc = pt.job.load()
            ocean = [s for s in sc.shapes() if s.id() == "ocean"][0]
            bsdf = ocean.bsdf()
            maps_ms = None
            if getattr(bsdf, "realtime", False):
                bsdf.refresh_maps(ocean, force=True)        # first: includes compilation
                t0 = time.perf_counter()
                bsdf.refresh_maps(ocean, force=True)        # what a moving boat pays
                dr.sync_thread()
                maps_ms = 1e3 * (time.perf_counter() - t0)
            img = Render.run_loaded(pt.job, sc)
            out["rows"].append({"family": pt.family, "label": pt.label,
                                "relmse_window": metrics.relmse(img[win], ref_img[win]),
                                "relmse": metrics.relmse(img, ref_img),
                                "maps_ms": maps_ms})
        return out
    return extra


# ---------------------------------------------------------------------------------------
# foam coverage against wind
# ---------------------------------------------------------------------------------------
def foam_coverage(wind_speed: float, seeds=(0, 1, 2), times=(12.5, 25.0, 37.5),
                  size: float = 256.0, resolution: int = 256, **foam) -> dict:
    """Whitecap fraction (foam > 1/2) and mean foam opacity of a Pierson-Moskowitz sea of
    ``wind_speed`` with the gerstner defaults (45 waves, choppiness 0.7, foam law of
    :class:`mi_gems.ocean.foam.FoamParams`), averaged over seeds and times."""
    import drjit as dr
    from mi_gems.ocean import spectrum as S
    from mi_gems.ocean.foam import FoamField, FoamParams, opacity_dr
    from mi_gems.ocean.params import GERSTNER_SPEC
    chop = [p.default for p in GERSTNER_SPEC if p.name == "choppiness"][0]
    wc, op = [], []
    for seed in seeds:
        w = S.sample_waves(wind_speed, 0.0, 45, choppiness=chop, seed=seed)
        f = FoamField(w, FoamParams(size=size, resolution=resolution, **foam))
        for t in times:
            f.advance_to(t)
            a = f.as_numpy()
            wc.append(float(np.mean(a > 0.5)))
            o = opacity_dr(f.state, f.p)
            dr.eval(o)
            op.append(float(np.mean(np.array(o))))
    return {"wind_speed": wind_speed, "whitecap_fraction": float(np.mean(wc)),
            "whitecap_fraction_std": float(np.std(wc)), "mean_opacity": float(np.mean(op))}


def _foam_table(winds, quick):
    from mi_gems.ocean.foam import monahan_coverage
    kw = dict(seeds=(0,), times=(12.5,), size=128.0, resolution=128) if quick else {}
    rows = []
    for U in winds:
        r = foam_coverage(U, **kw)
        r["monahan_1980"] = float(monahan_coverage(U))
        r["ratio_to_monahan"] = r["whitecap_fraction"] / r["monahan_1980"]
        rows.append(r)
    W = np.array([r["whitecap_fraction"] for r in rows])
    ok = W > 0
    fit = np.polyfit(np.log(np.array(winds)[ok]), np.log(W[ok]), 1) if ok.sum() >= 2 else (np.nan,)
    return {"rows": rows, "power_law_exponent_ours": float(fit[0]),
            "power_law_exponent_monahan": 3.41,
            "calibration": "foam_rate calibrated at 10 m/s only, towards Monahan's ~1 %"}


_FOAM_CACHE: dict = {}


def _foam_job(winds, quick, which):
    def run():
        key = (tuple(winds), quick)
        if key not in _FOAM_CACHE:
            _FOAM_CACHE[key] = _foam_table(winds, quick)
        v = np.array([r[which] for r in _FOAM_CACHE[key]["rows"]], np.float32)
        return np.repeat(v[None, :, None], 3, axis=2)
    return run


def _monahan_image(winds):
    from mi_gems.ocean.foam import monahan_coverage
    v = monahan_coverage(np.array(winds)).astype(np.float32)
    return np.repeat(v[None, :, None], 3, axis=2)


# ---------------------------------------------------------------------------------------
# the frame and its horizon
# ---------------------------------------------------------------------------------------
def horizon_profile(scene) -> dict:
    """The sea's top edge per image column against the horizon row (pixel-centre rays)."""
    import mitsuba as mi
    from mi_gems.validation.case_ocean import pixel_center_hits
    ray, si, w, h = pixel_center_hits(scene)
    ocean = [s for s in scene.shapes() if s.id() == "ocean"][0]
    hit = np.array(si.is_valid() & (si.shape == mi.ShapePtr(ocean))).reshape(h, w)
    other = np.array(si.is_valid()).reshape(h, w) & ~hit
    below = np.array(ray.d.z).reshape(h, w) < 0
    r_h = np.argmax(below, axis=0)
    # below the horizon another shape (the ship) may hide the sea's edge: not a gap
    covered = hit | (other & below)
    r_top = np.where(covered.any(axis=0), np.argmax(covered, axis=0), h)
    d = r_top - r_h
    return {"width": w, "columns_with_spikes": int(np.sum(d < 0)),
            "columns_hidden_by_other_shapes": int(np.sum((other & below)[r_h, np.arange(w)])),
            "rows_above_horizon_max": int(max(0, -int(d.min()))),
            "columns_with_gaps": int(np.sum(d > 0)), "rows_gap_max": int(max(0, int(d.max()))),
            "holes_below_horizon_px": int(np.sum(below & ~hit & ~other))}


def horizon_band_normals(scene, rows: int = 8) -> dict:
    """Shading aliasing along the horizon, deterministic: the shading normals of the
    pixel-centre hits in the ``rows`` rows just below the horizon row.  Waves shorter
    than the far grid rows, point-sampled, tilt them at random (the dark and bright
    blotches of the 'row of spikes'); a surface that carries only what its grid can
    carry keeps them near the vertical.  Returns the mean tilt (degrees) and the
    standard deviation across image columns of the per-column mean tilt."""
    import drjit as dr
    import mitsuba as mi
    from mi_gems.validation.case_ocean import pixel_center_hits
    ray, si, w, h = pixel_center_hits(scene)
    n = si.sh_frame.n
    dr.eval(n)
    nz = np.clip(np.array(n.z).reshape(h, w), -1.0, 1.0)
    tilt = np.degrees(np.arccos(nz))
    ocean = [s for s in scene.shapes() if s.id() == "ocean"][0]
    valid = np.array(si.is_valid() & (si.shape == mi.ShapePtr(ocean))).reshape(h, w)
    below = np.array(ray.d.z).reshape(h, w) < 0
    r_h = int(np.median(np.argmax(below, axis=0)))
    band = np.where(valid[r_h:r_h + rows], tilt[r_h:r_h + rows], np.nan)
    seen = np.isfinite(band).any(axis=0)             # columns where the ship hides the band
    band = band[:, seen]
    col = np.nanmean(band, axis=0)
    return {"band_rows": rows, "mean_tilt_deg": float(np.nanmean(band)),
            "column_tilt_std_deg": float(np.nanstd(col)),
            "pixel_to_pixel_tilt_change_deg": float(np.nanmean(np.abs(np.diff(band, axis=1))))}


def grid_use(scene) -> dict:
    """Share of the projected grid's vertices that land in view, and grid rows in view,
    with Johanson's uniform rows and with the slab rows thinned (mi_gems.ocean.grid)."""
    from mi_gems.ocean import grid as Gd
    from mi_gems.ocean.waves import displace
    ocean = [s for s in scene.shapes() if s.id() == "ocean"][0]
    cam, w = ocean._camera, ocean.waves
    hb = w.height_bound(ocean.p["bound_sigmas"])
    n = ocean.n
    t = float(ocean.time[0])
    w_px, h_px = [int(v) for v in scene.sensors()[0].film().crop_size()]
    out = {}
    for name, wt in (("johanson_uniform_rows", 1.0), ("slab_rows_thinned", 0.1)):
        x0, y0 = Gd.projected_grid(cam, n, -hb, hb, w.max_horizontal(), ocean.p["max_distance"],
                                   slab_row_weight=wt)
        P = displace(w, x0, y0, t)[0]
        d = P - cam.origin
        z = d @ cam.forward
        sx = (d @ cam.right) / np.maximum(z, 1e-9) / cam.tan_half_x
        sy = (d @ cam.up) / np.maximum(z, 1e-9) / cam.tan_half_y
        vis = (z > 0) & (np.abs(sx) <= 1) & (np.abs(sy) <= 1)
        rows = np.sort((1 - sy.reshape(n, n)[:, n // 2]) * 0.5 * h_px)
        inview = rows[(rows >= 0) & (rows <= h_px)]
        out[name] = {"vertices_in_view": float(vis.mean()), "grid_rows_in_view": int(inview.size),
                     "largest_row_gap_px": float(np.diff(inview).max()) if inview.size > 1 else None}
    return out


def _frame_extra(size):
    def extra(quick: bool) -> dict:
        from mi_gems.render import load_scene
        sz = (240, 135) if quick else (480, 270)
        out = {"size": list(sz)}
        for aa in ("true", "false"):
            sc = load_scene("clear_sailing.xml", size=sz, spp=1, antialias=aa, foam="false",
                            fog="false")
            out[f"horizon_antialias_{aa}"] = {**horizon_profile(sc), **horizon_band_normals(sc)}
            if aa == "true":
                out["projected_grid"] = grid_use(sc)
        # the same for the issue 7 sea (45 hand-made waves), which showed the spikes
        import mitsuba as mi
        from mi_gems.paths import SCENES_DIR, cache_dir
        from mi_gems.io import atomic_path
        data = (SCENES_DIR / "data").resolve()
        text = (SCENES_DIR / "clear_sailing.xml").read_text().replace(
            '<float name="wind_speed" value="$wind_speed"/>',
            '<string name="waves_file" value="data/clear_sailing_waves.csv"/>').replace(
            'value="data/', f'value="{data}/')          # the copy lives in the cache
        path = cache_dir() / "clear_sailing_issue7_waves.xml"
        with atomic_path(path) as tmp:
            with open(tmp, "w") as f:
                f.write(text)
        for aa in ("true", "false"):
            sc = mi.load_file(str(path), width=sz[0], height=sz[1], spp=1, foam="false",
                              antialias=aa, fog="false")
            out[f"issue7_waves_horizon_antialias_{aa}"] = {**horizon_profile(sc),
                                                           **horizon_band_normals(sc)}
        return out
    return extra


# ---------------------------------------------------------------------------------------
def cases():
    from mi_gems.validation.case_ocean_shading import source_digest
    out = []
    rsize, qrsize = (160, 90), (96, 54)
    ref = Render("clear_sailing_reference.xml", spp=1024, size=rsize,
                 params={**REFLECTION, "water_albedo": 0})
    qref = Render("clear_sailing_reference.xml", spp=128, size=qrsize,
                  params={**REFLECTION, "water_albedo": 0})
    pts, qpts = _reflection_points(rsize, (4, 16, 64), False), _reflection_points(qrsize, (4, 16), True)
    out.append(Case(
        name="ocean_reflection",
        description="The ship's reflections: ocean_water reflection=realtime (sky through a "
                    "2-D copy of the ship, sun glitter behind its depth map from the sun) and "
                    "reflection=traced, against roughdielectric water that absorbs what it "
                    "refracts (volpath): 5 m/s sea, sun behind the ship, exact Fresnel.",
        reference=ref, quick_reference=qref, points=pts, quick_points=qpts,
        extra=_reflection_extra(ref, qref, pts, qpts)))

    digest = source_digest("foam")
    winds_ref = Computed(lambda: _monahan_image(WINDS), key=f"monahan1980|{WINDS}")
    qwinds_ref = Computed(lambda: _monahan_image(QUICK_WINDS), key=f"monahan1980|{QUICK_WINDS}")

    def foam_pts(winds, quick):
        return [Point("whitecap_fraction", "foam > 1/2", Computed(
                    _foam_job(winds, quick, "whitecap_fraction"),
                    key=f"foam-wc|{winds}|{quick}|{digest}")),
                Point("mean_opacity", "mean drawn opacity", Computed(
                    _foam_job(winds, quick, "mean_opacity"),
                    key=f"foam-op|{winds}|{quick}|{digest}"))]
    out.append(Case(
        name="ocean_foam",
        description="Foam coverage against wind speed (1 x N 'images', one pixel per wind of "
                    f"{list(WINDS)} m/s) next to Monahan & O'Muircheartaigh 1980's whitecap "
                    "coverage W = 3.84e-6 U^3.41 (no physical reference exists; the foam rate "
                    "is calibrated at 10 m/s only).",
        reference=winds_ref, quick_reference=qwinds_ref,
        points=[p for p in foam_pts(WINDS, False)], quick_points=foam_pts(QUICK_WINDS, True),
        hdr=True, extra=lambda quick: _foam_table(QUICK_WINDS if quick else WINDS, quick)))

    fsize, qfsize = (240, 135), (96, 54)
    fref = Render("clear_sailing_reference.xml", spp=1024, size=fsize)
    qfref = Render("clear_sailing_reference.xml", spp=96, size=qfsize)

    def frame_pts(size, spps):
        nofog = {"fog": "false"}                # the reference has no haze
        pts = [Point("clear_sailing.xml", f"defaults but fog=false, spp={s}",
                     Render("clear_sailing.xml", spp=s, size=size, params=nofog), {"spp": s})
               for s in spps]
        pts.append(Point("reflection=traced", f"fog=false, spp={spps[-1]}",
                         Render("clear_sailing.xml", spp=spps[-1], size=size,
                                params={**nofog, "reflection": "traced"}), {"spp": spps[-1]}))
        pts.append(Point("with fog", f"defaults (the haze is not in the reference), spp={spps[0]}",
                         Render("clear_sailing.xml", spp=spps[0], size=size), {"spp": spps[0]}))
        return pts
    out.append(Case(
        name="ocean_frame",
        description="The open sea: clear_sailing.xml at its defaults (10 m/s wind, sun ~26 deg "
                    "up, calibrated water, glitter, foam, the ship and its reflection) beside "
                    "its path-traced reference clear_sailing_reference.xml; extra: the horizon "
                    "row and the projected grid's use of its vertices.",
        reference=fref, quick_reference=qfref,
        points=frame_pts(fsize, (16, 64)), quick_points=frame_pts(qfsize, (16,)),
        extra=_frame_extra(fsize)))
    return out
