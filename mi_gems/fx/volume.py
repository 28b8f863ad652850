"""Smoke as a heterogeneous volume: the puffs splatted into a grid (the reference).

Every puff is the Gaussian of :mod:`mi_gems.fx.laws` eq. (4), extinction
sigma_t(x) = C / ((2 pi)^(3/2) s^3) exp(-|x - p|^2 / (2 s^2)).  The grid holds its value at
the voxel centres of a fixed box, built as a separable sum (three 1-D Gaussians per puff:
one matrix product over the puffs, no loop), each 1-D factor normalised so that the
grid's integral of every puff is its C exactly, also for puffs smaller than a voxel.

Rendered with Mitsuba's own ``heterogeneous`` medium (a ``gridvolume`` of sigma_t) inside
a ``cube`` with a ``null`` BSDF, by ``volpath``: multiple scattering, self-shadowing and
the darker underside come from the light transport itself.  :class:`GridUpdater` pushes a
new grid through ``mi.traverse`` each frame (same shape: no recompilation).
"""
from __future__ import annotations

import numpy as np

__all__ = ["splat", "GridUpdater", "box_transforms"]


def _axis_weights(p, s, lo, hi, n):
    """(N, n) normalised 1-D Gaussian weights of centres ``p`` (N,) with std ``s`` (N,)
    at the n voxel centres of [lo, hi]; rows sum to 1 / voxel width (or 0 outside)."""
    h = (hi - lo) / n
    g = lo + (np.arange(n) + 0.5) * h
    d = (g[None, :] - p[:, None]) / s[:, None]
    w = np.exp(-0.5 * d * d)
    sums = w.sum(axis=1, keepdims=True)
    # a puff wider than its voxels: the exact density; a narrow one: its mass kept
    exact = 1.0 / (np.sqrt(2 * np.pi) * s[:, None])
    norm = np.where(s[:, None] > h, exact, 1.0 / (np.maximum(sums, 1e-300) * h))
    inside = (p > lo - 3 * s) & (p < hi + 3 * s)
    return w * norm * inside[:, None]


def splat(positions, sigma, cross_section, bbox_min, bbox_max, resolution) -> np.ndarray:
    """The extinction grid (nz, ny, nx) of puffs at ``positions`` (N, 3) with standard
    deviations ``sigma`` (N,) and optical cross sections ``cross_section`` (N,) (m^2)
    over the box [bbox_min, bbox_max], ``resolution`` = (nx, ny, nz)."""
    P = np.asarray(positions, np.float64).reshape(-1, 3)
    s = np.maximum(np.asarray(sigma, np.float64).reshape(-1), 1e-6)
    C = np.maximum(np.nan_to_num(np.asarray(cross_section, np.float64).reshape(-1)), 0.0)
    lo = np.asarray(bbox_min, np.float64)
    hi = np.asarray(bbox_max, np.float64)
    nx, ny, nz = (int(r) for r in resolution)
    ok = (C > 0) & np.all(np.isfinite(P), axis=1)
    P, s, C = P[ok], s[ok], C[ok]
    if len(P) == 0:
        return np.zeros((nz, ny, nx))
    wx = _axis_weights(P[:, 0], s, lo[0], hi[0], nx) * C[:, None]
    wy = _axis_weights(P[:, 1], s, lo[1], hi[1], ny)
    wz = _axis_weights(P[:, 2], s, lo[2], hi[2], nz)
    # grid[z, y, x] = sum_p wz[p, z] wy[p, y] wx[p, x]: one (nz ny) x N x nx product
    zy = (wz[:, :, None] * wy[:, None, :]).reshape(len(P), nz * ny)
    return (zy.T @ wx).reshape(nz, ny, nx)


def box_transforms(bbox_min, bbox_max):
    """(cube to_world, gridvolume to_world) 4x4 matrices of a box: the ``cube`` shape spans
    [-1, 1]^3, a ``gridvolume`` [0, 1]^3."""
    lo = np.asarray(bbox_min, np.float64)
    hi = np.asarray(bbox_max, np.float64)
    cube = np.eye(4)
    cube[:3, :3] = np.diag(0.5 * (hi - lo))
    cube[:3, 3] = 0.5 * (hi + lo)
    grid = np.eye(4)
    grid[:3, :3] = np.diag(hi - lo)
    grid[:3, 3] = lo
    return cube, grid


class GridUpdater:
    """Sets a ``gridvolume``'s data (``key``, e.g. ``'smoke_box.interior_medium.sigma_t.data'``)
    from a grid (nz, ny, nx) every frame; the shape must stay the same."""

    def __init__(self, params, key: str):
        if key not in params.keys():
            raise KeyError(f"smoke volume: the scene has no parameter '{key}'")
        self.params = params
        self.key = key
        self.shape = tuple(params[key].shape)

    def set(self, grid: np.ndarray) -> None:
        import drjit as dr
        import mitsuba as mi
        from ..jitutil import aligned
        g = np.asarray(grid, np.float64)
        if g.shape + (1,) != self.shape and g.shape != self.shape:
            raise ValueError(f"smoke volume: grid {g.shape} does not match {self.shape}")
        t = mi.TensorXf(mi.Float(aligned(g, np.float32, copy_limit=None)), self.shape)
        dr.eval(t)
        self.params[self.key] = t
