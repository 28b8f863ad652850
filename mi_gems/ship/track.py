"""The ``ship_rig`` kind of ``*.anim.json``: rigging and sails that follow the ship.

``{"type": "ship_rig", "ship": ID, "ropes": {"running": CURVE_ID, ...} | [CURVE_ID, ...],
"sway": [CURVE_ID, ...], "sails": MESH_ID | null, "rope_solver": {...}, "sail_solver": {...},
"wind": [x, y, z]}``

Every frame the curve shapes in ``ropes`` and the mesh ``sails`` are moved with the
ship's instance ``ID`` (its ``to_world``, set by the ``boat`` track declared before this
one); the ropes named in ``sway`` hang on the particle solver with both ends pinned to
the ship (:class:`mi_gems.ship.rigging.RopeSim`), the sails are cloth
(:class:`mi_gems.sim.cloth.Cloth`) pinned where they are bent to spars and sheets
(the pins are the vertices of the loaded mesh that the ship's sail generator pins),
filled by the wind (solver ``wind`` and ``wind_drag``).  The scene loads these shapes in
world space at the ship's loaded placement (a ``to_world`` equal to the ship's); the
track works in the ship frame of that placement.  Phone-wire ropes are re-clamped to the
camera after every move (:class:`mi_gems.ship.phonewire.PhoneWires`).
"""
from __future__ import annotations

import numpy as np

from ..errors import UserError
from ..jitutil import to_jit
from ..sim.particles import SolverParams, rigid_inverse, transform_points
from ..sim.sequence import register_track

__all__ = ["ShipRigTrack"]


def _solver(d: dict, defaults: dict, who: str) -> SolverParams:
    from dataclasses import fields
    names = {f.name for f in fields(SolverParams)}
    bad = [k for k in d if k not in names]
    if bad:
        raise UserError(f"animate: ship_rig {who}: unknown field(s) {bad}")
    v = {**defaults, **{k: (tuple(x) if isinstance(x, list) else x) for k, x in d.items()}}
    return SolverParams(**v)


class ShipRigTrack:
    def __init__(self, d: dict, ctx):
        import mitsuba as mi
        from .phonewire import PhoneWires
        self.params = ctx.params
        self.ship = d.get("ship", "ship")
        key = f"{self.ship}.to_world"
        if key not in self.params.keys():
            raise UserError(f"animate: ship_rig: scene has no instance '{self.ship}' with a to_world")
        self.M0 = np.array(self.params[key].matrix, np.float64).reshape(4, 4)
        M0i = rigid_inverse(self.M0)
        ropes = d.get("ropes", [])
        ropes = list(ropes.values()) if isinstance(ropes, dict) else list(ropes)
        self.sway = set(d.get("sway", []))
        wind = tuple(d.get("wind", (0.0, 0.0, 0.0)))
        self.wires = PhoneWires(ctx.scene, self.params)
        self.ropes = {}
        for rid in ropes:
            k = f"{rid}.control_points"
            if k not in self.params.keys():
                raise UserError(f"animate: ship_rig: scene has no curve shape '{rid}'")
            src = self.wires.shapes[rid]["true"] if rid in self.wires.shapes else self.params[k]
            cp = np.array(src, np.float64).reshape(-1, 4)
            seg = np.array(self.params[f"{rid}.segment_indices"], np.int64)
            local = cp.copy()
            local[:, :3] = transform_points(M0i, cp[:, :3])
            entry = {"local": local, "sim": None}
            if rid in self.sway:
                from .rigging import RopeSim
                strands, idx = _equal_strands(seg, local[:, :3])
                if strands is None:
                    raise UserError(f"animate: ship_rig: rope shape '{rid}' must hold strands of "
                                    "equal point counts to sway")
                p = _solver(d.get("rope_solver", {}), {"iterations": 20, "damping": 0.02,
                            "frame": "head", "tethers": False, "wind": wind,
                            "wind_drag": 0.3}, "rope_solver")
                entry["sim"] = RopeSim(strands, p, transform=self.M0)
                entry["idx"] = idx
            self.ropes[rid] = entry
        self.sails = d.get("sails")
        self.cloth = None
        if self.sails:
            vk = f"{self.sails}.vertex_positions"
            if vk not in self.params.keys():
                raise UserError(f"animate: ship_rig: scene has no mesh '{self.sails}'")
            from ..sim.cloth import Cloth
            from .ship import Ship
            V = np.array(self.params[vk], np.float64).reshape(-1, 3)
            F = np.array(self.params[f"{self.sails}.faces"], np.int64).reshape(-1, 3)
            local = transform_points(M0i, V)
            sails = Ship().sails
            if len(sails.weights) != len(V):
                raise UserError(f"animate: ship_rig: mesh '{self.sails}' is not the ship's sail "
                                f"mesh ({len(V)} vertices, the generator makes {len(sails.weights)})")
            p = _solver(d.get("sail_solver", {}), {"iterations": 12, "damping": 0.05,
                        "frame": "head", "wind": wind, "wind_drag": 0.8}, "sail_solver")
            self.cloth = Cloth(local, F, sails.weights, bending=True, params=p, transform=self.M0)

    def _M(self):
        return np.array(self.params[f"{self.ship}.to_world"].matrix, np.float64).reshape(4, 4)

    def step(self, t: float, dt: float):
        M = self._M()
        for e in self.ropes.values():
            if e["sim"] is not None:
                e["sim"].step(dt, M)
        if self.cloth is not None:
            self.cloth.step(dt, M)

    def apply(self, scene, params, t):
        import mitsuba as mi
        M = self._M()
        for rid, e in self.ropes.items():
            cp = e["local"].copy()
            if e["sim"] is not None:
                cp[e["idx"], :3] = e["sim"].local().reshape(-1, 3)
            cp[:, :3] = transform_points(M, cp[:, :3])
            flat = to_jit(cp, mi.Float)
            if rid in self.wires.shapes:
                self.wires.set_true_points(rid, flat)
            else:
                params[f"{rid}.control_points"] = flat
        if self.cloth is not None:
            # the cloth in the ship frame of its last step, placed by the ship's transform of
            # this frame (so pins and hull never drift apart by a frame)
            local = transform_points(rigid_inverse(self.cloth.system.T), self.cloth.positions())
            P = transform_points(M, local)
            params[f"{self.sails}.vertex_positions"] = to_jit(P, mi.Float)
            nk = f"{self.sails}.vertex_normals"
            if nk in params.keys() and len(params[nk]):
                from ..sim.cloth import vertex_normals
                N = vertex_normals(P, self.cloth.faces)
                params[nk] = to_jit(N, mi.Float)
        self.wires.update(0, apply=False)


def _equal_strands(seg: np.ndarray, pts: np.ndarray):
    """(S, P, 3) strands and their point indices from linear-curve segment indices, or
    (None, None) when the strands' point counts differ."""
    from .phonewire import strands_of
    starts, counts = strands_of(seg)
    # drop the writer's sentinel strand (degenerate, last)
    if len(counts) > 1 and counts[-1] != counts[0]:
        starts, counts = starts[:-1], counts[:-1]
    if len(counts) == 0 or len(set(counts.tolist())) != 1:
        return None, None
    P = int(counts[0])
    idx = starts[:, None] + np.arange(P)[None, :]
    return pts[idx], idx.ravel()


register_track("ship_rig", lambda d, ctx: ShipRigTrack(d, ctx))
