"""Benchmark ``ship_buoyancy``: the real hull's buoyancy and dynamics against independent
figures (issue 17: "its buoyancy computed from the hull's actual submerged volume").

* Submerged volume and centre of buoyancy of the bundled hull (level at the design
  draught, heeled 10 and 25 degrees): :func:`mi_gems.sim.boat.submerged` (divergence
  theorem over the clipped mesh) against an independent estimate that shares no code with
  it -- vertical rays through the hull mesh traced by Mitsuba, the inside length of each
  column below the waterline summed from the signed crossings (a stratified midpoint rule
  over ``NX x NY`` columns); the time of each.
* The waterplane (area, second moments about the centreline and the centre of
  flotation) from the same rays (thin slabs either side of the waterline), and from it
  the hydrostatic periods 2 pi sqrt(m / k) of heave, roll and pitch (k = rho g A_wp,
  m g GM); against the free, undamped oscillations of :class:`mi_gems.sim.boat.Boat` at
  the ship's declared parameters (``Ship.boat_params``).  Heave and pitch of this hull
  are coupled (its centre of flotation is not below the centre of mass, and the two
  periods are close), which moves each by ~1 %; roll is uncoupled.  ``linear_periods``:
  the uncoupled and coupled periods of the linearised boat (its own stiffness matrix).
* The ship dropped 1 m above its rest height settles at the design draught.
"""
from __future__ import annotations

import math
import time

import numpy as np

from mi_gems.bench import benchmark


def _columns(V, F, level, nx, ny, seed=7):
    """(inside length below ``level`` per column, its z moment, column x, y, cell area)
    from upward rays through the closed mesh (V, F): every crossing adds sign(n_z) *
    min(z, level) (entering where n_z < 0)."""
    import mitsuba as mi
    mesh = mi.Mesh("hull", len(V), len(F), has_vertex_normals=False)
    p = mi.traverse(mesh)
    p["vertex_positions"] = mi.Float(np.asarray(V, np.float32).ravel())
    p["faces"] = mi.UInt32(np.asarray(F, np.uint32).ravel())
    p.update()
    scene = mi.load_dict({"type": "scene", "hull": mesh})
    lo, hi = V.min(axis=0) - 0.01, V.max(axis=0) + 0.01
    rng = np.random.default_rng(seed)
    gx = lo[0] + (np.arange(nx) + rng.random(nx)) / nx * (hi[0] - lo[0])
    gy = lo[1] + (np.arange(ny) + rng.random(ny)) / ny * (hi[1] - lo[1])
    cell = (hi[0] - lo[0]) / nx * (hi[1] - lo[1]) / ny
    X, Y = (a.ravel() for a in np.meshgrid(gx, gy, indexing="ij"))
    out = []
    for lev in np.atleast_1d(level):
        L, Mz = np.zeros(len(X)), np.zeros(len(X))
        oz = np.full(len(X), lo[2] - 1.0)
        idx = np.arange(len(X))
        for _ in range(64):                         # one pass per crossing, not per column
            if len(idx) == 0:
                break
            si = scene.ray_intersect(mi.Ray3f(
                mi.Point3f(X[idx].astype(np.float32), Y[idx].astype(np.float32),
                           oz[idx].astype(np.float32)), mi.Vector3f(0, 0, 1)))
            ok = np.array(si.is_valid())
            idx, z = idx[ok], np.array(si.p.z, np.float64)[ok]
            s = np.sign(np.array(si.n.z, np.float64)[ok])
            zc = np.minimum(z, lev)
            L[idx] += s * zc
            Mz[idx] += s * 0.5 * zc * zc
            oz[idx] = z + 1e-4
        out.append((L, Mz))
    return out, X, Y, cell


def _period(series, dt):
    s = np.asarray(series) - np.mean(series)
    zc = np.nonzero((s[:-1] < 0) & (s[1:] >= 0))[0]
    tz = zc + (-s[zc]) / (s[zc + 1] - s[zc])
    return float(np.diff(tz).mean() * dt)


def linear_periods(boat) -> dict:
    """Periods of the boat's linearised heave / pitch / roll about its calm rest state:
    the 3x3 stiffness K = -dF/dq of :meth:`Boat.forces` (central differences), uncoupled
    2 pi sqrt(M_ii / K_ii) and coupled (eigenvalues of M^-1 K)."""
    q0 = np.array([boat.equilibrium_draught_z(), 0.0, 0.0])
    e = np.array([1e-3, 1e-4, 1e-4])
    K = np.zeros((3, 3))
    for j in range(3):
        dq = np.zeros(3)
        dq[j] = e[j]
        fp = boat.forces(0.0, q0[0] + dq[0], q0[1:] + dq[1:])[:3]
        fm = boat.forces(0.0, q0[0] - dq[0], q0[1:] - dq[1:])[:3]
        K[:, j] = -(np.array(fp) - np.array(fm)) / (2 * e[j])
    M = np.diag([boat.p.mass, *boat.p.inertia])
    w2 = np.sort(np.linalg.eigvals(np.linalg.solve(M, K)).real)
    return {"uncoupled_heave_pitch_roll_s": [2 * math.pi * math.sqrt(M[i, i] / K[i, i])
                                              for i in range(3)],
            "coupled_s": sorted((2 * math.pi / np.sqrt(w2)).tolist())}


@benchmark("ship_buoyancy")
def bench_ship_buoyancy(quick: bool = False) -> dict:
    from mi_gems.ship import Ship
    from mi_gems.sim.boat import Boat, BoatParams, Hull, flat_surface, rotation_xyz, submerged
    ship = Ship()
    H = ship.hull_mesh()
    V, F = H.vertices, H.faces
    hull = Hull(V, F)
    d0 = ship.form.draught
    nx, ny = (240, 800) if quick else (700, 2400)
    out = {"hull_triangles": int(len(F)), "design_draught_m": d0, "ray_columns": [nx, ny]}
    # level, at the design draught; and thin slabs for the waterplane
    dz = 0.02
    t = time.perf_counter()
    cols, X, Y, cell = _columns(V, F, [d0, d0 + dz, d0 - dz], nx, ny)
    t_rays = time.perf_counter() - t
    (L, Mz), (Lp, _), (Lm, _) = cols
    Vr = L.sum() * cell
    cbr = np.array([(L * X).sum(), (L * Y).sum(), Mz.sum()]) * cell / Vr
    t = time.perf_counter()
    Vd, cbd = hull.displacement(d0)
    t_div = time.perf_counter() - t
    out.update(volume_divergence_m3=Vd, volume_rays_m3=Vr, volume_rel_diff=Vd / Vr - 1,
               cb_divergence_m=cbd.tolist(), cb_rays_m=cbr.tolist(),
               cb_max_abs_diff_m=float(np.abs(cbd - cbr).max()),
               time_divergence_s=t_div, time_rays_3_levels_s=t_rays)
    w = (Lp - Lm) / (2 * dz)
    A = w.sum() * cell
    yF = (w * Y).sum() * cell / A
    IT, IL = (w * X * X).sum() * cell, (w * (Y - yF) ** 2).sum() * cell
    dVdd = (hull.displacement(d0 + dz)[0] - hull.displacement(d0 - dz)[0]) / (2 * dz)
    out.update(waterplane_area_rays_m2=A, dV_dd_divergence_m2=dVdd)
    # heeled
    for phi in (10.0, 25.0):
        R = rotation_xyz(0.0, math.radians(phi), 0.0)
        Vh = V @ R.T
        vol, c = submerged(Vh, F, d0 - Vh[:, 2])
        ((Lh, _),), Xh, _, ch = _columns(Vh, F, [d0], nx, ny)
        vr = Lh.sum() * ch
        xr = (Lh * Xh).sum() * ch / vr
        out[f"heel_{phi:g}deg"] = {"volume_divergence_m3": vol, "volume_rays_m3": vr,
                                   "volume_rel_diff": vol / vr - 1, "x_B_divergence_m": c[0],
                                   "x_B_rays_m": xr}
    # dynamics at the declared parameters
    bp = ship.boat_params()
    m, KG = bp["mass"], bp["center_of_mass"][2]
    rho, g = 1025.0, 9.81
    GM_T = cbr[2] + IT / Vr - KG
    GM_L = cbr[2] + IL / Vr - KG
    hydro = {"heave": 2 * math.pi * math.sqrt(m / (rho * g * A)),
             "roll": 2 * math.pi * math.sqrt(bp["inertia"][1] / (m * g * GM_T)),
             "pitch": 2 * math.pi * math.sqrt(bp["inertia"][0] / (m * g * GM_L))}
    out.update(GM_T_m=GM_T, GM_L_m=GM_L)

    def params(**kw):
        return BoatParams(mass=m, center_of_mass=tuple(bp["center_of_mass"]),
                          inertia=tuple(bp["inertia"]), **kw)
    dt, T = (1 / 120, 20.0) if quick else (1 / 240, 60.0)
    for kind, amp in (("heave", 0.05), ("roll", math.radians(1.0)), ("pitch", math.radians(0.3))):
        b = Boat(hull, flat_surface(0.0), params(drag_linear=(0.0, 0.0, 0.0), max_substep=dt))
        if kind == "heave":
            b.z += amp
        else:
            b.angles = np.array([0.0, amp]) if kind == "roll" else np.array([amp, 0.0])
        s = []
        for _ in range(int(T / dt)):
            b.step(dt)
            s.append(b.z if kind == "heave" else b.angles[1 if kind == "roll" else 0])
        Ts = _period(s, dt)
        out[f"period_{kind}"] = {"boat_s": Ts, "hydrostatic_s": hydro[kind],
                                 "rel_diff": Ts / hydro[kind] - 1}
    b = Boat(hull, flat_surface(0.0), params(), z=KG - d0 + 1.0)
    out["linear_periods"] = linear_periods(b)
    for _ in range(900):
        b.step(1 / 30)
    out.update(settled_draught_m=-b.keel_depth(), settled_angles_deg=np.degrees(b.angles).tolist())
    return out
