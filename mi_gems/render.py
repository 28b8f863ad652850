"""Scene loading and rendering helpers shared by the CLI, the harness and the tests."""
from __future__ import annotations

import contextlib
import os
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from .paths import scene_path

__all__ = ["load_scene", "render", "KernelStats", "kernel_stats", "Timer", "scene_size",
           "scene_parameters", "register_scene_hook"]


def _xml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (tuple, list)):
        return " ".join(str(x) for x in v)
    return str(v)


_PARAM_REF = re.compile(r"\$([A-Za-z_][A-Za-z0-9_]*)")
_INCLUDE = re.compile(r"<include\s[^>]*filename=\"([^\"$]+)\"")
#: film properties that a new size makes meaningless (the whole film is rendered)
_CROP = ("crop_offset_x", "crop_offset_y", "crop_width", "crop_height")

#: name -> fn(scene), run on every scene load_scene returns (e.g. the phone-wire ropes of
#: mi_gems.ship.phonewire are clamped to the loaded camera); register_scene_hook adds one
SCENE_HOOKS: dict = {}


def register_scene_hook(name: str, fn) -> None:
    """Run ``fn(scene)`` on every scene :func:`load_scene` loads (idempotent per name)."""
    SCENE_HOOKS[name] = fn


def _hooked(scene):
    for fn in SCENE_HOOKS.values():
        fn(scene)
    return scene


def scene_parameters(path) -> set:
    """The ``$name`` parameters a scene file (and the files it includes) refers to."""
    names: set = set()
    seen: set = set()

    def visit(p: Path):
        if p in seen or not p.is_file():
            return
        seen.add(p)
        text = p.read_text(errors="replace")
        names.update(_PARAM_REF.findall(text))
        for inc in _INCLUDE.findall(text):
            visit((p.parent / inc).resolve())
    visit(Path(path).resolve())
    return names


def _set_integer(el, name: str, value: int):
    import xml.etree.ElementTree as ET
    for child in el:
        if child.get("name") == name:
            child.tag, child.attrib = "integer", {"name": name, "value": str(int(value))}
            return
    ET.SubElement(el, "integer", name=name, value=str(int(value)))


def _child(el, tag: str, default_type: str):
    import xml.etree.ElementTree as ET
    c = el.find(tag)
    if c is None:
        c = ET.SubElement(el, tag, type=default_type)
    return c


def _xml_sized(path: Path, size, spp) -> str | None:
    """The scene's XML with every sensor's film set to ``size`` and its sampler to ``spp``
    (inserted where the scene relies on the defaults), or None when the file has no
    sensor of its own (it may include one) or does not parse (Mitsuba then reports it)."""
    import xml.etree.ElementTree as ET
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError):
        return None
    sensors = list(root.iter("sensor"))
    if not sensors:
        return None
    for sensor in sensors:
        if size is not None:
            film = _child(sensor, "film", "hdrfilm")
            for c in [c for c in film if c.get("name") in _CROP]:
                film.remove(c)
            _set_integer(film, "width", size[0])
            _set_integer(film, "height", size[1])
        if spp is not None:
            _set_integer(_child(sensor, "sampler", "independent"), "sample_count", spp)
    return ET.tostring(root, encoding="unicode")


def _resize_loaded(scene, size, spp):
    """Set the film size and sample count of every sensor of a loaded scene (for scenes
    whose sensors are in included files); plugins that read the film size while loading
    saw the old one."""
    import mitsuba as mi
    for sensor in scene.sensors():
        if spp is not None:
            sensor.sampler().set_sample_count(int(spp))
        if size is not None:
            params = mi.traverse(sensor)
            if "film.size" in params:
                params["film.size"] = mi.ScalarVector2u(int(size[0]), int(size[1]))
                params["film.crop_size"] = mi.ScalarVector2u(int(size[0]), int(size[1]))
                params["film.crop_offset"] = mi.ScalarPoint2u(0, 0)
                params.update()


def _is_sensor(d) -> bool:
    import mitsuba as mi
    t = d.get("type") if isinstance(d, dict) else None
    if not isinstance(t, str):
        return False
    from .registry import PLUGINS
    if t in PLUGINS:
        return PLUGINS[t]["kind"] == "sensor"
    return mi.PluginManager.instance().plugin_type(t) == mi.ObjectType.Sensor


def _dict_sized(d: dict, size, spp) -> tuple[dict, bool]:
    """A copy of a ``mi.load_dict`` dict with every sensor's film and sampler set (the
    caller's dicts are not modified); and whether a sensor was found."""
    found = False

    def walk(x):
        nonlocal found
        if not isinstance(x, dict):
            return x
        y = {k: walk(v) for k, v in x.items()}
        if _is_sensor(y):
            found = True
            if size is not None:
                film = dict(y.get("film") or {"type": "hdrfilm"})
                for k in _CROP:
                    film.pop(k, None)
                film["width"], film["height"] = int(size[0]), int(size[1])
                y["film"] = film
            if spp is not None:
                sampler = dict(y.get("sampler") or {"type": "independent"})
                sampler["sample_count"] = int(spp)
                y["sampler"] = sampler
        return y
    return walk(d), found


def load_scene(scene, size: tuple[int, int] | None = None, spp: int | None = None, **params):
    """Load a scene: an XML file (name in scenes_xml/ or path) with ``<default>`` overrides
    (``params``: every name must be one the scene uses, as with ``mitsuba -D``), a dict for
    ``mi.load_dict``, or a callable returning such a dict.

    ``size=(width, height)`` and ``spp`` work on any scene.  Where the scene uses
    ``$width``/``$height`` (``$spp``) they are passed as those parameters -- every bundled
    scene does, so plugins that derive something from them see them; otherwise every
    sensor's film size (its crop window dropped) and its sampler's sample count are set
    to them in the XML (or dict) before it is loaded, whatever the scene declares.
    """
    import mitsuba as mi
    if callable(scene) and not isinstance(scene, (str, os.PathLike)):
        scene = scene()
    if isinstance(scene, dict):
        if size is None and spp is None:
            return _hooked(mi.load_dict(scene))
        d, found = _dict_sized(scene, size, spp)
        loaded = mi.load_dict(d)
        if not found:
            _resize_loaded(loaded, size, spp)
        return _hooked(loaded)
    path = scene_path(scene)
    kw = {k: _xml_value(v) for k, v in params.items()}
    rest_size, rest_spp = size, spp
    if size is not None or spp is not None:
        used = scene_parameters(path)
        if size is not None and {"width", "height"} <= used:
            kw["width"], kw["height"] = str(int(size[0])), str(int(size[1]))
            rest_size = None
        if spp is not None and "spp" in used:
            kw["spp"] = str(int(spp))
            rest_spp = None
    if rest_size is None and rest_spp is None:
        return _hooked(mi.load_file(str(path), **kw))
    text = _xml_sized(path, rest_size, rest_spp)
    if text is None:
        loaded = mi.load_file(str(path), **kw)
        _resize_loaded(loaded, rest_size, rest_spp)
        return _hooked(loaded)
    old = mi.file_resolver()                  # relative paths resolve beside the scene
    fr = mi.FileResolver(old)
    fr.prepend(str(path.parent))
    mi.set_file_resolver(fr)
    loaded = None
    try:
        loaded = mi.load_string(text, **kw)
    except Exception:
        pass                                  # report the error where it is, in the file
    finally:
        mi.set_file_resolver(old)
    if loaded is not None:
        return _hooked(loaded)
    mi.load_file(str(path), **kw)             # raises with the file's name and line
    raise RuntimeError(f"{path}: the scene loads, but not with its film set to "
                       f"{rest_size} and {rest_spp} spp")


def scene_size(scene) -> tuple[int, int]:
    film = scene.sensors()[0].film()
    s = film.crop_size()
    return int(s[0]), int(s[1])


def render(scene, spp: int | None = None, seed: int = 0, sensor: int = 0,
           integrator=None) -> np.ndarray:
    """Render and return an HxWxC float32 numpy array (waits for the kernels)."""
    import mitsuba as mi
    import drjit as dr
    img = mi.render(scene, spp=spp or 0, seed=seed, sensor=sensor, integrator=integrator)
    out = np.array(img, dtype=np.float32)
    dr.sync_thread()
    return out


@dataclass
class KernelStats:
    """What Dr.Jit did inside a ``with kernel_stats() as ks:`` block."""
    launched: int = 0
    compiled: int = 0           # kernels not found in the in-memory cache (new code)
    from_disk: int = 0          # of those, loaded from the on-disk cache
    compile_ms: float = 0.0     # code generation + backend compilation (all launched kernels)
    new_compile_ms: float = 0.0  # the same, of the compiled (or disk-loaded) kernels only
    codegen_ms: float = 0.0     # IR -> LLVM of every launched kernel (paid even for disk-cache hits)
    backend_ms: float = 0.0     # backend compilation of every launched kernel
    max_ops: int = 0            # IR operations of the largest kernel (the megakernel)
    hashes: set = field(default_factory=set)
    launch_hashes: list = field(default_factory=list)   # every launch's hash, in order

    def as_dict(self) -> dict:
        return {"launched": self.launched, "compiled": self.compiled,
                "from_disk": self.from_disk, "compile_ms": round(self.compile_ms, 3)}


@contextlib.contextmanager
def kernel_stats():
    """Collect Dr.Jit kernel statistics (launches, compilations, compile time)."""
    import drjit as dr
    was = dr.flag(dr.JitFlag.KernelHistory)
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    dr.kernel_history_clear()
    ks = KernelStats()
    try:
        yield ks
    finally:
        dr.sync_thread()
        for k in dr.kernel_history():
            if str(k.get("type")) != "KernelType.JIT":
                continue
            ks.launched += 1
            ks.hashes.add(k.get("hash"))
            ks.launch_hashes.append(str(k.get("hash")))
            codegen, backend = float(k.get("codegen_time", 0.0)), float(k.get("backend_time", 0.0))
            ks.codegen_ms += codegen
            ks.backend_ms += backend
            ks.max_ops = max(ks.max_ops, int(k.get("operation_count", 0)))
            ks.compile_ms += codegen + backend
            if not k.get("cache_hit", 1) or k.get("cache_disk", 0):
                ks.compiled += 1
                ks.from_disk += int(bool(k.get("cache_disk", 0)))
                ks.new_compile_ms += codegen + backend
        dr.set_flag(dr.JitFlag.KernelHistory, was)


class Timer:
    """``with Timer() as t: ...; t.s`` wall seconds (waits for Dr.Jit at exit)."""

    def __enter__(self):
        self.t0 = time.perf_counter()
        return self

    def __exit__(self, *exc):
        try:
            import drjit as dr
            dr.sync_thread()
        except Exception:
            pass
        self.s = time.perf_counter() - self.t0
        return False


def timed(fn: Callable, repeats: int = 1):
    """Run ``fn`` once to warm up (compile), then ``repeats`` times.

    Returns (result, warm seconds (median), first-run seconds, KernelStats of the first run).
    """
    with kernel_stats() as ks, Timer() as t_first:
        result = fn()
    times = []
    for _ in range(max(1, repeats)):
        with Timer() as t:
            result = fn()
        times.append(t.s)
    return result, float(np.median(times)), t_first.s, ks
