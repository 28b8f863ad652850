"""Nalu's factorised lookup-table Marschner: table building, mip chains and lookups.

The Nalu demo (NVIDIA 2004; GPU Gems 2, ch. 23, "Hair Animation and Rendering in the
Nalu Demo") evaluates the Marschner fibre BSDF

    S(wi, wo) = sum_p M_p(theta_h) N_p(theta_d, phi) / cos^2(theta_d)          ([M03] eq. 4)

([M03]: Marschner, Jensen, Cammarano, Worley, Hanrahan, "Light Scattering from Human Hair
Fibers", SIGGRAPH 2003) with two texture lookups instead of the maths:

* the **M table**, indexed by (sin theta_i, sin theta_o), holds
  (M_R, M_TT, M_TRT, cos theta_d)      with theta_h = (theta_i + theta_o)/2, theta_d = (theta_o - theta_i)/2;
* the **N tables**, indexed by (cos theta_d, cos phi) -- (cos theta_i, cos phi) for the
  energy-conserving model (``n_at_theta_i``), which takes N on the specular cone -- hold
  N_R and the coloured N_TT
  (absorption baked in) and the coloured N_TRT, in one texture ``n`` = (N_TT.rgb, N_R,
  N_TRT.rgb, 0) -- Nalu's RGBA N table plus a second RGB one, fetched together as one
  8-wide packet per texel.  N_R is stored divided by |cos(phi/2)| (multiplied back at lookup): it
  vanishes like a square root of 1 + cos(phi) at phi = pi, which bilinear filtering in
  cos(phi) cannot follow (dark hair, whose only lobe is R, showed 30 % error there).
  ``nalu_compat`` reproduces the demo's N_TRT ~= N_TT (``n`` then has 4 channels and
  N_TRT is neither built nor looked up).

Every table is built here from the *same* lobe functions as the full model
(:mod:`mi_gems.hair.marschner`), passed in as callables, so there is one formula in the
code base.  Each texel is **prefiltered**: it stores the mean of the lobe function over
the texel's footprint (midpoint sub-samples: 4 x 4 for M, 2 x 4 for N along (cos theta_d,
cos phi); all texels and sub-samples of a
table in one Dr.Jit kernel), so that narrow features (R at small beta, TRT glints and
caustics) do not alias.  Coarser mip levels are exact box averages of level 0 (an
area-weighted separable resampling, valid for any resolution, not only powers of two),
packed with level 0 into one atlas texture per table; a lookup clamps its coordinates to
the texel centres of its level, so bilinear filtering never bleeds across levels and the
borders extend the edge texels (``WrapMode.Clamp`` semantics).

The functions here are plain Dr.Jit and usable outside Mitsuba's BSDF interface
(tests and validation call them directly).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

__all__ = ["MipAtlas", "LobeTables", "build_m_table", "build_n_tables", "mip_levels",
           "box_resample_matrix", "direction_coords", "footprint_level", "eval_tables",
           "LOBES"]

LOBES = ("r", "tt", "trt")


# ----------------------------------------------------------------------------------------
# building blocks (numpy: not the bottleneck, runs once per build)
# ----------------------------------------------------------------------------------------

def _subsample_coords(res: int, sub: int, lo: float, hi: float) -> np.ndarray:
    """Midpoint sub-sample positions of every texel of an axis: shape (res, sub)."""
    w = (hi - lo) / res
    i = np.arange(res, dtype=np.float64)[:, None]
    a = (np.arange(sub, dtype=np.float64)[None, :] + 0.5) / sub
    return lo + (i + a) * w


def _subs(sub):
    return (sub, sub) if isinstance(sub, int) else (int(sub[0]), int(sub[1]))


def _grid_lanes(res: int, sub, lo_x, hi_x, lo_y, hi_y):
    """(x, y) lane arrays for all texels x sub-samples, texel-major so that the sx x sy
    samples of one texel are contiguous (row y, column x: tensor layout (H=y, W=x));
    ``sub`` = n or (sx, sy) midpoint sub-samples per texel along x and y."""
    sx, sy = _subs(sub)
    xs = _subsample_coords(res, sx, lo_x, hi_x)           # (res_x, sx)
    ys = _subsample_coords(res, sy, lo_y, hi_y)           # (res_y, sy)
    # order: [ty, tx, sy, sx]
    X = np.broadcast_to(xs[None, :, None, :], (res, res, sy, sx))
    Y = np.broadcast_to(ys[:, None, :, None], (res, res, sy, sx))
    return (np.ascontiguousarray(X.reshape(-1), dtype=np.float32),
            np.ascontiguousarray(Y.reshape(-1), dtype=np.float32))


def _block_mean(values: Sequence, res: int, sub) -> np.ndarray:
    """Evaluate a list of lane arrays in one kernel; mean over each texel's sub-samples.
    Returns (res, res, len(values)) float32."""
    import drjit as dr
    import mitsuba as mi
    sx, sy = _subs(sub)
    n = sx * sy
    lanes = res * res * n
    values = [v if dr.width(v) == lanes else dr.full(mi.Float, 0.0, lanes) + v for v in values]
    dr.eval(*values)
    out = [dr.block_sum(v, n) / n for v in values]
    dr.eval(*out)
    arr = np.stack([np.asarray(o, dtype=np.float64) for o in out], axis=-1)
    return arr.reshape(res, res, len(values))


def box_resample_matrix(n_fine: int, n_coarse: int) -> np.ndarray:
    """(n_coarse, n_fine) matrix averaging fine texels into coarse ones by overlap length:
    the exact box prefilter over each coarse texel's footprint (any sizes)."""
    e_f = np.linspace(0.0, 1.0, n_fine + 1)
    e_c = np.linspace(0.0, 1.0, n_coarse + 1)
    lo = np.maximum(e_c[:-1, None], e_f[None, :-1])
    hi = np.minimum(e_c[1:, None], e_f[None, 1:])
    w = np.clip(hi - lo, 0.0, None)
    return w / w.sum(axis=1, keepdims=True)


def mip_levels(level0: np.ndarray, mipmap: bool) -> list[np.ndarray]:
    """[level0, level1, ...] down to 1x1, each the box average of level 0 (ceil halving)."""
    levels = [level0]
    if not mipmap:
        return levels
    r = level0.shape[0]
    while r > 1:
        prev = levels[-1]
        r = (r + 1) // 2
        if prev.shape[0] % 2 == 0:        # nested footprints: the 2x2 mean is the exact box average
            C = prev.shape[2]
            levels.append(prev.reshape(r, 2, r, 2, C).mean(axis=(1, 3), dtype=np.float64).astype(prev.dtype))
            continue
        A = box_resample_matrix(level0.shape[0], r)
        t = np.tensordot(A, level0, axes=(1, 0))                      # (r, W, C)
        levels.append(np.ascontiguousarray(np.tensordot(t, A, axes=(1, 1)).transpose(0, 2, 1)))
    return levels


def level_layout(r0: int, k):
    """(size, x offset, y offset) of mip level k in the atlas, in closed form so that a
    lookup needs no gather: level 0 at the origin; level k >= 1 of size ceil(r0 2^-k) at
    x = r0, y = (k - 1) + floor(r0 (1 - 2^(1-k))) (one texel of slack per level absorbs
    the rounding up; consecutive levels never overlap).  ``k`` may be a Python int or a
    mi.Float holding integers (exact: dyadic arithmetic on small integers)."""
    import drjit as dr
    if isinstance(k, int):
        if k == 0:
            return r0, 0, 0
        return (math.ceil(r0 * 2.0 ** -k), r0, (k - 1) + math.floor(r0 * (1.0 - 2.0 ** (1 - k))))
    sc = dr.exp2(-k)
    size = dr.ceil(r0 * sc)
    top = k > 0.0
    ox = dr.select(top, float(r0), 0.0)
    oy = dr.select(top, (k - 1.0) + dr.floor(r0 - 2.0 * r0 * sc), 0.0)
    return size, ox, oy


class MipAtlas:
    """A mip chain packed in one ``mi.Texture2f``: level 0 at the origin, levels >= 1 in a
    column to its right (:func:`level_layout`).  ``lookup(u, v, level)`` is bilinear within
    a level (coordinates clamped to the level's texel centres) and linear between levels
    (trilinear).  Dr.Jit textures pad channels to a power of two and fetch each texel as
    one packet, so a 4- or 8-channel table costs four packet gathers per level."""

    def __init__(self, levels: list[np.ndarray]):
        import mitsuba as mi
        r0 = levels[0].shape[0]
        C = levels[0].shape[2]
        lay = [level_layout(r0, k) for k in range(len(levels))]
        for k, lv in enumerate(levels):
            assert lv.shape[0] == lay[k][0], (k, lv.shape, lay[k])
            if k >= 2:          # the column of coarse levels: no two levels overlap
                assert lay[k - 1][2] + lay[k - 1][0] <= lay[k][2], (k, lay)
        W = r0 + (lay[1][0] if len(levels) > 1 else 0)
        H = max(r0, max(oy + s for s, _, oy in lay))
        atlas = np.zeros((H, W, C), dtype=np.float32)
        for lv, (s, ox, oy) in zip(levels, lay):
            atlas[oy:oy + s, ox:ox + s, :] = lv
        self.channels = C
        self.n_levels = len(levels)
        self.size = (W, H)
        self.resolution = r0
        self.texture = mi.Texture2f(mi.TensorXf(np.ascontiguousarray(atlas)))
        self.levels_np = levels

    def _level(self, u, v, k):
        """Bilinear lookup at integer level k (a Python int or a mi.Float of integers)."""
        import drjit as dr
        import mitsuba as mi
        s, ox, oy = level_layout(self.resolution, k)
        # clamp at the borders: the first/last texel centres of this level (no bleeding)
        px = ox + dr.clip(u * s, 0.5, s - 0.5)
        py = oy + dr.clip(v * s, 0.5, s - 0.5)
        W, H = self.size
        return self.texture.eval(mi.Point2f(px * (1.0 / W), py * (1.0 / H)))

    def lookup(self, u, v, level=None):
        """Channels (list of mi.Float) at table coordinates u, v in [0, 1] (clamped);
        ``level`` None -> level 0, else a continuous mi.Float level (trilinear)."""
        import drjit as dr
        if level is None or self.n_levels == 1:
            return self._level(u, v, 0)
        L = dr.clip(level, 0.0, float(self.n_levels - 1))
        k0 = dr.floor(L)
        f = L - k0
        a = tuple(self._level(u, v, k0))

        def blend(u, v, k0, f, *a):           # trilinear: lerp with the next level
            b = self._level(u, v, dr.minimum(k0 + 1.0, float(self.n_levels - 1)))
            return tuple(dr.lerp(x, y, f) for x, y in zip(a, b))

        def keep(u, v, k0, f, *a):
            return tuple(a)

        # the second level is fetched only where the footprint falls between two levels;
        # shading points without ray differentials (level 0) skip it
        return list(dr.if_stmt((u, v, k0, f) + a, f > 0.0, blend, keep))


# ----------------------------------------------------------------------------------------
# table construction from the lobe functions
# ----------------------------------------------------------------------------------------

def build_m_table(m_fn: Callable, res: int, sub=4, lobes: Sequence[str] = LOBES) -> np.ndarray:
    """Level 0 of the M table: (res, res, 4) = (M_R, M_TT, M_TRT, cos theta_d), column x =
    sin theta_i, row y = sin theta_o, both over [-1, 1]; each texel the mean over its footprint.

    ``m_fn(p, theta_i, theta_o) -> mi.Float`` is the longitudinal factor of the full model
    (p = 0, 1, 2: M_p(theta_h), or M_p(theta_h) / W_p(theta_i) when energy conserving); a
    lobe not in ``lobes`` is stored as 0 and never evaluated.
    """
    import drjit as dr
    import mitsuba as mi
    xs, ys = _grid_lanes(res, sub, -1.0, 1.0, -1.0, 1.0)
    si, so = mi.Float(xs), mi.Float(ys)
    th_i = dr.asin(dr.clip(si, -1.0, 1.0))
    th_o = dr.asin(dr.clip(so, -1.0, 1.0))
    th_d = 0.5 * (th_o - th_i)                        # Marschner 2003, sec. 2.2: theta_d
    vals = []
    for p, name in enumerate(LOBES):
        vals.append(mi.Float(m_fn(p, th_i, th_o)) if name in lobes else dr.zeros(mi.Float, dr.width(si)))
    vals.append(dr.cos(th_d))
    return _block_mean(vals, res, sub).astype(np.float32)


def r_weight(cos_phi):
    """sqrt((1 + cos phi) / 2) = |cos(phi/2)|: the factor N_R's table channel is divided by."""
    import drjit as dr
    return dr.sqrt(dr.maximum(0.5 * (1.0 + cos_phi), 0.0))


#: N-table sub-samples per texel (cos theta_d, cos phi): N varies slowly with theta_d and
#: has its narrow features (TRT glints, caustics) along phi
N_SUB = (2, 4)


def build_n_tables(n_fn: Callable, res: int, sub=N_SUB, lobes: Sequence[str] = LOBES,
                   nalu_compat: bool = False):
    """Level 0 of the N tables over column x = cos theta_d in [0, 1], row y = cos phi in [-1, 1].

    Returns (res, res, 8) = (N_TT.rgb, N_R / r_weight(cos phi), N_TRT.rgb, 0), or
    (res, res, 4) without the N_TRT channels when ``nalu_compat`` or TRT is disabled.
    ``n_fn(p, theta_d, phi)`` returns the azimuthal lobe of the full model ([M03] eq. 8;
    mi.Float or mi.Color3f, absorption included).
    """
    import drjit as dr
    import mitsuba as mi
    xs, ys = _grid_lanes(res, sub, 0.0, 1.0, -1.0, 1.0)
    cd, cp = mi.Float(xs), mi.Float(ys)
    th_d = dr.acos(dr.clip(cd, 0.0, 1.0))
    phi = dr.acos(dr.clip(cp, -1.0, 1.0))             # N_p is even in phi: phi in [0, pi]
    zero = dr.zeros(mi.Float, dr.width(cd))

    def rgb(x):
        c = mi.Color3f(x)
        return [c[0], c[1], c[2]]

    # N_R is colourless; it vanishes like cos(phi/2) = sqrt((1 + cos phi)/2) at phi = pi, a
    # square root in the table's cos(phi) coordinate that bilinear filtering reproduces
    # badly: the table stores N_R / r_weight(cos phi), smooth, and the lookup multiplies back
    n_r = dr.mean(mi.Color3f(n_fn(0, th_d, phi))) / r_weight(cp) if "r" in lobes else zero
    n_tt = rgb(n_fn(1, th_d, phi)) if "tt" in lobes else [zero] * 3
    if nalu_compat and "tt" not in lobes and "trt" in lobes:
        # the demo stores one coloured N; with TT disabled it is TRT's
        n_tt = rgb(n_fn(2, th_d, phi))
    want_trt = (not nalu_compat) and "trt" in lobes
    vals = n_tt + [n_r]
    if want_trt:
        vals += rgb(n_fn(2, th_d, phi))
    arr = _block_mean(vals, res, sub).astype(np.float32)
    if want_trt:
        arr = np.concatenate([arr, np.zeros_like(arr[..., :1])], axis=-1)
    return np.ascontiguousarray(arr)


# ----------------------------------------------------------------------------------------
# evaluation
# ----------------------------------------------------------------------------------------

def direction_coords(wi, wo, accurate_cos=False):
    """(sin theta_i, sin theta_o, cos theta_o, cos phi) of two local directions in the hair
    frame (+y = fibre tangent, phi in the xz plane); robust for directions along the fibre.
    cos theta_o is sqrt(1 - sin^2) as in marschner's eval, or with ``accurate_cos``
    sqrt(x^2 + z^2) (no cancellation near the poles: the sampling density uses it)."""
    import drjit as dr
    # non-finite input (a NaN direction) maps to a valid table coordinate: lookups and
    # gathers never leave their arrays
    s_i = dr.select(dr.isfinite(wi.y), dr.clip(wi.y, -1.0, 1.0), 0.0)
    s_o = dr.select(dr.isfinite(wo.y), dr.clip(wo.y, -1.0, 1.0), 0.0)
    pi2 = wi.x * wi.x + wi.z * wi.z
    po2 = wo.x * wo.x + wo.z * wo.z
    c_o = dr.minimum(dr.sqrt(po2), 1.0) if accurate_cos else dr.safe_sqrt(1.0 - s_o * s_o)
    den = pi2 * po2
    # cos(phi_o - phi_i) without trigonometry.  phi_i is undefined along the fibre: take
    # phi_i = atan2(0, 0) = 0 there, as the sampler and marschner do (cos phi = wo.x / |wo_xz|)
    cphi = dr.select(den > 1e-20, (wi.x * wo.x + wi.z * wo.z) * dr.rsqrt(dr.maximum(den, 1e-20)),
                     dr.select(po2 > 1e-20, wo.x * dr.rsqrt(dr.maximum(po2, 1e-20)), 1.0))
    cphi = dr.select(dr.isfinite(cphi), dr.clip(cphi, -1.0, 1.0), 1.0)
    return s_i, s_o, dr.select(dr.isfinite(c_o), c_o, 0.0), cphi


def footprint_level(si, res: int):
    """Continuous mip level of a res x res direction table from the ray footprint.

    Mitsuba provides screen-space partials only through ``si.duv_dx/duv_dy`` (computed by
    ``si.bsdf(ray)`` for a BSDF with the NeedsDifferentials flag when the ray carries
    differentials -- in Mitsuba 3.9.1 camera rays of ``direct`` in wavefront mode, not
    ``path``/``prb``, not in symbolic mode; see the plugin's docstring) and
    ``si.dp_du/dp_dv`` (zero on ``linearcurve``).  The footprint is the angle the pixel
    subtends at the hit, |dp/dx| / t, i.e. the change of the view direction across the
    pixel; in table units (the sine axes span 2) it covers angle * res / 2 texels.
    Without partials the level is 0."""
    import drjit as dr
    dpx = si.dp_du * si.duv_dx.x + si.dp_dv * si.duv_dx.y
    dpy = si.dp_du * si.duv_dy.x + si.dp_dv * si.duv_dy.y
    ang = dr.sqrt(dr.maximum(dr.squared_norm(dpx), dr.squared_norm(dpy))) / dr.maximum(si.t, 1e-6)
    texels = ang * (0.5 * res)
    lvl = dr.log2(dr.maximum(texels, 1.0))
    return dr.select(dr.isfinite(lvl), lvl, 0.0)


@dataclass
class LobeTables:
    """The M and N atlases of one parameter set, plus what was built and how long it took."""
    m: MipAtlas | None
    n: MipAtlas | None
    n_trt: bool                      # n holds N_TRT in channels 4-6 (else TRT uses N_TT)
    resolution: int
    lobes: tuple
    nalu_compat: bool
    mipmap: bool
    build_s: dict = field(default_factory=dict)
    #: N is indexed by cos(theta_i) instead of cos(theta_d) (the energy-conserving model
    #: takes N on the specular cone)
    n_at_theta_i: bool = False

    @staticmethod
    def build(m_fn: Callable, n_fn: Callable, resolution: int = 128, *, sub=4, n_sub=N_SUB,
              lobes: Sequence[str] = LOBES, nalu_compat: bool = False, mipmap: bool = True,
              which: Sequence[str] = ("m", "n"), previous: "LobeTables | None" = None,
              n_at_theta_i: bool = False) -> "LobeTables":
        """Build the tables (``which`` selects M and/or N; the others are taken from
        ``previous``, so a change of absorption does not rebuild the M table)."""
        lobes = tuple(l for l in LOBES if l in lobes)
        out = LobeTables(m=None, n=None, n_trt=False, resolution=resolution, lobes=lobes,
                         nalu_compat=nalu_compat, mipmap=mipmap, n_at_theta_i=n_at_theta_i)
        if previous is not None:
            out.m, out.n, out.n_trt = previous.m, previous.n, previous.n_trt
            out.build_s = dict(previous.build_s)
        if "m" in which:
            t0 = time.perf_counter()
            out.m = MipAtlas(mip_levels(build_m_table(m_fn, resolution, sub, lobes), mipmap))
            out.build_s["m"] = time.perf_counter() - t0
        if "n" in which:
            t0 = time.perf_counter()
            n = build_n_tables(n_fn, resolution, n_sub, lobes, nalu_compat)
            out.n = MipAtlas(mip_levels(n, mipmap))
            out.n_trt = n.shape[2] == 8
            out.build_s["n"] = time.perf_counter() - t0
        return out

    def eval(self, wi, wo, level=None):
        """S(wi, wo) * cos(theta_o) from the tables (mi.Color3f), the same convention as
        the full model's eval: wi, wo local directions (+y tangent), ``wo`` the integration
        variable.  ``level``: continuous mip level (mi.Float) or None for level 0."""
        return eval_tables(self, wi, wo, level)


def eval_tables(t: LobeTables, wi, wo, level=None):
    """Nalu's factorised evaluation (see module docstring):
        S cos(theta_o) = [M_R N_R + M_TT N_TT + M_TRT N_TRT] cos(theta_o) / cos^2(theta_d)
    with (M_R, M_TT, M_TRT, cos theta_d) = M(sin theta_i, sin theta_o) and
    N_* = N(cos theta_d, cos phi); cos theta_d is read from the M table as in the demo
    (N(cos theta_i, cos phi) when ``n_at_theta_i``)."""
    import drjit as dr
    import mitsuba as mi
    from .marschner import COS2_THETA_D_MIN
    s_i, s_o, c_o, cphi = direction_coords(wi, wo, accurate_cos=True)
    lv = level if t.mipmap else None
    m = t.m.lookup(0.5 * (s_i + 1.0), 0.5 * (s_o + 1.0), lv)
    cd = dr.clip(m[3], 0.0, 1.0)
    v = 0.5 * (cphi + 1.0)
    cn = dr.safe_sqrt(1.0 - s_i * s_i) if t.n_at_theta_i else cd
    n = t.n.lookup(cn, v, lv)
    res = dr.zeros(mi.Color3f)
    if "r" in t.lobes:
        res += m[0] * (n[3] * r_weight(cphi))
    n_tt = mi.Color3f(n[0], n[1], n[2])
    if "tt" in t.lobes:
        res += m[1] * n_tt
    if "trt" in t.lobes:
        if t.n_trt:
            res += m[2] * mi.Color3f(n[4], n[5], n[6])
        else:                                      # nalu_compat: N_TRT ~= N_TT
            res += m[2] * n_tt
    res *= c_o / dr.maximum(cd * cd, COS2_THETA_D_MIN)     # the full model's clamp
    return dr.select(dr.isfinite(res), dr.maximum(res, 0.0), 0.0)


# ----------------------------------------------------------------------------------------
# importance sampling from the tables
# ----------------------------------------------------------------------------------------
#: share of the azimuthal sampling density that is uniform (bounds the sample weights)
PHI_UNIFORM_MIX = 0.05
#: floor of a lobe's selection probability, as a fraction of the total
LOBE_PROB_FLOOR = 0.02
#: theta_o is sampled from the full model's truncated, pole-warped lobe density
#: (:func:`mi_gems.hair.marschner_sampler.sample_theta_o`, centre 2 alpha_p - theta_i, a
#: logistic with the variance of a Gaussian of width 2 beta_s), beta_s = sqrt(beta^2 + blur^2)
#: (blur: the M table's texel in theta, 1/(resolution cos theta_i) rad, which widens narrow
#: lobes in the table).  (A defensive wider component is not needed: the logistic's tails are
#: heavier than the tabulated Gaussian's; largest weights:
#: ``python -m mi_gems.validation.case_marschner_table zero_valued``.)


@dataclass
class SamplingTables:
    """Exact, table-driven sampling densities (sample() and pdf() read the same arrays).

    * lobe choice: probabilities over a grid of sin theta_i (nearest cell), proportional
      to the full model's lobe-energy estimate (``energy_fn(theta_i) -> [E_R, E_TT, E_TRT]``);
    * theta_o: the full model's lobe density (truncated to the sphere, pole-warped),
      widened by the table's blur;
    * |phi| in [0, pi]: continuous and piecewise linear over ``bins`` uniform bins, per
      row of cos theta_d (cos theta_i when ``n_at_theta_i``; nearest row), its node values
      the luminance of N_p averaged over the two adjacent bins, mixed with PHI_UNIFORM_MIX
      of a density uniform over the support of N_p; sampled by inverting the CDF (a
      quadratic within the bin, the bin drawn in O(1) by Walker's alias method: 4 gathers);
      the sign of phi is a fair coin (N_p is even).
      With ``nalu_compat`` the TRT density and lobe probability are N_TT's, as the compat
      evaluation uses it.
    """
    lobe_prob: object      # mi.Float, 3 * n_i   (p-major)
    phi_pdf: object        # mi.Float, 3 * rows * (bins + 1): density of |phi| per radian at the nodes
    phi_alias_q: object    # mi.Float, 3 * rows * bins: alias-method acceptance probability of each bin
    phi_alias_j: object    # mi.UInt32, 3 * rows * bins: the bin's alias
    n_i: int
    rows: int
    bins: int
    lobes: tuple
    blur: float = 0.0      # M-table blur (radians) added in quadrature to beta
    n_at_theta_i: bool = False


def build_sampling_tables(n_fn: Callable, energy_fn: Callable, lobes: Sequence[str] = LOBES,
                          rows: int = 64, bins: int = 128, sub: int = 2, n_i: int = 128,
                          resolution: int | None = None, nalu_compat: bool = False,
                          n_at_theta_i: bool = False) -> SamplingTables:
    import drjit as dr
    import mitsuba as mi
    lobes = tuple(l for l in LOBES if l in lobes)
    # lobe probabilities over sin theta_i cell centres
    s = (np.arange(n_i) + 0.5) / n_i * 2.0 - 1.0
    th_i = dr.asin(mi.Float(s.astype(np.float32)))
    es = energy_fn(th_i)
    E = np.zeros((3, n_i))
    for p, name in enumerate(LOBES):
        if name in lobes:
            E[p] = np.asarray(es[p] + dr.zeros(mi.Float, n_i), dtype=np.float64)
    on = np.array([n in lobes for n in LOBES])
    if nalu_compat and on[1] and on[2]:
        E[2] = E[1]          # the compat TRT carries N_TT's energy (else weights of ~20, blond)
    tot = np.maximum(E.sum(0), 1e-12)
    E = np.where(on[:, None], np.maximum(E, LOBE_PROB_FLOOR * tot), 0.0)
    P = E / E.sum(0, keepdims=True)
    # azimuthal densities: rows over cos theta_d, bins over |phi| in [0, pi]
    xs, ys = _grid_lanes_rect(rows, bins, sub, 0.0, 1.0, 0.0, math.pi)
    cd, ph = mi.Float(xs), mi.Float(ys)
    th_d = dr.acos(dr.clip(cd, 0.0, 1.0))
    vals = []
    for p, name in enumerate(LOBES):
        if name in lobes:
            q = 1 if (nalu_compat and p == 2 and "tt" in lobes) else p    # what eval uses
            vals.append(mi.luminance(mi.Color3f(n_fn(q, th_d, ph))))
        else:
            vals.append(dr.zeros(mi.Float, dr.width(cd)))
    dr.eval(*vals)
    n = sub * sub
    dens = np.stack([np.asarray(dr.block_sum(v, n) / n, dtype=np.float64) for v in vals])  # (3, bins*rows)
    dens = np.maximum(dens.reshape(3, bins, rows).transpose(0, 2, 1), 0.0)                # (3, rows, bins)
    # node values of a continuous, piecewise-linear density over |phi|: the mean of the two
    # bins a node separates (a node touching the support belongs to it)
    pad = np.pad(dens, ((0, 0), (0, 0), (1, 1)), mode="edge")
    nodes = 0.5 * (pad[..., :-1] + pad[..., 1:])                                          # (3, rows, bins+1)
    dphi = math.pi / bins

    def mass(f):
        return (0.5 * (f[..., :-1] + f[..., 1:])).sum(-1, keepdims=True) * dphi

    m = mass(nodes)
    shape = np.where(m > 1e-30, nodes / np.maximum(m, 1e-30), 1.0 / math.pi)
    support = (shape > 0.0).astype(np.float64)
    uniform = support / np.maximum(mass(support), 1e-30)
    pdf = (1.0 - PHI_UNIFORM_MIX) * shape + PHI_UNIFORM_MIX * uniform                     # per radian of |phi|
    pdf = pdf / mass(pdf)
    q, j = alias_tables((0.5 * (pdf[..., :-1] + pdf[..., 1:]) * dphi).reshape(3 * rows, bins))
    return SamplingTables(lobe_prob=mi.Float(P.reshape(-1).astype(np.float32)),
                          phi_pdf=mi.Float(pdf.reshape(-1).astype(np.float32)),
                          phi_alias_q=mi.Float(q.reshape(-1).astype(np.float32)),
                          phi_alias_j=mi.UInt32(j.reshape(-1).astype(np.uint32)),
                          n_i=n_i, rows=rows, bins=bins, lobes=lobes,
                          blur=0.0 if resolution is None else 1.0 / resolution, n_at_theta_i=n_at_theta_i)


def alias_tables(P: np.ndarray):
    """Walker's alias tables (Vose's construction) of the rows of P (each a discrete
    distribution over n bins): (q, alias) such that drawing a bin k uniformly and keeping it
    with probability q[k], else taking alias[k], draws bin i with probability P[i].  All rows
    are built in lockstep (numpy), n steps."""
    P = np.asarray(P, dtype=np.float64)
    T, n = P.shape
    q = P / np.maximum(P.sum(1, keepdims=True), 1e-300) * n
    alias = np.tile(np.arange(n), (T, 1))
    done = np.zeros((T, n), dtype=bool)
    rows = np.arange(T)
    for _ in range(n - 1):
        small = (~done) & (q < 1.0)
        large = (~done) & (q >= 1.0)
        ok = small.any(1) & large.any(1)
        if not ok.any():
            break
        s = np.argmax(small, 1)
        l = np.argmax(large, 1)
        r = rows[ok]
        alias[r, s[ok]] = l[ok]
        q[r, l[ok]] -= 1.0 - q[r, s[ok]]
        done[r, s[ok]] = True
    q[~done] = 1.0                          # what is left: full bins (rounding)
    return np.clip(q, 0.0, 1.0), alias


def _grid_lanes_rect(nx: int, ny: int, sub: int, lo_x, hi_x, lo_y, hi_y):
    """Like _grid_lanes for an (ny rows) x (nx columns) grid, row-major in y."""
    xs = _subsample_coords(nx, sub, lo_x, hi_x)
    ys = _subsample_coords(ny, sub, lo_y, hi_y)
    X = np.broadcast_to(xs[None, :, None, :], (ny, nx, sub, sub))
    Y = np.broadcast_to(ys[:, None, :, None], (ny, nx, sub, sub))
    return (np.ascontiguousarray(X.reshape(-1), dtype=np.float32),
            np.ascontiguousarray(Y.reshape(-1), dtype=np.float32))


def _cell(x, n: int):
    """Cell index of x in [0, 1) on n cells; clamped, and 0 for NaN (never out of bounds)."""
    import drjit as dr
    import mitsuba as mi
    c = dr.clip(dr.floor(x * n), 0, n - 1)
    return mi.UInt32(dr.select(dr.isfinite(c), c, 0.0))


def _theta_n_cos(st: SamplingTables, ti, to):
    """cos of the inclination the N rows are indexed by (theta_d, or theta_i)."""
    import drjit as dr
    return dr.cos(ti) if st.n_at_theta_i else dr.cos(0.5 * (to - ti))


def _sampling_pdf(st: SamplingTables, s_i, s_o, c_o, cphi, alphas, betas):
    """Solid-angle density of table sampling at (theta_i, theta_o, phi)."""
    import drjit as dr
    import mitsuba as mi
    ti = dr.asin(s_i)
    to = dr.atan2(s_o, c_o)
    x = dr.acos(cphi) * (st.bins / math.pi)
    b = _cell(x * (1.0 / st.bins), st.bins)
    f = dr.clip(x - mi.Float(b), 0.0, 1.0)
    return _sampling_pdf_cells(st, ti, to, c_o, _cell(0.5 * (s_i + 1.0), st.n_i),
                               _cell(_theta_n_cos(st, ti, to), st.rows), b, f, alphas, betas)


def _theta_width(st: SamplingTables, beta, cos_ti):
    """beta_s: the lobe width beta widened by the M table's blur at inclination theta_i."""
    import drjit as dr
    blur = st.blur / dr.maximum(cos_ti, 0.2)
    return dr.sqrt(dr.square(beta) + blur * blur)


def _sampling_pdf_cells(st: SamplingTables, ti, to, c_o, ki, row, b, f, alphas, betas):
    """The density from the angles and the table cells (sample() knows them already):
    bin b of |phi|, f in [0, 1] its position inside the bin."""
    import drjit as dr
    import mitsuba as mi
    from .marschner_sampler import pdf_theta_o
    c_i = dr.cos(ti)
    pdf = mi.Float(0.0)
    for p, name in enumerate(LOBES):
        if name not in st.lobes:
            continue
        pr = dr.gather(mi.Float, st.lobe_prob, p * st.n_i + ki)
        base = (p * st.rows + row) * (st.bins + 1) + b
        pphi = dr.lerp(dr.gather(mi.Float, st.phi_pdf, base), dr.gather(mi.Float, st.phi_pdf, base + 1), f)
        q = pdf_theta_o(to, 2.0 * alphas[p] - ti, 2.0 * _theta_width(st, betas[p], c_i))
        pdf += pr * q * (0.5 * pphi)
    pdf = pdf / dr.maximum(c_o, 1e-30)
    return dr.select(dr.isfinite(pdf), pdf, 0.0)


def pdf_tables(st: SamplingTables, wi, wo, alphas, betas):
    """pdf(wo | wi) per unit solid angle of :func:`sample_tables` (exact)."""
    s_i, s_o, c_o, cphi = direction_coords(wi, wo, accurate_cos=True)
    return _sampling_pdf(st, s_i, s_o, c_o, cphi, alphas, betas)


def sample_tables(st: SamplingTables, wi, u1, u2, alphas, betas):
    """Sample wo ~ pdf_tables(wi, .): returns (wo, pdf, valid).  ``alphas``/``betas``: the
    three lobes' shifts and widths (radians), indexed by lobe."""
    import drjit as dr
    import mitsuba as mi
    from .marschner_sampler import sample_theta_o
    s_i = dr.select(dr.isfinite(wi.y), dr.clip(wi.y, -1.0, 1.0), 0.0)
    ti = dr.asin(s_i)
    phi_i = dr.atan2(wi.z, wi.x)
    ki = _cell(0.5 * (s_i + 1.0), st.n_i)
    # lobe choice (u1), remapped remainder ur decides the sign of phi
    on = [p for p, n in enumerate(LOBES) if n in st.lobes]
    lobe = mi.UInt32(on[0])
    alpha = mi.Float(alphas[on[0]])
    beta = mi.Float(betas[on[0]])
    cdf = mi.Float(0.0)
    pr0 = dr.gather(mi.Float, st.lobe_prob, on[0] * st.n_i + ki)
    ur = u1 / dr.maximum(pr0, 1e-12)
    for k in range(1, len(on)):
        p = on[k]
        cdf += dr.gather(mi.Float, st.lobe_prob, on[k - 1] * st.n_i + ki)
        pr = dr.gather(mi.Float, st.lobe_prob, p * st.n_i + ki)
        sel = u1 >= cdf
        lobe = dr.select(sel, p, lobe)
        alpha = dr.select(sel, alphas[p], alpha)
        beta = dr.select(sel, betas[p], beta)
        ur = dr.select(sel, (u1 - cdf) / dr.maximum(pr, 1e-12), ur)
    # theta_o (ur: its first bit is the sign of phi)
    to = sample_theta_o(u2.x, 2.0 * alpha - ti, 2.0 * _theta_width(st, beta, dr.cos(ti)))
    row = _cell(_theta_n_cos(st, ti, to), st.rows)
    # |phi|: bin by the alias method, then the linear density inside the bin
    tab = lobe * st.rows + row
    x = dr.clip(u2.y, 0.0, 1.0 - 1e-7) * st.bins
    k = mi.UInt32(dr.minimum(dr.floor(x), st.bins - 1))
    r = x - mi.Float(k)
    qk = dr.gather(mi.Float, st.phi_alias_q, tab * st.bins + k)
    keep = r < qk
    j = dr.select(keep, k, dr.gather(mi.UInt32, st.phi_alias_j, tab * st.bins + k))
    r = dr.select(keep, r * dr.rcp(dr.maximum(qk, 1e-12)), (r - qk) * dr.rcp(dr.maximum(1.0 - qk, 1e-12)))
    base = tab * (st.bins + 1)
    f0 = dr.gather(mi.Float, st.phi_pdf, base + j)
    f1 = dr.gather(mi.Float, st.phi_pdf, base + j + 1)
    c = dr.clip(r, 0.0, 1.0) * 0.5 * (f0 + f1)
    a = 0.5 * (f1 - f0)
    # (kept off the bin's ends: where a node is 0 the density there is 0)
    t = dr.clip(2.0 * c / dr.maximum(f0 + dr.safe_sqrt(f0 * f0 + 4.0 * a * c), 1e-30), 1e-5, 1.0 - 1e-5)
    aphi = (mi.Float(j) + t) * (math.pi / st.bins)
    phi = dr.select(ur < 0.5, aphi, -aphi)
    st_, ct_ = dr.sincos(to)
    sp, cp = dr.sincos(phi_i + phi)
    wo = mi.Vector3f(ct_ * cp, st_, ct_ * sp)
    pdf = _sampling_pdf_cells(st, ti, to, dr.abs(ct_), ki, row, mi.UInt32(j), t, alphas, betas)
    valid = pdf > 0.0
    return wo, dr.select(valid, pdf, 0.0), valid
