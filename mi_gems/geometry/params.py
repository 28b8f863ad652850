"""Parameters of the ``catmullclark`` shape (the table lives with the maths)."""
from __future__ import annotations

from ..params import Param

SPEC = [
    Param("filename", str, "", "control mesh, PLY or OBJ (polygons kept); or give vertices/faces"),
    Param("mode", str, "adaptive", "'adaptive' (screen error <= max_error_px, needs sensor) "
          "or 'uniform' (every patch at level)", choices=("adaptive", "uniform")),
    Param("max_error_px", float, 1.0, "largest screen-space edge error, pixels (adaptive)",
          range=(0.01, 1000.0), traversable=True),
    Param("level", int, 3, "subdivision level of mode='uniform'", range=(0, 8)),
    Param("max_level", int, 6, "deepest level anywhere (isolation depth of the patch trees)",
          range=(0, 8)),
    Param("max_triangles", int, 4_000_000, "cap on the triangle count (levels are lowered "
          "with a warning)", range=(16, 100_000_000)),
    Param("boundary", str, "edge_and_corner", "boundary rule: OpenSubdiv's "
          "VTX_BOUNDARY_EDGE_AND_CORNER or EDGE_ONLY", choices=("edge_and_corner", "edge_only")),
    Param("crease", float, 0.0, "sharpness given to every edge listed in 'creases' when "
          "that tensor has two columns", range=(0.0, 10.0)),
    Param("flip_normals", bool, False, "reverse the faces' orientation"),
    Param("pose", str, "", "a *.anim.json whose skinning track for this shape's id poses the "
          "control mesh when the scene loads (the still of an animated scene); the control "
          "mesh as read stays the rest pose of mi-gems animate"),
    Param("pose_time", float, 0.0, "time (s) of the pose taken from 'pose'", range=(-1e6, 1e6)),
]
