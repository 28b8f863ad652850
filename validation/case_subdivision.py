"""Validation case ``subdivision``: screen-adaptive Catmull-Clark against the limit surface.

Scene: Timbury's arm (112-quad control mesh) bent at the elbow by its skinning track,
seen by the camera of ``timbury_arm.xml``: rendered at 240x168, geometry figures at
960x672 and a sweep of widths (see :func:`geometry_figures`).  Reference: the limit surface by
uniform refinement to level 5 with limit projection (:mod:`mi_gems.geometry.reference`,
no patch tree), rendered as a mesh with its limit normals.  Points: ``catmullclark``
adaptive for max_error_px in {4, 2, 1, 0.5} and uniform levels 1..3.  ``extra``: per
point the triangle count, the edge-midpoint screen error (max, p99), the dense-sample
distance to the limit surface in pixels (p99, max) and the re-tessellation time.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from mi_gems.validate import Case, Point, Render

SIZE = (240, 168)          # the renders (FLIP against the limit-surface render)
GEOM_SIZE = (960, 672)     # the geometry figures and the triangle ratio
SWEEP = (360, 480, 720, 960, 1440, 1920)
REF_LEVEL = 5
GEOM_REF_LEVEL = 6        # the geometry figures: dense samples of level-4 triangles
TOLS = (4.0, 2.0, 1.0, 0.5)
LEVELS = (1, 2, 3, 4)
CAM = dict(origin=[0.40, -1.05, 0.30], target=[0.36, 0.0, 0.10], fov=42.0)


def posed_arm(t: float = 1.0):
    """The arm's control mesh posed by its sequence at time t (rest = the OBJ)."""
    from mi_gems.geometry.meshfile import read_control_mesh
    from mi_gems.paths import SCENES_DIR
    from mi_gems.anim.track import SkinningTrack
    m = read_control_mesh(Path(SCENES_DIR) / "data" / "timbury_arm.obj")
    decl = json.loads((Path(SCENES_DIR) / "timbury_arm.anim.json").read_text())["simulations"][0]
    tr = SkinningTrack(decl, {"arm.control_points": m.points.reshape(-1)})
    m.points = tr.points(t)
    return m


def camera(size=SIZE):
    from mi_gems.geometry.screen import ScreenCamera
    return ScreenCamera.look_at(CAM["origin"], CAM["target"], [0, 0, 1], CAM["fov"], *size)


def _base(shape):
    import mitsuba as mi
    return {"type": "scene",
            "integrator": {"type": "path", "max_depth": 3},
            "cam": {"type": "perspective", "id": "cam", "fov": CAM["fov"], "fov_axis": "x",
                    "to_world": mi.ScalarTransform4f().look_at(origin=CAM["origin"], target=CAM["target"], up=[0, 0, 1]),
                    "film": {"type": "hdrfilm", "width": SIZE[0], "height": SIZE[1]},
                    "sampler": {"type": "independent"}},
            "env": {"type": "envmap", "filename": str(Path(__import__("mi_gems.paths", fromlist=["x"]).SCENES_DIR) / "data" / "timbury_sky.exr"),
                    "to_world": mi.ScalarTransform4f().rotate([1, 0, 0], 90)},
            "arm": dict(shape, bsdf={"type": "roughplastic", "alpha": 0.3,
                                     "diffuse_reflectance": {"type": "rgb", "value": [0.6, 0.4, 0.3]}})}


def _reference_scene():
    import mitsuba as mi
    from mi_gems.geometry.surface import Surface
    from mi_gems.geometry.reference import uniform_limit_mesh
    m = posed_arm()
    s = Surface(m.points.shape[0], m.face_sizes, m.face_verts, depth=0)
    p, n, q = uniform_limit_mesh(s.base, m.points, REF_LEVEL)
    tri = np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])
    d = _base({})
    d["arm"] = {"type": "ply", "filename": _write_ply(p, n, tri),
                "bsdf": {"type": "roughplastic", "alpha": 0.3,
                         "diffuse_reflectance": {"type": "rgb", "value": [0.6, 0.4, 0.3]}}}
    return d


def _write_ply(p, n, tri):
    import mitsuba as mi
    from mi_gems.paths import cache_dir
    f = Path(cache_dir()) / f"subdivision_ref_L{REF_LEVEL}.ply"
    f.parent.mkdir(parents=True, exist_ok=True)
    mesh = mi.Mesh("ref", p.shape[0], tri.shape[0], has_vertex_normals=True)
    prm = mi.traverse(mesh)
    prm["vertex_positions"] = mi.Float(p.astype(np.float32).ravel())
    prm["vertex_normals"] = mi.Float(n.astype(np.float32).ravel())
    prm["faces"] = mi.UInt32(tri.astype(np.uint32).ravel())
    prm.update()
    mesh.write_ply(str(f))
    return str(f)


def _cc_scene(**kw):
    import mitsuba as mi
    m = posed_arm()
    shape = {"type": "catmullclark", "max_level": 5,
             "vertices": mi.TensorXf(m.points.astype(np.float32)),
             "faces": mi.TensorXf(m.face_verts.reshape(-1, 4).astype(np.float32)),
             "sensor": {"type": "ref", "id": "cam"}}
    shape.update(kw)
    return _base(shape)


def _points(tols, levels):
    pts = []
    for e in tols:
        pts.append(Point("adaptive", f"max_error_px={e:g}",
                         Render(lambda e=e: _cc_scene(max_error_px=e), spp=64, size=SIZE,
                                key=f"subdivision:adaptive:{e}"), {"max_error_px": e}))
    for L in levels:
        pts.append(Point("uniform", f"level={L}",
                         Render(lambda L=L: _cc_scene(mode="uniform", level=L), spp=64, size=SIZE,
                                key=f"subdivision:uniform:{L}"), {"level": L}))
    return pts


def _uniform_meeting(s, fr, cam, ref, ref_level, tol=1.0):
    """The coarsest uniform level whose every edge is within tol px (measured on the
    reference), and its triangle count."""
    from mi_gems.geometry.tessellate import tessellate
    from mi_gems.geometry import measure as ms
    for L in range(0, s.depth + s.base_level + 1):
        U = tessellate(s, fr, cam, mode="uniform", level=L)
        if ms.edge_errors(U, ref, ref_level, cam).max() <= tol:
            return L, int(U.triangles.shape[0])
    return None, None


def geometry_figures(tols=TOLS, levels=LEVELS, ref_level=GEOM_REF_LEVEL, size=GEOM_SIZE,
                     sweep=SWEEP) -> dict:
    """Geometry figures at ``size`` (960x672: uniform refinement needs level 2 there, so
    the comparison is not bounded by level 0 as it is at 240x168, where uniform level 1
    already meets 1 px and no mesh can have fewer than 1/4 of its triangles), and the
    adaptive/uniform triangle ratio at 1 px over a sweep of widths (the uniform level that
    meets 1 px jumps by powers of two, so the ratio swings with the resolution).  The
    patch trees are isolated to ``ref_level - 2`` levels: the verification (and the
    per-cell diagonal choice) needs the midpoints one level below the deepest triangles."""
    from mi_gems.geometry.surface import Surface
    from mi_gems.geometry.tessellate import tessellate
    from mi_gems.geometry.reference import uniform_limit_grid
    from mi_gems.geometry import measure as ms
    m = posed_arm()
    s = Surface(m.points.shape[0], m.face_sizes, m.face_verts, face_uvs=m.face_uvs, depth=ref_level - 2)
    cam = camera(size)
    fr = s.frame(m.points)
    ref, _ = uniform_limit_grid(s.base, fr.base_points, ref_level)
    out = {"resolution": {"width": size[0], "height": size[1]}}
    runs = [("adaptive", f"max_error_px={e:g}", dict(max_error_px=e)) for e in tols] + \
           [("uniform", f"level={L}", dict(mode="uniform", level=L)) for L in levels]
    for fam, label, kw in runs:
        ts = []
        for _ in range(3):
            t0 = time.perf_counter()
            T = tessellate(s, s.frame(m.points), cam, **kw)
            ts.append(time.perf_counter() - t0)
        e = ms.edge_errors(T, ref, ref_level, cam)
        d = ms.dense_errors(T, ref, ref_level, cam)
        out[f"{fam} {label}"] = {"triangles": int(T.triangles.shape[0]),
                                 "edge_err_max_px": float(e.max()),
                                 "edge_err_p99_px": float(np.percentile(e, 99)),
                                 "dense_err_p99_px": float(np.percentile(d, 99)),
                                 "dense_err_max_px": float(d.max()),
                                 "retessellate_ms": 1000 * float(np.median(ts))}
    need = [r for k, r in out.items() if k.startswith("uniform") and r["edge_err_max_px"] <= 1.0]
    ada = out.get("adaptive max_error_px=1")
    if need and ada:
        out["ratio adaptive(1px) / uniform meeting 1px"] = {
            "triangles": ada["triangles"] / min(r["triangles"] for r in need), "target": 0.25}
    rows = {}
    for w in sweep:
        c = camera((w, w * 7 // 10))
        T = tessellate(s, fr, c, max_error_px=1.0)
        L, n = _uniform_meeting(s, fr, c, ref, ref_level)
        rows[f"{w}x{w * 7 // 10}"] = {
            "adaptive_triangles": int(T.triangles.shape[0]),
            "adaptive_edge_err_max_px": float(ms.edge_errors(T, ref, ref_level, c).max()),
            "uniform_level": L, "uniform_triangles": n,
            "ratio": (T.triangles.shape[0] / n) if n else float("nan")}
    if rows:
        r = np.array([v["ratio"] for v in rows.values()])
        out["ratio sweep (1 px)"] = dict(rows, geometric_mean=float(np.exp(np.mean(np.log(r)))),
                                         max=float(r.max()), target=0.25)
    return out


def cases():
    ref = Render(_reference_scene, spp=256, size=SIZE, key=f"subdivision:reference:L{REF_LEVEL}")
    return [Case(name="subdivision",
                 description="catmullclark (adaptive per direction, uniform) against the "
                             f"Catmull-Clark limit surface (uniform level {REF_LEVEL} + limit "
                             "projection) on Timbury's bent arm",
                 reference=ref, points=_points(TOLS, LEVELS[:3]),
                 quick_points=_points((1.0,), (2,)), hdr=True,
                 extra=lambda quick: geometry_figures((1.0,) if quick else TOLS,
                                                      (2,) if quick else LEVELS,
                                                      5 if quick else GEOM_REF_LEVEL,
                                                      sweep=(480,) if quick else SWEEP))]
