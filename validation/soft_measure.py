"""Measurements of the soft-shadow cases that are not whole-image metrics: the depth-bias
study (shadow acne, peter-panning), pixel masks (the arm, its UV seams) and metrics over
a mask.  Used by :mod:`mi_gems.validation.case_soft_shadows`.

Shadow acne and peter-panning are measured on the depth map itself, with the lookups the
``shadowmap`` emitter uses, against exact ray-traced visibility on simple scenes:

* **acne**: a plane lit by a spot light at incidence θ (nothing above it): the fraction of
  points of the plane (a 64 x 64 grid inside the light's footprint) with visibility
  < 0.99 -- the *lit fraction* is one minus it, and should be 1 -- and the mean shadowing
  ``1 - V``;
* **peter-panning**: a wall (0.4 wide, 0.2 high, 0.02 thick) standing on the plane, the
  light behind it at elevation φ: along the line on the plane from the wall's foot away
  from the light, the ray-traced shadow is dark from the foot to ``h / tan φ``; the
  *gap* is the distance from the foot to the first point the map shades (V < 0.5), in
  world units and in texels of the map (0: the shadow touches its caster).
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["bias_study", "acne", "peter_panning", "pixel_hits", "masked_metrics", "seam_mask"]

WALL = dict(width=0.4, height=0.2, thick=0.02)


def _light(elev_deg: float, dist: float = 1.5, azim: float = 0.0):
    e = math.radians(elev_deg)
    return (dist * math.cos(e) * math.cos(azim), dist * math.cos(e) * math.sin(azim),
            dist * math.sin(e))


def _build(shapes: dict, origin, resolution: int):
    import mitsuba as mi
    from mi_gems.shadow import Light
    from mi_gems.shadow.depth import build_depth_map, caster_points
    scene = mi.load_dict({"type": "scene", **shapes})
    o = np.asarray(origin, np.float64)
    light = Light("spot", position=tuple(o), direction=tuple(-o / np.linalg.norm(o)))
    dm = build_depth_map(scene, light, caster_points(scene.shapes()), resolution)
    return scene, dm


def _lookup(dm, p, n, filt: str, bias, radius=4.0, light_radius=0.05, taps=16):
    if filt == "hard":
        return dm.hard(p, n, bias)
    if filt == "pcf":
        return dm.pcf(p, n, radius, "poisson", taps, bias, True)
    return dm.pcss(p, n, light_radius, False, "poisson", taps, 16, bias, 32.0, True)


def _p3(a):
    import mitsuba as mi
    a = np.asarray(a, np.float32).reshape(-1, 3)
    return mi.Point3f(*(mi.Float(np.ascontiguousarray(a[:, k])) for k in range(3)))


def acne(incidence_deg: float, bias, filt: str = "hard", resolution: int = 512) -> dict:
    """Lit fraction of a bare plane (should be 1) under a spot light at ``incidence_deg``."""
    import mitsuba as mi
    plane = {"plane": {"type": "rectangle", "to_world": mi.ScalarTransform4f().scale(0.5)}}
    _, dm = _build(plane, _light(90.0 - incidence_deg), resolution)
    g = (np.arange(64) + 0.5) / 64 * 0.8 - 0.4
    x, y = np.meshgrid(g, g)
    pts = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], 1)
    v = np.array(_lookup(dm, _p3(pts), mi.Vector3f(0, 0, 1), filt, bias))
    return {"incidence_deg": incidence_deg, "lit_fraction": float(np.mean(v >= 0.99)),
            "mean_shadowing": float(np.mean(1.0 - v))}


def peter_panning(elevation_deg: float, bias, filt: str = "hard", resolution: int = 512) -> dict:
    """Gap between a wall's foot and its shadow on the plane (0: no peter-panning)."""
    import drjit as dr
    import mitsuba as mi
    W = WALL
    shapes = {"plane": {"type": "rectangle", "to_world": mi.ScalarTransform4f().scale(1.0)},
              "wall": {"type": "cube", "to_world": mi.ScalarTransform4f().translate(
                  [0.0, 0.0, W["height"] / 2]).scale([W["thick"] / 2, W["width"] / 2, W["height"] / 2])}}
    o = _light(elevation_deg, dist=1.5, azim=0.0)           # light on the +x side
    scene, dm = _build(shapes, o, resolution)
    L = W["height"] / math.tan(math.radians(elevation_deg))
    xs = -W["thick"] / 2 - np.linspace(0.0, min(L, 0.6), 400)   # from the foot, away from the light
    pts = np.stack([xs, np.zeros_like(xs), np.full_like(xs, 1e-5)], 1)
    p = _p3(pts)
    v = np.array(_lookup(dm, p, mi.Vector3f(0, 0, 1), filt, bias))
    # ray-traced truth from the light's position
    d = np.asarray(o)[None] - pts
    dist = np.linalg.norm(d, axis=1)
    ray = mi.Ray3f(p, mi.Vector3f(*(mi.Float((d[:, k] / dist).astype(np.float32)) for k in range(3))))
    ray.maxt = mi.Float((dist * (1 - 1e-4)).astype(np.float32))
    truth = ~np.array(scene.ray_test(ray))
    dark = np.flatnonzero(v < 0.5)
    foot = -W["thick"] / 2
    # None: no dark point over the whole exact shadow -- the shadow is lost (not +inf, which
    # JSON does not have)
    gap = float(foot - xs[dark[0]]) if len(dark) else None
    texel = float(np.array(dr.rcp(dm.projection.texels_per_unit(
        mi.Float(float(np.linalg.norm(np.asarray(o) - np.array([foot, 0, 0])))), resolution)))[0])
    return {"elevation_deg": elevation_deg, "gap": gap,
            "gap_texels": None if gap is None else gap / texel,
            "exact_shadow_length": L, "truth_dark_at_foot": bool(not truth[0]),
            "lit_in_exact_shadow": float(np.mean(v[~truth] >= 0.5)) if np.any(~truth) else 0.0}


def bias_study(quick: bool) -> dict:
    """Acne and peter-panning against the bias settings, for each filter."""
    from mi_gems.shadow.depth import Bias
    def sl(c, k):
        return Bias(c, k, receiver_plane=False)
    settings = [("no bias", sl(0.0, 0.0)), ("constant 0.5", sl(0.5, 0.0)),
                ("constant 0.5 + slope 1", sl(0.5, 1.0)), ("constant 0.5 + slope 3", sl(0.5, 3.0)),
                ("constant 4", sl(4.0, 0.0)),
                ("receiver plane, constant 0.5 + slope 1 (default)", Bias(0.5, 1.0, receiver_plane=True))]
    if quick:
        settings = [settings[0], settings[2], settings[5]]
    filters = ("hard", "pcf") if quick else ("hard", "pcf", "pcss")
    incid = (30.0, 60.0, 80.0) if not quick else (60.0,)
    elev = (20.0, 45.0) if not quick else (30.0,)
    rows = []
    for name, b in settings:
        for f in filters:
            row = {"bias": name, "filter": f}
            for th in incid:
                a = acne(th, b, f)
                row[f"lit_fraction_{int(th)}deg"] = a["lit_fraction"]
            for ph in elev:
                pp = peter_panning(ph, b, f)
                row[f"gap_{int(ph)}deg"] = pp["gap"]
                row[f"gap_texels_{int(ph)}deg"] = pp["gap_texels"]
            rows.append(row)
    return {"rows": rows, "resolution": 512, "pcf_radius_texels": 4, "pcss_light_radius": 0.05,
            "note": "lit_fraction: share of a bare plane's points with V >= 0.99 (should be 1: "
                    "1 - it is the acne); gap: distance from a wall's foot to its shadow on the "
                    "plane (world units; the wall is 0.2 high, the map 512 texels), 0 = no "
                    "peter-panning, None = no shadow at all over its exact length (lost)"}


# ------------------------------------------------------------------------- pixel masks
def pixel_hits(scene, shape_id: str, ss: int = 4) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(coverage (H, W) in [0, 1] of the shape among ss x ss rays per pixel, hit
    positions (H, W, ss², 3) (nan where missed), the shape's hit mask (H, W, ss²))."""
    import drjit as dr
    import mitsuba as mi
    sensor = scene.sensors()[0]
    W, H = sensor.film().crop_size()
    W, H = int(W), int(H)
    j, i = np.meshgrid(np.arange(H * ss), np.arange(W * ss), indexing="ij")
    fx = ((i + 0.5) / (W * ss)).astype(np.float32).ravel()
    fy = ((j + 0.5) / (H * ss)).astype(np.float32).ravel()
    ray, _ = sensor.sample_ray(0.0, 0.5, mi.Point2f(mi.Float(fx), mi.Float(fy)), mi.Point2f(0.5, 0.5))
    si = scene.ray_intersect(ray)
    target = [s for s in scene.shapes() if s.id() == shape_id][0]
    tid = int(dr.reinterpret_array(mi.UInt32, mi.ShapePtr(target))[0])
    on = np.array(si.is_valid() & (dr.reinterpret_array(mi.UInt32, si.shape) == tid))
    P = np.stack([np.array(si.p.x), np.array(si.p.y), np.array(si.p.z)], 1)
    P[~on] = np.nan
    on = on.reshape(H, ss, W, ss).transpose(0, 2, 1, 3).reshape(H, W, ss * ss)
    P = P.reshape(H, ss, W, ss, 3).transpose(0, 2, 1, 3, 4).reshape(H, W, ss * ss, 3)
    return on.mean(-1), P, on


def seam_mask(P: np.ndarray, on: np.ndarray, seam_a: np.ndarray, seam_b: np.ndarray,
              delta: float) -> np.ndarray:
    """(H, W) share of a pixel's shape hits that lie within ``delta`` of a seam segment."""
    from mi_gems.shadow.uvraster import distance_to_segments
    H, W, S, _ = P.shape
    flat = P.reshape(-1, 3)
    ok = on.reshape(-1)
    near = np.zeros(len(flat), bool)
    if ok.any():
        near[ok] = distance_to_segments(flat[ok], seam_a, seam_b) < delta
    return near.reshape(H, W, S).mean(-1)


def masked_metrics(img, ref, mask, ref2=None) -> dict:
    """Mean FLIP, relMSE (and relMSE* with its standard error when ``ref2`` is given) over
    the pixels where ``mask`` (H, W, weights in [0, 1]) is at least 1/2."""
    from mi_gems import metrics
    m = np.asarray(mask) >= 0.5
    n = int(m.sum())
    if n == 0:
        return {"pixels": 0}
    _, fmap = metrics.flip(img, ref)
    a, r = np.asarray(img, np.float64), np.asarray(ref, np.float64)
    rel = (a - r) ** 2 / (r * r + metrics.RELMSE_EPS)
    out = {"pixels": n, "flip": float(fmap[m].mean()), "relmse": float(rel[m].mean())}
    if ref2 is not None:
        z = lambda x: np.where(m[..., None], np.asarray(x, np.float64), 0.0)   # noqa: E731
        v, se = metrics.relmse_corrected(z(img), z(ref), z(ref2))
        k = m.size / n
        out["relmse_corrected"], out["relmse_corrected_se"] = v * k, se * k
    return out


# ------------------------------------------------- texture-space blur against the surface
def surface_samples(scene, shape_id: str, light_pos, n: int, seed: int = 0):
    """``n`` points uniform by area on the shape (Mitsuba's own ``sample_position``), their
    uv and their exact visibility of the point light (shadow rays): the independent
    reference of a texture-space signal."""
    import mitsuba as mi
    shape = [s for s in scene.shapes() if s.id() == shape_id][0]
    rng = mi.PCG32(n, seed)
    ps = shape.sample_position(0.0, mi.Point2f(rng.next_float32(), rng.next_float32()))
    p = np.stack([np.array(ps.p.x), np.array(ps.p.y), np.array(ps.p.z)], 1).astype(np.float64)
    nn = np.stack([np.array(ps.n.x), np.array(ps.n.y), np.array(ps.n.z)], 1)
    uv = np.stack([np.array(ps.uv.x), np.array(ps.uv.y)], 1)
    L = np.asarray(light_pos, np.float64)[None]
    o = p + 1e-4 * nn * np.sign(np.sum((L - p) * nn, 1, keepdims=True))
    d = L - o
    dist = np.linalg.norm(d, axis=1)
    ray = mi.Ray3f(_p3(o), mi.Vector3f(*(mi.Float((d[:, k] / dist).astype(np.float32)) for k in range(3))))
    ray.maxt = mi.Float((dist * (1 - 1e-5)).astype(np.float32))
    vis = (~np.array(scene.ray_test(ray))).astype(np.float64)
    vis[np.sum((L - p) * nn, 1) <= 0] = 0.0             # facing away: no direct light
    return p, uv, vis, float(shape.surface_area()[0])


def surface_blur(q: np.ndarray, samples: np.ndarray, values: np.ndarray, variance: float,
                 spacing: float) -> np.ndarray:
    """Σ G(|q - s|) V(s) / Σ G over the samples (uniform by area): the Gaussian blur of V on
    the surface (Euclidean distances: σ is small against the curvature).  A Gaussian
    narrower than the samples' spacing is the identity (returns nan: use V(q)).  Samples
    are binned in cells of 3.5 σ; each cell's queries see the 27 cells around."""
    sig = math.sqrt(variance)
    if sig < 1.5 * spacing:
        return np.full(len(q), np.nan)
    h = 3.5 * sig                                      # weights beyond: < 0.3 %
    lo = np.minimum(samples.min(0), q.min(0)) - h
    cs = np.floor((samples - lo) / h).astype(np.int64)
    cq = np.floor((q - lo) / h).astype(np.int64)
    dims = np.maximum(cs.max(0), cq.max(0)) + 2
    key = lambda c: (c[:, 0] * dims[1] + c[:, 1]) * dims[2] + c[:, 2]   # noqa: E731
    ks = key(cs)
    order = np.argsort(ks)
    ks, S, V = ks[order], samples[order], values[order]
    out = np.empty(len(q))
    kq = key(cq)
    offs = np.array([(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)])
    for cell in np.unique(kq):                         # over occupied cells (tens to thousands)
        qi = np.flatnonzero(kq == cell)
        c0 = cq[qi[0]]
        nk = key(c0[None] + offs)
        st, en = np.searchsorted(ks, nk, "left"), np.searchsorted(ks, nk, "right")
        sel = np.concatenate([np.arange(a_, b_) for a_, b_ in zip(st, en)]) if len(st) else []
        Sc, Vc = S[sel], V[sel]
        d2 = np.sum((q[qi, None, :] - Sc[None]) ** 2, -1)
        w = np.exp(-d2 / (2 * variance))
        out[qi] = (w @ Vc) / np.maximum(w.sum(1), 1e-300)
    return out


def surface_reference(profile, q, q_vis, samples, values, spacing) -> np.ndarray:
    """(Q, 3) the profile's per-channel blur of the exact visibility at the points ``q``."""
    W = np.asarray(profile.weights, np.float64)
    out = np.zeros((len(q), 3))
    for i, v in enumerate(profile.variances):
        g = surface_blur(q, samples, values, v, spacing)
        g = np.where(np.isnan(g), q_vis, g)
        out += g[:, None] * W[i][None]
    return out
