"""catmullclark: refinement against OpenSubdiv, exact limit evaluation, adaptive
tessellation (error bound, watertightness), the plugin and its failure modes."""
import warnings

import numpy as np
import pytest

import mitsuba as mi
import drjit as dr

from mi_gems.geometry.topology import Topology, TopologyError
from mi_gems.geometry.refine import refine_uniform
from mi_gems.geometry.limit import limit_masks
from mi_gems.geometry.surface import Surface
from mi_gems.geometry.tessellate import tessellate
from mi_gems.geometry.screen import ScreenCamera
from mi_gems.geometry.reference import uniform_limit_grid
from mi_gems.geometry.models import arm
from mi_gems.geometry import measure
from mi_gems.params import ParamError

CUBE_V = np.array([[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1],
                   [-1, -1, 1], [1, -1, 1], [1.3, 1.5, 1.2], [-1, 1, 1.]])
CUBE_F = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]]


def _grid(n=4):
    V = [[i, j, 0.3 * np.sin(i * j)] for j in range(n) for i in range(n)]
    F = [[j * n + i, j * n + i + 1, (j + 1) * n + i + 1, (j + 1) * n + i]
         for j in range(n - 1) for i in range(n - 1)]
    return V, F


MIXED_V = [[0, 0, 0], [1, 0, 0], [1, 1, 0.5], [0, 1, 0], [2, 0.5, 0], [-1, 0.5, 0.3]]
MIXED_F = [[0, 1, 2, 3], [1, 4, 2], [0, 3, 5]]


def _topo(V, F, **kw):
    return Topology(len(V), np.array([len(f) for f in F]), np.array([i for f in F for i in f]), **kw)


@pytest.mark.parametrize("mesh", ["cube", "grid", "mixed"])
def test_uniform_refinement_matches_opensubdiv(mesh):
    osd = pytest.importorskip("pyOpenSubdiv.pysubdivision")
    V, F = {"cube": (CUBE_V.tolist(), CUBE_F), "grid": _grid(), "mixed": (MIXED_V, MIXED_F)}[mesh]
    # the wrapper uses OpenSubdiv's VTX_BOUNDARY_EDGE_ONLY
    t = _topo(V, F, boundary_corners=False)
    for level in (1, 2, 3):
        _, x, _ = refine_uniform(t, np.array(V, float), level)
        o = np.array(osd.pysubdivide(level, V, F, [i for f in F for i in f],
                                     [len(f) for f in F])["vertices"])
        assert x.shape == o.shape
        d = np.linalg.norm(x[:, None] - o[None], axis=2)
        # identical positions (OpenSubdiv refines in float32), each matched one-to-one
        assert d.min(1).max() < 1e-5 and d.min(0).max() < 1e-5
        assert np.unique(d.argmin(1)).size == x.shape[0]


def test_limit_masks_are_the_limit_of_refinement():
    # a closed crease loop (crease vertices, smooth vertices; no dart: see limit.py)
    t = _topo(CUBE_V, CUBE_F, edge_sharpness_in={(4, 5): 10.0, (5, 6): 10.0, (6, 7): 10.0, (7, 4): 10.0})
    t1, x1, _ = refine_uniform(t, CUBE_V, 1)
    p, _ = limit_masks(t1).evaluate(x1)
    _, xl, _ = refine_uniform(t1, x1, 7)        # vertex points keep their index
    err = np.abs(xl[:t1.n_verts] - p).max()
    assert err < 3e-5
    _, x2, _ = refine_uniform(t1, x1, 5)
    assert np.abs(x2[:t1.n_verts] - p).max() > 4 * err     # converging, not equal by accident


def test_sharp_crease_limit_is_the_bspline_of_the_crease_polygon():
    # a flat grid whose middle row is an infinitely sharp crease lifted in z
    n = 7
    V = np.array([[i, j, 1.0 * (j == 3) * (1 + 0.3 * i * i / n)] for j in range(n) for i in range(n)], float)
    F = [[j * n + i, j * n + i + 1, (j + 1) * n + i + 1, (j + 1) * n + i] for j in range(n - 1) for i in range(n - 1)]
    cre = {(3 * n + i, 3 * n + i + 1): 10.0 for i in range(n - 1)}
    s = Surface(n * n, np.full(len(F), 4), np.array(F).reshape(-1), creases=cre, depth=3)
    fr = s.frame(V)
    # patch (i=2, j=3): its v=0 edge is crease segment (2,3) -> (3,3)
    patch = 3 * (n - 1) + 2
    u = np.arange(9)
    p, _ = s.evaluate(fr, np.full(9, patch), u, np.zeros(9, int), 3)
    c = V[3 * n + 1:3 * n + 5]                  # control polygon around the segment
    t = u / 8.0
    B = np.stack([(1 - t) ** 3, 3 * t ** 3 - 6 * t ** 2 + 4, -3 * t ** 3 + 3 * t ** 2 + 3 * t + 1, t ** 3]) / 6
    assert np.abs(p - B.T @ c).max() < 1e-12


@pytest.mark.parametrize("crease", [None, {(4, 5): 10.0, (5, 6): 10.0}, {(4, 5): 1.5}])
def test_patch_trees_are_exact_against_uniform_limit(crease):
    t = _topo(CUBE_V, CUBE_F, edge_sharpness_in=crease)
    s = Surface(8, t.face_sizes, t.face_verts, creases=crease, depth=4)
    fr = s.frame(CUBE_V)
    P, N = uniform_limit_grid(s.base, fr.base_points, 4)
    r, i, j = np.meshgrid(np.arange(6), np.arange(17), np.arange(17), indexing="ij")
    p, nn = s.evaluate(fr, r.ravel(), i.ravel(), j.ravel(), 4)
    assert np.abs(p - P.reshape(-1, 3)).max() < 1e-12
    assert np.sum(nn * N.reshape(-1, 3), 1).min() > 1 - 1e-9


def test_ngon_mesh_base_patches_exact():
    s = Surface(len(MIXED_V), [4, 3, 3], [i for f in MIXED_F for i in f], depth=3)
    assert s.base_level == 1 and s.n_patches == 10
    fr = s.frame(np.array(MIXED_V, float))
    P, _ = uniform_limit_grid(s.base, fr.base_points, 2)
    r, i, j = np.meshgrid(np.arange(10), np.arange(5), np.arange(5), indexing="ij")
    p, _ = s.evaluate(fr, r.ravel(), i.ravel(), j.ravel(), 2)
    assert np.abs(p - P.reshape(-1, 3)).max() < 1e-12


@pytest.fixture(scope="module")
def arm_setup():
    m = arm()
    s = Surface(m.points.shape[0], m.face_sizes, m.face_verts, face_uvs=m.face_uvs, depth=5)
    # close to the hand, the shoulder far away: a mix of levels
    cam = ScreenCamera.look_at([0.85, -0.12, 0.05], [0.2, 0.05, 0.0], [0, 0, 1], 60, 200, 150)
    return m, s, cam


def test_adaptive_error_bound_and_per_direction(arm_setup):
    m, s, cam = arm_setup
    fr = s.frame(m.points)
    T = tessellate(s, fr, cam, max_error_px=1.0)
    ref, _ = uniform_limit_grid(s.base, fr.base_points, int(max(T.level_u.max(), T.level_v.max())) + 1)
    e = measure.edge_errors(T, ref, int(max(T.level_u.max(), T.level_v.max())) + 1, cam)
    assert e.max() <= 1.0 + 1e-9
    assert np.any(T.level_u != T.level_v)              # refined per direction
    assert len(np.unique(T.level_u)) >= 3              # mixed levels
    assert np.all(np.isfinite(T.positions)) and np.all(np.isfinite(T.normals))
    # vertices are limit points: compare with the uniform grid
    U = tessellate(s, fr, None, mode="uniform", level=2)
    P2, _ = uniform_limit_grid(s.base, fr.base_points, 2)
    lim = measure._lookup(P2, 2, U.tri_patch, U.tri_param.reshape(-1, 3, 2)[:, 0])
    assert np.abs(U.positions[U.triangles[:, 0]] - lim).max() < 1e-12


def test_watertight_mixed_levels(arm_setup):
    m, s, cam = arm_setup
    T = tessellate(s, s.frame(m.points), cam, max_error_px=0.7)
    _, inv = np.unique(T.positions, axis=0, return_inverse=True)
    tri = inv.reshape(-1)[T.triangles]
    e = np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), 1)
    _, c = np.unique(e, axis=0, return_counts=True)
    assert np.all(c == 2)                              # closed, no T-junction, no crack
    d = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    assert np.unique(d, axis=0).shape[0] == d.shape[0]  # consistently oriented


def _arm_dict(**kw):
    m = arm()
    d = {"type": "catmullclark", "vertices": mi.TensorXf(m.points.astype(np.float32)),
         "faces": mi.TensorXf(m.face_verts.reshape(-1, 4).astype(np.float32)),
         "uvs": mi.TensorXf(m.face_uvs.astype(np.float32))}
    d.update(kw)
    return d


def _cam_dict(origin, target, w=96, h=72, fov=60):
    return {"type": "perspective", "id": "cam", "fov": fov,
            "to_world": mi.ScalarTransform4f().look_at(origin=origin, target=target, up=[0, 0, 1]),
            "film": {"type": "hdrfilm", "width": w, "height": h}}


def test_rays_at_patch_boundaries_never_pass_through():
    sc = mi.load_dict({"type": "scene", "cam": _cam_dict([0.85, -0.12, 0.05], [0.2, 0.05, 0]),
                       "arm": dict(_arm_dict(max_error_px=0.7), sensor={"type": "ref", "id": "cam"})})
    shape = [s for s in sc.shapes() if s.id() == "arm"][0]
    T, surf = shape.tessellation, shape.surface
    # points on base edges whose two patches have different levels along them
    pe = surf.patch_edges
    lev_along = np.stack([T.level_u, T.level_v, T.level_u, T.level_v], 1)
    ep = surf.edge_patch
    k0 = np.argmax(pe[ep[:, 0]] == np.arange(surf.n_edges)[:, None], 1)
    k1 = np.argmax(pe[ep[:, 1]] == np.arange(surf.n_edges)[:, None], 1)
    mixed = (np.maximum(T.level_u, T.level_v)[ep[:, 0]] != np.maximum(T.level_u, T.level_v)[ep[:, 1]]) | \
        (lev_along[ep[:, 0], k0] != lev_along[ep[:, 1], k1])
    edges = np.flatnonzero(mixed)
    assert edges.size > 10
    # points on the chords of output edges that lie along a base edge between patches of
    # different levels: where a T-junction would open a crack
    mixed_patch = np.zeros(surf.n_patches, bool)
    mixed_patch[surf.edge_patch[edges].reshape(-1)] = True
    tri, par, tp = T.triangles, T.tri_param, T.tri_patch
    pts, nrm, nrm2 = [], [], []
    P = T.positions
    # the triangle across every edge (edges welded by position)
    _, wv = np.unique(P, axis=0, return_inverse=True)
    wt = wv.reshape(-1)[tri]
    ek = np.sort(np.concatenate([wt[:, [0, 1]], wt[:, [1, 2]], wt[:, [2, 0]]]), 1)
    _, einv = np.unique(ek, axis=0, return_inverse=True)
    einv = einv.reshape(-1)
    etri = np.tile(np.arange(tri.shape[0]), 3)
    order = np.argsort(einv, kind="stable")
    pair = etri[order].reshape(-1, 2)                      # closed mesh: two per edge
    other = np.empty(einv.size, np.int64)
    other[order[0::2]], other[order[1::2]] = pair[:, 1], pair[:, 0]
    gn = np.cross(P[tri[:, 1]] - P[tri[:, 0]], P[tri[:, 2]] - P[tri[:, 0]])
    gn /= np.linalg.norm(gn, axis=1, keepdims=True)
    for k_, (a_, b_) in enumerate(((0, 1), (1, 2), (2, 0))):
        pa, pb = par[:, a_], par[:, b_]
        on = ((pa[:, 0] == pb[:, 0]) & np.isin(pa[:, 0], (0.0, 1.0))) | \
             ((pa[:, 1] == pb[:, 1]) & np.isin(pa[:, 1], (0.0, 1.0)))
        on &= mixed_patch[tp]
        g = np.cross(P[tri[on, 1]] - P[tri[on, 0]], P[tri[on, 2]] - P[tri[on, 0]])
        cen = P[tri[on]].mean(1)
        for w in (0.25, 0.5, 0.75):
            q = (1 - w) * P[tri[on, a_]] + w * P[tri[on, b_]]
            # just across the edge, on the neighbour's side: in a crack if there is one
            # (not exactly on the shared edge, where float32 rounding decides)
            # (perpendicular to the edge, in the triangle's plane, away from its centroid)
            ed = P[tri[on, b_]] - P[tri[on, a_]]
            ed /= np.linalg.norm(ed, axis=1, keepdims=True)
            out = q - cen
            out -= np.sum(out * ed, 1, keepdims=True) * ed
            pts.append(q + 2e-5 * out / np.linalg.norm(out, axis=1, keepdims=True))
            nrm.append(g / np.linalg.norm(g, axis=1, keepdims=True))
            nrm2.append(gn[other[k_ * tri.shape[0] + np.flatnonzero(on)]])
    p, n, n2 = np.concatenate(pts), np.concatenate(nrm), np.concatenate(nrm2)
    # rays from the camera at the points that face it: a crack would let a ray through
    # to the far side of the arm (centimetres beyond) or out into the background
    cam_o = np.array([0.85, -0.12, 0.05])
    to = p - cam_o
    dist = np.linalg.norm(to, axis=1)
    d = to / dist[:, None]
    # both triangles at the edge face the camera (at a silhouette edge the neighbour turns
    # away, and the point just across lies outside the silhouette: a miss that is no crack)
    facing = (np.sum(-d * n, 1) > 0.3) & (np.sum(-d * n2, 1) > 0.3)
    assert facing.sum() > 100
    o = np.repeat(cam_o[None], facing.sum(), 0)
    d = d[facing]
    ray = mi.Ray3f(mi.Point3f(*[mi.Float(o[:, k].astype(np.float32)) for k in range(3)]),
                   mi.Vector3f(*[mi.Float(d[:, k].astype(np.float32)) for k in range(3)]))
    si = sc.ray_intersect(ray)
    hit = np.array(si.is_valid())
    assert hit.all(), f"{(~hit).sum()} of {hit.size} rays passed through"
    beyond = np.array(si.t) - dist[facing]
    assert beyond.max() < 1e-4, f"{(beyond >= 1e-4).sum()} rays went through the surface"


def test_plugin_traverse_retessellates_without_new_kernels():
    sc = mi.load_dict({"type": "scene", "cam": _cam_dict([0.4, -1.0, 0.3], [0.36, 0, 0.05], 48, 32),
                       "integrator": {"type": "direct"}, "light": {"type": "constant"},
                       "arm": dict(_arm_dict(), sensor={"type": "ref", "id": "cam"})})
    params = mi.traverse(sc)
    rest = np.array(params["arm.control_points"]).reshape(-1, 3)
    counts = []
    for k in range(6):
        P = rest.copy()
        P[:, 2] += 0.02 * k * P[:, 0]
        params["arm.control_points"] = mi.Float(P.astype(np.float32).ravel())
        params.update()
        with dr.scoped_set_flag(dr.JitFlag.KernelHistory, True):
            img = mi.render(sc, spp=2)
            dr.eval(img)
            hist = dr.kernel_history([dr.KernelType.JIT])
        counts.append(sum(1 for h in hist if not h.get("cache_hit", False)
                          and int(h.get("operation_count", 0)) > 1000))   # render kernels
        shape = [s for s in sc.shapes() if s.id() == "arm"][0]
        bb = sc.bbox()
        assert abs(bb.max[2] - float(P[:, 2].max())) < 0.1
        assert shape.face_count() == shape.last_stats["triangles"]
    assert counts[-1] == 0 and counts[-2] == 0, counts


def test_bad_inputs_give_one_line_errors():
    V = mi.TensorXf(np.zeros((5, 3), np.float32) + np.arange(5)[:, None].astype(np.float32))
    with pytest.raises(Exception, match="non-manifold edge"):
        mi.load_dict({"type": "catmullclark", "mode": "uniform", "vertices": V,
                      "faces": mi.TensorXf(np.array([[0, 1, 2], [0, 1, 3], [0, 1, 4]], np.float32))})
    with pytest.raises(Exception, match="inconsistent orientation"):
        mi.load_dict({"type": "catmullclark", "mode": "uniform", "vertices": V,
                      "faces": mi.TensorXf(np.array([[0, 1, 2], [0, 1, 3]], np.float32))})
    with pytest.raises(Exception, match=r"catmullclark: parameter 'max_error_px' = 0 is out of range"):
        mi.load_dict({"type": "catmullclark", "mode": "uniform", "max_error_px": 0.0, "vertices": V,
                      "faces": mi.TensorXf(np.array([[0, 1, 2]], np.float32))})
    with pytest.raises(Exception, match="parameter 'sensor' is required"):
        mi.load_dict({"type": "catmullclark", "vertices": V,
                      "faces": mi.TensorXf(np.array([[0, 1, 2]], np.float32))})
    with pytest.raises(Exception, match="no such file"):
        mi.load_dict({"type": "catmullclark", "mode": "uniform", "filename": "/nonexistent.obj"})
    with pytest.raises(Exception, match="out of range"):
        mi.load_dict({"type": "catmullclark", "mode": "uniform", "vertices": V,
                      "faces": mi.TensorXf(np.array([[0, 1, 9]], np.float32))})


def test_degenerate_isolated_and_camera_inside():
    m = arm()
    F = m.face_verts.reshape(-1, 4)
    F = np.concatenate([F, [[3, 3, 3, 3], [5, 6, 6, 5]]])            # two degenerate faces
    V = np.concatenate([m.points, [[9.0, 9, 9]]])                       # an isolated vertex
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        s = Surface(V.shape[0], np.full(F.shape[0], 4), F.reshape(-1), depth=5)
    assert s.dropped_faces == 2 and s.isolated_vertices == 1
    assert any("degenerate" in str(x.message) for x in w)
    fr = s.frame(V)
    for cam in (ScreenCamera.look_at([0.2, 0, 0], [0.5, 0, 0], [0, 0, 1], 90, 400, 300),   # inside
                ScreenCamera.look_at([0.3, -1, 0], [0.3, -2, 0], [0, 0, 1], 40, 400, 300),  # behind
                ScreenCamera.look_at([50, 50, 50], [60, 60, 60], [0, 0, 1], 40, 400, 300)):  # away
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            T = tessellate(s, fr, cam, max_error_px=0.2, max_triangles=60000)
        assert np.all(np.isfinite(T.positions)) and np.all(np.isfinite(T.normals))
        assert T.triangles.shape[0] <= 60000
        assert not T.capped or any("capped" in str(x.message) for x in w)
