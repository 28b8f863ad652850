"""The one motion model of every effect particle, integrated exactly.

Translation (droplets, smoke puffs, debris, cannonballs): linear drag toward an ambient
velocity ``u`` (still air, or the wind) plus a constant acceleration ``a`` (gravity, or
the buoyancy of hot smoke)::

    dv/dt = -k (v - u) + a                                         (1)

with the exact solution over a step h (E = exp(-k h))::

    v(h) = v E + (k u + a) phi1
    x(h) = x + v phi1 + (k u + a) phi2,     phi1 = (1 - E) / k,  phi2 = (h - phi1) / k

phi1 -> h and phi2 -> h^2 / 2 as k -> 0 (evaluated with ``expm1`` and a series for small
k h, so k = 0 is ballistic flight and any k >= 0, h >= 0 is finite).  The solution
composes exactly (two steps of h equal one of 2 h), so the state after any sequence of
frame steps is the closed form of (1) at the elapsed time, whatever dt is: no step size
limit, no NaN, no energy gain.  With u = 0 the mechanical energy E = |v|^2 / 2 - a . x
decreases as dE/dt = -k |v|^2 <= 0.

Terminal velocity: v_inf = u + a / k; a smoke puff launched at v0 therefore slows on the
time scale 1 / k and then drifts with the wind while it rises at a_z / k.

Rotation (debris): each particle spins about a fixed axis at a rate that decays with
angular drag ``k_s``: omega(t) = omega0 exp(-k_s t), so the angle turned over a step is
omega phi1(k_s, h) (the same phi1).  Orientations are unit quaternions (w, x, y, z).
"""
from __future__ import annotations

import numpy as np

__all__ = ["phi", "advance", "spin", "quat_rotate", "quat_from_axis_angle", "quat_multiply",
           "energy"]


def phi(k, h):
    """(E, phi1, phi2) of the exact step for drag rates ``k`` >= 0 and step ``h`` >= 0
    (arrays broadcast): E = exp(-k h), phi1 = (1 - E)/k, phi2 = (h - phi1)/k."""
    k = np.asarray(k, np.float64)
    h = np.asarray(h, np.float64)
    kh = k * h
    E = np.exp(-kh)
    small = kh < 1e-4
    ks = np.where(small, 1.0, k)                         # never divide by 0
    phi1 = np.where(small, h * (1.0 - 0.5 * kh + kh * kh / 6.0), -np.expm1(-kh) / ks)
    phi2 = np.where(small, h * h * (0.5 - kh / 6.0 + kh * kh / 24.0), (h - phi1) / ks)
    return E, phi1, phi2


def advance(x, v, h, drag, accel, ambient=0.0):
    """State after a step ``h`` of (1): returns (x', v').

    ``x``, ``v`` (N, 3); ``drag`` (N,) or scalar (1/s); ``accel`` and ``ambient`` (3,) or
    (N, 3); ``h`` scalar or (N,) (the flight time of each particle: per-particle ages
    give the closed form at different times)."""
    x = np.asarray(x, np.float64)
    v = np.asarray(v, np.float64)
    E, p1, p2 = phi(drag, h)
    E, p1, p2 = (np.asarray(q)[..., None] for q in (E, p1, p2))
    f = np.asarray(drag, np.float64)[..., None] * np.asarray(ambient, np.float64) + np.asarray(accel, np.float64)
    return x + v * p1 + f * p2, v * E + f * p1


def energy(x, v, accel):
    """Mechanical energy per unit mass |v|^2 / 2 - a . x (N,): non-increasing under (1)
    with still air (u = 0)."""
    return 0.5 * np.einsum("ij,ij->i", v, v) - np.asarray(x, np.float64) @ np.asarray(accel, np.float64)


def quat_from_axis_angle(axis, angle):
    """Unit quaternions (N, 4) (w, x, y, z) of rotations by ``angle`` about unit ``axis``."""
    axis = np.asarray(axis, np.float64)
    half = 0.5 * np.asarray(angle, np.float64)
    return np.concatenate([np.cos(half)[..., None], axis * np.sin(half)[..., None]], axis=-1)


def quat_multiply(a, b):
    """Hamilton products a b of quaternion arrays (N, 4)."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def quat_rotate(q, p):
    """Rotate points ``p`` (N, K, 3) (or (N, 3)) by unit quaternions ``q`` (N, 4):
    p + 2 w (r x p) + 2 r x (r x p), r = (x, y, z)."""
    q = np.asarray(q, np.float64)
    p = np.asarray(p, np.float64)
    w = q[:, 0]
    r = q[:, 1:]
    if p.ndim == 3:
        w = w[:, None, None]
        r = r[:, None, :]
    else:
        w = w[:, None]
    rb = np.broadcast_to(r, p.shape)
    t = 2.0 * np.cross(rb, p)
    return p + w * t + np.cross(rb, t)


def spin(q, omega, h, spin_drag):
    """Advance orientations ``q`` (N, 4) and angular velocities ``omega`` (N, 3) (axis times
    rate, rad/s; the axis is fixed) by ``h`` under angular drag ``spin_drag`` (1/s)."""
    omega = np.asarray(omega, np.float64)
    E, p1, _ = phi(spin_drag, h)
    rate = np.linalg.norm(omega, axis=-1)
    axis = omega / np.maximum(rate, 1e-30)[..., None]
    dq = quat_from_axis_angle(axis, rate * p1)
    q2 = quat_multiply(dq, q)
    q2 /= np.maximum(np.linalg.norm(q2, axis=-1, keepdims=True), 1e-30)
    return q2, omega * np.asarray(E)[..., None]
