"""The ``mi-gems`` command: info, render, validate, bench (and topic extensions).

Bad input ends with exit status 1 and one line on stderr (``mi-gems: ...``), never a
traceback: a missing file, malformed XML, an unknown plugin, a bad mi_gems parameter, an
unwritable output path.  ``MI_GEMS_DEBUG=1`` shows the traceback as well.

Every command that renders takes the same options, defined once here: the scene options
(:func:`add_scene_options`: ``--spp``, ``--size WxH``, ``-D NAME=VALUE``, read back by
:func:`scene_options`) and the runtime options (:func:`add_runtime_options`:
``--variant``, ``--threads``, applied by :func:`setup_runtime`).  Topic packages add
commands in ``mi_gems/<topic>/cli.py`` (``add_commands(subparsers)``), found by
:func:`extension_modules`; one that fails to load stops the command with its name.
"""
from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys
import time
from pathlib import Path


class CLIError(Exception):
    pass


# ----------------------------------------------------------------------------------------
def parse_defines(items) -> dict:
    """``-D name=value`` options (render, animate) as {name: value}."""
    out = {}
    for it in items or []:
        k, sep, v = it.partition("=")
        if not sep or not k.strip():
            raise CLIError(f"-D expects name=value, got {it!r}")
        out[k.strip()] = v.strip()
    return out


def _parse_size(s):
    if s is None:
        return None
    try:
        w, h = s.lower().split("x")
        w, h = int(w), int(h)
        if w <= 0 or h <= 0:
            raise ValueError
        return w, h
    except ValueError:
        raise CLIError(f"--size expects WxH with positive integers, got {s!r}") from None


def add_scene_options(sp) -> None:
    """``--spp``, ``--size`` and ``-D``: the scene options of every rendering command."""
    sp.add_argument("--spp", type=int, metavar="N",
                    help="samples per pixel, on any scene (sets every sensor's sampler)")
    sp.add_argument("--size", metavar="WxH",
                    help="image size, on any scene (sets every sensor's film; a crop window "
                         "is dropped)")
    sp.add_argument("-D", dest="define", action="append", metavar="NAME=VALUE",
                    help="set the scene parameter $NAME (repeatable; a name the scene does not "
                         "use is an error); -D spp=N is --spp N")


def scene_options(args) -> tuple:
    """(size or None, spp or None, {name: value}) from the scene options, checked."""
    defines = parse_defines(getattr(args, "define", None))
    spp = getattr(args, "spp", None)
    if "spp" in defines:            # -D spp=N is the same as --spp N (the flag wins)
        spp_d = defines.pop("spp")
        if spp is None:
            try:
                spp = int(spp_d)
            except ValueError:
                raise CLIError(f"-D spp expects an integer, got {spp_d!r}") from None
    if spp is not None and spp < 1:
        raise CLIError("--spp must be >= 1")
    return _parse_size(getattr(args, "size", None)), spp, defines


def add_runtime_options(sp) -> None:
    """``--variant`` and ``--threads``: every command that runs Mitsuba."""
    sp.add_argument("--variant", help="Mitsuba variant (default: $MI_GEMS_VARIANT or llvm_ad_rgb)")
    sp.add_argument("--threads", type=int, help="number of Dr.Jit worker threads")


def _check_writable(path: str):
    folder = os.path.dirname(os.path.abspath(path)) or "."
    if not os.path.isdir(folder):
        raise CLIError(f"cannot write {path}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise CLIError(f"cannot write {path}: folder {folder} is not writable")


def setup_runtime(args):
    """Apply ``--variant`` and ``--threads``."""
    import mi_gems
    import drjit as dr
    if getattr(args, "variant", None):
        mi_gems.set_variant(args.variant)
    if getattr(args, "threads", None):
        if args.threads < 1:
            raise CLIError("--threads must be >= 1")
        dr.set_thread_count(args.threads)


# ----------------------------------------------------------------------------------------
def cmd_info(args) -> int:
    import mitsuba as mi
    import drjit as dr
    import mi_gems
    from mi_gems import registry
    setup_runtime(args)
    if args.plugin:
        from mi_gems.plugindoc import format_doc, plugin_doc
        if args.plugin not in registry.PLUGINS:
            raise CLIError(f"info: no mi_gems plugin {args.plugin!r}; registered: "
                           f"{', '.join(sorted(registry.PLUGINS)) or 'none'}")
        print(format_doc(plugin_doc(args.plugin)))
        return 0
    print(f"mi_gems      {mi_gems.__version__}")
    print(f"Mitsuba      {mi.__version__}")
    print(f"Dr.Jit       {dr.__version__}")
    print(f"variant      {mi.variant()}")
    print(f"libLLVM      {mi_gems.LLVM_VERSION} at {mi_gems.LLVM_PATH}")
    print(f"threads      {dr.thread_count()}")
    print("plugins (mi-gems info PLUGIN: parameters and examples):")
    for name, info in sorted(registry.PLUGINS.items()):
        mod = info["module"].rsplit(".", 1)[-1]
        note = "" if info["supported"] else "  (variant not supported)"
        print(f"  {info['kind']:<11} {name:<18} plugins/{mod}.py{note}")
    for mod, err in registry.FAILED.items():
        print(f"  FAILED      {mod}: {err}")
    return 0 if not registry.FAILED else 1


def cmd_render(args) -> int:
    import numpy as np
    import drjit as dr
    from mi_gems import io as mio
    from mi_gems.paths import scene_path
    from mi_gems.render import kernel_stats, load_scene
    import mitsuba as mi
    setup_runtime(args)
    try:
        path = scene_path(args.scene)
    except FileNotFoundError as e:
        raise CLIError(str(e)) from None
    out = args.output or os.path.splitext(os.path.basename(str(path)))[0] + ".exr"
    if not out.lower().endswith(".exr"):
        raise CLIError(f"output must end in .exr, got {out!r}")
    _check_writable(out)
    size, spp, defines = scene_options(args)
    t0 = time.perf_counter()
    scene = load_scene(str(path), size=size, spp=spp, **defines)
    load_s = time.perf_counter() - t0
    sensor = scene.sensors()[0]
    spp = spp or sensor.sampler().sample_count()
    integrator = scene.integrator()
    # mi_gems integrators post-process the whole image (non-linear): render them in one pass
    single = type(integrator).__module__.startswith("mi_gems.") or args.passes == 1
    passes = 1 if single else max(1, min(args.passes, spp))
    per = [spp // passes + (1 if i < spp % passes else 0) for i in range(passes)]
    acc = None
    try:
        from tqdm import tqdm
        bar = tqdm(total=spp, unit="spp", desc="render", disable=args.quiet or not sys.stderr.isatty())
    except ImportError:  # pragma: no cover
        bar = None
    t1 = time.perf_counter()
    with kernel_stats() as ks:
        for i, n in enumerate(per):
            img = mi.render(scene, spp=n, seed=args.seed + i)
            a = np.array(img, dtype=np.float64) * n
            acc = a if acc is None else acc + a
            if bar is not None:
                bar.update(n)
    if bar is not None:
        bar.close()
    render_s = time.perf_counter() - t1
    image = (acc / spp).astype(np.float32)
    bad = int(np.count_nonzero(~np.isfinite(image)))
    mio.write_exr(out, image, half=args.half)
    png = os.path.splitext(out)[0] + ".png"
    mio.write_png(png, image)
    if not args.quiet:
        h, w = image.shape[:2]
        print(f"wrote {out} ({w}x{h}, {spp} spp, {'half' if args.half else 'float'}) and {png}")
        print(f"time: total {load_s + render_s:.3f} s = load {load_s:.3f} s + render "
              f"{render_s:.3f} s; kernel compilation {ks.compile_ms / 1000:.3f} s "
              f"({ks.compiled} kernel(s) compiled or loaded, {ks.launched} launched)")
        if bad:
            print(f"warning: {bad} non-finite pixel values in the image", file=sys.stderr)
    return 0


def cmd_validate(args) -> int:
    from mi_gems.validate import run_cases, summary_table
    setup_runtime(args)
    from mi_gems import dist
    log = (lambda *a: None) if args.quiet else (lambda *a: print(*a, flush=True))
    if dist.wanted(args):
        from mi_gems.dist.validate import run_cases as run_cases_dask
        res = run_cases_dask(args.case or None, quick=args.quick, out=args.out, log=log,
                             workers=args.workers, scheduler=args.scheduler,
                             threads=args.threads, progress=not args.quiet)
    else:
        res = run_cases(args.case or None, quick=args.quick, out=args.out, log=log)
    print(summary_table(res))
    print(f"report: {os.path.abspath(os.path.join(args.out, 'report.html'))}")
    return 1 if res["errors"] else 0


def cmd_bench(args) -> int:
    from mi_gems import bench
    setup_runtime(args)
    res = bench.run(args.names or None, quick=args.quick, out=args.out)
    print(f"benchmarks: {os.path.abspath(args.out)}")
    for name, err in res["errors"].items():
        print(f"ERROR {name}: {err}", file=sys.stderr)
    return 1 if res["errors"] else 0


# ----------------------------------------------------------------------------------------
def extension_modules() -> list[str]:
    """``mi_gems.<topic>.cli`` for every subpackage of mi_gems that has a ``cli.py``
    (found on disk, nothing imported)."""
    import mi_gems
    out = []
    for root in mi_gems.__path__:
        for m in pkgutil.iter_modules([root]):
            if m.ispkg and any(c.name == "cli" for c in pkgutil.iter_modules([str(Path(root) / m.name)])):
                out.append(f"mi_gems.{m.name}.cli")
    return sorted(set(out))


def _add_extensions(sub) -> None:
    for modname in extension_modules():
        before = dict(sub.choices)
        try:
            mod = importlib.import_module(modname)
            mod.add_commands(sub)
        except Exception as e:
            from mi_gems.errors import one_line
            raise CLIError(f"command-line extension {modname} is broken: "
                           f"{type(e).__name__}: {one_line(e)}") from e
        clash = [n for n, p in before.items() if sub.choices.get(n) is not p]
        if clash:
            raise CLIError(f"command-line extension {modname} redefines the command(s) "
                           f"{', '.join(clash)}")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="mi-gems", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    s = sub.add_parser("info", help="versions, variant, libLLVM, threads, registered plugins; "
                                    "with PLUGIN: its parameters and examples")
    s.add_argument("plugin", nargs="?", metavar="PLUGIN",
                   help="a plugin name: print its parameter table and its XML / Python examples")
    add_runtime_options(s)
    s.set_defaults(func=cmd_info)

    s = sub.add_parser("render", help="render a scene to EXR (+ sRGB PNG preview)")
    s.add_argument("scene", help="scene XML (a path, or a name in scenes_xml/)")
    s.add_argument("-o", "--output", help="output .exr (default: <scene>.exr here)")
    add_scene_options(s)
    s.add_argument("--half", action="store_true", help="write half-float EXR")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--passes", type=int, default=8, help="render in this many passes (progress)")
    s.add_argument("-q", "--quiet", action="store_true")
    add_runtime_options(s)
    s.set_defaults(func=cmd_render)

    s = sub.add_parser("validate", help="run validation cases: error against time")
    s.add_argument("--quick", action="store_true", help="small sizes: a few minutes on 2 cores")
    s.add_argument("--case", action="append", metavar="NAME", help="run only this case (repeatable)")
    s.add_argument("--out", default="report", help="report folder (default: report)")
    s.add_argument("-q", "--quiet", action="store_true")
    add_runtime_options(s)
    from mi_gems import dist
    dist.add_options(s)                  # --workers, --scheduler (Dask)
    s.set_defaults(func=cmd_validate)

    s = sub.add_parser("bench", help="benchmarks against the anchors, in one process")
    s.add_argument("names", nargs="*", metavar="NAME")
    s.add_argument("--quick", action="store_true")
    s.add_argument("--out", default="report/bench.json")
    add_runtime_options(s)
    s.set_defaults(func=cmd_bench)

    _add_extensions(sub)
    return p


def main(argv=None) -> int:
    debug = bool(os.environ.get("MI_GEMS_DEBUG"))
    try:
        import mi_gems  # noqa: F401  (libLLVM discovery may fail here: one line, not a trace)
    except ImportError as e:
        print(f"mi-gems: {e}", file=sys.stderr)
        return 1
    from mi_gems.errors import UserError, one_line
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        return int(args.func(args) or 0)
    except SystemExit:
        raise
    except KeyboardInterrupt:
        print("mi-gems: interrupted", file=sys.stderr)
        return 130
    except (CLIError, UserError, FileNotFoundError, PermissionError, IsADirectoryError,
            ValueError, RuntimeError, OSError, ImportError) as e:
        if debug:
            import traceback
            traceback.print_exc()
        print(f"mi-gems: {one_line(e)}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
