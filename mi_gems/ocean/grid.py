"""Sea-plane tessellations: a uniform grid and Johanson's projected grid (2004).

Both return the *undisplaced* base-plane points (x0, y0) of an n x n vertex grid in
row-major order (row j, column i -> index j n + i) plus, from :func:`grid_faces`, the
shared triangle topology; :mod:`mi_gems.ocean.waves` then displaces the points.

Projected grid (C. Johanson, "Real-time water rendering -- introducing the projected
grid concept", Lund University, 2004, sec. 2.3-2.4):

1. the 8 corners of the camera frustum (near plane, and the far plane capped at
   ``max_distance``) and its 12 edges are intersected with the two planes bounding the
   displaced surface, z = zmin and z = zmax; together with the corners lying between them
   they bound the visible part of the sea (none: the sea is not visible -> ``None``);
2. a *projector* is placed at the camera position, raised above z = zmax if the camera is
   inside the displacement slab or under the surface, with no roll, and aimed at a blend of
   the point where the (mirrored, if the camera looks up) view direction meets the sea
   plane and a point at a fixed distance along it (Johanson sec. 2.4.1);
3. the points, projected on the base plane z = 0 (and widened by the horizontal Gerstner
   displacement bound), are transformed to the projector's screen space; their bounding
   box is the *range* (Johanson's M_range);
4. every grid vertex (u, v) in [0, 1]^2 of that range is a projector ray, intersected with
   z = 0: the grid is uniform in screen space, so it is fine in the foreground and coarse
   towards the horizon, and only the visible sea is tessellated.  (One change: the rows
   of the bands that only the highest crests can bring into view -- from a camera a few
   metres above 2 m crests, half the range -- are 10 x sparser, :func:`_row_warp`.)

All coordinates are in the sea's local frame (z up).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Camera", "camera_state", "uniform_grid", "grid_faces", "grid_steps", "projected_grid",
           "frustum_sea_points", "camera_from_sensor", "Projector"]


@dataclass
class Camera:
    """A pinhole camera in the sea's local frame.

    ``to_local``-style data: ``origin`` (3,), orthonormal ``forward``, ``up`` (3,),
    ``tan_half_x`` / ``tan_half_y`` = tan of half the horizontal / vertical field of view,
    ``near`` and ``far`` clip distances (metres).
    """
    origin: np.ndarray
    forward: np.ndarray
    up: np.ndarray
    tan_half_x: float
    tan_half_y: float
    near: float = 0.01
    far: float = 1e4

    @classmethod
    def look_at(cls, origin, target, up=(0, 0, 1), fov_x: float = 60.0, aspect: float = 1.0,
                near: float = 0.01, far: float = 1e4) -> "Camera":
        o = np.asarray(origin, dtype=np.float64)
        f = np.asarray(target, dtype=np.float64) - o
        f /= np.linalg.norm(f)
        u = np.asarray(up, dtype=np.float64)
        r = np.cross(f, u)
        if np.linalg.norm(r) < 1e-9:
            r = np.cross(f, np.array([1.0, 0, 0]) if abs(f[0]) < 0.9 else np.array([0, 1.0, 0]))
        r /= np.linalg.norm(r)
        u = np.cross(r, f)
        tx = math.tan(math.radians(fov_x) / 2)
        return cls(o, f, u, tx, tx / aspect, near, far)

    @property
    def right(self) -> np.ndarray:
        r = np.cross(self.forward, self.up)
        return r / np.linalg.norm(r)

    def corners(self, max_distance: float | None = None) -> np.ndarray:
        """The 8 frustum corners (near 0-3, far 4-7) as an 8 x 3 array."""
        far = self.far if max_distance is None else min(self.far, max_distance)
        near = max(self.near, 1e-4)
        r, u, f = self.right, self.up, self.forward
        out = []
        for dist in (near, far):
            for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                d = f + sx * self.tan_half_x * r + sy * self.tan_half_y * u
                out.append(self.origin + dist * d)   # on the plane at distance `dist`
        return np.array(out)


def camera_from_sensor(sensor, world_to_local=None) -> Camera:
    """A :class:`Camera` from a Mitsuba perspective sensor (optionally into a local frame).

    ``world_to_local``: a 4x4 numpy matrix (rigid), e.g. the inverse of the sea's to_world.
    """
    import mitsuba as mi
    params = mi.traverse(sensor)
    m = np.array(sensor.world_transform().matrix, dtype=np.float64).reshape(4, 4)
    if world_to_local is not None:
        m = np.asarray(world_to_local, dtype=np.float64) @ m
    origin = m[:3, 3]
    forward = m[:3, 2] / np.linalg.norm(m[:3, 2])     # Mitsuba cameras look along local +z
    up = m[:3, 1] / np.linalg.norm(m[:3, 1])
    size = sensor.film().size()
    aspect = float(size[0]) / float(size[1])
    fov = float(params["x_fov"][0]) if hasattr(params["x_fov"], "__len__") else float(params["x_fov"])
    tx = math.tan(math.radians(fov) / 2)
    near = float(params["near_clip"]) if "near_clip" in params else 0.01
    far = float(params["far_clip"]) if "far_clip" in params else 1e4
    return Camera(origin, forward, up, tx, tx / aspect, near, far)


def camera_state(sensor) -> bytes:
    """What a projected grid depends on: the sensor's transform, field of view and film
    size, as bytes (compared by value, outside kernel recording)."""
    import mitsuba as mi
    m = np.array(sensor.world_transform().matrix, dtype=np.float64).reshape(4, 4)
    params = mi.traverse(sensor)
    fov = np.array(params["x_fov"], dtype=np.float64).reshape(-1) if "x_fov" in params \
        else np.zeros(1)
    size = np.array(sensor.film().size(), dtype=np.float64).reshape(-1)
    return np.concatenate([m.reshape(-1), fov, size]).tobytes()


def uniform_grid(size: float, resolution: int):
    """Base points of an n x n grid spanning [-size/2, size/2]^2 evenly (row-major)."""
    n = int(resolution)
    if n < 2:
        raise ValueError("uniform_grid: resolution must be >= 2")
    s = np.linspace(-0.5 * size, 0.5 * size, n)
    x, y = np.meshgrid(s, s)            # row j = y index, column i = x index
    return x.reshape(-1), y.reshape(-1)


def grid_faces(resolution: int) -> np.ndarray:
    """Triangles (2 (n-1)^2 x 3, uint32) of a row-major n x n grid, counter-clockwise when
    the columns run along +x and the rows along +y (normal +z)."""
    n = int(resolution)
    i = np.arange(n - 1)
    I, J = np.meshgrid(i, i)
    a = (J * n + I).reshape(-1)
    f = np.stack([np.stack([a, a + 1, a + n + 1], 1), np.stack([a, a + n + 1, a + n], 1)], 1)
    return f.reshape(-1, 3).astype(np.uint32)


def grid_steps(x0: np.ndarray, y0: np.ndarray, resolution: int):
    """Per-vertex base-plane step vectors (sux, suy, svx, svy) of a row-major n x n grid:
    half the distance vector between the two neighbours along a column (u) and along a
    row (v) -- central differences, one-sided on the border.  What the anti-aliasing
    filter of :func:`mi_gems.ocean.waves.antialias_weight_dr` reads."""
    n = int(resolution)
    X = np.asarray(x0, np.float64).reshape(n, n)
    Y = np.asarray(y0, np.float64).reshape(n, n)
    out = []
    for axis in (1, 0):                     # u: along a row (columns), v: across rows
        for A in (X, Y):
            out.append(np.gradient(A, axis=axis).reshape(-1))
    return tuple(out)


def frustum_sea_points(camera: Camera, zmin: float, zmax: float,
                       max_distance: float | None = None) -> np.ndarray:
    """Johanson step 1: frustum edges x {z = zmin, z = zmax} plus corners inside the slab."""
    c = camera.corners(max_distance)
    edges = [(0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4),
             (0, 4), (1, 5), (2, 6), (3, 7)]
    pts = [p for p in c if zmin <= p[2] <= zmax]
    for plane in (zmin, zmax):
        for a, b in edges:
            za, zb = c[a][2] - plane, c[b][2] - plane
            if za * zb <= 0 and za != zb:
                t = za / (za - zb)
                pts.append(c[a] + t * (c[b] - c[a]))
    return np.array(pts).reshape(-1, 3)


@dataclass
class Projector:
    origin: np.ndarray
    forward: np.ndarray
    right: np.ndarray
    up: np.ndarray
    u_range: tuple
    v_range: tuple


def _projector_basis(origin, aim, hint):
    f = aim - origin
    f /= np.linalg.norm(f)
    z = np.array([0.0, 0.0, 1.0])
    r = np.cross(f, z)                     # no roll: right stays horizontal
    if np.linalg.norm(r) < 1e-6:           # looking straight down: use the camera's heading
        r = np.cross(f, hint)
        if np.linalg.norm(r) < 1e-6:
            r = np.array([1.0, 0.0, 0.0])
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    return f, r, u


def _row_warp(camera, origin, fwd, up, v_rng, n, max_distance, weight):
    """Row coordinates v of the projector screen, uniform but for the bands that only a
    crest can bring into view.

    The range [v0, v1] covers the whole displacement slab; the camera sees the sea at
    rest (z = 0) only over [vb0, vb1] inside it.  From a low camera the outer bands (the
    strip just in front of the camera that only the highest crests reach) take a large
    share of the projector's screen -- half the rows at 5 m above 2 m crests -- and the
    visible sea would get the rest.  The outer bands are given ``weight`` x their share
    (a piecewise-linear warp of uniform rows, monotone, so the grid stays a grid)."""
    v0, v1 = v_rng
    pts = frustum_sea_points(camera, 0.0, 0.0, max_distance)
    if weight >= 1.0 or pts.shape[0] == 0:
        return np.linspace(v0, v1, n)
    d = pts - origin
    depth = d @ fwd
    ok = depth > 1e-9
    if not np.any(ok):
        return np.linspace(v0, v1, n)
    sv = (d[ok] @ up) / depth[ok]
    vb0, vb1 = max(v0, float(sv.min())), min(v1, float(sv.max()))
    if vb1 <= vb0:
        return np.linspace(v0, v1, n)
    knots_v = np.array([v0, vb0, vb1, v1])
    lengths = np.diff(knots_v) * np.array([weight, 1.0, weight])
    knots_t = np.concatenate([[0.0], np.cumsum(lengths)]) / max(lengths.sum(), 1e-300)
    return np.interp(np.linspace(0.0, 1.0, n), knots_t, knots_v)


def projected_grid(camera: Camera, resolution: int, zmin: float, zmax: float,
                   horizontal_margin: float = 0.0, max_distance: float | None = 2000.0,
                   aim_distance: float | None = None, return_projector: bool = False,
                   slab_row_weight: float = 0.1):
    """Johanson's projected grid: base points (x0, y0) of an n x n grid, or ``None`` when
    no part of the sea's displacement slab [zmin, zmax] is inside the frustum.

    ``horizontal_margin``: bound on the horizontal displacement (sum Q_i A_i) by which the
    visible region is widened so that displaced vertices still cover the screen edges.
    ``slab_row_weight``: relative row density of the bands only crests can bring into
    view (:func:`_row_warp`; 1 = Johanson's uniform rows).
    """
    n = int(resolution)
    if n < 2:
        raise ValueError("projected_grid: resolution must be >= 2")
    zmin, zmax = float(min(zmin, zmax)), float(max(zmin, zmax))
    pts = frustum_sea_points(camera, zmin, zmax, max_distance)
    if pts.shape[0] == 0:
        return None
    base = pts[:, :2]
    m = float(horizontal_margin)
    if m > 0:
        offs = np.array([[0, 0], [m, 0], [-m, 0], [0, m], [0, -m]], dtype=np.float64)
        base = (base[None, :, :] + offs[:, None, :]).reshape(-1, 2)
    P = np.concatenate([base, np.zeros((base.shape[0], 1))], axis=1)

    # Johanson 2.4.1: projector position never inside (or under) the displacement slab
    slab = max(zmax - zmin, 1e-3)
    elevation = zmax + max(0.05 * slab, 0.25)
    origin = camera.origin.copy()
    if origin[2] < elevation:
        origin[2] = elevation
    f = camera.forward.copy()
    heading = np.array([f[0], f[1], 0.0])
    if np.linalg.norm(heading) < 1e-9:
        heading = np.array([camera.up[0], camera.up[1], 0.0])
    heading /= max(np.linalg.norm(heading), 1e-12)
    if f[2] > 0:                           # camera looking up: mirror the view direction
        f[2] = -f[2]
    if aim_distance is None:
        aim_distance = max(10.0 * slab, 2.0 * origin[2])
    for _attempt in range(40):
        h = origin[2]
        fz = min(f[2], -1e-6)
        a1 = origin + f * (h / -fz)        # view ray meets the base plane
        a2 = origin + f * aim_distance
        a2[2] = 0.0                        # fixed-distance point projected on the plane
        wgt = abs(fz)
        aim = wgt * a1 + (1 - wgt) * a2
        aim[2] = 0.0
        fwd, right, up = _projector_basis(origin, aim, heading)
        v = P - origin
        depth = v @ fwd
        if np.all(depth > 1e-6 * max(1.0, h)):
            break
        origin[2] = 2.0 * origin[2] + 1.0  # some points behind the projector: raise it
    else:
        return None
    su = (v @ right) / depth
    sv = (v @ up) / depth
    u_rng = (float(su.min()), float(su.max()))
    v_rng = (float(sv.min()), float(sv.max()))
    uu = np.linspace(u_rng[0], u_rng[1], n)
    vv = _row_warp(camera, origin, fwd, up, v_rng, n, max_distance, slab_row_weight)
    U, V = np.meshgrid(uu, vv)
    d = fwd[None, :] + U.reshape(-1, 1) * right[None, :] + V.reshape(-1, 1) * up[None, :]
    dz = np.minimum(d[:, 2], -1e-12)       # every ray of the range points down (no roll)
    t = -origin[2] / dz
    x0 = origin[0] + t * d[:, 0]
    y0 = origin[1] + t * d[:, 1]
    if return_projector:
        return x0, y0, Projector(origin, fwd, right, up, u_rng, v_rng)
    return x0, y0
