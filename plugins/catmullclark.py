"""
Catmull-Clark subdivision surface (:monosp:`catmullclark`)
----------------------------------------------------------

A control mesh (quads, triangles, n-gons; boundaries; creases) turned into a triangle
mesh whose vertices lie exactly on the Catmull-Clark limit surface, with the exact limit
normals, refined per patch and per direction until every edge's screen-space error is at
most ``max_error_px`` for the camera given as ``sensor`` (Bunnell, GPU Gems 2 ch. 7; exact
evaluation by feature-adaptive patch trees, Nießner et al. 2012).  The mesh is watertight
at any mix of levels.  The maths is :mod:`mi_gems.geometry` (topology refinement in
``refine``, limit masks in ``limit``, patch trees in ``patches``, the per-frame
tessellation in ``tessellate``).

The control mesh comes from ``filename`` (PLY or OBJ, read with its polygons), or from
Python: ``vertices`` (a ``mi.TensorXf`` n x 3), ``faces`` (F x k, or flat with
``face_sizes``), optionally ``uvs`` (one (u, v) per face corner, face-varying, bilinear
inside each patch) and ``creases`` (m x 3: vertex a, vertex b, sharpness; or m x 2 with
``crease``).  ``to_world`` places the control points.

``mi.traverse`` exposes ``control_points`` (world space, flat x y z), ``camera_to_world``
and ``max_error_px``: setting any of them and calling ``params.update()`` re-tessellates
(numpy on the CPU: no kernel is compiled, and the renderer's kernels are reused since only
buffer sizes change).  :attr:`CatmullClark.last_stats` holds the counts and the time of
the last tessellation.

.. pluginparameters::

 * - filename
   - |string|
   - control mesh, PLY or OBJ (polygons kept); or give vertices/faces (Default: '').

 * - mode
   - |string|
   - 'adaptive' (screen error <= max_error_px, needs sensor) or 'uniform' (every patch at level) (Default: 'adaptive'). Accepted: one of 'adaptive', 'uniform'.

 * - max_error_px
   - |float|
   - largest screen-space edge error, pixels (adaptive) (Default: 1). Accepted: [0.01, 1000].
   - |exposed|

 * - level
   - |integer|
   - subdivision level of mode='uniform' (Default: 3). Accepted: [0, 8].

 * - max_level
   - |integer|
   - deepest level anywhere (isolation depth of the patch trees) (Default: 6). Accepted: [0, 8].

 * - max_triangles
   - |integer|
   - cap on the triangle count (levels are lowered with a warning) (Default: 4000000). Accepted: [16, 100000000].

 * - boundary
   - |string|
   - boundary rule: OpenSubdiv's VTX_BOUNDARY_EDGE_AND_CORNER or EDGE_ONLY (Default: 'edge_and_corner'). Accepted: one of 'edge_and_corner', 'edge_only'.

 * - crease
   - |float|
   - sharpness given to every edge listed in 'creases' when that tensor has two columns (Default: 0). Accepted: [0, 10].

 * - flip_normals
   - |boolean|
   - reverse the faces' orientation (Default: False).

 * - sensor
   - |sensor|
   - the camera the screen error is measured for: ``<ref id="camera" name="sensor"/>``
     (required with mode='adaptive').

 * - pose
   - |string|
   - a ``*.anim.json`` whose ``skinning`` track for this shape's id poses the control mesh
     when the scene loads (the still of an animated scene); the control mesh as read stays
     the rest pose that ``mi-gems animate`` skins (Default: '').

 * - pose_time
   - |float|
   - time (s) of the pose taken from ``pose`` (Default: 0).

 * - to_world
   - |transform|
   - placement of the control points (Default: identity).

Example (XML)::

    <sensor type="perspective" id="camera">
        <transform name="to_world"><lookat origin="0, -3, 1" target="0, 0, 0.3" up="0, 0, 1"/></transform>
        <film type="hdrfilm"><integer name="width" value="320"/><integer name="height" value="240"/></film>
    </sensor>
    <shape type="catmullclark">
        <string name="filename" value="data/timbury_arm.obj"/>
        <ref id="camera" name="sensor"/>
        <float name="max_error_px" value="1"/>
    </shape>

Example (Python)::

    V = np.array([[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1],
                  [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]], np.float32)
    F = np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [2, 3, 7, 6], [1, 2, 6, 5], [0, 4, 7, 3]],
                 np.float32)
    sphere_ish = mi.load_dict({"type": "catmullclark", "mode": "uniform", "level": 2,
                               "vertices": mi.TensorXf(V), "faces": mi.TensorXf(F)})
"""
from __future__ import annotations

import time

import numpy as np
import drjit as dr
import mitsuba as mi

from mi_gems.jitutil import to_jit
from mi_gems.params import ParamError, mesh_children, parse_props
from mi_gems.registry import register_plugin
from mi_gems.geometry.params import SPEC
from mi_gems.geometry.meshfile import MeshFileError, read_control_mesh
from mi_gems.geometry.models import ControlMesh
from mi_gems.geometry.screen import ScreenCamera
from mi_gems.geometry.surface import Surface
from mi_gems.geometry.tessellate import tessellate
from mi_gems.geometry.topology import TopologyError
import mi_gems.anim.track  # noqa: F401  (registers the "skinning" kind of *.anim.json)

_ARRAYS = ("vertices", "faces", "face_sizes", "uvs", "creases")


def _array(plugin, props, key, dtype):
    if key not in props:
        return None
    try:
        return np.array(props[key], dtype=dtype)
    except Exception:
        raise ParamError(plugin, key, "must be a tensor (mi.TensorXf)") from None


def _control_mesh(p, props) -> ControlMesh:
    if p["filename"]:
        if "vertices" in props:
            raise ParamError("catmullclark", "filename", "and 'vertices' are exclusive")
        try:
            return read_control_mesh(str(mi.file_resolver().resolve(p["filename"])))
        except MeshFileError as e:
            raise ParamError("catmullclark", "filename", f"= {p['filename']!r}: {e}") from None
    V = _array("catmullclark", props, "vertices", np.float64)
    F = _array("catmullclark", props, "faces", np.float64)
    if V is None or F is None:
        raise ParamError("catmullclark", "filename", "is required (or 'vertices' and 'faces')")
    if V.ndim != 2 or V.shape[1] != 3 or not np.all(np.isfinite(V)):
        raise ParamError("catmullclark", "vertices", f"must be n x 3 finite floats, got shape {V.shape}")
    if not np.all(F == np.round(F)):
        raise ParamError("catmullclark", "faces", "must hold integer vertex indices")
    F = F.astype(np.int64)
    fs = _array("catmullclark", props, "face_sizes", np.float64)
    if fs is None:
        if F.ndim != 2 or F.shape[1] < 3:
            raise ParamError("catmullclark", "faces", "must be F x k (k >= 3), or flat with face_sizes")
        sizes, flat = np.full(F.shape[0], F.shape[1]), F.reshape(-1)
    else:
        sizes, flat = fs.astype(np.int64).reshape(-1), F.reshape(-1)
    uv = _array("catmullclark", props, "uvs", np.float64)
    cr = _array("catmullclark", props, "creases", np.float64)
    creases = None
    if cr is not None and cr.size:
        cr = cr.reshape(cr.shape[0], -1)
        if cr.shape[1] == 2:
            cr = np.concatenate([cr, np.full((cr.shape[0], 1), p["crease"])], 1)
        if cr.shape[1] != 3:
            raise ParamError("catmullclark", "creases", "must be m x 3 (a, b, sharpness) or m x 2")
        creases = (cr[:, :2].astype(np.int64), cr[:, 2])
    return ControlMesh(V, sizes, flat, uv, creases)


def _posed(p, shape_id: str, rest: np.ndarray) -> np.ndarray:
    """The control points posed by the skinning track of ``p['pose']`` at ``pose_time``."""
    import json
    from mi_gems.anim.track import SkinningTrack
    path = str(mi.file_resolver().resolve(p["pose"]))
    try:
        with open(path) as f:
            decl = json.load(f)
    except (OSError, ValueError) as e:
        raise ParamError("catmullclark", "pose", f"= {p['pose']!r}: {e}") from None
    sims = [d for d in decl.get("simulations", []) if isinstance(d, dict)
            and d.get("type") == "skinning" and d.get("shape", "arm") == (shape_id or "arm")]
    if not sims:
        raise ParamError("catmullclark", "pose", f"= {p['pose']!r} has no skinning simulation "
                         f"for shape '{shape_id}'")
    key = f"{sims[0].get('shape', 'arm')}.control_points"
    try:
        track = SkinningTrack(sims[0], {key: rest.reshape(-1)})
        pts = track.points(p["pose_time"])
    except (ValueError, KeyError, TypeError) as e:
        raise ParamError("catmullclark", "pose", f"= {p['pose']!r}: {e}") from None
    if not np.all(np.isfinite(pts)):
        raise ParamError("catmullclark", "pose", "gives NaN or infinite control points")
    return pts


class CatmullClark(mi.Mesh):
    def __init__(self, props: mi.Properties):
        p = parse_props("catmullclark", props, SPEC, allow_objects=True,
                        extra_ok=lambda k: k == "to_world" or k in _ARRAYS)
        self.p = p
        base, sensor = mesh_children(props, exclude=_ARRAYS)
        if p["mode"] == "adaptive" and sensor is None:
            raise ParamError("catmullclark", "sensor", "is required with mode='adaptive': "
                             "<ref id=\"camera\" name=\"sensor\"/>")
        if p["mode"] == "uniform" and p["level"] > p["max_level"]:
            p["max_level"] = p["level"]
        cm = _control_mesh(p, props)
        pts = cm.points
        if "to_world" in p:
            m = np.array(p["to_world"].matrix, np.float64).reshape(4, 4)
            pts = pts @ m[:3, :3].T + m[:3, 3]
        if not np.all(np.isfinite(pts)):
            raise ParamError("catmullclark", "vertices", "hold NaN or infinite coordinates")
        self.rest_points = pts
        if p["pose"]:
            pts = _posed(p, props.id(), pts)
        try:
            self.surface = Surface(pts.shape[0], cm.face_sizes, cm.face_verts,
                                   creases=cm.creases, face_uvs=cm.face_uvs,
                                   depth=p["max_level"],
                                   boundary_corners=p["boundary"] == "edge_and_corner")
        except TopologyError as e:
            raise ParamError("catmullclark", "filename" if p["filename"] else "faces",
                             f"describes a mesh that cannot be subdivided: {e}") from None
        self.has_uv = self.surface.uv is not None
        super().__init__(props.id() or "catmullclark", 3, 1, base, True, self.has_uv)
        self.control_points = mi.Float(np.ascontiguousarray(pts, np.float32).reshape(-1))
        self.max_error = mi.Float(p["max_error_px"])
        self._sensor = sensor
        if sensor is not None:
            self.camera = ScreenCamera.from_sensor(sensor)
            self.camera_to_world = sensor.world_transform()
        else:
            self.camera = None
            self.camera_to_world = mi.AffineTransform4f()
        self._params = mi.traverse(self)
        self.last_stats = {}
        self.tessellation = None
        self._retessellate()

    # ------------------------------------------------------------------------------
    def _retessellate(self):
        t0 = time.perf_counter()
        cp = np.array(self.control_points, np.float64)
        if cp.size != 3 * self.surface.n_points or not np.all(np.isfinite(cp)):
            raise ParamError("catmullclark", "control_points",
                             f"must be {3 * self.surface.n_points} finite floats")
        tol = float(self.max_error[0]) if dr.width(self.max_error) else 1.0
        if not (0.01 <= tol <= 1000.0):
            raise ParamError("catmullclark", "max_error_px", f"= {tol:g} is out of range [0.01, 1000]")
        frame = self.surface.frame(cp.reshape(-1, 3))
        T = tessellate(self.surface, frame, self.camera, mode=self.p["mode"], max_error_px=tol,
                       level=self.p["level"], max_level=self.p["max_level"],
                       max_triangles=self.p["max_triangles"])
        tri = T.triangles
        nrm = T.normals
        if self.p["flip_normals"]:
            tri = tri[:, ::-1]
            nrm = -nrm
        t1 = time.perf_counter()
        # Aligned uploads: Dr.Jit compiles another kernel variant for unaligned host buffers,
        # so numpy's random alignment would recompile at random frames (mi_gems.jitutil).
        self._params["vertex_positions"] = to_jit(T.positions, mi.Float)
        self._params["vertex_normals"] = to_jit(nrm, mi.Float)
        if self.has_uv:
            self._params["vertex_texcoords"] = to_jit(T.uvs, mi.Float)
        self._params["faces"] = to_jit(tri, mi.UInt32)
        self._params.update()
        self.tessellation = T
        self.last_stats = dict(T.stats, tessellate_s=t1 - t0, upload_s=time.perf_counter() - t1,
                               capped=T.capped)

    def set_camera(self, sensor):
        """Measure the screen error for ``sensor`` from now on (re-tessellates)."""
        self._sensor = sensor
        self.camera = ScreenCamera.from_sensor(sensor)
        self.camera_to_world = sensor.world_transform()
        self._retessellate()

    def traverse(self, cb):
        super().traverse(cb)
        cb.put("control_points", self.control_points, mi.ParamFlags.NonDifferentiable)
        cb.put("camera_to_world", self.camera_to_world, mi.ParamFlags.NonDifferentiable)
        cb.put("max_error_px", self.max_error, mi.ParamFlags.NonDifferentiable)

    def parameters_changed(self, keys=[]):
        mine = {"control_points", "camera_to_world", "max_error_px"}
        if any(k in mine for k in keys):
            if "camera_to_world" in keys and self.camera is not None:
                m = np.array(self.camera_to_world.matrix, np.float64).reshape(4, 4)
                c = self.camera
                fov = float(np.degrees(2 * np.arctan(0.5 * c.width / c.focal_px)))
                self.camera = ScreenCamera.from_matrix(m, fov, c.width, c.height, c.near)
            self._retessellate()
            keys = [k for k in keys if k not in mine]
            if not keys:
                return
        super().parameters_changed(keys)

    def to_string(self):
        s = self.surface
        return (f"CatmullClark[control_points={s.n_points}, patches={s.n_patches}, "
                f"mode={self.p['mode']}, triangles={self.last_stats.get('triangles')}]")


register_plugin("shape", "catmullclark", CatmullClark, variants=lambda v: not v.startswith("scalar_"))
