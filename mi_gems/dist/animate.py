"""``mi-gems animate --workers K``: simulations stepped in the client, frames rendered on
Dask workers (see :mod:`mi_gems.dist`).

Per-frame geometry
------------------
:class:`GeometryRecorder` watches the sequence's scene parameters (``mi.traverse`` of the
scene, shared by every track): every key a track sets is recorded, and after each frame's
``Sequence.apply()`` the current value of every key set so far is written to
``OUT/geometry/frame_NNNN.npz`` (atomic).  A worker sets those values on its own copy of
the scene (:func:`apply_geometry`) and renders the frame with its seed.  A track that
changes the scene other than through these parameters would not be seen: Dask
rendering is refused for kinds not in :data:`PARAMS_ONLY_KINDS` (``ship_rig`` keeps its
phone wires' true points and view in the BSDF object) unless the track class sets
``params_only = True``.
"""
from __future__ import annotations

import os
import time

import numpy as np

from ..errors import UserError
from ..io import atomic_path

__all__ = ["GeometryRecorder", "apply_geometry", "geometry_path", "render_frame", "animate"]

#: simulation kinds whose tracks change the scene only through its parameters (what the
#: geometry files carry); a track class may also say so with ``params_only = True``
PARAMS_ONLY_KINDS = {"hair", "boat", "cloth", "skinning"}

_TRANSFORM = "T:"          # npz name prefix of a transform (its 4x4 matrix)
_SCALAR = "S:"             # ... of a Python scalar


def geometry_path(out_dir, frame: int) -> str:
    return os.path.join(os.fspath(out_dir), "geometry", f"frame_{frame:04d}.npz")


class GeometryRecorder:
    """Records the keys set on a ``mi.SceneParameters`` (through its ``set_dirty``, which
    every write and every in-place change detected by ``update()`` goes through)."""

    def __init__(self, params):
        self.params = params
        self.keys: list[str] = []
        orig = params.set_dirty

        def set_dirty(key):
            if key not in self.keys:
                self.keys.append(key)
            return orig(key)
        params.set_dirty = set_dirty

    def arrays(self) -> dict:
        out = {}
        for k in self.keys:
            v = self.params[k]
            if hasattr(v, "matrix"):
                out[_TRANSFORM + k] = np.array(v.matrix, np.float32).reshape(4, 4)
            elif isinstance(v, (bool, int, float)):
                out[_SCALAR + k] = np.array(v)
            else:
                out[k] = np.array(v)
        return out

    def write(self, path) -> int:
        """Write the recorded parameters' current values; returns the file's size."""
        os.makedirs(os.path.dirname(os.fspath(path)), exist_ok=True)
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, **self.arrays())
        return os.path.getsize(path)


def apply_geometry(params, path) -> None:
    """Set the parameters of a geometry file on a scene (``params = mi.traverse(scene)``)."""
    with np.load(path) as z:
        for name in z.files:
            a = z[name]
            if name.startswith(_TRANSFORM):
                k = name[len(_TRANSFORM):]
                params[k] = type(params[k])(a.astype(np.float64).tolist())
            elif name.startswith(_SCALAR):
                k = name[len(_SCALAR):]
                params[k] = type(params[k])(a.item())
            else:
                params[name] = type(params[name])(a)
    params.update()


_SCENES: dict = {}            # per worker: the loaded scene of a job, and its parameters


def _scene(job: dict):
    import mitsuba as mi
    from ..render import load_scene
    key = (job["scene"], job["size"], job["spp"], tuple(sorted(job["overrides"].items())),
           mi.variant())
    if key not in _SCENES:
        _SCENES.clear()
        scene = load_scene(job["scene"], size=job["size"], spp=job["spp"], **job["overrides"])
        _SCENES[key] = (scene, mi.traverse(scene))
    return _SCENES[key]


def render_frame(job: dict, frame: int, geometry: str, variant: str) -> dict:
    """Task: render one frame from its geometry file and write it (EXR + PNG)."""
    from .cluster import ensure_runtime
    ensure_runtime(variant)
    from ..render import kernel_stats, render
    from ..sim.sequence import frame_paths, write_frame
    t0 = time.perf_counter()
    scene, params = _scene(job)
    t1 = time.perf_counter()
    with kernel_stats() as ks:
        apply_geometry(params, geometry)
        img = render(scene, spp=job["spp"], seed=frame)
    write_frame(job["out"], frame, img)
    t2 = time.perf_counter()
    return {"frame": frame, "load_s": t1 - t0, "render_s": t2 - t1, "pid": os.getpid(),
            "kernels_compiled": ks.compiled, "compile_ms": ks.compile_ms,
            "geometry_bytes": os.path.getsize(geometry),
            "frame_bytes": sum(os.path.getsize(p) for p in frame_paths(job["out"], frame))}


def animate(scene_file, frames: int, fps: float, out_dir, anim=None, spp=None, size=None,
            progress: bool = True, params: dict | None = None, workers: int = 2,
            scheduler: str | None = None, threads: int | None = None, client=None) -> dict:
    """:func:`mi_gems.sim.sequence.animate` on Dask: the same frames, rendered by workers.

    Returns the serial statistics plus ``"tasks"`` (each frame's worker process, load and
    render time, geometry and frame bytes) and ``"simulate_s"`` (stepping in the client)."""
    import mitsuba as mi
    from ..sim.sequence import load_declaration, prepare
    from .cluster import Tracker, connect
    path, seq, todo, overrides, stats = prepare(scene_file, frames, fps, out_dir, anim,
                                                spp, size, params)
    if not todo:
        return stats
    for d, tr in zip(load_declaration(path, anim).get("simulations", []), seq.tracks):
        if d.get("type") not in PARAMS_ONLY_KINDS and not getattr(tr, "params_only", False):
            raise UserError(f"animate --workers: simulation kind {d.get('type')!r} changes "
                            f"the scene outside its parameters (not carried to the workers); "
                            f"render this scene without --workers")
    rec = GeometryRecorder(seq.params)
    job = {"scene": str(path), "size": tuple(size) if size else None, "spp": spp,
           "overrides": overrides, "out": os.path.abspath(os.fspath(out_dir))}
    variant = mi.variant()
    stats["tasks"], stats["simulate_s"] = [], 0.0

    def done(frame, info):
        stats["rendered"] += 1
        stats["tasks"].append(info)

    with connect(workers, scheduler, variant=variant, threads=threads, client=client) as c:
        tr = Tracker(len(todo), "animate", "frame", progress)
        try:
            for f in todo:
                t0 = time.perf_counter()
                seq.advance_to(f)
                seq.apply()
                g = geometry_path(out_dir, f)
                rec.write(g)
                stats["simulate_s"] += time.perf_counter() - t0
                fut = c.submit(render_frame, job, f, os.path.abspath(g), variant,
                               key=f"mi-gems-frame-{f:06d}-{os.urandom(4).hex()}")
                tr.add(fut, f"frame {f}")
                tr.poll(done)
        finally:
            tr.finish(done)
    if tr.failures:
        bad = [lab for lab, _ in tr.failures]
        raise UserError(f"animate: {len(bad)} frame(s) failed ({', '.join(bad[:10])}"
                        f"{', ...' if len(bad) > 10 else ''}); a re-run renders only those")
    stats["tasks"].sort(key=lambda d: d["frame"])
    return stats
