"""Animated sequences: step the simulations a scene declares, render every frame.

How a scene declares its animation
----------------------------------
A side file next to the scene, ``<scene stem>.anim.json`` (or ``--anim FILE``)::

    {
      "settle": 1.0,             # seconds simulated before frame 0 (hair comes to rest)
      "substeps": 2,             # simulation steps per frame
      "time_offset": 0.0,        # scene time at frame 0 (seconds)
      "time_params": ["ocean.time"],   # scene parameters set to the time every frame
      "simulations": [ {...}, ... ]
    }

Each simulation is one of

``{"type": "hair", "shape": ID, "head_shape": ID?, "scalp": {...}, "control": {...},
"fine": {...} | null, "tessellation": {"kind": "linear", "subdivisions": 1},
"radius": [root, tip], "solver": {SolverParams fields}, "motion": {...}}``
    ``scalp``: ``{"sphere": {"radius", "center", "target", "cap_deg", "tilt_deg"}}`` or
    ``{"file": "scalp.ply"}`` (relative to the scene); ``control``: ``particles``,
    ``length``, ``growth``; ``fine``: :class:`~mi_gems.sim.hair.FineHairs` arguments.
    The shape ``ID`` is a ``linearcurve``/``bsplinecurve`` whose file holds the rest pose
    of exactly these strands (:func:`write_rest_curves` writes it); its
    ``control_points`` are replaced every frame.  The head shape (``to_world`` or mesh
    vertices) follows ``motion``.

``{"type": "boat", "shape": ID, "ocean": ID, "hull": {"mesh": FILE | [FILE, ...]} |
{"box": [w, l, h], "samples": [nx, ny], "keel": [x, y, z]}, "params": {BoatParams fields}}``
    the boat floats on the ``gerstner`` shape ``ocean`` (its own waves and time) and sets
    ``ID.to_world`` every frame; its buoyancy is the submerged volume of the closed hull
    mesh (files relative to the declaration, in the shape's local frame) or of a box.  ``params.position`` defaults to the ship's x, y in the
    scene, ``yaw_deg`` to its heading.

``{"type": "cloth", "shape": ID, "weights": {"axis": [x, y, z], "from": a, "to": b},
"bending": true, "solver": {...}, "spheres": [[x, y, z, r], ...], "motion": {...}}``
    the mesh ``ID`` (PLY/OBJ or any Mitsuba mesh of the scene, as loaded = the pose at
    t = 0) becomes cloth (:class:`~mi_gems.sim.cloth.Cloth`): its edges are constraints,
    its vertices blend skinned (weight 0, pinned, following ``motion``) and simulated
    (weight 1) positions; the weight ramps from 0 to 1 along ``axis`` between the
    heights ``from`` and ``to``.  Vertex positions and normals are replaced every frame.

Other modules add kinds with :func:`register_track` (``TRACKS`` maps each ``type`` to a
factory ``(declaration, TrackContext) -> track``); every kind documents its own fields.

``motion`` (rigid, sinusoidal "swim" motion about ``pivot``)::

    {"pivot": [x, y, z],
     "translate": {"amplitude": [ax, ay, az], "frequency": [fx, fy, fz], "phase": [...]},
     "rotate": {"axis": [x, y, z], "amplitude_deg": a, "frequency": f, "phase": p},
     "teleport": {"time": t, "offset": [x, y, z]}}      # optional jump (stress)

Frames are written as ``frame_NNNN.exr`` and ``frame_NNNN.png`` (atomic, through
:mod:`mi_gems.io`); a re-run skips finished frames (the simulation is deterministic and
replayed without rendering to reach the first missing frame).
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from ..errors import UserError
from .boat import Boat, BoatParams, Hull, surface_from_waves
from .hair import (FineHairs, HairSim, CurveShapeUpdater, head_sphere_scalp, load_scalp,
                   strand_radii, tessellate, write_strands)
from .particles import SolverParams, transform_points

__all__ = ["Motion", "load_declaration", "declaration_path", "Sequence", "frame_paths",
           "write_rest_curves", "prepare", "write_frame", "animate"]


def declaration_path(scene) -> Path:
    p = Path(scene)
    return p.with_name(p.stem + ".anim.json")


def load_declaration(scene, anim=None) -> dict:
    path = Path(anim) if anim else declaration_path(scene)
    if not path.is_file():
        raise UserError(f"animate: no animation declaration {path} (see mi_gems.sim.sequence)")
    try:
        decl = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise UserError(f"animate: {path}: invalid JSON ({e.msg}, line {e.lineno})") from None
    if not isinstance(decl, dict) or not isinstance(decl.get("simulations", []), list):
        raise UserError(f"animate: {path}: expected an object with a 'simulations' list")
    decl["_dir"] = str(path.parent)
    return decl


def _dataclass_from(cls, d: dict, who: str):
    names = {f.name for f in fields(cls)}
    bad = [k for k in d if k not in names]
    if bad:
        raise UserError(f"animate: {who}: unknown field(s) {bad} (accepted: {sorted(names)})")
    vals = {k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items()}
    return cls(**vals)


class Motion:
    """Rigid head motion T(t) = translate(o(t)) translate(pivot) R(t) translate(-pivot)."""

    def __init__(self, d: dict | None = None):
        d = d or {}
        self.pivot = np.asarray(d.get("pivot", [0, 0, 0]), np.float64)
        tr = d.get("translate", {})
        self.t_amp = np.asarray(tr.get("amplitude", [0, 0, 0]), np.float64)
        self.t_freq = np.asarray(tr.get("frequency", [0, 0, 0]), np.float64)
        self.t_phase = np.asarray(tr.get("phase", [0, 0, 0]), np.float64)
        ro = d.get("rotate", {})
        ax = np.asarray(ro.get("axis", [0, 0, 1]), np.float64)
        self.r_axis = ax / max(np.linalg.norm(ax), 1e-12)
        self.r_amp = math.radians(float(ro.get("amplitude_deg", 0.0)))
        self.r_freq = float(ro.get("frequency", 0.0))
        self.r_phase = float(ro.get("phase", 0.0))
        tp = d.get("teleport")
        self.tp_time = None if tp is None else float(tp["time"])
        self.tp_offset = None if tp is None else np.asarray(tp["offset"], np.float64)
        for v in (self.pivot, self.t_amp, self.t_freq, self.t_phase):
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise UserError("animate: motion vectors must be 3 finite numbers")

    def __call__(self, t: float) -> np.ndarray:
        o = self.t_amp * np.sin(2 * math.pi * self.t_freq * t + self.t_phase)
        if self.tp_time is not None and t >= self.tp_time:
            o = o + self.tp_offset
        a = self.r_amp * math.sin(2 * math.pi * self.r_freq * t + self.r_phase)
        k = self.r_axis
        K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        R = np.eye(3) + math.sin(a) * K + (1 - math.cos(a)) * (K @ K)     # Rodrigues
        M = np.eye(4)
        M[:3, :3] = R
        M[:3, 3] = o + self.pivot - R @ self.pivot
        return M


def _set_rigid(params, shape_id: str, M: np.ndarray, rest_cache: dict, compose: bool = True):
    """Move a shape rigidly by M: its ``to_world`` where exposed (M times the loaded
    transform when ``compose``, else M itself), else its mesh vertices (M x loaded)."""
    import mitsuba as mi
    key = f"{shape_id}.to_world"
    if key in params.keys():
        if compose:
            if shape_id not in rest_cache:
                rest_cache[shape_id] = np.array(params[key].matrix, np.float64).reshape(4, 4)
            M = M @ rest_cache[shape_id]
        params[key] = type(params[key])(M.tolist())
        return
    vk, nk = f"{shape_id}.vertex_positions", f"{shape_id}.vertex_normals"
    if vk not in params.keys():
        raise UserError(f"animate: scene has no shape '{shape_id}' that can be moved")
    if shape_id not in rest_cache:
        V = np.array(params[vk], np.float64).reshape(-1, 3)
        N = np.array(params[nk], np.float64).reshape(-1, 3) if nk in params.keys() else None
        rest_cache[shape_id] = (V, N)
    V, N = rest_cache[shape_id]
    params[vk] = mi.Float(np.ascontiguousarray(transform_points(M, V), np.float32).ravel())
    if N is not None and len(N):
        params[nk] = mi.Float(np.ascontiguousarray(N @ M[:3, :3].T, np.float32).ravel())


class _HairTrack:
    def __init__(self, d: dict, base_dir: str):
        self.d = d
        self.shape = d.get("shape", "hair")
        self.head = d.get("head_shape")
        sc = d.get("scalp", {"sphere": {}})
        if "file" in sc:
            f = sc["file"]
            f = f if os.path.isabs(f) else os.path.join(base_dir, f)
            self.scalp = load_scalp(f)
        else:
            self.scalp = head_sphere_scalp(**sc.get("sphere", {}))
        ctl = d.get("control", {})
        fine = d.get("fine")
        self.fine = None if fine is None else FineHairs(self.scalp, **fine)
        solver = _dataclass_from(SolverParams, d.get("solver", {}), "hair solver")
        self.motion = Motion(d.get("motion"))
        self.sim = HairSim(self.scalp, params=solver, fine=self.fine,
                           transform=self.motion(0.0), **ctl)
        tes = d.get("tessellation", {})
        self.kind = tes.get("kind", "linear")
        self.subdiv = int(tes.get("subdivisions", 1))
        self.radius = d.get("radius", [0.0012, 0.0004])
        self.updater = None
        self.rest_cache = {}

    def step(self, t: float, dt: float):
        self.sim.step(dt, self.motion(t))

    def geometry(self):
        pts, _ = tessellate(self.sim.render_strands(), self.subdiv, self.kind)
        return pts, strand_radii(pts.shape[1], *self.radius)

    def apply(self, scene, params, t):
        if self.updater is None:
            self.updater = CurveShapeUpdater(scene, self.shape, params)
        pts, r = self.geometry()
        self.updater.set(pts, r)
        if self.head:
            _set_rigid(params, self.head, self.sim.system.T, self.rest_cache)


class _ClothTrack:
    """A mesh shape of the scene simulated as cloth (its vertices replaced every frame)."""

    def __init__(self, d: dict, params):
        from .cloth import Cloth
        self.shape = d.get("shape", "fin")
        vk, fk = f"{self.shape}.vertex_positions", f"{self.shape}.faces"
        if vk not in params.keys():
            raise UserError(f"animate: cloth: scene has no mesh with id '{self.shape}'")
        V = np.array(params[vk], np.float64).reshape(-1, 3)
        F = np.array(params[fk], np.int64).reshape(-1, 3)
        wd = d.get("weights", {})
        axis = np.asarray(wd.get("axis", [0, 0, -1]), np.float64)
        axis = axis / max(np.linalg.norm(axis), 1e-12)
        h = V @ axis                              # weight ramp along an axis: 0 = skinned
        lo = float(wd.get("from", h.min()))
        hi = float(wd.get("to", h.max()))
        w = np.clip((h - lo) / max(hi - lo, 1e-12), 0.0, 1.0)
        solver = _dataclass_from(SolverParams, d.get("solver", {}), "cloth solver")
        self.motion = Motion(d.get("motion"))
        M0 = self.motion(0.0)
        # the loaded vertices are the pose at t = 0: rest (local) = M0^-1 V
        rest = transform_points(np.linalg.inv(M0), V)
        self.cloth = Cloth(rest, F, w, bending=bool(d.get("bending", True)), params=solver,
                           spheres=d.get("spheres"), transform=M0)

    def step(self, t: float, dt: float):
        self.cloth.step(dt, self.motion(t))

    def apply(self, scene, params, t):
        import mitsuba as mi
        P = self.cloth.positions()
        params[f"{self.shape}.vertex_positions"] = mi.Float(np.ascontiguousarray(P, np.float32).ravel())
        nk = f"{self.shape}.vertex_normals"
        if nk in params.keys() and len(params[nk]):
            params[nk] = mi.Float(np.ascontiguousarray(self.cloth.normals(), np.float32).ravel())


class _BoatTrack:
    def __init__(self, d: dict, scene, params, base_dir: str = "."):
        self.shape = d.get("shape", "ship")
        ocean_id = d.get("ocean", "ocean")
        ocean = None
        for s in scene.shapes():
            if s.id() == ocean_id:
                ocean = s
        if ocean is None or not hasattr(ocean, "waves"):
            raise UserError(f"animate: boat: scene has no gerstner shape with id '{ocean_id}'")
        self.time_key = f"{ocean_id}.time"
        M0 = np.array(params[f"{self.shape}.to_world"].matrix, np.float64).reshape(4, 4)
        hull = Hull.from_declaration(d.get("hull", {}), base_dir)
        pd = dict(d.get("params", {}))
        com = M0[:3, :3] @ np.asarray(pd.get("center_of_mass", (0.0, 0.0, 1.0)), float) + M0[:3, 3]
        pd.setdefault("position", [float(com[0]), float(com[1])])
        pd.setdefault("yaw_deg", math.degrees(math.atan2(M0[1, 0], M0[0, 0])))
        bp = _dataclass_from(BoatParams, pd, "boat params")
        surface = surface_from_waves(ocean.waves, getattr(ocean, "to_world_matrix", None))
        self.boat = Boat(hull, surface, bp)
        # start level at the Archimedes draught over the local sea height
        h0, _ = surface(np.array([bp.position[0]]), np.array([bp.position[1]]), 0.0)
        self.boat.z = self.boat.equilibrium_draught_z(float(h0[0]))

    def set_clock(self, t_start: float):
        self.boat.time = t_start

    def step(self, t: float, dt: float):
        self.boat.step(dt)

    def apply(self, scene, params, t):
        _set_rigid(params, self.shape, self.boat.to_world(), {}, compose=False)


@dataclass(frozen=True)
class TrackContext:
    """What a simulation track's factory receives besides its own declaration."""
    scene: object
    params: object          # mi.traverse(scene), shared by every track
    base_dir: str           # folder of the declaration (relative file names resolve here)
    decl: dict              # the whole declaration
    tracks: list = field(default_factory=list)  # the tracks declared before this one


#: simulation kind -> factory(declaration: dict, ctx: TrackContext) -> track.  A track has
#: ``step(t, dt)`` and ``apply(scene, params, t)``; optionally ``set_clock(t_start)``
#: (called once with the scene time at which settling starts).
TRACKS: dict = {}


def register_track(kind: str, factory) -> None:
    """Make ``{"type": kind, ...}`` a simulation of ``*.anim.json`` declarations."""
    TRACKS[kind] = factory


class Sequence:
    """The simulations of a scene, stepped frame by frame (deterministic)."""

    def __init__(self, scene, decl: dict, fps: float = 24.0):
        import mitsuba as mi
        if not (math.isfinite(fps) and 0 < fps <= 1000):
            raise UserError(f"animate: --fps {fps} is out of range (0, 1000]")
        self.scene = scene
        self.params = mi.traverse(scene)
        self.fps = float(fps)
        self.substeps = int(decl.get("substeps", 1))
        if not 1 <= self.substeps <= 1000:
            raise UserError("animate: substeps must be in [1, 1000]")
        self.settle = float(decl.get("settle", 0.0))
        self.time_offset = float(decl.get("time_offset", 0.0))
        self.time_params = list(decl.get("time_params", []))
        for k in self.time_params:
            if k not in self.params.keys():
                raise UserError(f"animate: time parameter '{k}' is not in the scene")
        self.tracks = []
        ctx = TrackContext(scene=scene, params=self.params, base_dir=decl.get("_dir", "."), decl=decl,
                           tracks=self.tracks)
        for i, s in enumerate(decl.get("simulations", [])):
            kind = s.get("type")
            factory = TRACKS.get(kind)
            if factory is None:
                raise UserError(f"animate: simulation {i}: unknown type {kind!r} "
                                f"({', '.join(sorted(TRACKS))})")
            try:
                self.tracks.append(factory(s, ctx))
            except (ValueError, TypeError, KeyError) as e:
                raise UserError(f"animate: simulation {i} ({kind}): {e}") from None
        self.frame = -1
        n_settle = int(math.ceil(self.settle * self.fps * self.substeps)) if self.settle > 0 else 0
        t_start = self.time_offset - n_settle / (self.fps * self.substeps)
        for tr in self.tracks:          # clocked simulations reach the scene time at frame 0
            if hasattr(tr, "set_clock"):
                tr.set_clock(t_start)
        self._settle(n_settle)

    def _settle(self, n: int):
        dt = 1.0 / (self.fps * self.substeps)
        for _ in range(n):
            for tr in self.tracks:
                tr.step(0.0, dt)

    def time_of(self, frame: int) -> float:
        return self.time_offset + frame / self.fps

    def advance_to(self, frame: int):
        """Step every simulation up to ``frame`` (frames are only ever advanced)."""
        if frame < self.frame:
            raise ValueError("sequence: frames can only advance")
        dt = 1.0 / (self.fps * self.substeps)
        while self.frame < frame:
            if self.frame >= 0:
                t0 = self.time_of(self.frame)
                for k in range(1, self.substeps + 1):
                    for tr in self.tracks:
                        tr.step(t0 + k * dt - self.time_offset, dt)
            self.frame += 1

    def apply(self):
        """Push the current state into the scene (one params.update())."""
        import mitsuba as mi
        t = self.time_of(self.frame)
        for k in self.time_params:
            self.params[k] = type(self.params[k])(t) if not isinstance(self.params[k], float) else t
        for tr in self.tracks:
            tr.apply(self.scene, self.params, t)
        self.params.update()


register_track("hair", lambda d, ctx: _HairTrack(d, ctx.base_dir))
register_track("boat", lambda d, ctx: _BoatTrack(d, ctx.scene, ctx.params, ctx.base_dir))
register_track("cloth", lambda d, ctx: _ClothTrack(d, ctx.params))


def frame_paths(out_dir, frame: int) -> tuple[str, str]:
    base = os.path.join(os.fspath(out_dir), f"frame_{frame:04d}")
    return base + ".exr", base + ".png"


def write_rest_curves(decl: dict, path, which: int = 0, settle: bool = True, fps: float = 24.0) -> str:
    """Write the curve file of hair simulation ``which`` of a declaration: what the
    scene's curve shape must load (same strands, same tessellation).  ``settle``: the
    pose after the declaration's settling time at the frame-0 head position (what the
    scene shows when it is rendered without ``animate``), else the straight rest pose."""
    hairs = [s for s in decl.get("simulations", []) if s.get("type") == "hair"]
    if not hairs:
        raise UserError("animate: the declaration has no hair simulation")
    tr = _HairTrack(hairs[which], decl.get("_dir", "."))
    if settle:
        sub = int(decl.get("substeps", 1))
        dt = 1.0 / (fps * sub)
        for _ in range(int(math.ceil(float(decl.get("settle", 0.0)) * fps * sub))):
            tr.step(0.0, dt)
    pts, r = tr.geometry()
    return write_strands(path, pts, r)


def _check_manifest(out_dir, scene, decl, fps, spp, size, params):
    """Frames in ``out_dir`` belong to one animation: refuse to mix settings on resume."""
    import hashlib
    from ..io import atomic_path
    d = {k: v for k, v in decl.items() if k != "_dir"}
    key = {"scene": os.path.abspath(str(scene)),
           "scene_sha256": hashlib.sha256(Path(scene).read_bytes()).hexdigest(),
           "declaration_sha256": hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest(),
           "fps": float(fps), "spp": spp, "size": list(size) if size else None,
           "params": {k: str(v) for k, v in sorted((params or {}).items())}}
    f = os.path.join(os.fspath(out_dir), "animate.json")
    if os.path.isfile(f):
        try:
            old = json.loads(Path(f).read_text())
        except (OSError, json.JSONDecodeError):
            old = None
        if old is not None and old != key:
            diff = sorted(k for k in key if old.get(k) != key[k])
            raise UserError(f"animate: {out_dir} holds frames of a different animation "
                            f"({', '.join(diff)} changed): use another --out or empty it")
        if old == key:
            return
    with atomic_path(f) as tmp:
        Path(tmp).write_text(json.dumps(key, indent=1))


def prepare(scene_file, frames: int, fps: float, out_dir, anim=None, spp=None, size=None,
            params: dict | None = None):
    """What ``animate`` (serial or on Dask, :mod:`mi_gems.dist`) needs before rendering:
    (scene path, :class:`Sequence` on the loaded scene or None when nothing is left, frames
    still to render, scene overrides, stats).  Checks the manifest of ``out_dir`` and
    writes the rest pose of every hair simulation beside it."""
    from ..paths import scene_path
    from ..render import load_scene
    if not (1 <= int(frames) <= 10 ** 6):
        raise UserError(f"animate: --frames {frames} must be in [1, 1000000]")
    path = scene_path(scene_file)
    decl = load_declaration(path, anim)
    os.makedirs(out_dir, exist_ok=True)
    _check_manifest(out_dir, path, decl, fps, spp, size, params)
    todo = [f for f in range(frames) if not all(os.path.isfile(p) for p in frame_paths(out_dir, f))]
    stats = {"frames": int(frames), "rendered": 0, "skipped": int(frames) - len(todo)}
    overrides = dict(params or {})
    if todo:
        # the curve shape must hold exactly the declared strands: write the rest pose beside
        # the output and load the scene with it (a parameter the scene declares)
        for i, s in enumerate([s for s in decl["simulations"] if s.get("type") == "hair"]):
            key = s.get("file_param")
            if key:
                f = os.path.join(os.fspath(out_dir), f".rest_{i}.txt")
                write_rest_curves(decl, f, i, settle=False)
                overrides[key] = os.path.abspath(f)
    if not todo:
        return path, None, todo, overrides, stats
    scene = load_scene(str(path), size=size, spp=spp, **overrides)
    return path, Sequence(scene, decl, fps), todo, overrides, stats


def write_frame(out_dir, frame: int, img) -> None:
    """``frame_NNNN.exr`` and ``.png`` of a rendered frame (atomic)."""
    from ..io import write_exr, write_png
    exr, png = frame_paths(out_dir, frame)
    write_exr(exr, img[..., :3] if img.shape[-1] >= 3 else img)
    write_png(png, img[..., :3] if img.shape[-1] >= 3 else img)


def animate(scene_file, frames: int, fps: float, out_dir, anim=None, spp=None, size=None,
            progress: bool = True, params: dict | None = None, log=None) -> dict:
    """Render ``frames`` frames of a scene's declared animation into ``out_dir``.

    Returns {"rendered": n, "skipped": m, "frames": frames}.
    """
    from ..render import render
    _, seq, todo, _, stats = prepare(scene_file, frames, fps, out_dir, anim, spp, size, params)
    if not todo:
        return stats
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(todo), unit="frame", desc="animate")
    try:
        for f in todo:
            seq.advance_to(f)
            seq.apply()
            write_frame(out_dir, f, render(seq.scene, spp=spp, seed=f))
            stats["rendered"] += 1
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    return stats
