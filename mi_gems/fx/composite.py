"""The sprite pass: particles alpha-blended over the path-traced frame (the talk's way).

In a path tracer a sprite is a surface that every path and every shadow ray must cross:
next-event estimation at each crossing, shadow rays through every overlapping quad, and a
stochastic pass-through that leaves the smoke grainy.  The talk draws sprites after the
scene instead: sorted or not, each is lit once and blended over what lies behind it.
This module is that pass, on Mitsuba's ray tracer (the ``spritepass`` integrator):

1. **Per-particle light** (:func:`particle_radiance`) -- for every live particle, the
   light its puff scatters toward the camera per unit albedo,
   S_i = int L_i(w) T_i(w) p(-w . v_i) dw (v_i: towards the eye the sprite faces; p the
   Henyey-Greenstein phase function of asymmetry ``g``, 1 / 4 pi when g = 0), estimated
   with ``samples`` emitter samples (``Scene.sample_emitter_direction``: the sun, the sky,
   any emitter), each shadow ray walking through the other sprites (T = exp(-tau),
   tau = -sum ln(1 - alpha): the sprites' "deep shadow") and stopped by any other
   surface.  Multiple scattering is added as Wrenninge's octaves (2013; Hillaire 2016):
   S = sum_n a^n int L exp(-b^n tau) p_{c^n g} dw.  The cost is per particle, not per
   pixel sample.
2. **The scene without the sprites** -- the nested integrator renders the frame with every
   sprite shape collapsed (:func:`hidden`: sizes 0, zero-area quads, no recompilation).
3. **Blending** (:func:`sprite_layers`) -- per camera ray, the sprites in front of the
   first opaque surface, front to back in the order the ray tracer finds them (no sort):
   C += T alpha rho S, T *= 1 - alpha, where alpha = 1 - the BSDF's null
   transmission (the ``mask``'s opacity) and alpha rho = pi (f(+n) + f(-n)) from the
   sprite's own BSDF at the hit (reflectance + transmittance, so textures such as the
   ``sprite`` texture's underside shade apply): every sprite scatters as the puff it
   stands for, whatever its BSDF's angular shape.  Surfaces with a
   null component that are not sprites (phone-wire ropes, medium boundaries) are crossed
   with probability their transparency.
4. **Composite** (:func:`composite`) -- pixel = mean(C) + mean(T) x beauty; an alpha
   channel becomes 1 - mean(T) (1 - alpha).

What the pass leaves out, against a path-traced volume (:mod:`mi_gems.validation.case_fx`
measures it): multiple scattering beyond the octaves' approximation, the attenuation of
light inside a puff itself and the variation of the light across a puff (it is taken at
the centre; the talk's darker underside stands for it), light bounced off other surfaces
onto the sprites (direct light only), sprites in reflections and the sprites' shadows on
the scene.
"""
from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass

import numpy as np

from ..jitutil import to_jit

__all__ = ["SpriteSet", "sprite_set", "hidden", "particle_radiance", "hg", "sprite_layers",
           "camera_rays", "composite", "channels"]

#: transmittance below which a ray's remaining sprites are skipped (the pixel is covered)
OPAQUE = 1e-3
#: share of a light sample left (over the octaves) below which its shadow ray stops
#: (the remaining sprites would change the particle's light by less than this)
SHADOW_CUTOFF = 1e-2


@dataclass
class SpriteSet:
    """The scene's sprite shapes (``particles`` of kind 'sprites'), their registry ids and
    where each shape's particles start in the concatenated per-particle arrays."""
    shapes: list
    uids: list
    offsets: list
    total: int

    def __bool__(self):
        return bool(self.shapes)


def sprite_set(scene, ids=None) -> SpriteSet:
    """The sprite shapes of ``scene`` (those named in ``ids`` when given)."""
    import drjit as dr
    import mitsuba as mi
    shapes = [s for s in scene.shapes() if getattr(s, "particle_sprites", False)]
    if ids is not None:
        shapes = [s for s in shapes if s.id() in ids]
    uids, offsets, total = [], [], 0
    for s in shapes:
        uids.append(int(dr.reinterpret_array(mi.UInt32, mi.ShapePtr(s))[0]))
        offsets.append(total)
        total += s.n
    return SpriteSet(shapes, uids, offsets, total)


@contextlib.contextmanager
def hidden(scene, sprites: SpriteSet, params=None):
    """Collapse every sprite (sizes 0) for the duration of the block, then restore them
    (through ``mi.traverse``: the scene's acceleration structure follows)."""
    import mitsuba as mi
    if not sprites:
        yield
        return
    params = params if params is not None else mi.traverse(scene)
    keys = [f"{s.id()}.sizes" for s in sprites.shapes]
    saved = [mi.Float(params[k]) for k in keys]
    for k, s in zip(keys, sprites.shapes):
        params[k] = to_jit(np.zeros(s.n), mi.Float)
    params.update()
    try:
        yield
    finally:
        for k, v in zip(keys, saved):
            params[k] = v
        params.update()


def _live_particles(sprites: SpriteSet):
    """(slot indices (numpy int64), centres (M, 3), eyes (M, 3)) of the live particles
    (size > 0) of every sprite shape, slots numbered across the shapes."""
    idx, P, E = [], [], []
    for s, off in zip(sprites.shapes, sprites.offsets):
        live = np.flatnonzero(np.asarray(s.sizes, np.float32) > 0.0)
        if len(live):
            idx.append(off + live)
            P.append(np.asarray(s.positions, np.float32).reshape(-1, 3)[live])
            E.append(np.repeat(np.asarray(s.eye(), np.float32)[None], len(live), axis=0))
    if not idx:
        return np.zeros(0, np.int64), np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32)
    return np.concatenate(idx), np.concatenate(P), np.concatenate(E)


def _vec3(A, jit_type):
    """``jit_type`` (Point3f, Color3f) of the columns of ``A`` (N, 3), uploaded through
    :func:`mi_gems.jitutil.to_jit` (aligned: the same kernels whatever numpy's memory)."""
    import mitsuba as mi
    return jit_type(*(to_jit(A[:, i], mi.Float) for i in range(3)))


def _shape_lookup(sprites: SpriteSet, si):
    """(is a sprite, index of its particle in the concatenated arrays) of hits ``si``."""
    import drjit as dr
    import mitsuba as mi
    uid = dr.reinterpret_array(mi.UInt32, si.shape)
    is_sprite = mi.Bool(False)
    base = mi.UInt32(0)
    for u, off in zip(sprites.uids, sprites.offsets):     # opaque: one kernel for any scene
        m = si.is_valid() & (uid == dr.opaque(mi.UInt32, u))
        is_sprite |= m
        base = dr.select(m, dr.opaque(mi.UInt32, off), base)
    return is_sprite, base + si.prim_index // 2


def _transparency(bsdf, si, active):
    """The BSDF's null transmission at the hit (1 - a mask's opacity), and whether the
    surface has a null component at all."""
    import mitsuba as mi
    null = active & mi.has_flag(bsdf.flags(), mi.BSDFFlags.Null)
    t = bsdf.eval_null_transmission(si, null)
    return mi.Color3f(t), null


def hg(cos_theta, g):
    """Henyey-Greenstein phase function (1 - g^2) / (4 pi (1 + g^2 - 2 g cos)^(3/2));
    cos_theta between the directions of propagation before and after scattering."""
    import drjit as dr
    d = dr.maximum(1.0 + g * g - 2.0 * g * cos_theta, 1e-6)
    return (1.0 - g * g) / (4.0 * math.pi * d * dr.sqrt(d))


def particle_radiance(scene, sprites: SpriteSet, samples: int = 64, seed: int = 0,
                      max_layers: int = 64, octaves=((1.0, 1.0, 1.0),), g: float = 0.0):
    """Color3f (one per particle slot, of every sprite shape in turn): S = int L(w) T(w)
    p(-w . v) dw at each live particle's centre (computed for those only), the radiance its puff scatters toward the eye per unit albedo, from ``samples``
    emitter samples; T = exp(-tau) through the other sprites' transparency
    (tau = -sum ln(1 - alpha)), 0 behind any other surface (at most ``max_layers``
    surfaces crossed).  Dead slots get 0.

    ``octaves`` ((a_n, b_n, c_n), ...): multiple scattering as Wrenninge's octaves,
    S = sum_n a_n int L exp(-b_n tau) p_{c_n g} dw; the default one octave is single
    scattering.  With g = 0, S is the fluence / 4 pi."""
    import drjit as dr
    import mitsuba as mi
    slots, P, E = _live_particles(sprites)
    out = np.zeros((sprites.total, 3), np.float32)
    n, m = len(slots), max(int(samples), 2)    # (never a width-1 kernel)
    if n == 0:
        return _vec3(out, mi.Color3f)
    idx = dr.arange(mi.UInt32, n * m)
    j = idx // m
    centre = dr.gather(mi.Point3f, _vec3(P, mi.Point3f), j)
    view = dr.normalize(dr.gather(mi.Point3f, _vec3(E, mi.Point3f), j) - centre)
    live = mi.Bool(True)
    rng = mi.PCG32(n * m, idx, dr.opaque(mi.UInt64, int(seed) * 2 + 1))
    it = dr.zeros(mi.Interaction3f, n * m)
    it.p = centre
    ds, w = scene.sample_emitter_direction(it, mi.Point2f(rng.next_float32(), rng.next_float32()),
                                           False, live)
    live &= ds.pdf > 0.0
    scale = dr.maximum(dr.max(dr.abs(centre)), 1.0)
    ray = mi.Ray3f(centre + ds.d * (1e-5 * scale), ds.d)
    # environment and directional emitters are at infinity (their ds.dist is measured to
    # the scene's bounding sphere, which need not hold the particles)
    far = mi.has_flag(ds.emitter.flags(), mi.EmitterFlags.Infinite) | \
        mi.has_flag(ds.emitter.flags(), mi.EmitterFlags.DeltaDirection)
    remaining = mi.Float(dr.select(far | ~dr.isfinite(ds.dist), dr.inf, ds.dist * (1.0 - 1e-4)))
    tau = mi.Color3f(0.0)
    active = mi.Bool(live)
    i = mi.UInt32(0)
    total = sum(float(o[0]) for o in octaves)

    def left(tau):          # the share of the light the octaves still let through
        return sum(float(a) * dr.exp(-float(b) * dr.min(tau)) for a, b, _ in octaves) / total

    def cond(i, ray, remaining, tau, active):
        return active & (i < max_layers)

    def body(i, ray, remaining, tau, active):
        r = mi.Ray3f(ray)
        r.maxt = remaining
        si = scene.ray_intersect(r, active)
        hit = active & si.is_valid()
        t, null = _transparency(si.bsdf(), si, hit)
        step = dr.select(null, -dr.log(dr.maximum(t, 1e-30)), dr.inf)
        tau = dr.select(hit, tau + step, tau)
        go_on = hit & null & (left(tau) > SHADOW_CUTOFF)
        remaining = dr.select(go_on, remaining - si.t, remaining)
        ray = dr.select(go_on, si.spawn_ray(ray.d), ray)
        return i + 1, ray, remaining, tau, go_on

    i, ray, remaining, tau, active = dr.while_loop((i, ray, remaining, tau, active), cond, body)
    cos = dr.dot(-ds.d, view)
    T = mi.Color3f(0.0)
    for a, b, cg in octaves:
        T += float(a) * dr.exp(-float(b) * tau) * hg(cos, float(cg) * float(g))
    contrib = dr.select(live, w * T, 0.0)
    # the mean over each particle's samples in numpy: one kernel, and the channels read
    # one by one once evaluated (converting the Color3f whole would launch a kernel with
    # its size baked in, a new one whenever the number of live particles changes)
    out[slots] = channels(contrib).reshape(n, m, 3).mean(axis=1)
    return _vec3(out, mi.Color3f)


def camera_rays(sensor, size, rays_per_pixel: int, seed: int = 0):
    """Camera rays, ``rays_per_pixel`` jittered ones per pixel (box filter), pixel-major."""
    import drjit as dr
    import mitsuba as mi
    w, h = int(size[0]), int(size[1])
    s = int(rays_per_pixel)
    idx = dr.arange(mi.UInt32, w * h * s)
    pix = idx // s
    px = mi.Float(pix % w)
    py = mi.Float(pix // w)
    rng = mi.PCG32(w * h * s, idx, dr.opaque(mi.UInt64, int(seed) * 2 + 7))
    film = sensor.film()
    off = mi.ScalarVector2f(film.crop_offset())
    full = mi.ScalarVector2f(film.size())
    uv = mi.Point2f((px + rng.next_float32() + off.x) / full.x,
                    (py + rng.next_float32() + off.y) / full.y)
    ray, _ = sensor.sample_ray(0.0, 0.5, uv, mi.Point2f(0.5, 0.5))
    return ray


def sprite_layers(scene, sprites: SpriteSet, radiance, ray, seed: int = 0,
                  max_layers: int = 128):
    """Per ray, (C: Color3f, T: Color3f): the light the sprites in front of the first opaque
    surface send along it, blended front to back (``radiance``: the per-particle S of
    :func:`particle_radiance`), and the transmittance left for that surface."""
    import drjit as dr
    import mitsuba as mi
    n = dr.width(ray.o)
    rng = mi.PCG32(n, dr.arange(mi.UInt64, n), dr.opaque(mi.UInt64, int(seed) * 2 + 3))
    ctx = mi.BSDFContext()
    C = mi.Color3f(0.0)
    T = mi.Color3f(1.0)
    active = mi.Bool(True)
    i = mi.UInt32(0)
    r = mi.Ray3f(ray)

    def cond(i, r, C, T, active, rng):
        return active & (i < max_layers)

    def body(i, r, C, T, active, rng):
        si = scene.ray_intersect(r, active)
        hit = active & si.is_valid()
        is_sprite, k = _shape_lookup(sprites, si)
        is_sprite &= hit
        bsdf = si.bsdf()
        t, null = _transparency(bsdf, si, hit)
        up = mi.Vector3f(0.0, 0.0, dr.select(si.wi.z >= 0.0, 1.0, -1.0))
        ar = (bsdf.eval(ctx, si, up, is_sprite) + bsdf.eval(ctx, si, -up, is_sprite)) * math.pi
        S = dr.gather(mi.Color3f, radiance, k, is_sprite)
        C = dr.select(is_sprite, C + T * ar * S, C)
        T = dr.select(is_sprite, T * t, T)
        # a non-sprite surface with a null part (a phone-wire rope): crossed with
        # probability its transparency, else it ends the ray like any opaque surface
        cross = hit & ~is_sprite & null & (rng.next_float32() < dr.mean(t))
        go_on = (is_sprite | cross) & (dr.max(T) > OPAQUE)
        r = dr.select(go_on, si.spawn_ray(r.d), r)
        return i + 1, r, C, T, go_on, rng

    i, r, C, T, active, rng = dr.while_loop((i, r, C, T, active, rng), cond, body)
    T = dr.select(dr.max(T) > OPAQUE, T, 0.0)
    dr.eval(C, T)                    # one kernel for both
    return C, T


def channels(c) -> np.ndarray:
    """(N, 3) float32 of an evaluated Color3f, channel by channel (no conversion kernel)."""
    import drjit as dr
    dr.eval(c)
    return np.stack([np.asarray(c[k], np.float32) for k in range(3)], axis=1)


def composite(beauty: np.ndarray, C: np.ndarray, T: np.ndarray, rays_per_pixel: int) -> np.ndarray:
    """``beauty`` (H, W, ch >= 3) with the sprites blended over it: per pixel
    mean(C) + mean(T) x beauty on the colour, alpha (channel 3 of 4+) 1 - mean(T)(1 - a);
    further channels (AOVs) pass through.  ``C``, ``T``: (H W s, 3), pixel-major."""
    h, w = beauty.shape[:2]
    s = int(rays_per_pixel)
    Cm = np.asarray(C, np.float32).reshape(h, w, s, 3).mean(axis=2)
    Tm = np.asarray(T, np.float32).reshape(h, w, s, 3).mean(axis=2)
    out = np.array(beauty, np.float32, copy=True)
    out[..., :3] = Cm + Tm * out[..., :3]
    if out.shape[2] >= 4:
        out[..., 3] = 1.0 - Tm.mean(axis=2) * (1.0 - out[..., 3])
    return np.ascontiguousarray(np.nan_to_num(out, nan=0.0, posinf=0.0, neginf=0.0))
