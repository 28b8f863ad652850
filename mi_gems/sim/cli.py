"""``mi-gems animate``: step a scene's declared simulations and render every frame.

The declaration format (a ``<scene>.anim.json`` side file) is documented in
:mod:`mi_gems.sim.sequence`.
"""
from __future__ import annotations

__all__ = ["add_commands", "cmd_animate"]


def cmd_animate(args) -> int:
    from ..cli import scene_options, setup_runtime
    from .sequence import animate
    setup_runtime(args)
    from .. import dist
    size, spp, params = scene_options(args)
    kw = dict(anim=args.anim, spp=spp, size=size, progress=not args.quiet, params=params)
    if dist.wanted(args):
        from ..dist.animate import animate as animate_dask
        stats = animate_dask(args.scene, args.frames, args.fps, args.out, workers=args.workers,
                             scheduler=args.scheduler, threads=args.threads, **kw)
    else:
        stats = animate(args.scene, args.frames, args.fps, args.out, **kw)
    if not args.quiet:
        print(f"animate: {stats['rendered']} frame(s) rendered, {stats['skipped']} already done, "
              f"in {args.out}")
    return 0


def add_commands(subparsers) -> None:
    from ..cli import add_runtime_options, add_scene_options
    s = subparsers.add_parser(
        "animate", help="step the scene's simulations (hair, boat) and render every frame",
        description="Renders frame_NNNN.exr and .png into --out; finished frames are "
                    "skipped on a re-run.  The scene declares its simulations in a side "
                    "file SCENE.anim.json (see mi_gems.sim.sequence).")
    s.add_argument("scene", help="scene XML (a path or a name in scenes_xml/)")
    s.add_argument("--frames", type=int, required=True)
    s.add_argument("--fps", type=float, default=24.0)
    s.add_argument("--out", required=True, help="output folder")
    s.add_argument("--anim", default=None, help="declaration file (default: SCENE.anim.json)")
    add_scene_options(s)                 # --spp, --size, -D: the same as mi-gems render
    s.add_argument("-q", "--quiet", action="store_true")
    add_runtime_options(s)               # --variant, --threads
    from .. import dist
    dist.add_options(s)                  # --workers, --scheduler
    s.set_defaults(func=cmd_animate)
