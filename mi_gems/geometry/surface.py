"""A Catmull-Clark surface: control mesh -> base patches -> patch trees (topology, once).

:class:`Surface` holds everything that depends on the control mesh's connectivity only:
its validated topology, the base patches (the control quads, or the quads of one
Catmull-Clark step when the mesh has triangles or n-gons, as OpenSubdiv's ptex faces),
their edges and corners shared between patches, the face-varying UVs of every base patch
corner, and the patch trees (:mod:`mi_gems.geometry.patches`).  Moving control points is
:meth:`Surface.frame`: a sparse product and the patch nets, no topology work.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from .patches import build_patch_tree
from .refine import Stencil, refine_step
from .topology import Topology, TopologyError, clean_faces

__all__ = ["Surface", "Frame"]


@dataclass
class Frame:
    """Per-frame evaluation data of a :class:`Surface` at given control points."""
    nets: np.ndarray
    limit_p: np.ndarray
    limit_n: np.ndarray
    base_points: np.ndarray

    def as_tuple(self):
        return self.nets, self.limit_p, self.limit_n


class Surface:
    def __init__(self, n_points: int, face_sizes, face_verts, *, creases=None,
                 corners=None, face_uvs=None, depth: int = 6, boundary_corners: bool = True):
        self.n_points = int(n_points)
        sizes, verts, kept, dropped = clean_faces(face_sizes, face_verts, self.n_points)
        self.dropped_faces = dropped
        if dropped:
            warnings.warn(f"catmullclark: {dropped} degenerate face(s) (fewer than three "
                          "distinct corners) left out", RuntimeWarning, stacklevel=2)
        vs = None
        if corners is not None and len(corners):
            vs = np.zeros(self.n_points)
            c = np.asarray(corners, np.float64).reshape(-1, 2)
            idx = c[:, 0].astype(np.int64)
            if idx.min() < 0 or idx.max() >= self.n_points:
                raise TopologyError("a corner names a vertex out of range")
            vs[idx] = c[:, 1]
        t0 = Topology(self.n_points, sizes, verts, creases, vs, boundary_corners)
        self.control = t0
        self.isolated_vertices = int(self.n_points - t0.used_vertices().sum())
        # face-varying UVs per control face corner, kept faces only
        uv = None
        if face_uvs is not None:
            fu = np.asarray(face_uvs, np.float64).reshape(-1, 2)
            if fu.shape[0] != np.asarray(face_verts).size:
                raise TopologyError("face UVs: one (u, v) per face corner is needed")
            offs = np.concatenate([[0], np.cumsum(np.asarray(face_sizes, np.int64))])
            # corners kept by clean_faces: recompute by matching the kept faces' vertex runs
            sizes0 = np.asarray(face_sizes, np.int64)
            fv0 = np.asarray(face_verts, np.int64)
            face_of = np.repeat(np.arange(sizes0.size), sizes0)
            k = np.arange(fv0.size) - offs[face_of]
            nxt = offs[face_of] + (k + 1) % sizes0[face_of]
            keep = (fv0 != fv0[nxt])
            keepf = np.zeros(sizes0.size, bool)
            keepf[kept] = True
            keep &= keepf[face_of]
            uv = fu[keep]
            if not np.all(np.isfinite(uv)):
                raise TopologyError("face UVs must be finite")
        if t0.is_all_quads():
            self.base = t0
            self.base_stencil = None
            self.base_level = 0
            base_uv = uv
        else:
            self.base, self.base_stencil = refine_step(t0)
            self.base_level = 1
            base_uv = None
            if uv is not None:
                fs, fo = t0.face_sizes, t0.face_offsets
                hf = t0.he_face
                cen = np.stack([np.bincount(hf, weights=uv[:, j], minlength=t0.n_faces) / fs
                                for j in range(2)], 1)
                nx, pv = t0.he_next, t0.he_prev
                base_uv = np.stack([uv, 0.5 * (uv + uv[nx]), cen[hf], 0.5 * (uv + uv[pv])], 1)
                base_uv = base_uv.reshape(-1, 2)
        self.depth = max(0, int(depth) - self.base_level)
        self.tree = build_patch_tree(self.base, self.depth)
        b = self.base
        self.n_patches = b.n_faces
        self.patch_verts = b.face_verts.reshape(-1, 4)
        self.patch_edges = b.he_edge.reshape(-1, 4)            # edge k: corner k -> k+1
        # does patch edge k run along the canonical edge direction (edges[e, 0] -> edges[e, 1])?
        self.patch_edge_fwd = (b.face_verts == b.edges[b.he_edge, 0]).reshape(-1, 4)
        self.n_edges = b.n_edges
        self.edge_patch = b.edge_faces                         # (E, 2)
        # the corner slot k of the edge's first patch where the edge starts (canonical)
        h_first = np.full(b.n_edges, -1, np.int64)
        h_first[b.he_edge[::-1]] = np.arange(b.he_edge.size)[::-1]
        self.edge_h = h_first                                  # a half-edge of each edge
        self.uv = None if base_uv is None else base_uv.reshape(-1, 4, 2)
        # one patch corner per base vertex: where shared corners are evaluated (once)
        cv = self.patch_verts.reshape(-1)
        first = np.full(b.n_verts, -1, np.int64)
        first[cv[::-1]] = np.arange(cv.size)[::-1]
        self.vertex_corner = first                             # -1: not a patch corner
        self._slots()
        # the canonical patch corner (patch * 4 + k) of every corner slot, and the canonical
        # half-edge of every edge slot: shared samples are computed once and copied
        self.corner_slot_canon = first[cv[self.corner_slot_patch[:, 0] * 4 + self.corner_slot_patch[:, 1]]]
        self.edge_slot_edge = getattr(self, "edge_slot_edge", np.arange(self.n_edges))

    # ------------------------------------------------------------------------------
    def _slots(self):
        """Output vertex slots: corners per (vertex, UV), edges per (edge, UV side)."""
        b = self.base
        P = self.n_patches
        cv = self.patch_verts.reshape(-1)
        if self.uv is None:
            corner_key = cv
            u, inv = np.unique(corner_key, return_inverse=True)
            self.corner_slot = inv.reshape(P, 4)
            self.n_corner_slots = u.size
            self.edge_slot = self.patch_edges.copy()
            self.n_edge_slots = self.n_edges
            self.edge_slot_patch = np.stack([b.he_face[self.edge_h], self.edge_h % 4], 1)
            self.corner_slot_patch = np.zeros((u.size, 2), np.int64)
            self.corner_slot_patch[inv, 0] = np.repeat(np.arange(P), 4)
            self.corner_slot_patch[inv, 1] = np.tile(np.arange(4), P)
            return
        q = np.round(self.uv.reshape(-1, 2) * 2 ** 20).astype(np.int64)
        key = np.stack([cv, q[:, 0], q[:, 1]], 1)
        u, inv = np.unique(key, axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        self.corner_slot = inv.reshape(P, 4)
        self.n_corner_slots = u.shape[0]
        self.corner_slot_patch = np.zeros((u.shape[0], 2), np.int64)
        self.corner_slot_patch[inv, 0] = np.repeat(np.arange(P), 4)
        self.corner_slot_patch[inv, 1] = np.tile(np.arange(4), P)
        # an edge is a seam if its two patches' corner slots at its ends differ
        pe = self.patch_edges.reshape(-1)
        hid = np.arange(4 * P)
        fwd = self.patch_edge_fwd.reshape(-1)
        s0 = self.corner_slot.reshape(-1)
        s1 = self.corner_slot[:, [1, 2, 3, 0]].reshape(-1)
        start = np.where(fwd, s0, s1)
        end = np.where(fwd, s1, s0)
        key = np.stack([pe, start, end], 1)
        u2, inv2 = np.unique(key, axis=0, return_inverse=True)
        inv2 = inv2.reshape(-1)
        self.edge_slot = inv2.reshape(P, 4)
        self.n_edge_slots = u2.shape[0]
        self.edge_slot_patch = np.zeros((u2.shape[0], 2), np.int64)
        self.edge_slot_patch[inv2, 0] = hid // 4
        self.edge_slot_patch[inv2, 1] = hid % 4
        self.edge_slot_edge = u2[:, 0]

    # ------------------------------------------------------------------------------
    def frame(self, control_points: np.ndarray) -> Frame:
        cp = np.asarray(control_points, np.float64).reshape(-1, 3)
        if cp.shape[0] != self.n_points:
            raise ValueError(f"catmullclark: {cp.shape[0]} control points given, the mesh has "
                             f"{self.n_points}")
        x0 = cp if self.base_stencil is None else self.base_stencil.apply(cp)
        nets, lp, ln = self.tree.prepare(x0)
        return Frame(nets, lp, ln, x0)

    def evaluate(self, frame: Frame, patch, i, j, level: int, normals: bool = True):
        return self.tree.evaluate(frame.as_tuple(), patch, i, j, level, normals)

    def evaluate_grid(self, frame: Frame, patches, I, J, level: int, normals: bool = True):
        """Samples (I[a], J[b]) / 2^level of every patch: (P, nI, nJ, 3) positions, normals."""
        return self.tree.evaluate_grid(frame.as_tuple(), patches, I, J, level, normals)

    def uv_at(self, patch, u, v):
        """Bilinear face-varying UV of base patches at (u, v)."""
        c = self.uv[patch]
        u = np.asarray(u, np.float64)[..., None]
        v = np.asarray(v, np.float64)[..., None]
        return (1 - u) * (1 - v) * c[..., 0, :] + u * (1 - v) * c[..., 1, :] + \
            u * v * c[..., 2, :] + (1 - u) * v * c[..., 3, :]
