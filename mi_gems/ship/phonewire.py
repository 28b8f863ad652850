"""Sub-pixel ropes: Persson's "phone-wire AA" (2012) for Mitsuba curves.

Clear Sailing drew its ropes as lines whose width follows the viewer's distance; below a
pixel a line stays one pixel wide and becomes more transparent instead.  Persson's form
(also Arnold's ``min_pixel_width``): at view depth w a pixel spans

    s(w) = 2 w tan(fov_x / 2) / W          (= w tan(fov_y / 2) / (H / 2), square pixels)

so every control point's radius is clamped to at least half of ``min_pixel_width`` pixels,

    r_c = max(r, h w),      h = min_pixel_width s(w) / (2 w)                        (1)

and the wire is drawn with opacity

    alpha = r / r_c        (true radius over clamped radius)                        (2)

so that its expected coverage, 2 r_c alpha = 2 r, is the true one at every distance.
A widened wire's round end caps would add pi r r_c / 2 of coverage at each end (half a
pixel's worth of extra length).  ``linearcurve`` strands (:func:`clamp_linear_strands`)
are pulled in along the polyline by pi (r_c - r) / (4 sin theta) at each end (theta
between the wire and the line of sight; the points in between collapse onto the new
ends), which removes exactly that; a strand shorter than that -- a short rope far away
-- becomes one ball of radius sqrt(2 r_c L sin theta / pi) at its middle, whose
alpha-weighted disk pi rho^2 alpha is its true projected coverage 2 r L sin theta.
Primitives are never added or removed (no recompilation): collapsed points coincide.  For
``bsplinecurve`` the three end control points move by the same shift along the end
tangent, at most 0.45 of the end segment.
(1) is evaluated at the control points (the geometry) and (2) at the hit point from its
own depth: a segment whose ends are both clamped has r_c = h w along its whole length
(w is affine along a line, and a cubic B-spline of affine radii is affine), so (2) is
exact there for ``linearcurve`` and ``bsplinecurve`` alike; only a segment straddling
the threshold is off by the difference between max() and its chord.

The ``phonewire`` BSDF (:mod:`mi_gems.plugins.phonewire`) applies (2) around a nested
BSDF.  Unlike Mitsuba's ``mask``, which picks the nested BSDF with probability alpha (a
Bernoulli coverage per sample: the same noise as the unclamped wire), it takes the
nested lobe with probability q = alpha^split and passes through with weight
(1 - alpha)/(1 - q): the background behind the wire is blended by (1 - alpha) on
every sample and the wire's own direct light comes from emitter sampling weighted by
alpha (``eval`` is alpha f), so coverage no longer costs samples; ``split = 1`` is
Mitsuba's stochastic mask.  Shadow rays through the wire see 1 - alpha with ``volpath``
(``eval_null_transmission``); ``path`` traces them opaque against the clamped geometry.

:class:`PhoneWires` finds the curve shapes of a scene that carry a ``phonewire`` BSDF,
keeps their true control points and re-clamps them for the current camera
(``update()``: one ``params.update()``, no kernel recompilation), setting the BSDFs'
camera parameters with them.  :func:`prepare_scene` runs it after
:func:`mi_gems.render.load_scene`; a scene loaded otherwise shows the true (unclamped,
opaque) wires until ``PhoneWires(scene).update()`` is called.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["pixel_radius_per_depth", "clamp_radius", "wire_opacity", "nested_probability",
           "clamp_linear_strands", "camera_frame", "PhoneWires", "prepare_scene",
           "phonewire_spec"]


def pixel_radius_per_depth(fov_x_deg: float, width: int, min_pixel_width: float = 1.0) -> float:
    """h of Eq. (1): the clamped radius per unit view depth, min_pixel_width/2 pixels."""
    if not (0 < fov_x_deg < 180 and width > 0 and min_pixel_width >= 0):
        raise ValueError("phonewire: need 0 < fov < 180, width > 0, min_pixel_width >= 0")
    return 0.5 * min_pixel_width * 2.0 * math.tan(math.radians(fov_x_deg) / 2.0) / width


def clamp_radius(r, depth, h):
    """Eq. (1): max(r, h w) (Dr.Jit or numpy arrays; depth w along the view axis)."""
    import drjit as dr
    if isinstance(r, np.ndarray) or isinstance(depth, np.ndarray):
        return np.maximum(r, h * np.maximum(depth, 0.0))
    return dr.maximum(r, h * dr.maximum(depth, 0.0))


def wire_opacity(r, depth, h):
    """Eq. (2): r / max(r, h w), in (0, 1]; 1 when nothing is clamped (h = 0)."""
    import drjit as dr
    rc = clamp_radius(r, depth, h)
    if isinstance(rc, np.ndarray):
        return np.where(rc > 0, r / np.where(rc > 0, rc, 1.0), 1.0)
    return dr.select(rc > 0, r / dr.select(rc > 0, rc, 1.0), 1.0)


def nested_probability(alpha, split):
    """q = alpha^split: probability of sampling the nested lobe (1 = Mitsuba's mask)."""
    import drjit as dr
    return dr.select(alpha >= 1.0, 1.0, dr.power(dr.maximum(alpha, 0.0), split))


def strands_of(segment_indices, order: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """(first point, point count) of every strand of a curve from its ``segment_indices``
    (consecutive segments of a strand start at consecutive points; a segment spans
    ``order`` + 1 points: 1 for ``linearcurve``, 3 for ``bsplinecurve``)."""
    seg = np.sort(np.asarray(segment_indices, np.int64))
    if len(seg) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    first = np.concatenate([[True], seg[1:] != seg[:-1] + 1])
    last = np.concatenate([first[1:], [True]])
    return seg[first], seg[last] - seg[first] + 1 + order


def clamp_linear_strands(cp: np.ndarray, starts: np.ndarray, counts: np.ndarray,
                         depth: np.ndarray, h: float, origin=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Clamped control points (N, 4) of ``linearcurve`` strands: radii max(r, h w) (Eq. 1),
    ends pulled in along each strand by pi (r_c - r) / (4 sin theta) (theta between the
    wire and the line of sight from the camera at ``origin``), a strand shorter than that
    collapsed to a ball of radius sqrt(2 r_c L sin theta / pi) at its middle (see the
    module docstring).  Vectorised over points (numpy); points outside the strands (the curve
    writer's sentinel) are left as they are."""
    out = np.array(cp, np.float64, copy=True)
    if len(starts) == 0:
        return out
    r = out[:, 3].copy()
    rc = np.where(r > 1e-6, clamp_radius(r, depth, h), r)
    out[:, 3] = rc
    S = len(starts)
    sid = np.repeat(np.arange(S), counts)                      # strand of each point
    idx = np.repeat(starts - np.cumsum(np.r_[0, counts[:-1]]), counts) + np.arange(counts.sum())
    P = out[idx, :3]
    origin = np.asarray(origin, np.float64)
    first = np.r_[True, sid[1:] != sid[:-1]]
    seglen = np.where(first, 0.0, np.linalg.norm(P - np.roll(P, 1, axis=0), axis=1))
    s = np.cumsum(seglen)
    s0 = s[first]
    s = s - np.repeat(s0, counts)                               # arc length in its strand
    L = np.zeros(S)
    np.maximum.at(L, sid, s)
    last_i = np.cumsum(counts) - 1
    first_i = np.r_[0, last_i[:-1] + 1]
    a_idx, b_idx = idx[first_i], idx[last_i]
    # a cap's projection is a disk whatever the view, a pull-in shortens the projected
    # wire by delta sin(theta) (theta: between the wire's end and the line of sight)
    def sin_view(i, j):
        t = P[j] - P[i]
        v = P[i] - origin
        c = np.linalg.norm(np.cross(t, v), axis=1)
        n = np.linalg.norm(t, axis=1) * np.linalg.norm(v, axis=1)
        return np.clip(np.where(n > 0, c / np.where(n > 0, n, 1.0), 1.0), 0.05, 1.0)
    sa = sin_view(first_i, np.minimum(first_i + 1, last_i))
    sb = sin_view(last_i, np.maximum(last_i - 1, first_i))
    d0 = 0.25 * np.pi * np.maximum(rc[a_idx] - r[a_idx], 0.0) / sa
    d1 = 0.25 * np.pi * np.maximum(rc[b_idx] - r[b_idx], 0.0) / sb
    live = r[a_idx] > 1e-6
    short = live & (L <= d0 + d1)
    long_ = live & ~short
    # target arc length of every point: clipped into [d0, L - d1] (long), L/2 (short)
    lo = np.where(long_, d0, 0.0)
    hi = np.where(long_, L - d1, L)
    t = np.clip(s, np.repeat(lo, counts), np.repeat(hi, counts))
    # a short strand's points spread over +-eps around its middle (a zero-length segment
    # is not drawn at all)
    k = np.arange(len(s)) - np.repeat(np.cumsum(np.r_[0, counts[:-1]]), counts)
    frac = k / np.maximum(np.repeat(counts, counts) - 1, 1) - 0.5
    eps = np.repeat(np.minimum(1e-3 * rc[a_idx], 0.25 * L), counts)
    t = np.where(np.repeat(short, counts), np.repeat(0.5 * L, counts) + 2 * eps * frac, t)
    # interpolate positions along each polyline (a global, strictly increasing abscissa)
    offset = np.repeat(np.cumsum(np.r_[0.0, L[:-1] + 1.0]), counts)
    X = s + offset + np.arange(len(s)) * 1e-12
    Xt = t + offset + np.arange(len(s)) * 1e-12
    for k in range(3):
        out[idx, k] = np.interp(Xt, X, P[:, k])
    # short strands: one ball carrying the true coverage 2 r L
    if np.any(short):
        rho = np.sqrt(2.0 * rc[a_idx] * L * np.minimum(sa, sb) / np.pi)
        rho = np.maximum(rho, r[a_idx])
        m = np.repeat(short, counts)
        out[idx[m], 3] = np.repeat(rho, counts)[m]
    return out


def camera_frame(sensor) -> tuple[np.ndarray, np.ndarray, float, int]:
    """(origin, unit forward, horizontal fov in degrees, film width) of a perspective or
    thin-lens sensor."""
    import mitsuba as mi
    name = sensor.class_name() if hasattr(sensor, "class_name") else type(sensor).__name__
    p = mi.traverse(sensor)
    if "x_fov" not in p.keys():
        raise ValueError(f"phonewire: sensor {name} has no field of view (perspective or "
                         "thinlens needed)")
    M = np.array(sensor.world_transform().matrix, np.float64).reshape(4, 4)
    o = M[:3, 3].copy()
    f = M[:3, 2] / np.linalg.norm(M[:3, 2])
    fov = float(np.array(p["x_fov"]).ravel()[0])
    w = int(sensor.film().crop_size()[0])
    return o, f, fov, w


def phonewire_spec():
    """The ``phonewire`` BSDF's parameter table (list of mi_gems.params.Param)."""
    from ..params import Param
    return [
        Param("radius", float, 0.0, "true radius r of the shape's wires, metres (0: read from "
              "the curve's control points by PhoneWires.update)", range=(0.0, 1e6),
              traversable=True),
        Param("min_pixel_width", float, 1.0, "wires are drawn at least this many pixels "
              "wide (Persson: 1; Arnold's min_pixel_width)", range=(0.0, 64.0)),
        Param("split", float, 2.0, "the nested lobe is sampled with probability alpha^split "
              "(1: Mitsuba's stochastic mask; larger: the background blended by (1 - alpha) "
              "on every sample)", range=(1.0, 16.0)),
        Param("pixel_radius", float, 0.0, "h, the clamped radius per unit view depth (set "
              "by PhoneWires.update; 0: no clamping, alpha = 1)", range=(0.0, 1e3),
              traversable=True),
    ]


def _is_phonewire(bsdf) -> bool:
    return bsdf is not None and getattr(bsdf, "is_phonewire", False)


class PhoneWires:
    """Clamps the radii of a scene's ``phonewire`` curves to the camera (Eq. 1).

    ``PhoneWires(scene)`` records each such curve shape's true control points (the loaded
    ones, or those given later with :meth:`set_true_points`); :meth:`update` writes the
    clamped radii for sensor ``sensor`` and the BSDFs' camera parameters, then calls
    ``params.update()``.  Same point counts every time: no recompilation.
    """

    def __init__(self, scene, params=None):
        import drjit as dr
        import mitsuba as mi
        self.scene = scene
        self.params = params if params is not None else mi.traverse(scene)
        self.shapes = {}
        for s in scene.shapes():
            bsdf = s.bsdf()
            if not _is_phonewire(bsdf) or f"{s.id()}.control_points" not in self.params.keys():
                continue
            # the true points live with the BSDF: a second PhoneWires (an animation after
            # load_scene clamped the scene) must not take clamped radii for true ones
            # (per shape: Mitsuba merges identical BSDFs, so shapes may share one)
            store = getattr(bsdf, "_true_points", None)
            if store is None:
                store = bsdf._true_points = {}
            cp = store.get(s.id())
            if cp is None or dr.width(cp) != dr.width(self.params[f"{s.id()}.control_points"]):
                cp = store[s.id()] = mi.Float(self.params[f"{s.id()}.control_points"])
            seg = np.array(self.params[f"{s.id()}.segment_indices"], np.int64)
            bspline = "bspline" in s.class_name().lower()
            self.shapes[s.id()] = {"bsdf": bsdf, "true": cp, "bspline": bspline,
                                   "ends": _strand_ends(seg, bspline) if bspline else None,
                                   "strands": None if bspline else strands_of(seg)}
            self._check_radius(s.id())

    def _check_radius(self, sid):
        import drjit as dr
        import mitsuba as mi
        e = self.shapes[sid]
        r = np.array(e["true"], np.float64).reshape(-1, 4)[:, 3]
        r = r[r > 1e-6]                     # curvefile's sentinel strand has radius 1e-7
        if len(r) == 0:
            return
        r0 = float(e["bsdf"].radius[0]) if dr.width(e["bsdf"].radius) else 0.0
        if r0 <= 0:
            r0 = float(np.median(r))
            e["bsdf"].radius = mi.Float(r0)
        if np.abs(r / r0 - 1).max() > 1e-3:
            raise ValueError(f"phonewire: curve '{sid}' has radii {r.min():g}..{r.max():g} but "
                             f"its phonewire BSDF assumes one radius {r0:g} (parameter "
                             "'radius'): give wires of another radius their own shape and "
                             "phonewire BSDF with its own 'radius' (identical BSDFs are "
                             "merged by Mitsuba's loader)")

    def set_true_points(self, shape_id: str, control_points) -> None:
        """New true control points (x, y, z, r per point, flat; e.g. swaying ropes)."""
        import mitsuba as mi
        e = self.shapes[shape_id]
        e["true"] = mi.Float(control_points)
        e["bsdf"]._true_points[shape_id] = e["true"]

    def update(self, sensor: int = 0, apply: bool = True) -> None:
        import drjit as dr
        import mitsuba as mi
        if not self.shapes:
            return
        o, f, fov, width = camera_frame(self.scene.sensors()[sensor])
        for sid, e in self.shapes.items():
            bsdf = e["bsdf"]
            h = pixel_radius_per_depth(fov, width, bsdf.min_pixel_width)
            if not e["bspline"]:
                P = np.array(e["true"], np.float64).reshape(-1, 4)
                w = (P[:, :3] - o) @ f
                out = clamp_linear_strands(P, *e["strands"], w, h, o)
                from ..jitutil import to_jit
                self.params[f"{sid}.control_points"] = to_jit(out, mi.Float)
                bsdf.set_view(h, o, f)
                continue
            cp = e["true"]
            n = dr.width(cp) // 4
            idx = dr.arange(mi.UInt32, n) * 4
            x, y, z, r = (dr.gather(mi.Float, cp, idx + k) for k in range(4))
            # camera values as opaque variables: a moved camera reuses the same kernels
            oj = [dr.opaque(mi.Float, float(v)) for v in o]
            fj = [dr.opaque(mi.Float, float(v)) for v in f]
            w = (x - oj[0]) * fj[0] + (y - oj[1]) * fj[1] + (z - oj[2]) * fj[2]
            live = r > 1e-6                  # leave the sentinel strand as it is
            rc = dr.select(live, clamp_radius(r, w, dr.opaque(mi.Float, h)), r)
            out = dr.zeros(mi.Float, 4 * n)
            for k, v in enumerate((x, y, z, rc)):
                dr.scatter(out, v, idx + k)
            moved, frm, to = e["ends"]
            if dr.width(moved):
                # pull the strand ends in by pi (r_c - r) / 4 (the caps' extra coverage)
                pm = [dr.gather(mi.Float, v, moved) for v in (x, y, z)]
                d = [dr.gather(mi.Float, v, to) - dr.gather(mi.Float, v, frm) for v in (x, y, z)]
                length = dr.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
                shift = (0.25 * dr.pi) * (dr.gather(mi.Float, rc, moved) - dr.gather(mi.Float, r, moved))
                t = dr.select(length > 0, dr.minimum(shift, 0.45 * length) / dr.maximum(length, 1e-30), 0.0)
                for k in range(3):
                    dr.scatter(out, pm[k] + t * d[k], moved * 4 + k)
            self.params[f"{sid}.control_points"] = out
            # the BSDF's camera, set on the object (Mitsuba may share one BSDF between
            # shapes, and traverse then names it after one of them only); opaque values:
            # the traced kernels stay the same
            bsdf.set_view(h, o, f)
        if apply:
            self.params.update()

    def release(self, apply: bool = True) -> None:
        """Back to the true, unclamped, opaque wires (the reference)."""
        import mitsuba as mi
        for sid, e in self.shapes.items():
            self.params[f"{sid}.control_points"] = mi.Float(e["true"])
            e["bsdf"].set_view(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 1.0))
        if apply:
            self.params.update()


def _strand_ends(seg: np.ndarray, bspline: bool = True):
    """(moved point, tangent from, tangent to) UInt32 arrays for the ends of every
    ``bsplinecurve`` strand, from its ``segment_indices``: the curve's end is
    (P0 + 4 P1 + P2) / 6 of its three end control points, so all three move (along the
    end tangent P2 - P0)."""
    import mitsuba as mi
    starts, counts = strands_of(seg, 3)
    if len(starts) == 0:
        return mi.UInt32(), mi.UInt32(), mi.UInt32()
    s0, s1 = starts, starts + counts - 4          # first / last segment (4 points each)
    moved = np.concatenate([s0, s0 + 1, s0 + 2, s1 + 1, s1 + 2, s1 + 3])
    frm = np.concatenate([s0, s0, s0, s1 + 3, s1 + 3, s1 + 3])
    to = np.concatenate([s0 + 2, s0 + 2, s0 + 2, s1 + 1, s1 + 1, s1 + 1])
    from ..jitutil import to_jit
    u = lambda a: to_jit(a, mi.UInt32)      # noqa: E731
    return u(moved), u(frm), u(to)


def prepare_scene(scene):
    """Clamp a freshly loaded scene's phone wires to its first sensor (a no-op without:
    the scene is not even traversed)."""
    if not any(_is_phonewire(s.bsdf()) for s in scene.shapes()):
        return None
    pw = PhoneWires(scene)
    if pw.shapes:
        pw.update(0)
    return pw
