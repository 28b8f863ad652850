"""Prefiltered environment lighting (Timbury): SH9 and cosine-convolved irradiance,
GGX-prefiltered specular levels, split-sum tables, fp16 storage, and what the ``envlight``
integrator reads from a scene.

* :mod:`~mi_gems.env.source` — an environment from an EXR, an array or a scene's emitter;
* :mod:`~mi_gems.env.latlong` — Mitsuba's lat-long convention, lookups, resampling;
* :mod:`~mi_gems.env.sh` — RH2001 SH9 irradiance (the quadratic form);
* :mod:`~mi_gems.env.prefilter` — the irradiance map and the specular levels (Karis 2013);
* :mod:`~mi_gems.env.ggx`, :mod:`~mi_gems.env.lut` — the GGX lobe and the split-sum tables;
* :mod:`~mi_gems.env.maps` — building, fp16 storage, the content-keyed cache, dumps;
* :mod:`~mi_gems.env.shading`, :mod:`~mi_gems.env.materials` — shading a hit from the maps
  with the scene's own BSDFs; :mod:`~mi_gems.env.shapes`, :mod:`~mi_gems.env.sky` — the
  lens and torus meshes and the sky of ``scenes_xml/timbury_env.xml``.

Outside Mitsuba scenes::

    from mi_gems.env import from_exr, build_maps
    maps = build_maps(from_exr("sky.exr"))     # maps.sh9, maps.irradiance, maps.specular, maps.lut
"""
from .maps import EnvMaps, build_maps, dump_maps  # noqa: F401
from .source import Environment, from_array, from_emitter, from_exr, from_scene  # noqa: F401
