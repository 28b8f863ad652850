"""Parameter table of the ``osm_path`` integrator, which drives every shadow-map emitter."""
from __future__ import annotations

from ..params import Param

__all__ = ["PATH_SPEC"]

PATH_SPEC = [
    Param("max_depth", int, -1, "longest path depth (-1: unbounded; 2: direct light only)",
          range=(-1, None)),
    Param("rr_depth", int, 5, "depth from which Russian roulette starts", range=(1, None)),
    Param("hide_emitters", bool, False, "hide directly visible emitters"),
    Param("shadows", str, "maps", "how shadow-map emitters (``osm``, ``shadowmap``) shadow their light: 'maps' "
          "(the maps; their shadow rays skip the shapes the maps stand for) or 'rays' (maps "
          "never built, shadow rays traced against every shape: the ray-traced reference)",
          choices=("maps", "rays")),
    Param("fibre_self_shadow", bool, False, "let a hair fibre occlude the shadow rays that leave "
          "it; off by default: the fibre BSDF is a far-field model that already accounts for the "
          "light crossing its own fibre.  On the bundled hair scene the two settings differ by "
          "0.006 % in mean brightness and both match Mitsuba's ``path`` (``python -m "
          "mi_gems.validation.case_osm anchor``: self_shadow_mean_ratio)"),
]
