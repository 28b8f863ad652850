"""Shadow maps shared by every shadow-map technique: light-space projection, map storage,
lookups, and the Mitsuba side (emitter base class, shadow-ray scenes, change detection).

A technique (opacity maps for hair: :mod:`mi_gems.hair.osm`; depth maps with PCF / PCSS and
texture-space diffusion: :mod:`.depth`, :mod:`.tsd`, the ``shadowmap`` emitter; fibre
counts for dual scattering, issue 13) is built from these pieces, all vectorised
Dr.Jit, none of them bound to a variant at import:

Maths (no Mitsuba objects)
--------------------------
``Light(kind, position, direction)``
    'directional' | 'point' | 'spot' (a spot is a point light for the maps); ``key()``
    is what the maps depend on.
``fit_projection(light, points, margin=0) -> Projection``
    orthographic for a directional light, one perspective frustum (half-angle up to
    ``MAX_HALF_ANGLE`` = 70°) for a point / spot light outside the points, a six-face cube
    map otherwise (the light inside the geometry).
``Projection.project(p) -> (face, uv, depth, valid)``
    world points to a face, uv in [0, 1]² and depth (along the light, or distance to it);
    ``project_on_face(p, face)`` (the same point on a given face: footprints across cube
    edges), ``texels_per_unit(depth, R)`` (inverse texel size, for biases and footprints).
``LayeredMap(faces, layers, R, fill=0)``
    F × L × R × R floats in one ``mi.Float``: ``gather(texel, layer, active, default)``,
    ``reduce(op, values, texel, layer, active)`` (Add: opacity, Min: depth maps, Max),
    ``prefix_sum()`` over the layers, ``numpy()``.
``bilinear_taps(face, uv, R) -> [(texel, weight)] * 4``
    the one bilinear footprint, for splatting and for lookups; ``nearest_texel(face, uv,
    R, offset)`` for point taps (PCF); ``in_map(uv, valid)``.
``Projection.unproject(face, uv) -> (origin, direction)``
    the ray through a texel (what a depth map is rendered along).

Opaque shadow maps and texture-space shadows (issue 16)
-------------------------------------------------------
``depth.build_depth_map(casters_scene, light, points, R) -> DepthMap``
    one depth per texel (ray cast at its centre); ``DepthMap.hard / pcf / pcss(p, n, ...)``
    with the depth bias ``depth.Bias`` (constant + slope-scaled, receiver-plane); tap
    patterns in :mod:`.taps` (Poisson disc, grid, per-point rotation).
``uvraster.UVRaster``, ``diffusion.TextureBlur``, ``tsd.TextureShadow``
    a mesh's UV layout as a texture (coverage, overlaps, stretch, gutter, seams), the
    stretch-corrected separable blur by a sum of Gaussians (one Gaussian; d'Eon & Luebke's
    skin), and the visibility rendered into the texture and blurred (Nalu).
``soft.SoftShadows``
    the ``shadowmap`` emitter's state: casters, rebuilds, the visibility at a shading point.

Mitsuba side
------------
``emitter_base()``
    the base class of shadow-map emitters for the active variant: wraps one nested delta
    light (``nested_emitter(plugin, values)`` validates it), forwards sampling to it, and
    raises ``ShadowMapError`` (one line naming the plugin and ``osm_path``) when a render
    by another integrator samples it (``driving()`` marks the driver's renders), and
    ``require_driver(scene)`` raises the same line when ``mi_gems.render.load_scene``
    loads such an emitter under another integrator.  A subclass implements ``casters(scene)``
    (the shapes its maps stand for), ``update_maps(scene)``, ``clear_maps(scene)`` and
    ``visibility(si, active)`` (in [0, 1]); see :mod:`mi_gems.shadow.emitter`.
``osm_path`` (``plugins/osm_path.py``)
    the integrator that drives every shadow-map emitter (``osm``, ``shadowmap``): before each render it calls
    ``update_maps`` (``shadows="maps"``) or ``clear_maps`` (``shadows="rays"``, the
    ray-traced reference), traces each such emitter's shadow rays against the scene minus
    its ``casters`` (``ShadowScenes``, rebuilt when a shape they contain changes through
    ``mi.traverse``) and multiplies its light by ``visibility``.
``light_from_emitter(emitter)``, ``ParamWatch``, ``ptr_ids``
    a :class:`Light` that follows ``mi.traverse`` updates; exact change detection of
    traversable parameters (Dr.Jit variable identity, no data read); the ids that
    ``si.shape`` / ``ds.emitter`` carry.

Example: an opaque depth map and its shadow test, from the pieces
(``tests/test_shadow.py::test_depth_map_from_the_pieces`` runs it)::

    from mi_gems.shadow import Light, fit_projection, LayeredMap, bilinear_taps, nearest_texel, in_map
    light = Light("point", position=(0, 2, 0))
    proj = fit_projection(light, caster_points)            # (N, 3) numpy: what must be covered
    face, uv, depth, valid = proj.project(samples)         # mi.Point3f on the casters
    dmap = LayeredMap(proj.faces, 1, 512, fill=1e30)
    for texel, w in bilinear_taps(face, uv, 512):
        dmap.reduce(dr.ReduceOp.Min, depth, texel, 0, valid & (w > 0))
    f, u, d, v = proj.project(si.p)                        # at shading time
    z = dmap.gather(nearest_texel(f, u, 512), 0, in_map(u, v), default=1e30)
    lit = d <= z + bias
"""
from .light import LIGHT_KINDS, Light
from .maps import LayeredMap, bilinear_taps, in_map, nearest_texel
from .projection import MAX_HALF_ANGLE, Projection, fit_projection, orthonormal_basis
from .emitter import (DRIVER, ShadowMapError, drives_shadow_maps, driving, emitter_base,
                      is_shadow_map_emitter, nested_emitter, require_driver)
from .mitsuba import ParamWatch, ShadowScenes, light_from_emitter, ptr_ids, shape_ids

__all__ = ["Light", "LIGHT_KINDS", "Projection", "fit_projection", "MAX_HALF_ANGLE",
           "orthonormal_basis", "LayeredMap", "bilinear_taps", "nearest_texel", "in_map",
           "emitter_base", "nested_emitter", "ShadowMapError", "DRIVER", "is_shadow_map_emitter", "driving",
           "require_driver", "drives_shadow_maps", "ParamWatch", "ShadowScenes", "light_from_emitter", "ptr_ids", "shape_ids"]
