"""Parameter tables of the ocean plugins (``gerstner``, ``ocean_water``) and the one place
where a parsed ``gerstner`` table becomes a wave set.

``GERSTNER_SPEC`` / ``WATER_SPEC``: lists of :class:`mi_gems.params.Param` (the plugin
docstrings paste :func:`mi_gems.params.param_table` of them).
``waves_from_params(p, given)``: the :class:`~mi_gems.ocean.waves.Waves` of a parsed
table -- a CSV file (``waves_file``), a wind sea sampled from a spectrum
(``wind_speed`` > 0, :mod:`mi_gems.ocean.spectrum`) or Finch's generator (neither).
"""
from __future__ import annotations

import os

from ..params import Param, ParamError
from .foam import FoamParams
from .spectrum import SPECTRA, SPREADINGS
from .water import ETA_WATER

__all__ = ["GERSTNER_SPEC", "WATER_SPEC", "FINCH_ONLY", "WIND_ONLY", "waves_from_params",
           "cox_munk_mss", "micro_mss"]

#: Finch-generator parameters that a wind sea does not use (and the reverse)
FINCH_ONLY = ("median_wavelength", "direction_spread", "amplitude_ratio", "steepness")
WIND_ONLY = ("spectrum", "fetch", "gamma", "spreading", "spread_exponent", "min_wavelength",
             "choppiness")

_FOAM = FoamParams()        # the foam defaults live with the foam law

GERSTNER_SPEC = [
    Param("size", float, 200.0, "side of the uniform grid, metres", range=(1e-3, 1e6)),
    Param("resolution", int, 150, "vertices per side (resolution^2 vertices)",
          range=(2, 8192)),
    Param("time", float, 0.0, "simulation time t, seconds", range=(-1e9, 1e9),
          traversable=True),
    Param("waves_file", str, "", "CSV of explicit waves (amplitude,wavelength,"
          "direction_deg,steepness,phase); overrides the generator"),
    Param("wind_speed", float, 0.0, "wind speed U, m/s (at 19.5 m for Pierson-Moskowitz, 10 m "
          "for JONSWAP); > 0 samples the waves from the wind's spectrum instead of Finch's "
          "generator", range=(0.0, 100.0)),
    Param("spectrum", str, "pierson_moskowitz", "wind sea: 'pierson_moskowitz' (fully "
          "developed) or 'jonswap' (fetch-limited)", choices=SPECTRA),
    Param("fetch", float, 1e5, "wind sea, JONSWAP: fetch, metres (capped at full "
          "development)", range=(100.0, 1e7)),
    Param("gamma", float, 3.3, "wind sea, JONSWAP: peak enhancement", range=(1.0, 20.0)),
    Param("spreading", str, "hasselmann", "wind sea: directional spreading, cos^2s with "
          "Hasselmann's s(omega) or a constant 'spread_exponent'", choices=SPREADINGS),
    Param("spread_exponent", float, 10.0, "wind sea, spreading 'cos2s': the exponent s",
          range=(0.0, 1e4)),
    Param("min_wavelength", float, 1.0, "wind sea: shortest wave, metres (the spectrum's "
          "high-frequency cut)", range=(1e-2, 1e4)),
    Param("choppiness", float, 0.7, "wind sea: Tessendorf's lambda, every wave's Q_i (1: the "
          "trochoid), lowered to the no-loop limit 1 / sum k_i A_i", range=(0.0, 1.0)),
    Param("wave_count", int, 45, "number of waves (generator or wind sea)", range=(1, 4096)),
    Param("median_wavelength", float, 12.0, "Finch's generator: median wavelength, metres",
          range=(1e-3, 1e5)),
    Param("wind_direction", float, 0.0, "wind (and wave) direction, degrees from +x towards "
          "+y", range=(-360.0, 360.0)),
    Param("direction_spread", float, 30.0, "Finch's generator: half-angle of the wave "
          "directions around the wind, degrees", range=(0.0, 180.0)),
    Param("amplitude_ratio", float, 0.01, "Finch's generator: amplitude / wavelength",
          range=(0.0, 1.0)),
    Param("steepness", float, 0.6, "Finch's generator: Q = sum Q_i k_i A_i",
          range=(0.0, 1.0)),
    Param("seed", int, 0, "seed of the wave generator / wind sea", range=(0, 2**31 - 1)),
    Param("tessellation", str, "uniform", "grid: 'uniform' over size x size, or "
          "'projected' (Johanson 2004) from the sensor given as child 'sensor'",
          choices=("uniform", "projected")),
    Param("max_distance", float, 2000.0, "projected grid: farthest tessellated "
          "distance from the camera, metres", range=(1e-2, 1e7)),
    Param("bound_sigmas", float, 0.0, "projected grid: vertical displacement bound in "
          "RMS wave heights (0: the exact bound sum A_i, which never clips a crest)",
          range=(0.0, 100.0)),
    Param("antialias", bool, True, "fade each wave out where its phase advances more than "
          "pi/2 per grid step (gone at pi, the Nyquist limit): no aliased spikes on coarse "
          "(far) rows"),
    Param("micro_mss", float, -1.0, "mean square slope of the waves shorter than the mesh "
          "carries, drawn as shading roughness (mesh attribute 'vertex_roughness', Beckmann "
          "alpha = sqrt(micro_mss + the slopes the anti-aliasing removed)); -1: Cox & Munk "
          "1954's 0.003 + 5.12e-3 U minus the carried waves' for a wind sea, else 0",
          range=(-1.0, 10.0)),
    Param("foam", bool, False, "Jacobian foam as the mesh attribute 'vertex_foam' (drawn by "
          "ocean_water)"),
    Param("foam_coverage", float, _FOAM.coverage, "foam: J threshold, foam is made where "
          "J < coverage (Crest: 0.8)", range=(-10.0, 10.0)),
    Param("foam_rate", float, _FOAM.rate, "foam: made per second per unit of (coverage - J) "
          "(Crest: 5 x strength; 60 gives Monahan's 1 % whitecaps, foam > 0.5, at 10 m/s)",
          range=(0.0, 1e4)),
    Param("foam_fade", float, _FOAM.fade, "foam: decay rate, 1/s, foam *= max(0, 1 - fade dt) "
          "per step (Crest: 0.8)", range=(0.0, 1e3)),
    Param("foam_dt", float, _FOAM.dt, "foam: step of the simulation lattice, s",
          range=(1e-3, 10.0)),
    Param("foam_warmup", float, _FOAM.warmup, "foam: seconds simulated before the first frame",
          range=(0.0, 1e5)),
    Param("foam_size", float, _FOAM.size, "foam: side of the simulated patch, metres",
          range=(1e-2, 1e6)),
    Param("foam_resolution", int, _FOAM.resolution, "foam: texels per side of the patch",
          range=(2, 8192)),
]

WATER_SPEC = [
    Param("fresnel", str, "schlick", "Fresnel term: Schlick with 'exponent', or the "
          "exact dielectric factor", choices=("schlick", "exact")),
    Param("exponent", float, 5.0, "Schlick exponent p in F0 + (1 - F0)(1 - cos)^p",
          range=(0.5, 16.0), traversable=True),
    Param("eta", float, ETA_WATER, "relative index of refraction of water", range=(1.0, 3.0)),
    Param("upwelling", "rgb", (0.017, 0.10, 0.25), "body reflectance rho of the "
          "up-welling term (1 - F_o)(1 - F_i) rho / pi", range=(0.0, 1.0),
          traversable=True),
    Param("glossy_weight", float, 0.0, "fraction g of the Fresnel reflection in the "
          "Phong sun-highlight lobe (the rest is a mirror)", range=(0.0, 1.0)),
    Param("shininess", float, 400.0, "Phong exponent n of the highlight lobe",
          range=(1.0, 1e6)),
    Param("roughness", float, 0.0, "Beckmann alpha (RMS slope) of the reflection where the "
          "shape has no 'vertex_roughness' attribute (gerstner provides one); 0: a mirror",
          range=(0.0, 2.0)),
    Param("foam_albedo", "rgb", (0.8, 0.8, 0.8), "reflectance of the foam layer (diffuse), "
          "drawn with the opacity of the shape's 'vertex_foam' attribute (gerstner foam)",
          range=(0.0, 1.0)),
    Param("reflection", str, "traced", "'traced': the mirror and highlight lobes are path "
          "traced (the boat's reflection for free); 'realtime': the talk's look-ups -- sky "
          "along the mirror direction occluded by a 2-D copy of 'occluder', sun highlight "
          "occluded by its depth map from the sun (needs 'environment')",
          choices=("traced", "realtime")),
    Param("occlusion", bool, True, "realtime: hide the reflections behind 'occluder' (false: "
          "the sky and sun are reflected through the boat, the naive look)"),
    Param("billboard_resolution", int, 128, "realtime: texels along the 2-D copy's longer "
          "side", range=(4, 4096)),
    Param("billboard_spp", int, 4, "realtime: path-traced samples per texel of the copy",
          range=(1, 4096)),
    Param("shadow_resolution", int, 256, "realtime: texels per side of the boat's depth map "
          "from the sun", range=(4, 8192)),
]


def _resolve(path: str) -> str:
    """A relative file name as Mitsuba's file resolver finds it (the scene's folder)."""
    if os.path.isabs(path) or os.path.isfile(path):
        return path
    import mitsuba as mi
    return str(mi.file_resolver().resolve(path))


def cox_munk_mss(wind_speed: float) -> float:
    """Mean square slope of a clean sea surface (Cox & Munk 1954): 0.003 + 5.12e-3 U."""
    return 0.003 + 5.12e-3 * float(wind_speed)


def micro_mss(p: dict, waves) -> float:
    """The unresolved mean square slope of a parsed ``gerstner`` table (see 'micro_mss')."""
    if p["micro_mss"] >= 0.0:
        return float(p["micro_mss"])
    if p.get("wind_speed", 0.0) > 0.0:
        return max(0.0, cox_munk_mss(p["wind_speed"]) - waves.mean_square_slope())
    return 0.0


def waves_from_params(p: dict, plugin: str = "gerstner", given=()):
    """The wave set a parsed ``gerstner`` table describes.

    ``given``: the parameter names the user wrote (a wind sea rejects Finch-generator
    parameters and a file rejects both, instead of silently ignoring them).
    """
    from .spectrum import sample_waves
    from .waves import Waves, WaveFileError
    given = set(given)
    wind = p.get("wind_speed", 0.0) > 0.0
    if p.get("waves_file"):
        clash = [k for k in ("wind_speed",) + FINCH_ONLY + WIND_ONLY if k in given]
        if clash:
            raise ParamError(plugin, clash[0], "has no effect with 'waves_file' (the file "
                             "gives every wave)")
        try:
            return Waves.from_csv(_resolve(p["waves_file"]))
        except WaveFileError as e:
            raise ParamError(plugin, "waves_file", f"= {p['waves_file']!r}: {e}") from None
    if wind:
        clash = [k for k in FINCH_ONLY if k in given]
        if clash:
            raise ParamError(plugin, clash[0], "has no effect with 'wind_speed' (the "
                             "spectrum sets the waves; see 'choppiness', 'min_wavelength')")
        try:
            return sample_waves(p["wind_speed"], p["wind_direction"], p["wave_count"],
                                p["spectrum"], p["fetch"], p["gamma"], p["spreading"],
                                p["spread_exponent"], p["min_wavelength"], p["choppiness"],
                                p["seed"])
        except ValueError as e:
            raise ParamError(plugin, "wind_speed", f"= {p['wind_speed']:g}: {e}") from None
    clash = [k for k in WIND_ONLY if k in given]
    if clash:
        raise ParamError(plugin, clash[0], "needs 'wind_speed' > 0 (a wind sea)")
    return Waves.generate(p["wave_count"], p["median_wavelength"], p["wind_direction"],
                          p["direction_spread"], p["amplitude_ratio"], p["steepness"],
                          p["seed"])
