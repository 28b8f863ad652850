"""Clear Sailing's real-time water shading, as vectorised Dr.Jit functions.

The demo's fragment shader blends three terms with a Fresnel factor F(cos theta_o)::

    L = F (L_sky(r) + L_sun highlight) + (1 - F) L_up                          (1)

with r the mirror direction, L_sky the environment seen along r and L_up a constant
up-welling colour.  The ``ocean_water`` BSDF realises (1) inside a path tracer:

* reflection, weight F:  a mirror lobe (fraction 1 - g) that sees the environment and
  the sun disk, plus a normalised Phong lobe around r (fraction g, exponent n), the
  sub-grid roughness highlight the demo added for the sun:
  f cos = F g (n + 1) / (2 pi) cos^n(alpha)   (alpha: angle between wo and r);
* up-welling, weight 1 - F: the light scattered back by the water body, modelled as a
  diffuse body reflectance rho:  f cos = (1 - F(cos_o)) (1 - F(cos_i)) rho / pi cos_i,
  so that under a fixed sky L_up = rho E' / pi is the demo's constant colour while the
  BSDF stays reciprocal and energy conserving (F + (1 - F) rho <= 1).

F is Schlick's approximation with a configurable exponent (Schlick 1994, Eq. 24 with 5
replaced by p: F = F0 + (1 - F0)(1 - cos)^p, F0 = ((eta - 1)/(eta + 1))^2; the demo found
p < 5 better for views from above) or the exact unpolarised dielectric Fresnel factor of
a water surface (eta = 1.333, Mitsuba's ``mi.fresnel``, the same as ``dielectric``).
"""
from __future__ import annotations

__all__ = ["ETA_WATER", "f0_from_eta", "fresnel_schlick", "fresnel_exact", "fresnel",
           "phong_lobe", "phong_sample", "mirror_above_geometry", "shade_realtime",
           "schlick_error_exponent", "upwelling_from_calibration"]

ETA_WATER = 1.333


def f0_from_eta(eta: float) -> float:
    """Normal-incidence reflectance F0 = ((eta - 1) / (eta + 1))^2."""
    return ((eta - 1.0) / (eta + 1.0)) ** 2


def fresnel_schlick(cos_theta, f0, exponent):
    """Schlick's Fresnel with exponent p: F0 + (1 - F0)(1 - cos theta)^p (cos clamped to [0, 1])."""
    import drjit as dr
    c = dr.clip(cos_theta, 0.0, 1.0)
    return f0 + (1.0 - f0) * dr.power(1.0 - c, exponent)


def fresnel_exact(cos_theta, eta=ETA_WATER):
    """Exact unpolarised dielectric reflectance from air (Mitsuba's mi.fresnel)."""
    import drjit as dr
    import mitsuba as mi
    c = dr.clip(cos_theta, 0.0, 1.0)
    return mi.fresnel(type(c)(c), eta)[0]


def fresnel(cos_theta, mode: str = "schlick", exponent=5.0, eta: float = ETA_WATER):
    """F(cos theta) for ``mode`` 'schlick' (with ``exponent``) or 'exact'."""
    if mode == "exact":
        return fresnel_exact(cos_theta, eta)
    if mode != "schlick":
        raise ValueError(f"fresnel: mode {mode!r} is not 'schlick' or 'exact'")
    return fresnel_schlick(cos_theta, f0_from_eta(eta), exponent)


def phong_lobe(cos_alpha, shininess):
    """Normalised Phong lobe (n + 1)/(2 pi) cos^n(alpha), 0 for alpha > 90 deg.

    Integrates to 1 over the hemisphere around the lobe axis (it is a pdf in solid angle).
    """
    import drjit as dr
    c = dr.maximum(cos_alpha, 0.0)
    return dr.select(cos_alpha > 0, (shininess + 1.0) * dr.inv_two_pi * dr.power(c, shininess), 0.0)


def phong_sample(u1, u2, shininess):
    """A direction around +z with density :func:`phong_lobe` (cos alpha = u1^(1/(n+1)))."""
    import drjit as dr
    cos_a = dr.power(u1, 1.0 / (shininess + 1.0))
    sin_a = dr.safe_sqrt(1.0 - cos_a * cos_a)
    s, c = dr.sincos(dr.two_pi * u2)
    return sin_a * c, sin_a * s, cos_a


def mirror_above_geometry(r, ng):
    """Reflect direction ``r`` about the plane of unit normal ``ng`` if it points below it.

    Keeps a mirror direction computed with a smooth shading normal on the visible side
    of the geometric surface (the r.z = |r.z| clamp of real-time water shaders, done in
    the triangle's frame).  Dr.Jit 3-vectors in any common frame.
    """
    import drjit as dr
    d = dr.dot(r, ng)
    return dr.select(d < 0, r - 2.0 * d * ng, r)


def upwelling_from_calibration(L_ref, L_zero, L_one):
    """Body reflectance rho (per channel) that makes ocean_water match a reference.

    ocean_water's radiance is affine in rho: L(rho) = L(0) + rho (L(1) - L(0)), so from
    renders with rho = 0 and rho = 1 of a view dominated by up-welling light (flat water
    seen from the zenith) the rho matching the reference L_ref is one division per
    channel (numpy arrays ... x C; the pixel means are used).  Clipped to [0, 1].
    """
    import numpy as np
    ref = np.asarray(L_ref, np.float64).reshape(-1, np.shape(L_ref)[-1]).mean(0)
    l0 = np.asarray(L_zero, np.float64).reshape(-1, np.shape(L_zero)[-1]).mean(0)
    l1 = np.asarray(L_one, np.float64).reshape(-1, np.shape(L_one)[-1]).mean(0)
    den = np.where(np.abs(l1 - l0) > 1e-12, l1 - l0, 1e-12)
    return np.clip((ref - l0) / den, 0.0, 1.0)[:3]


def shade_realtime(cos_o, reflected_radiance, upwelling_radiance, mode="schlick",
                   exponent=5.0, eta=ETA_WATER):
    """Eq. (1) with a given up-welling radiance: F L_refl + (1 - F) L_up (Dr.Jit arrays)."""
    F = fresnel(cos_o, mode, exponent, eta)
    return F * reflected_radiance + (1.0 - F) * upwelling_radiance


def schlick_error_exponent(exponents, eta: float = ETA_WATER, samples: int = 256):
    """Mean |Schlick_p - exact| over cos in (0, 1] for each exponent (numpy helper)."""
    import numpy as np
    import drjit as dr
    import mitsuba as mi
    c = (np.arange(samples) + 0.5) / samples
    ex = np.array(fresnel_exact(mi.Float(c), eta))
    out = []
    for p in exponents:
        s = np.array(fresnel_schlick(mi.Float(c), f0_from_eta(eta), float(p)))
        out.append(float(np.mean(np.abs(s - ex))))
    return out

