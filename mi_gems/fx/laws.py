"""Closed forms of the battle effects: splash height, apex heights with drag, smoke
growth and fade, cannonball aim.

Splash height against impact speed (crater energy balance)
---------------------------------------------------------
A ball of diameter D and density rho_b strikes the sea at speed U.  A fraction
``efficiency`` (eps) of its kinetic energy (pi / 12) rho_b D^3 U^2 opens a hemispherical
crater of radius R against gravity; the crater's potential energy is that of the water
removed (mass (2/3) pi R^3 rho_w) lifted from its centroid depth 3R/8 to the surface,
(pi / 4) rho_w g R^4.  Equating the two::

    R = D (eps (rho_b / rho_w) Fr / 3)^(1/4),        Fr = U^2 / (g D)          (1)

the Froude-number scaling R ~ D Fr^(1/4) of impact craters (Engel 1966, "Crater depth
in fluid impacts", J. Appl. Phys. 37; Prosperetti and Oguz 1993, Annu. Rev. Fluid Mech.
25, for drops).  The crater's collapse throws the central (Worthington) jet; we take its
rise proportional to the crater radius, H = ``jet_ratio`` R, so::

    H(U) = jet_ratio D (eps (rho_b / rho_w) U^2 / (3 g D))^(1/4)  ~  U^(1/2) D^(3/4)   (2)

The crown thrown from the rim rises to ``crown_ratio`` H and lands within about the same
distance.  Defaults (eps = 0.25, jet_ratio = 2.5): a 15 cm iron ball at 150 m/s opens a
1.5 m crater and throws a 3.7 m column; at 300 m/s, 2.1 m and 5.3 m.  The emitter
(:func:`mi_gems.fx.emitters.splash`) launches each droplet at the vertical speed whose
apex *with the droplets' air drag* is its share of H (:func:`launch_speed_for_apex`), so
the simulated splash reaches H(U) (tests/test_fx.py measures it).

Apex with linear drag
---------------------
A particle launched upward at w0 under gravity g and drag k (dv/dt = -k v - g) stops at::

    z_max = w0 / k - (g / k^2) ln(1 + k w0 / g)        (-> w0^2 / (2 g) as k -> 0)   (3)

(:func:`apex_height`); :func:`launch_speed_for_apex` inverts it (Newton on the monotone
eps - ln(1 + eps) = H k^2 / g, eps = k w0 / g).  Under linear drag the vertical motion
does not depend on the horizontal one, so (3) holds for oblique launches too.

Smoke
-----
A puff is a Gaussian of optical cross section C (m^2: extinction coefficient times
volume integral of the density) and standard deviation s::

    sigma_t(r) = C / ((2 pi)^(3/2) s^3) exp(-r^2 / (2 s^2))                         (4)

whose optical depth along a line at distance b from its centre is::

    tau(b) = C / (2 pi s^2) exp(-b^2 / (2 s^2))                                    (5)

The puff grows as s(t) = s1 - (s1 - s0) exp(-t / tau_s) (turbulent entrainment that slows
as the puff slows) and dissipates as C(t) = C0 exp(-t / tau_f): its central optical depth
tau0(t) = C(t) / (2 pi s(t)^2) (:func:`puff_depth`) fades from both.  It moves by
:mod:`mi_gems.fx.motion` with buoyancy a = (0, 0, b) and the wind u: launched along the
firing line at v0, it comes to rest relative to the wind after ~1/k and rises at b / k.
"""
from __future__ import annotations

import numpy as np

from .motion import phi

__all__ = ["G", "RHO_WATER", "RHO_IRON", "PUFF_HALF_WIDTH", "crater_radius", "splash_height", "apex_height",
           "launch_speed_for_apex", "puff_depth", "aim"]

G = 9.81
RHO_WATER = 1025.0
RHO_IRON = 7870.0
#: a smoke puff's sprite half-width in units of its standard deviation s
PUFF_HALF_WIDTH = 3.5


def crater_radius(speed, diameter=0.15, ball_density=RHO_IRON, water_density=RHO_WATER,
                  efficiency=0.25, g=G):
    """Eq. (1): crater radius (m) for impact speed(s) ``speed`` (m/s)."""
    U = np.abs(np.asarray(speed, np.float64))
    D = float(diameter)
    fr = U * U / (g * D)
    return D * np.maximum(efficiency * (ball_density / water_density) * fr / 3.0, 0.0) ** 0.25


def splash_height(speed, diameter=0.15, ball_density=RHO_IRON, water_density=RHO_WATER,
                  efficiency=0.25, jet_ratio=2.5, g=G):
    """Eq. (2): height (m) of the splash's central jet for impact speed(s) ``speed``."""
    return jet_ratio * crater_radius(speed, diameter, ball_density, water_density, efficiency, g)


def _eps_minus_log1p(e):
    e = np.asarray(e, np.float64)
    small = e < 1e-3
    series = e * e * (0.5 - e / 3.0 + e * e / 4.0)
    return np.where(small, series, e - np.log1p(np.where(small, 0.0, e)))


def apex_height(w0, drag, g=G):
    """Eq. (3): highest rise (m) above the launch point at upward speed ``w0`` >= 0 with
    drag ``drag`` (1/s) >= 0."""
    w0 = np.maximum(np.asarray(w0, np.float64), 0.0)
    k = np.asarray(drag, np.float64)
    k_safe = np.where(k > 0, k, 1.0)
    e = k * w0 / g
    with_drag = g / (k_safe * k_safe) * _eps_minus_log1p(e)
    return np.where(k * w0 / g > 1e-8, with_drag, 0.5 * w0 * w0 / g)


def launch_speed_for_apex(height, drag, g=G):
    """Inverse of :func:`apex_height`: the upward speed (m/s) that rises ``height`` >= 0
    under drag ``drag``."""
    H = np.maximum(np.asarray(height, np.float64), 0.0)
    k = np.broadcast_to(np.asarray(drag, np.float64), H.shape)
    w_nodrag = np.sqrt(2.0 * g * H)
    c = H * k * k / g
    e = np.maximum(np.sqrt(2.0 * c), c)            # start at or above the root (convex f)
    for _ in range(60):                            # Newton on f(e) = e - ln(1+e) - c
        f = _eps_minus_log1p(e) - c
        fp = e / (1.0 + e)
        e = np.maximum(e - f / np.maximum(fp, 1e-300), 0.0)
    k_safe = np.where(k > 0, k, 1.0)
    return np.where(c > 1e-12, e * g / k_safe, w_nodrag)


def puff_depth(cross_section, size):
    """Eq. (5) at b = 0: central optical depth C / (2 pi s^2) of a Gaussian puff."""
    s = np.maximum(np.asarray(size, np.float64), 1e-9)
    return np.asarray(cross_section, np.float64) / (2.0 * np.pi * s * s)


def aim(origin, target, flight_time, drag, accel=(0.0, 0.0, -G)):
    """Launch velocity (3,) that carries a particle of the motion model from ``origin`` to
    ``target`` in ``flight_time`` seconds (exact: x(T) = x0 + v0 phi1 + a phi2)."""
    T = float(flight_time)
    if not T > 0:
        raise ValueError(f"aim: flight time {T!r} must be > 0")
    _, p1, p2 = phi(float(drag), T)
    d = np.asarray(target, np.float64) - np.asarray(origin, np.float64)
    return (d - np.asarray(accel, np.float64) * float(p2)) / float(p1)
