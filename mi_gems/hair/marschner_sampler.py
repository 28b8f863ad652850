"""Importance sampling of the Marschner fibre model and its exact pdf.

The model (lobes, optics, value) is :mod:`mi_gems.hair.marschner`; the root solver
:mod:`mi_gems.hair.marschner_solver`.  Variant-agnostic.

Sampling
--------
Lobe p with probability proportional to :func:`lobe_energies` (mean attenuation over h,
floored at 5 % of the total, theta_d = theta_i clamped to 75 deg).

theta_o (:func:`sample_theta_o`): a logistic with the variance of the lobe's Gaussian in
theta_o = 2 theta_h - theta_i (centre 2 alpha_p - theta_i, width 2 beta_p; heavier tails than
the Gaussian, so weights stay bounded, and a closed-form CDF: no erf in the pdf) truncated
to [-pi/2, pi/2] (inverse CDF, so every sample is a valid direction: none is lost at grazing
angles), then
warped within ~:data:`POLE_EPS` (half the lobe's width if less) of the fibre's poles: the pole distance x = pi/2 - |theta|
of the sample becomes x' with x = C x'^3 / (x'^2 + 3 eps^2) (a bijection of each hemisphere,
~the identity beyond a few eps; its inverse is the one real root of a cubic), so that the
density per unit solid angle falls to 0 at the poles (like the pole distance) instead of
growing like 1/cos(theta_o): Mitsuba's chi2 quadrature cannot integrate that singularity,
nor the azimuthal fan of a merely bounded density there, and the value itself vanishes
at the poles unless both directions are grazing.  A lobe far beyond a pole is the exponential tail of its
logistic at that pole.

phi: on the theta where N is evaluated (theta_d, or theta_i when energy conserving): for R
and TT, h ~ U(-1, 1) and phi = phi(p, h) with the solver's own phi (the cubic, or the exact
phi for ``solver="exact"``) -- its density is exactly N_p / A (sum over roots of
1/|2 dphi/dh|, :func:`~mi_gems.hair.marschner.azimuthal_jacobian`, same solver), so weights
are bounded by the attenuation; for TRT, whose density has integrable singularities at the
folds that eval suppresses, a smooth mixture: the glint Gaussians at +-phi_c (share 0.3 t), a
uniform share (0.1, also covering elliptical fibres) and a central wrapped Gaussian spanning
the TRT support.  The pdf is per unit solid angle:
sum_p P(p) q_p(theta_o) pdf_phi,p(phi) / cos(theta_o), bounded.
"""
from __future__ import annotations

import math

import drjit as dr
import mitsuba as mi

from .marschner import (_F, _color, azimuthal_jacobian, bravais, caustic, eval_angles, fresnel_pair,
                        gaussian, lobe_factors, local_angles, transmittance)
from .marschner_solver import PI, TWO_PI, phi_cubic, phi_exact, rcp_pos, solve_depressed_cubic, wrap_pi

__all__ = ["eval_pdf_local", "eval_pdf_angles", "pdf_local", "sample_local", "lobe_energies",
           "lobe_probabilities", "trt_phi_pdf", "sample_theta_o", "pdf_theta_o", "POLE_EPS"]

LOBE_FLOOR = 0.05                # minimum share of an enabled lobe when sampling
ENERGY_THETA_MAX = math.radians(75.0)   # lobe energies: |theta_d| clamped (grazing M lobes are wide)
GLINT_MIX = 0.3                  # share of TRT azimuthal samples drawn from the glint lobes
ECC_UNIFORM_MIX = 0.1            # defensive uniform share for elliptical TRT

#: width (radians) of the polar warp of theta_o, at most: the density per solid angle falls
#: to 0 at the poles instead of growing like 1/cos(theta_o).  A lobe narrower than
#: POLE_EPS / POLE_EPS_PER_WIDTH gets a warp POLE_EPS_PER_WIDTH times its width (else a
#: narrow lobe at a pole, both directions grazing, would meet a density warped to 0 where
#: its value peaks: weights of 5e3 at beta = 0.5 deg)
POLE_EPS = 0.05
POLE_EPS_PER_WIDTH = 0.5
_SQRT2 = math.sqrt(2.0)


def _warp_eps(sigma):
    """(eps, C) of the polar warp of a lobe of width sigma: x = C x'^3 / (x'^2 + 3 eps^2) maps
    [0, pi/2] onto itself."""
    eps = dr.minimum(POLE_EPS, POLE_EPS_PER_WIDTH * sigma)
    return eps, 1.0 + 3.0 * dr.square(eps) * (1.0 / (0.5 * math.pi) ** 2)

_GL_NODES = (0.5,)       # 1-point Gauss-Legendre (midpoint) on [0, 1]: an estimate for sampling


# ------------------------------------------------------------------ theta_o
#: the logistic whose variance matches a Gaussian of width sigma has scale sigma sqrt(3) / pi
_LOGISTIC = math.sqrt(3.0) / math.pi
#: beyond this many scales past the pole, a lobe's logistic is replaced by its exponential tail
_TAIL_T = 20.0


def _logistic_setup(mu, sigma):
    """The truncated logistic of a lobe in the reflected coordinate x = sgn theta (so that its
    centre m = |mu| >= 0; the interval [-pi/2, pi/2] is its own mirror image):
    (sgn, m, s, t_a, t_b, tail) with t = (x - m) / s at the interval's ends."""
    sgn = dr.select(mu >= 0.0, 1.0, -1.0)
    m = dr.abs(mu)
    s = sigma * _LOGISTIC
    inv_s = rcp_pos(s)
    t_a = (-0.5 * PI - m) * inv_s
    t_b = (0.5 * PI - m) * inv_s
    return sgn, m, s, inv_s, t_a, t_b, t_b < -_TAIL_T


def _sigmoid(t):
    return rcp_pos(1.0 + dr.exp(-t))


def sample_theta_o(u, mu, sigma):
    """theta_o in [-pi/2, pi/2] from the lobe's logistic (centre ``mu``, the variance of a
    Gaussian of width ``sigma``, radians) truncated to the sphere (inverse CDF: every sample
    is a valid direction), then warped at the poles (module docstring).  A lobe more than
    20 scales beyond a pole is its exponential tail from that pole (the same formula as the
    logistic's there, without underflow)."""
    sgn, m, s, inv_s, t_a, t_b, tail = _logistic_setup(mu, sigma)
    fa, fb = _sigmoid(t_a), _sigmoid(t_b)
    f = fa + u * (fb - fa)
    one_minus_f = _sigmoid(-t_a) - u * (fb - fa)
    t = dr.log(dr.maximum(f, 1e-30) * rcp_pos(dr.maximum(one_minus_f, 1e-30)))
    r = dr.exp(t_a - t_b)                                     # tail: F ~ e^t
    t_tail = t_b + dr.log(dr.maximum(r + u * (1.0 - r), 1e-30))
    x = m + s * dr.select(tail, t_tail, t)
    th = dr.clip(sgn * x, -0.5 * PI, 0.5 * PI)
    return dr.mulsign(0.5 * PI - _unwarp_distance(0.5 * PI - dr.abs(th), sigma), th)


def _unwarp_distance(d, sigma):
    """The warped pole distance x' >= 0 of a pole distance x = d: the one real root of
    x'^3 - (x/C) x'^2 - 3 eps^2 (x/C) = 0 (Cardano, the solver's own)."""
    eps, c = _warp_eps(sigma)
    a = -d * rcp_pos(c)
    b = 3.0 * eps * eps * a
    P = -a * a * (1.0 / 3.0)
    Q = 2.0 / 27.0 * a * a * a + b
    y = solve_depressed_cubic(P, Q, three=False)[0][0]
    return dr.clip(y - a * (1.0 / 3.0), 2e-6, 0.5 * PI)       # (never onto the pole itself)


def pdf_theta_o(theta_o, mu, sigma):
    """Density per d(theta_o) of :func:`sample_theta_o` (exact)."""
    eps, c = _warp_eps(sigma)
    e2 = dr.square(eps)
    xw = dr.maximum(0.5 * PI - dr.abs(theta_o), 0.0)
    x2 = dr.square(xw)
    den = rcp_pos(x2 + 3.0 * e2)
    th = dr.mulsign(0.5 * PI - c * x2 * xw * den, theta_o)
    jac = c * x2 * (x2 + 9.0 * e2) * dr.square(den)          # d(pole distance) / d(warped one)
    sgn, m, s, inv_s, t_a, t_b, tail = _logistic_setup(mu, sigma)
    t = (sgn * th - m) * inv_s
    e = dr.exp(-dr.abs(t))
    logistic = e * rcp_pos(dr.square(1.0 + e) * (_sigmoid(t_b) - _sigmoid(t_a)))
    expo = dr.exp(t - t_b) * rcp_pos(1.0 - dr.exp(t_a - t_b))
    return dr.select(tail, expo, logistic) * inv_s * jac


def lobe_theta_o(p: int, ti, prm):
    """(centre, width) of lobe p's Gaussian in theta_o = 2 theta_h - theta_i."""
    return 2.0 * prm.alpha(p) - ti, 2.0 * prm.beta(p)


# ------------------------------------------------------------------ lobe choice
def lobe_energies(theta_i, prm):
    """Energy estimate E_p ~= mean_h A(p, h) at theta_d = theta_i (|theta_d| <= 75 deg;
    luminance), per enabled lobe (list aligned with ``prm.lobes``); midpoint rule over h in
    [0, 1].  The Fresnel factors and T of a node are shared by the three lobes."""
    td = dr.clip(_F(theta_i), -ENERGY_THETA_MAX, ENERGY_THETA_MAX)
    eta_p, eta_pp = bravais(prm.eta, td)
    need_t = any(p > 0 for p in prm.lobes)
    es = {p: mi.Float(0.0) for p in prm.lobes}
    wq = 1.0 / len(_GL_NODES)
    # one exponential: T of the luminance-weighted absorption (an estimate, used for sampling)
    sig_l = mi.luminance(_color(prm.sigma_a))
    for h in _GL_NODES:
        f_i, f_t = fresnel_pair(h, eta_p, eta_pp, math.sqrt(1.0 - h * h), internal=2 in es)
        if 0 in es:
            es[0] += wq * f_i
        if need_t:
            t = transmittance(h, eta_p, td, prm.eta, sig_l)[0]
            a1 = dr.square(1.0 - f_i) * t
            if 1 in es:
                es[1] += wq * a1
            if 2 in es:
                es[2] += wq * a1 * t * f_t
    return [es[p] for p in prm.lobes]


def lobe_probabilities(theta_i, prm, tabulated: bool = True, factors=None):
    """Selection probability of each enabled lobe (aligned with ``prm.lobes``).  The
    energy-conserving model reads them from its tables (``factors`` = the
    :func:`~mi_gems.hair.marschner.lobe_factors` lookup if already made)."""
    n = len(prm.lobes)
    if n == 1:
        return [mi.Float(1.0)]
    if tabulated and prm.energy_conserving:
        if factors is None:
            factors = lobe_factors(theta_i, prm)
        pr = factors[2][: n - 1]
        rest = mi.Float(1.0)
        for x in pr:
            rest = rest - x
        return list(pr) + [dr.maximum(rest, 0.0)]
    es = lobe_energies(theta_i, prm)
    tot = mi.Float(0.0)
    for e in es:
        tot += e
    tot = dr.maximum(tot, 1e-12)
    es = [dr.maximum(e, LOBE_FLOOR * tot) for e in es]
    tot = mi.Float(0.0)
    for e in es:
        tot += e
    inv = rcp_pos(tot)
    return [e * inv for e in es]


# ------------------------------------------------------------------ azimuthal densities
def _trt_proposal(theta_n, prm, solver="cubic"):
    """The smooth TRT azimuthal proposal at theta_n (module docstring): (phi_c, sigma_c,
    half, q_g, q_u).  Glint Gaussians at +-phi_c (share GLINT_MIX t), a uniform share
    (ECC_UNIFORM_MIX) and a central Gaussian of width sigma_c.  For a circular fibre the
    central and uniform parts are restricted to the TRT support |phi| <= half (the fold
    phi_c of the solver, or the edge value 4c - pi at h = +-1), where N_TRT lives: no
    sample lands where the value is exactly zero.  An elliptical fibre (whose support
    moves with phi_h) keeps them over the whole circle."""
    eta_p, _ = bravais(prm.eta, theta_n)
    phic, _, _, t = caustic(theta_n, prm, prm.eta, solver)
    c = dr.asin(dr.clip(rcp_pos(eta_p), -1.0, 1.0))
    half = dr.minimum(dr.maximum(dr.abs(phic), dr.abs(4.0 * c - PI)), PI)   # support half-width
    sigma_c = dr.minimum(dr.maximum(0.6 * half, prm.caustic_width), 0.6 * PI)
    q_g = GLINT_MIX * t
    return phic, sigma_c, half, q_g, ECC_UNIFORM_MIX


def trt_phi_pdf(theta_n, phi, prm, solver: str = "cubic"):
    """Density (over phi in [-pi, pi)) of the TRT azimuthal proposal (smooth, no folds)."""
    phic, sigma_c, half, q_g, q_u = _trt_proposal(_F(theta_n), prm, solver)
    rel = wrap_pi(_F(phi))
    wc = prm.caustic_width
    glint = 0.5 * (gaussian(wc, wrap_pi(rel - phic)) + gaussian(wc, wrap_pi(rel + phic)))
    if prm.use_eccentricity:
        central = gaussian(sigma_c, rel) + gaussian(sigma_c, rel - TWO_PI) + gaussian(sigma_c, rel + TWO_PI)
        uniform = 1.0 / TWO_PI
    else:
        inside = dr.abs(rel) <= half
        mass = dr.erf(half * rcp_pos(sigma_c * _SQRT2))
        central = dr.select(inside, gaussian(sigma_c, rel) * rcp_pos(mass), 0.0)
        uniform = dr.select(inside, 0.5 * rcp_pos(half), 0.0)
    return q_g * glint + q_u * uniform + (1.0 - q_g - q_u) * central


def _sample_trt_phi(ur, u, theta_n, prm, solver):
    """phi ~ trt_phi_pdf: ``ur`` picks the component, ``u`` places the sample."""
    phic, sigma_c, half, q_g, q_u = _trt_proposal(theta_n, prm, solver)
    take_g = ur < q_g
    take_u = (~take_g) & (ur < q_g + q_u)
    ug = dr.select(take_g, ur * rcp_pos(dr.maximum(q_g, 1e-12)), 0.0)
    sgn = dr.select(ug < 0.5, 1.0, -1.0)
    glint = sgn * phic + prm.caustic_width * (_SQRT2 * _erfinv_centered(u))
    if prm.use_eccentricity:
        central = sigma_c * (_SQRT2 * _erfinv_centered(u))
        uniform = TWO_PI * u - PI
    else:
        mass = dr.erf(half * rcp_pos(sigma_c * _SQRT2))
        central = dr.clip(sigma_c * _SQRT2 * dr.erfinv(dr.clip(mass * (2.0 * u - 1.0), -1.0 + 1e-7, 1.0 - 1e-7)),
                          -half, half)
        uniform = half * (2.0 * u - 1.0)
    return wrap_pi(dr.select(take_g, glint, dr.select(take_u, uniform, central)))


def _phi_density(p, theta_n, phi, prm, solver):
    if p == 2:
        return trt_phi_pdf(theta_n, phi, prm, solver)
    return azimuthal_jacobian(p, theta_n, phi, prm, solver)


# ------------------------------------------------------------------ eval + pdf
def eval_pdf_angles(ti, to, phi, phi_h, cos_o, prm, want_value=True, want_pdf=True, solver="cubic",
                    phi_ref=None, factors=None):
    """(S cos(theta_o), pdf) from the angles (phi = phi_o - phi_i; phi_h only for
    elliptical fibres); pdf per unit solid angle.  Shared by eval, pdf and sample."""
    if factors is None:
        factors = lobe_factors(ti, prm, solver)
    value = eval_angles(ti, to, phi, phi_h, cos_o, prm, solver, phi_ref, factors) if want_value else None
    pdf = None
    if want_pdf:
        theta_n = ti if prm.energy_conserving else 0.5 * (to - ti)
        phi = wrap_pi(phi)
        probs = lobe_probabilities(ti, prm, factors=factors)
        pdf = mi.Float(0.0)
        for k, p in enumerate(prm.lobes):
            mu, sigma = lobe_theta_o(p, ti, prm)
            pdf += probs[k] * pdf_theta_o(to, mu, sigma) * _phi_density(p, theta_n, phi, prm, solver)
        pdf = pdf * rcp_pos(dr.maximum(cos_o, 1e-30))
        pdf = dr.select(dr.isfinite(pdf), pdf, 0.0)
    return value, pdf


def eval_pdf_local(wi, wo, prm, want_value=True, want_pdf=True, solver: str = "cubic", phi_ref=None):
    """(S cos(theta_o), pdf) for local directions; pdf is per unit solid angle.

    ``phi_ref``: azimuth of the elliptical cross section's axis in the local frame (used
    only when ``prm.use_eccentricity``; default 0, the local x axis)."""
    ti, to, phi, phi_h, cos_o = local_angles(wi, wo, prm)
    return eval_pdf_angles(ti, to, phi, phi_h, cos_o, prm, want_value, want_pdf, solver, phi_ref)


def pdf_local(wi, wo, prm, solver: str = "cubic"):
    return eval_pdf_local(wi, wo, prm, False, True, solver)[1]


# ------------------------------------------------------------------ sampling
def _erfinv_centered(u):
    return dr.erfinv(dr.clip(2.0 * u - 1.0, -1.0 + 1e-7, 1.0 - 1e-7))


def sample_local(wi, u1, u2, prm, solver: str = "cubic", phi_ref=None):
    """Sample wo: lobe p with probability ~ lobe energy, theta_o from the lobe's truncated,
    pole-warped Gaussian (:func:`sample_theta_o`), phi from the density of phi(p, h) for
    uniform h with the solver's phi (exactly N_p / A for R and TT), mixed with the glint
    Gaussians for TRT (and a uniform share for elliptical fibres).

    Returns (wo, pdf, weight, lobe, valid) with weight = eval / pdf.
    """
    u1 = _F(u1)
    ti = dr.atan2(wi.y, dr.sqrt(dr.square(wi.x) + dr.square(wi.z)))
    factors = lobe_factors(ti, prm, solver)
    probs = lobe_probabilities(ti, prm, factors=factors)
    p0 = prm.lobes[0]
    lobe = dr.full(mi.UInt32, p0, dr.width(u1))
    mu, sigma = (x + 0.0 * u1 for x in lobe_theta_o(p0, ti, prm))
    cdf = mi.Float(0.0)
    ur = u1 * rcp_pos(dr.maximum(probs[0], 1e-12))
    for k in range(1, len(prm.lobes)):
        cdf += probs[k - 1]
        sel = u1 >= cdf
        p = prm.lobes[k]
        m_p, s_p = lobe_theta_o(p, ti, prm)
        lobe = dr.select(sel, p, lobe)
        mu = dr.select(sel, m_p, mu)
        sigma = dr.select(sel, s_p, sigma)
        ur = dr.select(sel, (u1 - cdf) * rcp_pos(dr.maximum(probs[k], 1e-12)), ur)
    ur = dr.clip(ur, 0.0, 1.0 - 1e-7)
    to = sample_theta_o(u2.x, mu, sigma)
    theta_n = ti if prm.energy_conserving else 0.5 * (to - ti)
    eta_p, _ = bravais(prm.eta, theta_n)
    h = 2.0 * u2.y - 1.0
    gam = dr.asin(dr.clip(h, -1.0, 1.0))
    phi = -2.0 * gam                                                   # R: exact
    if 1 in prm.lobes:
        phi_tt = phi_exact(1, gam, eta_p) if solver == "exact" else phi_cubic(1, gam, eta_p)
        phi = dr.select(lobe == 1, phi_tt, phi)
    if 2 in prm.lobes:
        phi = dr.select(lobe == 2, _sample_trt_phi(ur, u2.y, theta_n, prm, solver), phi)
    phi = wrap_pi(phi)
    st, ct = dr.sincos(to)
    sp, cp = dr.sincos(phi)
    # rotate by phi_i = atan2(wi.z, wi.x) without computing it (phi_i = 0 along the fibre)
    r2_i = dr.square(wi.x) + dr.square(wi.z)
    along = r2_i < 1e-30
    inv_ri = dr.rsqrt(dr.maximum(r2_i, 1e-30))
    ci = dr.select(along, 1.0, wi.x * inv_ri)
    si_ = dr.select(along, 0.0, wi.z * inv_ri)
    wo = mi.Vector3f(ct * (ci * cp - si_ * sp), st, ct * (si_ * cp + ci * sp))
    phi_h = None
    if prm.use_eccentricity:
        phi_i = dr.atan2(wi.z, wi.x)
        phi_h = phi_i + 0.5 * phi
    # evaluate at the sampled angles (shares theta_n, eta', the caustic... with the sampling)
    value, pdf = eval_pdf_angles(ti, to, phi, phi_h, dr.abs(ct), prm, True, True, solver, phi_ref, factors)
    valid = pdf > 0.0
    weight = dr.select(valid, value * rcp_pos(dr.maximum(pdf, 1e-30)), 0.0)
    weight = dr.select(dr.isfinite(weight[0] + weight[1] + weight[2]), weight, 0.0)
    return wo, dr.select(valid, pdf, 0.0), weight, lobe, valid
