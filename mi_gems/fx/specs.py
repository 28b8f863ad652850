"""Parameter tables of the ``particles`` shape and the ``sprite`` texture."""
from __future__ import annotations

from ..params import Param

__all__ = ["particles_spec", "sprite_spec", "spritepass_spec"]


def particles_spec():
    return [
        Param("capacity", int, 1024, "number of particle slots (fixed: the mesh never changes "
              "size; dead particles are drawn with zero size)", range=(1, 4_000_000)),
        Param("kind", str, "sprites", "'sprites': a camera-facing quad per particle (texcoords, "
              "vertex attributes vertex_fade and vertex_phase for the sprite texture); "
              "'triangles': a tumbling splinter per particle (vertex_color)",
              choices=("sprites", "triangles")),
        Param("rotate", bool, False, "sprites: turn each quad in its plane by an angle drawn "
              "from its phase (droplets; leave off for smoke, whose pattern keeps its "
              "underside down)"),
        Param("up", "rgb", (0.0, 0.0, 1.0), "sprites: the world's up direction (a sprite's v "
              "axis follows it)"),
        Param("seed", int, 0, "triangles: seed of the splinter shapes and colours",
              range=(0, 2**31 - 1)),
    ]


def sprite_spec():
    return [
        Param("pattern", str, "smoke", "sprite pattern P(u, v, w): 'puff' (a Gaussian puff "
              "seen from any side), 'smoke' (the puff with rolling billows), 'droplets' "
              "(clusters of drops in a mist; w picks one of the frames)",
              choices=("puff", "smoke", "droplets")),
        Param("output", str, "opacity", "'opacity': 1 - exp(-density vertex_fade P(u, v, "
              "vertex_phase)), for a mask; 'shade': color times the talk's underside "
              "darkening 1 - underside (1 - smoothstep(v)), for the reflectance",
              choices=("opacity", "shade")),
        Param("resolution", int, 64, "pattern texels per side", range=(4, 1024)),
        Param("frames", int, 16, "pattern layers along w (animation frames or variants)",
              range=(1, 256)),
        Param("seed", int, 0, "seed of the pattern", range=(0, 2**31 - 1)),
        Param("density", float, 1.0, "scale of the optical depth", range=(0.0, 1e6)),
        Param("color", "rgb", (1.0, 1.0, 1.0), "shade: the colour at the top of the sprite",
              range=(0.0, 1e6)),
        Param("underside", float, 0.0, "shade: how much darker the bottom edge is (0: none, "
              "1: black)", range=(0.0, 1.0)),
    ]


def spritepass_spec():
    return [
        Param("enabled", bool, True, "blend the sprites over the nested render; false renders "
              "the scene as it is (the sprites path-traced by the nested integrator)"),
        Param("spp", int, 0, "camera rays per pixel of the blending pass (0: the render's "
              "samples per pixel)", range=(0, 65536)),
        Param("light_samples", int, 64, "emitter samples per particle of its light (the "
              "sprites' lighting, shadowed through the other sprites)", range=(1, 65536)),
        Param("max_layers", int, 128, "sprites (and phone-wire ropes) a camera or shadow ray "
              "crosses at most", range=(1, 4096)),
        Param("g", float, 0.0, "Henyey-Greenstein asymmetry of the sprites' scattering (0: "
              "isotropic; > 0: forward, backlit smoke glows)", range=(-0.95, 0.95)),
        Param("octaves", int, 2, "multiple scattering as Wrenninge's octaves: the light sums "
              "n = 0 .. octaves-1 terms r^n int L exp(-r^n tau) p_{r^n g}; 1 is single "
              "scattering", range=(1, 8)),
        Param("octave_ratio", float, 0.5, "r of the octaves (0.5: Wrenninge 2013, "
              "Hillaire 2016)", range=(0.01, 1.0)),
        Param("shapes", str, "", "ids of the particles shapes to blend, comma separated "
              "(empty: every particles shape of kind 'sprites')"),
    ]
