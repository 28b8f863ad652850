"""Screen-adaptive, crack-free tessellation of a Catmull-Clark surface, per frame.

Each base patch gets a level per direction (lu, lv): a (2^lu + 1) x (2^lv + 1) grid of
limit-surface samples.  The levels come from the screen-space error of edges (Bunnell,
GPU Gems 2 ch. 7): the distance in pixels between an edge's chord midpoint and the limit
surface at the edge's parametric midpoint.  It is measured on a probe grid of every patch
(levels 0 .. probe-1 exactly, finer levels extrapolated at the measured rate, between
the chord error's h^2 law and half of it next to extraordinary vertices),
separately along u and v, so that a patch that only bends one way (an arm across its
length) is split in that direction only.

Watertight by construction: every base edge has one level, the largest that the patches
on either side need along it, and its samples are evaluated once and shared; a patch's
grid along u is at least as fine as its two u edges (lu = max of their levels), and the
grid's boundary samples are collapsed onto the coarser edge's samples (the boundary row
becomes a fan, no T-junction).  Every vertex is an exact limit point with the exact limit
normal (:mod:`mi_gems.geometry.patches`).

The probe only predicts; verification passes then measure every output edge exactly (the
u and v edges of every grid cell and both of its diagonals), split each cell along the
diagonal with the smaller error (the cell's twist bends one diagonal away from the surface
and the other towards it), and refine a patch that still has an edge above the tolerance
in the one direction that edge needs: u or v for a side, and for a diagonal the direction
of the cell's larger side error -- never both because a diagonal is long.  Patches whose
grid did not change keep their last measurement.  All of it is numpy over all patches at
once (one evaluation call per pass for every sample); the only Python loops run over the
distinct (lu, lv) pairs.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from .screen import ScreenCamera
from .surface import Frame, Surface

__all__ = ["Tessellation", "select_levels", "tessellate", "PROBE_LEVEL"]

PROBE_LEVEL = 2
RMAX = 0.5


@dataclass
class Tessellation:
    positions: np.ndarray        # (V, 3)
    normals: np.ndarray          # (V, 3)
    uvs: np.ndarray | None       # (V, 2)
    triangles: np.ndarray | None  # (T, 3)
    tri_patch: np.ndarray | None  # (T,) base patch of each triangle
    tri_param: np.ndarray | None  # (T, 3, 2) (u, v) of each corner in its patch
    level_u: np.ndarray          # (P,)
    level_v: np.ndarray
    level_edge: np.ndarray       # (E,)
    capped: bool = False
    stats: dict = field(default_factory=dict)
    groups: list = field(default_factory=list)   # per (lu, lv): patches, grid ids and params


def _probe_errors(surf: Surface, frame: Frame, cam: ScreenCamera, q: int):
    """Max screen error of u- and v-edges at levels 0 .. q-1 for every patch: (P, q) x 2."""
    P = surf.n_patches
    n = (1 << q) + 1
    G, _ = surf.evaluate_grid(frame, np.arange(P), np.arange(n), np.arange(n), q, False)
    eu = np.zeros((P, q))
    ev = np.zeros((P, q))
    for l in range(q):
        s = 1 << (q - l)                    # samples per segment at level l
        h = s // 2
        a = G[:, 0:n - 1:s, :, :]            # segment starts along u (all rows)
        b = G[:, s::s, :, :]
        m = G[:, h::s, :, :]
        eu[:, l] = cam.error_px(0.5 * (a + b), m).reshape(P, -1).max(1)
        a = G[:, :, 0:n - 1:s, :]
        b = G[:, :, s::s, :]
        m = G[:, :, h::s, :]
        ev[:, l] = cam.error_px(0.5 * (a + b), m).reshape(P, -1).max(1)
    return eu, ev


def _rate(err: np.ndarray) -> np.ndarray:
    """Per-level decay of the error beyond the probe: the measured ratio of the last two
    probe levels, between 1/4 (the chord error's h^2 law on smooth B-spline patches) and
    1/2 (slower, next to extraordinary vertices, where the curvature grows)."""
    P, q = err.shape
    if q < 2:
        return np.full(P, 0.25)
    r = err[:, q - 1] / np.maximum(err[:, q - 2], 1e-300)
    return np.clip(np.where(err[:, q - 2] > 0, r, 0.25), 0.25, RMAX)


def _err_at(err: np.ndarray, l: np.ndarray) -> np.ndarray:
    """Error at level l per patch: measured below the probe level, extrapolated beyond."""
    P, q = err.shape
    li = np.minimum(l, q - 1)
    e = err[np.arange(P), li]
    return e * _rate(err) ** (np.maximum(l - (q - 1), 0))


def _need(err: np.ndarray, tol: float, depth: int) -> np.ndarray:
    """Smallest level whose (measured or extrapolated) error is <= tol."""
    P, q = err.shape
    ok = err <= tol
    first = np.where(ok.any(1), ok.argmax(1), q)
    # beyond the probe: e(l) = e(q-1) r^(l-q+1)
    last = np.maximum(err[:, q - 1], 1e-300)
    extra = np.ceil(np.log(last / tol) / -np.log(_rate(err)) - 1e-9).astype(np.int64) + (q - 1)
    need = np.where(first < q, first, np.maximum(extra, q))
    return np.clip(need, 0, depth)


def select_levels(surf: Surface, frame: Frame, cam: ScreenCamera | None, *, mode: str,
                  max_error_px: float = 1.0, level: int = 2, max_level: int | None = None,
                  max_triangles: int = 4_000_000, diagonal_sum: bool = False, need=None):
    """Levels (lu, lv) per patch and one level per edge (relative to the base patches)."""
    depth = surf.depth
    cap_level = depth if max_level is None else int(np.clip(max_level - surf.base_level, 0, depth))
    P = surf.n_patches
    if mode == "uniform":
        l = int(np.clip(level - surf.base_level, 0, depth))
        need_u = np.full(P, l)
        need_v = np.full(P, l)
    elif need is not None:
        need_u, need_v = need
    else:
        q = min(PROBE_LEVEL, max(depth, 1))
        eu, ev = _probe_errors(surf, frame, cam, q)
        need_u = _need(eu, max_error_px, cap_level)
        need_v = _need(ev, max_error_px, cap_level)
        # a cell's diagonal bends as both its edges do: keep e_u + e_v <= tol, refining
        # the direction with the larger error first
        for _ in range(2 * cap_level + 2 if diagonal_sum else 0):
            a, b = _err_at(eu, need_u), _err_at(ev, need_v)
            bad = (a + b > max_error_px) & ((need_u < cap_level) | (need_v < cap_level))
            if not np.any(bad):
                break
            up_u = bad & (((a >= b) & (need_u < cap_level)) | (need_v >= cap_level))
            need_u = need_u + up_u
            need_v = need_v + (bad & ~up_u)
    capped = False
    while True:
        lu, lv, le = _propagate(surf, need_u, need_v)
        tris = int(np.sum(2 * (1 << lu) * (1 << lv)))
        if tris <= max_triangles:
            break
        top = int(max(lu.max(), lv.max()))
        if top == 0:
            break
        need_u = np.minimum(need_u, top - 1)
        need_v = np.minimum(need_v, top - 1)
        capped = True
    if capped:
        warnings.warn(f"catmullclark: the tessellation was capped at {max_triangles} triangles "
                      f"(levels <= {top - 1 + surf.base_level}); raise max_triangles or "
                      "max_error_px", RuntimeWarning, stacklevel=2)
    return lu, lv, le, capped, need_u, need_v


def _propagate(surf: Surface, need_u, need_v):
    pe = surf.patch_edges
    along = np.stack([need_u, need_v, need_u, need_v], 1)
    le = np.zeros(surf.n_edges, np.int64)
    np.maximum.at(le, pe.reshape(-1), along.reshape(-1))
    lu = np.maximum(le[pe[:, 0]], le[pe[:, 2]])
    lv = np.maximum(le[pe[:, 1]], le[pe[:, 3]])
    return lu, lv, le


def _edge_ij(k, m, N):
    """Grid index (i, j) at level log2(N) of index m along patch edge k (patch direction)."""
    i = np.choose(k, [m, N, N - m, 0 * m])
    j = np.choose(k, [0 * m, m, N, N - m])
    return i, j


def tessellate(surf: Surface, frame: Frame, cam: ScreenCamera | None = None, *,
               mode: str = "adaptive", max_error_px: float = 1.0, level: int = 2,
               max_level: int | None = None, max_triangles: int = 4_000_000,
               verify: int = 4) -> Tessellation:
    """Tessellate.  With a camera, every output edge's error is measured exactly (chord
    midpoint against the limit point) and each grid cell is split along the diagonal with
    the smaller error (the twist of a cell bends one diagonal away from the surface and the
    other towards it).  In adaptive mode, up to ``verify`` passes then refine the patches
    that still have an edge above ``max_error_px``, in the direction that edge needs only:
    u for edges along u, v for edges along v, and for a cell's diagonal the direction of
    the cell's larger side error (Bunnell's per-direction split)."""
    if mode == "adaptive" and cam is None:
        raise ValueError("tessellate: adaptive mode needs a camera")
    kw = dict(mode=mode, max_error_px=max_error_px, level=level, max_level=max_level,
              max_triangles=max_triangles)
    lu, lv, le, capped, nu, nv = select_levels(surf, frame, cam, **kw)
    T = _build(surf, frame, lu, lv, le, capped)
    cap_level = surf.depth if max_level is None else int(np.clip(max_level - surf.base_level, 0, surf.depth))
    flips, state = None, None
    passes = int(verify) if mode == "adaptive" else 0
    for k in range(passes + 1):
        if cam is None:
            break
        flips, bu, bv, emax, state = _verify(surf, frame, cam, T, max_error_px, state)
        T.stats["verified_max_error_px"] = emax
        T.stats["verify_passes"] = k + 1
        bu &= nu < cap_level
        bv &= nv < cap_level
        if k == passes or capped or not (np.any(bu) or np.any(bv)):
            break
        nu, nv = nu + bu, nv + bv
        lu, lv, le, capped, nu, nv = select_levels(surf, frame, cam, need=(nu, nv), **kw)
        T = _build(surf, frame, lu, lv, le, capped)
    _triangulate(T, flips)
    return T


# u edges (n, Nu, Nv+1), v edges (n, Nu+1, Nv), the two diagonals of the cells (n, Nu, Nv):
# grid slices of their two ends
_S, _A, _B = slice(None), slice(None, -1), slice(1, None)
_EDGES = (((_A, _S), (_B, _S)),          # u edges
          ((_S, _A), (_S, _B)),          # v edges
          ((_A, _A), (_B, _B)),          # diagonal v00-v11
          ((_B, _A), (_A, _B)))          # diagonal v10-v01


def _group_midpoints(surf, ps, ids, par, L2):
    """(ends, samples) of one group's u edges, v edges and the cells' two diagonals: the
    vertex ids at both ends and the (patch, i, j) of the midpoints on the finest grid."""
    out = []
    sh = surf.depth - L2
    for sa, sb in _EDGES:
        a_ids, b_ids = ids[(_S,) + sa], ids[(_S,) + sb]
        ij = np.rint((par[(_S,) + sa] + par[(_S,) + sb]) * (1 << (L2 - 1))).astype(np.int64) << sh
        pp = np.broadcast_to(ps[:, None, None], a_ids.shape)
        out.append((a_ids, b_ids, (pp.reshape(-1), ij[..., 0].reshape(-1), ij[..., 1].reshape(-1))))
    return out


def _group_errors(par, ids, errs, tol):
    """(flip (n, Nu, Nv), refine u (n,), refine v (n,), max error (n,)) of one group."""
    n = ids.shape[0]
    eu, ev, d0, d1 = errs
    v00, v10, v11, v01 = ids[:, :-1, :-1], ids[:, 1:, :-1], ids[:, 1:, 1:], ids[:, :-1, 1:]
    degen = (v00 == v10) | (v10 == v11) | (v11 == v01) | (v01 == v00)
    flip = ~degen & (d1 < d0)
    diag = np.where(degen, 0.0, np.minimum(d0, d1))     # a collapsed cell's "diagonals" are sides
    cu = np.maximum(eu[:, :, :-1], eu[:, :, 1:])         # the cell's side errors along u, v
    cv = np.maximum(ev[:, :-1, :], ev[:, 1:, :])
    bad_d = diag > tol
    su_v = np.abs(par[:, :, 1:, 0] - par[:, :, :-1, 0]) > 0   # fan spokes: v edges moving in u
    sv_u = np.abs(par[:, 1:, :, 1] - par[:, :-1, :, 1]) > 0   # and u edges moving in v
    bu = (eu > tol).any((1, 2)) | ((ev > tol) & su_v).any((1, 2)) | (bad_d & (cu >= cv)).any((1, 2))
    bv = (ev > tol).any((1, 2)) | ((eu > tol) & sv_u).any((1, 2)) | (bad_d & (cu < cv)).any((1, 2))
    emax = np.maximum(np.maximum(eu.reshape(n, -1).max(1), ev.reshape(n, -1).max(1)),
                      diag.reshape(n, -1).max(1))
    return flip, bu, bv, emax


def _verify(surf, frame, cam, T, tol, prev=None):
    """Exact screen error of every grid edge and of both diagonals of every cell.

    Each cell is split along the diagonal with the smaller error; a patch with an edge
    above ``tol`` is refined along u (edges along u), v (edges along v), or, for a cell's
    diagonal, the direction of the cell's larger side error.  ``prev`` (the state of the
    last pass) skips the patches whose grid has not changed.  Returns the per-group flips,
    the patches to refine along u and v, the largest error (NaN where a patch is at the
    isolation depth and cannot be checked) and the state."""
    P = surf.n_patches
    X = T.positions
    key = np.concatenate([T.level_u[:, None], T.level_v[:, None], T.level_edge[surf.patch_edges]], 1)
    changed = np.ones(P, bool) if prev is None else np.any(key != prev["key"], 1)
    bu = np.zeros(P, bool) if prev is None else prev["bu"] & ~changed
    bv = np.zeros(P, bool) if prev is None else prev["bv"] & ~changed
    emax = np.zeros(P) if prev is None else np.where(changed, 0.0, prev["emax"])
    flips, store, todo = [], {}, []
    for gi, g in enumerate(T.groups):
        ps, Nu, Nv, L = g["patches"], g["Nu"], g["Nv"], g["L"]
        flip = np.zeros((ps.size, Nu, Nv), bool)
        flips.append(flip)
        row = np.full(P, -1, np.int64)
        row[ps] = np.arange(ps.size)
        store[(Nu, Nv)] = (flip, row)
        if L + 1 > surf.depth:                     # midpoints below the isolation depth
            emax[ps] = np.nan
            continue
        old = ~changed[ps]
        if prev is not None and np.any(old):
            pf, prow = prev["flips"][(Nu, Nv)]
            flip[old] = pf[prow[ps[old]]]
        new = np.flatnonzero(~old)
        if new.size:
            todo.append((gi, new, _group_midpoints(surf, ps[new], g["ids"][new], g["par"][new], L + 1)))
    if todo:                                       # every midpoint in one evaluation
        lim, _ = surf.evaluate(frame, *[np.concatenate(c) for c in zip(*[e[2] for t in todo for e in t[2]])],
                               surf.depth, False)
        o = 0
        for gi, new, mids in todo:
            g = T.groups[gi]
            ps = g["patches"][new]
            errs = []
            for a_ids, b_ids, smp in mids:
                k = smp[0].size
                e = cam.error_px(0.5 * (X[a_ids] + X[b_ids]), lim[o:o + k].reshape(a_ids.shape + (3,)))
                e[a_ids == b_ids] = 0.0
                errs.append(e)
                o += k
            f, a, b, e = _group_errors(g["par"][new], g["ids"][new], errs, tol)
            flips[gi][new] = f
            bu[ps], bv[ps], emax[ps] = a, b, e
    state = {"key": key, "bu": bu, "bv": bv, "emax": emax, "flips": store}
    top = float(np.nan) if np.isnan(emax).any() else float(emax.max(initial=0.0))
    return flips, bu.copy(), bv.copy(), top, state


def _triangulate(T: Tessellation, flips=None):
    """Two triangles per grid cell, split along v00-v11 (or v10-v01 where ``flips``);
    cells collapsed onto a coarser edge become one triangle or none."""
    tri_parts, tp_parts, tparam_parts = [], [], []
    for k, g in enumerate(T.groups):
        ids, par, ps = g["ids"], g["par"], g["patches"]
        Nu, Nv = g["Nu"], g["Nv"]
        v = np.stack([ids[:, :-1, :-1], ids[:, 1:, :-1], ids[:, 1:, 1:], ids[:, :-1, 1:]], -1).reshape(-1, 4)
        q = np.stack([par[:, :-1, :-1], par[:, 1:, :-1], par[:, 1:, 1:], par[:, :-1, 1:]], -2).reshape(-1, 4, 2)
        f = None if flips is None or flips[k] is None else flips[k].reshape(-1)
        a = np.array([0, 1, 2]); b = np.array([0, 2, 3])
        t1, t2 = v[:, a], v[:, b]
        q1, q2 = q[:, a], q[:, b]
        if f is not None and np.any(f):
            a2 = np.array([0, 1, 3]); b2 = np.array([1, 2, 3])
            t1 = np.where(f[:, None], v[:, a2], t1)
            t2 = np.where(f[:, None], v[:, b2], t2)
            q1 = np.where(f[:, None, None], q[:, a2], q1)
            q2 = np.where(f[:, None, None], q[:, b2], q2)
        tp = np.repeat(ps, Nu * Nv)
        tri = np.concatenate([t1, t2])
        tparam = np.concatenate([q1, q2])
        tpp = np.concatenate([tp, tp])
        good = (tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])
        tri_parts.append(tri[good])
        tp_parts.append(tpp[good])
        tparam_parts.append(tparam[good])
    T.triangles = np.concatenate(tri_parts)
    T.tri_patch = np.concatenate(tp_parts)
    T.tri_param = np.concatenate(tparam_parts)
    T.stats["triangles"] = int(T.triangles.shape[0])
    if flips is not None:
        T.stats["flipped_cells"] = int(sum(int(f.sum()) for f in flips if f is not None))


def _build(surf, frame, lu, lv, le, capped) -> Tessellation:
    P = surf.n_patches
    has_uv = surf.uv is not None
    # ---- corner vertices ---------------------------------------------------------
    # positions from one canonical patch corner per base vertex (bit-identical copies),
    # UVs from each slot's own patch
    cs = surf.corner_slot_patch
    canon = surf.corner_slot_canon
    ck = canon % 4
    ci = np.array([0, 1, 1, 0])
    cj = np.array([0, 0, 1, 1])
    D = surf.depth
    samples = [(canon // 4, ci[ck] << D, cj[ck] << D)]    # every vertex, evaluated at once
    cuv = surf.uv_at(cs[:, 0], ci[cs[:, 1]], cj[cs[:, 1]]) if has_uv else None
    n_c = cs.shape[0]
    # ---- edge vertices -----------------------------------------------------------
    slot_edge = surf.edge_slot_edge
    sl = le[slot_edge]
    cnt = (1 << sl) - 1
    edge_base = n_c + np.concatenate([[0], np.cumsum(cnt)[:-1]]).astype(np.int64)
    n_e = int(cnt.sum())
    es = np.repeat(np.arange(sl.size), cnt)
    c_idx = np.arange(n_e) - np.repeat(edge_base - n_c, cnt) + 1          # canonical 1..N-1
    N = 1 << sl[es]
    lev_e = sl[es]
    # positions from the edge's canonical half-edge (both sides of a UV seam get the same)
    h = surf.edge_h[slot_edge[es]]
    hp, hk = h // 4, h % 4
    hf = surf.patch_edge_fwd[hp, hk]
    ei, ej = _edge_ij(hk, np.where(hf, c_idx, N - c_idx), N)
    sh = D - lev_e                          # all levels at once, on the finest grid
    samples.append((hp, ei << sh, ej << sh))
    euv = None
    if has_uv:
        sp, sk = surf.edge_slot_patch[es, 0], surf.edge_slot_patch[es, 1]
        fwd = surf.patch_edge_fwd[sp, sk]
        ui, uj = _edge_ij(sk, np.where(fwd, c_idx, N - c_idx), N)
        euv = surf.uv_at(sp, ui / N, uj / N)
    # ---- patch interiors and triangles, grouped by (lu, lv) -----------------------
    uv_parts = [cuv, euv]
    groups = []
    next_id = n_c + n_e
    pairs = np.unique(np.stack([lu, lv], 1), axis=0)
    for a_lu, a_lv in pairs:
        a_lu, a_lv = int(a_lu), int(a_lv)
        ps = np.flatnonzero((lu == a_lu) & (lv == a_lv))
        Nu, Nv = 1 << a_lu, 1 << a_lv
        L = max(a_lu, a_lv)
        ni = (Nu - 1) * (Nv - 1)
        ids = np.empty((ps.size, Nu + 1, Nv + 1), np.int64)
        # interior
        if ni > 0:
            ia = np.arange(1, Nu) << (D - a_lu)
            jb = np.arange(1, Nv) << (D - a_lv)
            A, B = np.meshgrid(ia, jb, indexing="ij")
            pp = np.repeat(ps, ni)
            A, B = np.tile(A.reshape(-1), ps.size), np.tile(B.reshape(-1), ps.size)
            samples.append((pp, A, B))
            if has_uv:
                uv_parts.append(surf.uv_at(pp, A / (1 << D), B / (1 << D)))
            ids[:, 1:Nu, 1:Nv] = (next_id + np.arange(ps.size * ni)).reshape(ps.size, Nu - 1, Nv - 1)
            next_id += ps.size * ni
        # boundary rows, collapsed onto the edges' samples
        par = np.zeros((ps.size, Nu + 1, Nv + 1, 2))
        Ag, Bg = np.meshgrid(np.arange(Nu + 1) / Nu, np.arange(Nv + 1) / Nv, indexing="ij")
        par[..., 0], par[..., 1] = Ag, Bg
        for k in range(4):
            npatch = Nu if k in (0, 2) else Nv
            mm = np.arange(npatch + 1)
            e = surf.patch_edges[ps, k]
            slot = surf.edge_slot[ps, k]
            lev = le[e]
            Ne = 1 << lev
            me = (mm[None, :] * Ne[:, None] + npatch // 2) // npatch        # collapse
            fw = surf.patch_edge_fwd[ps, k][:, None]
            cidx = np.where(fw, me, Ne[:, None] - me)
            vid = edge_base[slot][:, None] + cidx - 1
            c0 = surf.corner_slot[ps, k][:, None]
            c1 = surf.corner_slot[ps, (k + 1) % 4][:, None]
            vid = np.where(me == 0, c0, np.where(me == Ne[:, None], c1, vid))
            t = me / Ne[:, None]                                            # patch direction
            if k == 0:
                ids[:, :, 0] = vid
                par[:, :, 0, 0] = t
            elif k == 1:
                ids[:, Nu, :] = vid
                par[:, Nu, :, 1] = t
            elif k == 2:
                ids[:, ::-1, Nv] = vid
                par[:, ::-1, Nv, 0] = 1 - t
            else:
                ids[:, 0, ::-1] = vid
                par[:, 0, ::-1, 1] = 1 - t
        groups.append({"patches": ps, "Nu": Nu, "Nv": Nv, "L": L, "ids": ids, "par": par})
    positions, normals = surf.evaluate(frame, *[np.concatenate(c) for c in zip(*samples)], D)
    uvs = np.concatenate([u for u in uv_parts if u is not None]) if has_uv else None
    stats = {"vertices": int(positions.shape[0]),
             "max_level": int(max(lu.max(), lv.max())) + surf.base_level,
             "mean_level_u": float(lu.mean()) + surf.base_level,
             "mean_level_v": float(lv.mean()) + surf.base_level}
    return Tessellation(positions, normals, uvs, None, None, None, lu, lv, le, capped, stats, groups)
