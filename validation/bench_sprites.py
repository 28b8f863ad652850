"""Benchmark ``sprites``: the battle's sprites blended by ``spritepass`` against the same
sprites path-traced by volpath as ``mask`` surfaces (issue 18: the talk's speed).

``scenes_xml/clear_sailing_battle.xml`` advanced by its sequence to frame 26 (1.08 s: the
splash, the smoke of three shots, keel spray and the debris all alive), rendered in one
process, each warmed up once, the median of ``repeats`` runs (``mi_gems.render.timed``):

* ``composite``: the scene's integrator (``spritepass`` over volpath), with its per-stage
  times (the sprites' light, the nested render without the sprites, the blending);
* ``path_traced``: the nested volpath alone on the same scene (the sprites as surfaces);
* ``no_sprites``: the nested volpath with the sprites collapsed (what the frame costs
  without any effect).

The ratio path_traced / composite is the speed-up; the images differ by design (the pass
leaves out what :mod:`mi_gems.fx.composite` lists), their error against the truth is the
``fx_smoke`` case's.
"""
from __future__ import annotations

import time

from mi_gems.bench import benchmark

FRAME = 26


@benchmark("sprites")
def sprites(quick: bool = False) -> dict:
    from mi_gems.fx import composite as CP
    from mi_gems.paths import scene_path
    from mi_gems.render import load_scene, render, timed
    from mi_gems.sim.sequence import Sequence, load_declaration
    size, spp, repeats = ((160, 90), 8, 2) if quick else ((320, 180), 16, 3)
    path = scene_path("clear_sailing_battle.xml")
    scene = load_scene(str(path), size=size, spp=spp)
    seq = Sequence(scene, load_declaration(path), 24.0)
    t0 = time.perf_counter()
    seq.advance_to(FRAME)
    seq.apply()
    sim_s = time.perf_counter() - t0
    integ = scene.integrator()
    nested = integ.nested
    sprites = CP.sprite_set(scene)
    live = {s.id(): int((s.sizes.numpy() > 0).sum()) for s in sprites.shapes}

    def hidden():
        with CP.hidden(scene, sprites):
            render(scene, spp=spp, integrator=nested)

    jobs = {"composite": lambda: render(scene, spp=spp),
            "path_traced": lambda: render(scene, spp=spp, integrator=nested),
            "no_sprites": hidden}
    times = {k: timed(fn, repeats)[1] for k, fn in jobs.items()}   # warm median
    render(scene, spp=spp)
    stages = {k: round(v, 4) for k, v in integ.last.items() if k.endswith("_s")}
    return {"frame": FRAME, "size": list(size), "spp": spp, "sim_s": round(sim_s, 3),
            "live_particles": live, "seconds": {k: round(v, 4) for k, v in times.items()},
            "composite_stages_s": stages,
            "speedup_vs_path_traced": round(times["path_traced"] / times["composite"], 2),
            "overhead_vs_no_sprites": round(times["composite"] / times["no_sprites"], 2)}
