"""The ``skinning`` kind of ``*.anim.json``: a skinned, blend-shaped control mesh.

Declaration (one entry of ``"simulations"``)::

    {"type": "skinning", "shape": "arm",            # a catmullclark shape of the scene
     "method": "dqs" | "lbs",
     "bones": [{"name": "upper", "parent": null, "head": [x, y, z], "tail": [x, y, z]},
               {"name": "fore", "parent": "upper", "head": [...], "tail": [...]}, ...],
     "weights": {"power": 4},                       # segment_weights (distance to bones)
     "pose": {"fore": {"axis": [0, 0, 1], "offset_deg": 20, "amplitude_deg": 45,
                       "frequency": 0.5, "phase": 0}},
     "blend_shapes": [{"name": "flex", "region": {"center": [x, y, z], "radius": r},
                       "offset": [dx, dy, dz],
                       "weight": {"bone": "fore", "per_deg": 0.01}}]}

The shape's control points as loaded are the rest pose (world space; a shape posed at load
by its ``pose`` parameter keeps the rest pose it read, and that one is used).  Each frame the
blend shapes are added (``rest + sum_k w_k(t) delta_k``, linear in the weights), the
result is skinned, and the shape's ``control_points`` are set; the shape re-tessellates
for its camera when the sequence updates the scene.  A blend-shape target is a smooth
bump: every control point within ``radius`` of ``center`` moves by ``offset`` times
``(1 - (d / radius)^2)^2``; its weight is a constant ``value`` or ``per_deg`` times a
bone's current angle.
"""
from __future__ import annotations

import math

import numpy as np

from .blendshapes import BlendShapes
from .skinning import Skeleton, dqs, lbs, quat_axis_angle, segment_weights

__all__ = ["SkinningTrack", "BonePose"]


class BonePose:
    def __init__(self, d: dict):
        ax = np.asarray(d.get("axis", [0, 0, 1]), np.float64)
        if ax.shape != (3,) or not np.all(np.isfinite(ax)) or np.linalg.norm(ax) == 0:
            raise ValueError("pose axis must be three finite numbers, not all zero")
        self.axis = ax / np.linalg.norm(ax)
        self.offset = math.radians(float(d.get("offset_deg", 0.0)))
        self.amp = math.radians(float(d.get("amplitude_deg", 0.0)))
        self.freq = float(d.get("frequency", 0.0))
        self.phase = float(d.get("phase", 0.0))

    def angle(self, t: float) -> float:
        return self.offset + self.amp * math.sin(2 * math.pi * self.freq * t + self.phase)


class SkinningTrack:
    def __init__(self, d: dict, params, scene=None):
        import mitsuba as mi
        self.shape = d.get("shape", "arm")
        key = f"{self.shape}.control_points"
        if key not in params.keys():
            raise ValueError(f"scene has no catmullclark shape with id '{self.shape}'")
        self.key = key
        self.rest = np.array(params[key], np.float64).reshape(-1, 3)
        # a shape posed at load (its 'pose' parameter) keeps its rest pose aside
        for sh in (scene.shapes() if scene is not None else []):
            if sh.id() == self.shape and getattr(sh, "rest_points", None) is not None:
                self.rest = np.asarray(sh.rest_points, np.float64).reshape(-1, 3)
        self.method = d.get("method", "dqs")
        if self.method not in ("dqs", "lbs"):
            raise ValueError(f"method {self.method!r} is not 'dqs' or 'lbs'")
        bones = d.get("bones") or []
        if not bones:
            raise ValueError("a skinning track needs 'bones'")
        names = [b["name"] for b in bones]
        parents = [(-1 if b.get("parent") is None else names.index(b["parent"])) for b in bones]
        self.skeleton = Skeleton(names, parents, [b["head"] for b in bones])
        tails = [b["tail"] for b in bones]
        wd = d.get("weights", {})
        self.idx, self.w = segment_weights(self.rest, self.skeleton, tails,
                                           power=float(wd.get("power", 4.0)))
        self.pose = {n: BonePose(p) for n, p in d.get("pose", {}).items()}
        for n in self.pose:
            self.skeleton.index(n)
        self.blend = BlendShapes.from_declaration(self.rest, d.get("blend_shapes", []))
        self.blend_decl = d.get("blend_shapes", [])
        self._mi = mi

    def rotations(self, t: float) -> np.ndarray:
        R = np.tile([1.0, 0, 0, 0], (self.skeleton.n_bones, 1))
        for n, p in self.pose.items():
            R[self.skeleton.index(n)] = quat_axis_angle(p.axis, p.angle(t))
        return R

    def weights_at(self, t: float) -> np.ndarray:
        out = []
        for b in self.blend_decl:
            w = b.get("weight", {"value": 1.0})
            if "bone" in w:
                p = self.pose.get(w["bone"])
                ang = 0.0 if p is None else math.degrees(p.angle(t))
                out.append(float(w.get("per_deg", 0.0)) * ang)
            else:
                out.append(float(w.get("value", 1.0)))
        return np.asarray(out, np.float64)

    def points(self, t: float) -> np.ndarray:
        base = self.blend.apply(self.weights_at(t)) if self.blend.n_targets else self.rest
        M = self.skeleton.skin_matrices(self.rotations(t))
        return (dqs if self.method == "dqs" else lbs)(base, self.idx, self.w, M)

    def step(self, t: float, dt: float):
        self.t = t

    def apply(self, scene, params, t):
        P = self.points(t)
        params[self.key] = self._mi.Float(np.ascontiguousarray(P, np.float32).reshape(-1))


def _factory(d, ctx):
    return SkinningTrack(d, ctx.params, ctx.scene)


from ..sim.sequence import register_track  # noqa: E402

register_track("skinning", _factory)
