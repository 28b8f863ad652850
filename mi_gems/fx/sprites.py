"""Particles as one mesh each: camera-facing sprites and tumbling triangles; sprite patterns.

Geometry (numpy, vectorised over particles; what the ``particles`` shape uploads):

* :func:`billboards` -- one quad per particle, centred on it, facing the camera's
  position, its v axis along the world's up projected onto the sprite plane (so a
  pattern's bottom is the side away from the sun in the sky), optionally turned in its
  plane; texcoords (0, 0) at the bottom left.  A particle of size 0 (dead) is a
  zero-area quad: buffers never change size, kernels never recompile.
* :func:`tumbling` -- one triangle per particle: a splinter template (:func:`splinters`)
  scaled by the particle's size and turned by its orientation quaternion.

Patterns (``sprite`` texture): a sprite is a thin slab whose optical depth is
fade * P(u, v, w), opacity 1 - exp(-fade P); ``w`` is the particle's phase (the talk's
"3-D texture": an animated pattern, or a choice among variants).

* :func:`puff_pattern` -- eq. (5) of :mod:`mi_gems.fx.laws`: a Gaussian puff seen from any
  side, P = exp(-b^2 / (2 s^2)) with the sprite half-width 3.5 s, so fade is the puff's
  central optical depth C / (2 pi s^2);
* :func:`smoke_pattern` -- the puff modulated by periodic fractal noise (billows that
  roll as w advances), its integral kept equal to the puff's (the same optical mass);
* :func:`droplet_pattern` -- clusters of opaque droplets (sizes from a power law) in a
  faint mist, one arrangement per layer of w.
"""
from __future__ import annotations

import math

import numpy as np

from .laws import PUFF_HALF_WIDTH
from .motion import quat_rotate

__all__ = ["sprite_faces", "billboards", "splinters", "tumbling", "triangle_faces",
           "puff_pattern", "smoke_pattern", "droplet_pattern", "PATTERNS", "wood_colours"]


def sprite_faces(n: int) -> np.ndarray:
    """(2n, 3) faces of n quads whose corners are vertices 4i .. 4i + 3."""
    b = 4 * np.arange(n, dtype=np.int64)[:, None]
    return np.concatenate([b + [0, 1, 2], b + [0, 2, 3]], axis=1).reshape(-1, 3)


_CORNERS = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
_UV = 0.5 * (_CORNERS + 1.0)


def billboards(centres, half, eye, up=(0.0, 0.0, 1.0), angle=None):
    """Vertices (4N, 3) and texcoords (4N, 2) of camera-facing quads of half-width
    ``half`` (N,) centred on ``centres`` (N, 3), facing the point ``eye`` (3,);
    ``angle`` (N,) turns each quad in its own plane (radians)."""
    c = np.asarray(centres, np.float64).reshape(-1, 3)
    s = np.maximum(np.nan_to_num(np.asarray(half, np.float64).reshape(-1), nan=0.0), 0.0)
    c = np.nan_to_num(c)
    n = len(c)
    d = c - np.asarray(eye, np.float64)
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    upv = np.asarray(up, np.float64) / max(np.linalg.norm(up), 1e-12)
    r = np.cross(d, upv)
    rl = np.linalg.norm(r, axis=1, keepdims=True)
    # looking straight along up: any right vector orthogonal to d
    alt = np.cross(d, np.array([1.0, 0.0, 0.0]) if abs(upv[0]) < 0.9 else np.array([0.0, 1.0, 0.0]))
    r = np.where(rl > 1e-6, r / np.maximum(rl, 1e-12), alt / np.maximum(np.linalg.norm(alt, axis=1, keepdims=True), 1e-12))
    u = np.cross(r, d)
    if angle is not None:
        a = np.asarray(angle, np.float64).reshape(-1, 1)
        r, u = np.cos(a) * r + np.sin(a) * u, -np.sin(a) * r + np.cos(a) * u
    V = (c[:, None, :] + s[:, None, None] * (_CORNERS[None, :, 0:1] * r[:, None, :]
                                            + _CORNERS[None, :, 1:2] * u[:, None, :]))
    return V.reshape(4 * n, 3), np.tile(_UV, (n, 1))


def triangle_faces(n: int) -> np.ndarray:
    return np.arange(3 * n, dtype=np.int64).reshape(n, 3)


def splinters(n: int, seed: int = 0) -> np.ndarray:
    """(n, 3, 3) splinter triangles of unit half-length in their own frame: long and
    thin (width 0.1 to 0.45 of the length), the apex anywhere along the side."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, 99]))
    w = rng.uniform(0.1, 0.45, n)
    t = rng.uniform(-0.6, 0.6, n)
    T = np.zeros((n, 3, 3))
    T[:, 0, 0] = -1.0
    T[:, 1, 0] = 1.0
    T[:, 2, 0] = t
    T[:, 2, 1] = w
    T[:, :, 1] -= w[:, None] / 3.0                     # centroid at the origin
    T[:, :, 0] -= (t / 3.0)[:, None]
    return T


def tumbling(centres, sizes, q, templates):
    """Vertices (3N, 3) of the splinters ``templates`` (N, 3, 3) scaled by ``sizes`` (N,),
    turned by the unit quaternions ``q`` (N, 4), at ``centres`` (N, 3)."""
    c = np.nan_to_num(np.asarray(centres, np.float64).reshape(-1, 3))
    s = np.maximum(np.nan_to_num(np.asarray(sizes, np.float64).reshape(-1)), 0.0)
    P = quat_rotate(np.asarray(q, np.float64), templates * s[:, None, None])
    return (c[:, None, :] + P).reshape(-1, 3)


def wood_colours(n: int, seed: int = 0) -> np.ndarray:
    """(n, 3) linear RGB of splinters: the hull's dark planking, its ochre gun-deck band,
    pale fresh-split wood."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, 7]))
    palette = np.array([[0.045, 0.028, 0.016], [0.08, 0.05, 0.025], [0.30, 0.20, 0.07],
                        [0.42, 0.30, 0.16], [0.02, 0.018, 0.016]])
    pick = rng.choice(len(palette), n, p=[0.35, 0.25, 0.15, 0.2, 0.05])
    return palette[pick] * rng.uniform(0.75, 1.25, (n, 1))


# --------------------------------------------------------------------------------------
# patterns: arrays (frames, res, res) of the optical-depth profile P(u, v, w)
# --------------------------------------------------------------------------------------
def _uv(res: int):
    g = (np.arange(res) + 0.5) / res
    u, v = np.meshgrid(g, g, indexing="xy")            # [v, u]
    return u, v


def puff_pattern(res: int = 64, frames: int = 1, seed: int = 0) -> np.ndarray:
    """Eq. (5): exp(-b^2 / (2 s^2)), b the distance from the centre; the sprite's
    half-width is :data:`~mi_gems.fx.laws.PUFF_HALF_WIDTH` s, and the profile tapers to 0
    between 3 s and the rim (a round sprite: 0.6 % of the puff's optical mass is lost)."""
    u, v = _uv(res)
    b = PUFF_HALF_WIDTH * np.hypot(2 * u - 1, 2 * v - 1)     # in units of s
    edge = np.clip((PUFF_HALF_WIDTH - b) / (PUFF_HALF_WIDTH - 3.0), 0.0, 1.0)
    P = np.exp(-0.5 * b * b) * edge * edge * (3.0 - 2.0 * edge)
    return np.broadcast_to(P, (frames, res, res)).copy()


def _periodic_noise(shape, seed: int, slope: float = 2.2) -> np.ndarray:
    """Zero-mean, unit-variance noise periodic along every axis: white noise shaped in
    Fourier space by |k|^-slope (fractal billows)."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, 31]))
    ks = np.meshgrid(*[np.fft.fftfreq(n) * n for n in shape], indexing="ij")
    k = np.sqrt(sum(kk * kk for kk in ks))
    amp = np.where(k > 0, np.maximum(k, 1.0) ** -slope, 0.0)
    spec = np.fft.fftn(rng.normal(size=shape)) * amp
    n = np.real(np.fft.ifftn(spec))
    return (n - n.mean()) / max(n.std(), 1e-12)


def smoke_pattern(res: int = 64, frames: int = 16, seed: int = 0, roughness: float = 0.45) -> np.ndarray:
    """The puff times exp(roughness * noise(u, v, w)) (log-normal billows, never a hole),
    rescaled per frame so that its integral equals the puff's (the sprite carries the
    puff's optical mass)."""
    P = puff_pattern(res, frames)
    n = _periodic_noise((frames, res, res), seed)
    M = P * np.exp(roughness * n)
    return M * (P.sum(axis=(1, 2)) / np.maximum(M.sum(axis=(1, 2)), 1e-12))[:, None, None]


def droplet_pattern(res: int = 64, frames: int = 8, seed: int = 0, droplets: int = 36) -> np.ndarray:
    """Per frame, ``droplets`` opaque drops (optical depth 8, anti-aliased edge) scattered
    about the centre (radii from a power law, a few large ones), over a faint mist."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, 53]))
    u, v = _uv(res)
    out = np.empty((frames, res, res))
    mist = 0.25 * puff_pattern(res)[0]
    px = 1.0 / res
    for f in range(frames):                              # a few frames, vectorised over pixels
        c = 0.5 + 0.2 * rng.normal(size=(droplets, 2))
        c = np.clip(c, 0.12, 0.88)
        r = 0.018 * (1.0 - rng.random(droplets)) ** -0.45
        r = np.minimum(r, 0.09)
        dist = np.hypot(u[None] - c[:, 0, None, None], v[None] - c[:, 1, None, None])
        cover = np.clip((r[:, None, None] - dist) / px + 0.5, 0.0, 1.0)
        out[f] = mist + 8.0 * np.minimum(cover.sum(axis=0), 1.0)
    return out


PATTERNS = {"puff": puff_pattern, "smoke": smoke_pattern, "droplets": droplet_pattern}
