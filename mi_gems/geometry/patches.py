"""Exact evaluation of the Catmull-Clark limit surface: feature-adaptive patch trees.

As in Nießner, Loop, Meyer & DeRose 2012 (OpenSubdiv's ``far`` PatchTable built after an
adaptive refinement), each base quad is a root: if its four corners are regular (interior,
valence 4, no sharp edge or vertex) the limit surface over it is the uniform bicubic
B-spline of its 4x4 neighbourhood and is evaluated exactly anywhere; otherwise it is split
into its four children, which are tested again, down to ``depth`` levels.  Irregular
quads left at ``depth`` are only ever sampled at their corners (every sample of level
<= depth is one), where the limit masks (:mod:`mi_gems.geometry.limit`) give the exact
limit position and normal.

Only what the irregular faces need is refined: level l+1 keeps the children of the
irregular faces' one-ring, which holds the two-ring of their irregular children, so every
kept vertex is exact (the rest of a level's refinement, next to its artificial border,
is dropped).  All of this is topology, done once; per frame the control points go
through the sparse level stencils (:meth:`PatchTree.levels_points`) and samples are
evaluated with :meth:`PatchTree.evaluate`, both vectorised over all samples.

Parameters: base patch (c0, c1, c2, c3) has c0 at (u, v) = (0, 0), c1 at (1, 0), c2 at
(1, 1), c3 at (0, 1); the normal is ``P_u x P_v`` (outward for counter-clockwise faces).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .limit import limit_masks, safe_normalize
from .refine import Stencil, refine_step
from .topology import Topology

__all__ = ["PatchTree", "build_patch_tree", "bspline_basis"]

REGULAR, IRREGULAR, INTERIOR = 0, 1, 2


def bspline_basis(t: np.ndarray):
    """Uniform cubic B-spline basis (4, n) and its derivative at ``t`` in [0, 1]."""
    t = np.asarray(t, np.float64)
    t2, t3 = t * t, t * t * t
    s = 1.0 - t
    b = np.stack([s * s * s, 3 * t3 - 6 * t2 + 4, -3 * t3 + 3 * t2 + 3 * t + 1, t3]) / 6.0
    d = np.stack([-3 * s * s, 9 * t2 - 12 * t, -9 * t2 + 6 * t + 3, 3 * t2]) / 6.0
    return b, d


def _regular_faces(t: Topology, faces: np.ndarray) -> np.ndarray:
    """Which of ``faces`` (quads with complete neighbourhoods) are regular B-spline patches."""
    nv = t.n_verts
    nfaces = t.face_valence()
    val = t.valence()
    sharp = np.zeros(nv, bool)
    se = t.edges[t.edge_sharpness > 0]
    sharp[se.reshape(-1)] = True
    okv = (nfaces == 4) & (val == 4) & ~sharp & (t.vertex_sharpness <= 0) & ~t.boundary_vertex()
    # every face around a corner must be a quad
    nonquad = np.zeros(nv, bool)
    nq = t.face_sizes[t.he_face] != 4
    nonquad[t.face_verts[nq]] = True
    okv &= ~nonquad
    quad = t.face_sizes[faces] == 4
    off = t.face_offsets[faces]
    res = quad.copy()
    for k in range(4):
        res &= okv[t.face_verts[np.where(quad, off + k, off)]]
    return res


def _patch_points(t: Topology, faces: np.ndarray) -> np.ndarray:
    """(n, 4, 4) vertex indices of the regular faces' B-spline nets, [a][b] with a along
    u (c0 -> c1) and b along v (c0 -> c3); the face is cells [1..2]^2."""
    fv, nx, pv, tw = t.face_verts, t.he_next, t.he_prev, t.he_twin
    n = faces.size
    P = np.zeros((n, 4, 4), np.int64)
    off = t.face_offsets[faces]

    def rot(a, b, k):                     # rotate grid index by k quarter turns about 1.5
        for _ in range(k):
            a, b = 3 - b, a
        return a, b
    for k in range(4):
        h = off + k                        # c_k -> c_k+1
        tt = tw[h]                         # c_k+1 -> c_k in the neighbour across edge k
        x = fv[nx[nx[tt]]]                 # next to c_k, outside
        y = fv[pv[tt]]                     # next to c_k+1, outside
        n1 = nx[tt]                        # c_k -> x
        q = fv[pv[tw[n1]]]                 # diagonal across corner c_k
        for (a, b), val in (((1, 1), fv[h]), ((1, 0), x), ((2, 0), y), ((0, 0), q)):
            ra, rb = rot(a, b, k)
            P[:, ra, rb] = val
    return P


def _one_ring_faces(t: Topology, faces: np.ndarray) -> np.ndarray:
    """Mask of the faces sharing a vertex with any of ``faces``."""
    vm = np.zeros(t.n_verts, bool)
    sel = np.zeros(t.n_faces, bool)
    sel[faces] = True
    vm[t.face_verts[sel[t.he_face]]] = True
    ring = np.zeros(t.n_faces, bool)
    np.logical_or.at(ring, t.he_face, vm[t.face_verts])
    return ring


def _submesh(t: Topology, keep_faces: np.ndarray):
    """Topology of the kept faces (vertices renumbered; sharpness carried over).

    Returns (sub topology, old vertex index of each new vertex, new face index of old faces)."""
    fsel = np.zeros(t.n_faces, bool)
    fsel[keep_faces] = True
    hsel = fsel[t.he_face]
    used = np.zeros(t.n_verts, bool)
    used[t.face_verts[hsel]] = True
    old = np.flatnonzero(used)
    new_of = np.full(t.n_verts, -1, np.int64)
    new_of[old] = np.arange(old.size)
    fv = new_of[t.face_verts[hsel]]
    sizes = t.face_sizes[fsel]
    sh = t.edge_sharpness > 0
    # sharp edges whose both ends are kept (boundary edges become sharp by themselves)
    e = t.edges[sh]
    ok = used[e[:, 0]] & used[e[:, 1]]
    pairs = new_of[e[ok]]
    vals = t.edge_sharpness[sh][ok]
    vs = t.vertex_sharpness[old]
    sub = Topology(old.size, sizes, fv, (pairs, vals), vs, t.boundary_corners)
    face_new = np.full(t.n_faces, -1, np.int64)
    face_new[np.flatnonzero(fsel)] = np.arange(int(fsel.sum()))
    return sub, old, face_new


@dataclass
class PatchTree:
    depth: int
    n_roots: int
    level_stencils: list          # Stencil level l-1 -> l (l = 1..depth), local numbering
    level_offsets: np.ndarray     # first global index of each level's points
    level_topology: list
    node_kind: np.ndarray
    node_child: np.ndarray        # first of 4 children (INTERIOR nodes)
    node_patch: np.ndarray        # regular patch index (REGULAR) / irregular leaf (IRREGULAR)
    patch_points: np.ndarray      # (n_regular, 4, 4) global point indices
    leaf_corner_row: np.ndarray   # (n_irregular, 4) rows into the limit masks
    limit: object                 # LimitMasks at the deepest level (or None)
    limit_level: int

    def levels_points(self, x0: np.ndarray) -> np.ndarray:
        """All levels' points (global numbering) from the base level's points."""
        xs = [np.asarray(x0, np.float64)]
        for st in self.level_stencils:
            xs.append(st.apply(xs[-1]))
        return np.concatenate(xs, 0)

    def prepare(self, x0: np.ndarray):
        """Per-frame data: (patch control nets (n, 4, 4, 3), limit positions, limit normals)."""
        X = self.levels_points(x0)
        nets = X[self.patch_points]
        if self.limit is not None:
            lx = X[self.level_offsets[self.limit_level]:self.level_offsets[self.limit_level + 1]]
            lp, ln = self.limit.evaluate(lx)
        else:
            lp = ln = np.zeros((0, 3))
        return nets, lp, ln

    def _basis_table(self):
        """Cubic B-spline basis and derivative at every dyadic k / 2^depth (per topology)."""
        tab = getattr(self, "_btab", None)
        if tab is None:
            b, d = bspline_basis(np.arange((1 << self.depth) + 1) / float(1 << self.depth))
            tab = self._btab = np.ascontiguousarray(np.stack([b, d], -1).transpose(1, 0, 2))
        return tab                                                     # (2^depth + 1, 4, 2)

    def _locate(self, root, a, b):
        """Tree leaf of every sample (a, b) / 2^depth of ``root``: (node, a, b, depth of the
        node), (a, b) in units of the leaf's own 2^-(depth - node depth).  Only the samples
        whose node is split descend (compacted level by level)."""
        node = root.copy()
        a = a.copy()
        b = b.copy()
        lg = np.zeros(root.shape, np.int64)
        idx = np.flatnonzero(self.node_kind[node] == INTERIOR)
        na, nb, nn = a[idx], b[idx], node[idx]
        for d in range(self.depth):
            if idx.size == 0:
                break
            h = 1 << (self.depth - d - 1)
            qa = na >= h
            qb = nb >= h
            a2 = na - qa * h
            b2 = nb - qb * h
            k = np.where(qa, np.where(qb, 2, 1), np.where(qb, 3, 0))
            s = np.choose(k, [a2, b2, h - a2, h - b2])
            t = np.choose(k, [b2, h - a2, h - b2, a2])
            nn = self.node_child[nn] + k
            na, nb = s, t
            more = self.node_kind[nn] == INTERIOR
            done = ~more
            di = idx[done]
            node[di], a[di], b[di], lg[di] = nn[done], na[done], nb[done], d + 1
            idx, na, nb, nn = idx[more], na[more], nb[more], nn[more]
        return node, a, b, lg

    def evaluate(self, frame, root: np.ndarray, i: np.ndarray, j: np.ndarray, level: int,
                 normals: bool = True):
        """Limit positions and unit normals at (u, v) = (i, j) / 2^level of base patches
        ``root`` (level <= depth).  ``frame`` is what :meth:`prepare` returned; with
        ``normals=False`` the normals are None (positions only, cheaper)."""
        nets, lp, ln = frame
        root = np.asarray(root, np.int64)
        shift = self.depth - int(level)
        if shift < 0:
            raise ValueError("PatchTree.evaluate: level exceeds the isolation depth")
        node, a, b, lg = self._locate(root, np.asarray(i, np.int64) << shift,
                                      np.asarray(j, np.int64) << shift)
        kind = self.node_kind[node]
        pos = np.empty(root.shape + (3,))
        nrm = np.empty(root.shape + (3,)) if normals else None
        reg = np.flatnonzero(kind == REGULAR)
        if reg.size:
            tab = self._basis_table()
            Bu = tab[a[reg] << lg[reg]]                                    # (m, 4, 2)
            Bv = tab[b[reg] << lg[reg]]
            net = nets[self.node_patch[node[reg]]]                         # (m, 4, 4, 3) [a][b]
            m = reg.size
            if not normals:
                # p = sum_a sum_b bu_a bv_b net_ab
                W = (Bu[:, :, None, 0] * Bv[:, None, :, 0]).reshape(m, 16)
                pos[reg] = np.einsum("mk,mkc->mc", W, net.reshape(m, 16, 3))
            else:
                T = np.matmul(net.transpose(0, 1, 3, 2).reshape(m, 12, 4), Bv)  # (m, 12, 2): [a c][bv dv]
                R = np.matmul(T.reshape(m, 4, 6).transpose(0, 2, 1), Bu)        # (m, 6, 2): [c bv|dv][bu du]
                R = R.reshape(m, 3, 2, 2)
                pos[reg] = R[:, :, 0, 0]
                nrm[reg] = safe_normalize(np.cross(R[:, :, 0, 1], R[:, :, 1, 0]))
        irr = np.flatnonzero(kind != REGULAR)
        if irr.size:
            aa, bb = a[irr], b[irr]
            ss = (1 << self.depth) >> lg[irr]
            if np.any(((aa != 0) & (aa != ss)) | ((bb != 0) & (bb != ss))):
                raise ValueError("PatchTree.evaluate: a sample inside an irregular leaf")
            c = np.where(aa == 0, np.where(bb == 0, 0, 3), np.where(bb == 0, 1, 2))
            row = self.leaf_corner_row[self.node_patch[node[irr]], c]
            pos[irr] = lp[row]
            if normals:
                nrm[irr] = ln[row]
        return pos, nrm

    def evaluate_grid(self, frame, roots: np.ndarray, I: np.ndarray, J: np.ndarray, level: int,
                      normals: bool = True):
        """Samples (I[a], J[b]) / 2^level of every root: positions (R, nI, nJ, 3) and normals.

        A regular node's grid is two matrix products with the B-spline basis of its rows and
        columns; a split node hands each quadrant of the grid to its child (in the child's
        rotated parameters), so an extraordinary patch is evaluated as the grids of its
        regular sub-patches, and its irregular leaves only at their corners."""
        roots = np.asarray(roots, np.int64)
        shift = self.depth - int(level)
        if shift < 0:
            raise ValueError("PatchTree.evaluate_grid: level exceeds the isolation depth")
        A = np.asarray(I, np.int64) << shift
        B = np.asarray(J, np.int64) << shift
        return self._grid(frame, roots, A, B, 0, normals)

    def _grid(self, frame, nodes, A, B, d, normals):
        nets, lp, ln = frame
        m, nI, nJ = nodes.size, A.size, B.size
        pos = np.empty((m, nI, nJ, 3))
        nrm = np.empty((m, nI, nJ, 3)) if normals else None
        if m == 0 or nI == 0 or nJ == 0:
            return pos, nrm
        kind = self.node_kind[nodes]
        r = np.flatnonzero(kind == REGULAR)
        if r.size:
            tab = self._basis_table()
            K = 2 if normals else 1
            Bu = tab[A << d][:, :, :K].transpose(1, 0, 2).reshape(4, nI * K)
            Bv = tab[B << d][:, :, :K].transpose(1, 0, 2).reshape(4, nJ * K)
            n = r.size
            net = nets[self.node_patch[nodes[r]]]                           # (n, a, b, c)
            T = net.transpose(0, 1, 3, 2).reshape(n * 12, 4) @ Bv               # (n a c, J kv)
            T = T.reshape(n, 4, 3 * nJ * K).transpose(0, 2, 1).reshape(-1, 4) @ Bu
            T = T.reshape(n, 3, nJ, K, nI, K)                                  # [c, J, kv, I, ku]
            pos[r] = T[:, :, :, 0, :, 0].transpose(0, 3, 2, 1)
            if normals:
                pu = T[:, :, :, 0, :, 1].transpose(0, 3, 2, 1)
                pv = T[:, :, :, 1, :, 0].transpose(0, 3, 2, 1)
                nrm[r] = safe_normalize(np.cross(pu, pv))
        H = 1 << (self.depth - d)
        q = np.flatnonzero(kind == IRREGULAR)
        if q.size:
            ca = np.where(A == 0, 0, np.where(A == H, 1, -1))
            cb = np.where(B == 0, 0, np.where(B == H, 1, -1))
            if np.any(ca < 0) or np.any(cb < 0):
                raise ValueError("PatchTree.evaluate: a sample inside an irregular leaf")
            corner = np.array([[0, 3], [1, 2]])[ca[:, None], cb[None, :]]      # (nI, nJ)
            row = self.leaf_corner_row[self.node_patch[nodes[q]]][:, corner]   # (q, nI, nJ)
            pos[q] = lp[row]
            if normals:
                nrm[q] = ln[row]
        s = np.flatnonzero(kind == INTERIOR)
        if s.size:
            h = H >> 1
            lo_a, hi_a = np.flatnonzero(A < h), np.flatnonzero(A >= h)
            lo_b, hi_b = np.flatnonzero(B < h), np.flatnonzero(B >= h)
            child = self.node_child[nodes[s]]
            # child k's (s, t) from the parent's quadrant (a2, b2): 0: (a2, b2), 1: (b2, h - a2),
            # 2: (h - a2, h - b2), 3: (h - b2, a2); transposed blocks for 1 and 3
            quads = ((0, lo_a, lo_b, A[lo_a], B[lo_b], False),
                     (1, hi_a, lo_b, B[lo_b], h - (A[hi_a] - h), True),
                     (2, hi_a, hi_b, h - (A[hi_a] - h), h - (B[hi_b] - h), False),
                     (3, lo_a, hi_b, h - (B[hi_b] - h), A[lo_a], True))
            for k, ia, jb, S, Tt, tr in quads:
                if ia.size == 0 or jb.size == 0:
                    continue
                p, nn = self._grid(frame, child + k, S, Tt, d + 1, normals)
                if tr:
                    p = p.transpose(0, 2, 1, 3)
                    nn = nn.transpose(0, 2, 1, 3) if normals else None
                pos[np.ix_(s, ia, jb)] = p
                if normals:
                    nrm[np.ix_(s, ia, jb)] = nn
        return pos, nrm

    @property
    def n_regular(self) -> int:
        return int(self.patch_points.shape[0])

    def stats(self) -> dict:
        return {"depth": self.depth, "roots": self.n_roots, "nodes": int(self.node_kind.size),
                "regular_patches": self.n_regular,
                "irregular_leaves": int(self.leaf_corner_row.shape[0]),
                "level_points": np.diff(self.level_offsets).tolist()}


def build_patch_tree(base: Topology, depth: int) -> PatchTree:
    """Isolate the irregular features of the all-quad ``base`` mesh ``depth`` levels deep."""
    if not base.is_all_quads():
        raise ValueError("build_patch_tree: the base mesh must be all quads (refine once)")
    depth = int(depth)
    # node arrays, grown level by level
    kinds, childs, patches = [], [], []
    nets, leaves = [], []
    n_reg = 0
    n_irr = 0
    level_top = [base]
    stencils = []
    offsets = [0, base.n_verts]
    roots = np.arange(base.n_faces)
    # nodes of the current level: their face index in level_top[-1]
    cur_faces = roots
    cur_nodes = np.arange(roots.size)
    n_nodes = roots.size
    kind_all = np.full(n_nodes, INTERIOR, np.int64)
    child_all = np.full(n_nodes, -1, np.int64)
    patch_all = np.full(n_nodes, -1, np.int64)
    net_list = []
    leaf_list = []           # (level-local vertex ids of 4 corners)
    leaf_level_ok = True
    t = base
    for lev in range(depth + 1):
        reg = _regular_faces(t, cur_faces)
        # regular leaves
        rn = cur_nodes[reg]
        if rn.size:
            P = _patch_points(t, cur_faces[reg]) + offsets[-2]
            kind_all[rn] = REGULAR
            patch_all[rn] = n_reg + np.arange(rn.size)
            n_reg += rn.size
            net_list.append(P)
        irr_faces = cur_faces[~reg]
        irr_nodes = cur_nodes[~reg]
        if lev == depth or irr_faces.size == 0:
            if irr_faces.size:
                kind_all[irr_nodes] = IRREGULAR
                patch_all[irr_nodes] = n_irr + np.arange(irr_nodes.size)
                n_irr += irr_nodes.size
                off = t.face_offsets[irr_faces]
                leaf_list.append(np.stack([t.face_verts[off + k] for k in range(4)], 1))
            break
        # refine the one-ring of the irregular faces
        ring = _one_ring_faces(t, irr_faces)
        # keep enough context for exact refinement: the submesh already holds the 2-ring
        ct, st = refine_step(t)
        keep_parent = np.flatnonzero(ring)
        child_faces = (4 * keep_parent[:, None] + np.arange(4)).reshape(-1)   # quads only
        sub, old, face_new = _submesh(ct, child_faces)
        # stencil: rows of st for the kept child vertices (renumbered)
        rmap = np.full(st.n_rows, -1, np.int64)
        rmap[old] = np.arange(old.size)
        sel = rmap[st.rows] >= 0
        stencils.append(Stencil(rmap[st.rows[sel]], st.cols[sel], st.weights[sel], old.size, t.n_verts))
        offsets.append(offsets[-1] + old.size)
        # children of the irregular nodes
        first = n_nodes + 4 * np.arange(irr_nodes.size)
        child_all[irr_nodes] = first
        new_nodes = (first[:, None] + np.arange(4)).reshape(-1)
        new_faces = face_new[(4 * irr_faces[:, None] + np.arange(4)).reshape(-1)]
        n_nodes += new_nodes.size
        kind_all = np.concatenate([kind_all, np.full(new_nodes.size, INTERIOR, np.int64)])
        child_all = np.concatenate([child_all, np.full(new_nodes.size, -1, np.int64)])
        patch_all = np.concatenate([patch_all, np.full(new_nodes.size, -1, np.int64)])
        cur_nodes, cur_faces = new_nodes, new_faces
        t = sub
        level_top.append(t)
    limit = None
    leaf_rows = np.zeros((0, 4), np.int64)
    if leaf_list:
        corners = leaf_list[0]
        uniq, inv = np.unique(corners.reshape(-1), return_inverse=True)
        limit = limit_masks(t, uniq)
        leaf_rows = inv.reshape(-1, 4)
    patch_points = np.concatenate(net_list, 0) if net_list else np.zeros((0, 4, 4), np.int64)
    return PatchTree(depth, int(roots.size), stencils, np.asarray(offsets, np.int64), level_top,
                     kind_all, child_all, patch_all, patch_points, leaf_rows, limit,
                     len(level_top) - 1)
