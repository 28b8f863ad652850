"""Clear Sailing's ship: phone-wire ropes against the true ropes; the four lights against
the path-traced ship.

* ``ship_ropes``: the ship's rigging (shrouds, stays, ratlines, lifts, braces; true radii
  1.2-3.5 cm) at four distances (80-640 m, every rope well below a pixel) against a white
  sky, black ropes, so the image is 1 - coverage.  Reference: the true (unclamped) ropes
  at high spp.  Families: ``phonewire`` (radii clamped to half a pixel, opacity true /
  clamped radius; Persson 2012) and ``unclamped`` (the true ropes, the reference's own
  estimator) over spp, plus the clamp width ``min_pixel_width`` at 4 spp.  ``extra``: the
  coverage of each rigging (by distance) for the reference and both families at their
  highest spp; a rope that got darker or lighter with distance shows there as a ratio
  away from 1.
* ``ship_lighting_shade`` / ``ship_lighting_sun``: ``shiplight`` (the talk's four lights:
  sun with a depth-map shadow, sky diffuse + specular, ambient, the sea's light) against
  the path-traced ship in clear_sailing.xml (same sunsky, sea, materials), seen from the
  shaded side with the sun behind the sails and from the sunny side; ship pixels only.
  Families: shiplight over spp, the depth map's resolution and PCF, and path tracing at
  low spp (the same time budget, the noise it costs).
"""
from __future__ import annotations

import hashlib
import math

import numpy as np

from mi_gems.validate import Case, Point, Render

DISTANCES = (80.0, 160.0, 320.0, 640.0)
CENTRES = (0.235, 0.625, 0.82, 0.94)      # image x of each rigging (fraction of the width)
FOV = 40.0
CLASSES = ("standing", "ratlines", "running")


def _files():
    from mi_gems.paths import SCENES_DIR
    return {c: SCENES_DIR / "data" / f"ship_rigging_{c}.txt" for c in CLASSES}


def _digest() -> str:
    h = hashlib.sha256()
    for f in _files().values():
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def ropes_dict(clamped: bool, width: int, height: int, spp: int,
               min_pixel_width: float = 1.0) -> dict:
    import mitsuba as mi
    T = mi.ScalarTransform4f
    t = math.tan(math.radians(FOV) / 2)
    # every rope a ray crosses is one path vertex (a null interaction): room for many
    d = {"type": "scene", "integrator": {"type": "path", "max_depth": 64, "rr_depth": 64},
         "camera": {"type": "perspective", "fov": FOV, "near_clip": 1.0, "far_clip": 1e5,
                    "to_world": T().look_at(origin=[0, 0, 12], target=[0, 1, 12], up=[0, 0, 1]),
                    "sampler": {"type": "independent", "sample_count": spp},
                    "film": {"type": "hdrfilm", "width": width, "height": height,
                             "rfilter": {"type": "box"}, "pixel_format": "rgb"}},
         "sky": {"type": "constant", "radiance": 1.0}}
    from mi_gems.ship.rigging import RADII
    black = {"type": "diffuse", "reflectance": 0.0}
    for k, (dist, cx) in enumerate(zip(DISTANCES, CENTRES)):
        x = (2 * cx - 1) * dist * t
        M = T().translate([x, dist, 0.0]).rotate([0, 0, 1], 50.0)
        for c, f in _files().items():
            bsdf = ({"type": "phonewire", "radius": RADII[c], "min_pixel_width": min_pixel_width,
                     "material": black} if clamped else black)
            d[f"r{k}_{c}"] = {"type": "linearcurve", "filename": str(f), "to_world": M,
                              "bsdf": bsdf}
    return d


def _render(clamped, size, spp, mpw=1.0):
    key = f"ship_ropes|{clamped}|{size}|{mpw}|{DISTANCES}|{CENTRES}|{FOV}|{_digest()}"
    return Render(lambda: ropes_dict(clamped, size[0], size[1], spp, mpw), spp=spp, size=size,
                  key=key)


def _columns(width: int):
    """Column ranges of the four riggings (split half-way between their centres)."""
    c = np.array(CENTRES) * width
    edges = np.concatenate([[0], 0.5 * (c[1:] + c[:-1]), [width]]).round().astype(int)
    return [(edges[i], edges[i + 1]) for i in range(len(c))]


def coverage_by_distance(img: np.ndarray) -> list[float]:
    cov = 1.0 - img[..., :3].mean(axis=-1)
    return [float(cov[:, a:b].sum()) for a, b in _columns(img.shape[1])]


def _ropes_extra(ref, tops):
    def extra(quick: bool) -> dict:
        from mi_gems.validate import reference_image
        r = ref[1] if quick else ref[0]
        ref_img, _ = reference_image(r)
        rows = {"distance_m": list(DISTANCES), "reference": coverage_by_distance(ref_img)}
        for name, job in tops(quick).items():
            img = job.compute()
            cov = coverage_by_distance(img)
            rows[name] = cov
            rows[name + "_ratio"] = [c / max(rc, 1e-9) for c, rc in zip(cov, rows["reference"])]
        return rows
    return extra


def cases():
    return rope_cases() + lighting_cases()


def rope_cases():
    size, qsize = (256, 144), (160, 90)
    ref = _render(False, size, 4096)
    qref = _render(False, qsize, 1024)
    spps, qspps = (1, 2, 4, 8, 16, 64), (1, 4, 16)

    def pts(sz, sp):
        out = []
        for fam, clamped in (("phonewire", True), ("unclamped", False)):
            out += [Point(family=fam, label=f"{fam} {s} spp", x={"spp": s},
                          job=_render(clamped, sz, s)) for s in sp]
        out += [Point(family="min_pixel_width", label=f"width {w} px, 4 spp", x={"spp": 4},
                      job=_render(True, sz, 4, w)) for w in (0.5, 2.0)]
        return out

    def tops(quick):
        sz, s = (qsize, qspps[-1]) if quick else (size, spps[-1])
        return {"phonewire": _render(True, sz, s), "unclamped": _render(False, sz, s)}

    return [Case(
        name="ship_ropes",
        description="Phone-wire ropes (radii clamped to half a pixel, opacity true/clamped "
                    "radius, Persson 2012) vs the true sub-pixel ropes of the ship's rigging "
                    "at 80-640 m (black ropes, white sky: image = 1 - coverage); reference: "
                    "the true ropes at 4096 spp (quick: 1024).  extra: coverage of each "
                    "rigging against distance.",
        reference=ref, quick_reference=qref, points=pts(size, spps),
        quick_points=pts(qsize, qspps), hdr=False, x_axis="spp",
        extra=_ropes_extra((ref, qref), tops))]


# ---------------------------------------------------------------------------------------
# ship_lighting: the four lights against the path-traced ship
# ---------------------------------------------------------------------------------------
#: camera of each view, relative to the ship (its frame: x starboard, y forward, z up)
VIEWS = {
    # the talk's look: the ship sailing away, the sun ahead of it behind the sails
    "shade": {"origin": (-36.0, -56.0, 5.0), "target": (0.0, 1.0, 11.0), "fov": 45.0},
    # from the sunny side, the sun behind the camera: sunlit hull, shadows on deck
    "sun": {"origin": (52.0, 44.0, 10.0), "target": (0.0, 1.0, 11.0), "fov": 45.0},
}
LIGHT_SCENE = {"tessellation": "uniform", "resolution": 256, "time": 12.5}


def _ship_matrix(scene) -> np.ndarray:
    import mitsuba as mi
    return np.array(mi.traverse(scene)["ship.to_world"].matrix, np.float64).reshape(4, 4)


def load_ship_view(view: str, size, spp, max_depth: int = 12):
    """clear_sailing.xml (uniform sea, its own sky, waves and ship) with the camera of
    ``view`` placed relative to the ship."""
    import mitsuba as mi
    from mi_gems.render import load_scene
    scene = load_scene("clear_sailing.xml", size=size, spp=spp, max_depth=max_depth,
                       **LIGHT_SCENE)
    M = _ship_matrix(scene)
    v = VIEWS[view]
    o = M[:3, :3] @ np.array(v["origin"]) + M[:3, 3]
    t = M[:3, :3] @ np.array(v["target"]) + M[:3, 3]
    p = mi.traverse(scene)
    p["camera.to_world"] = mi.ScalarTransform4f().look_at(origin=o.tolist(), target=t.tolist(),
                                                          up=[0, 0, 1])
    if "camera.x_fov" in p.keys():
        p["camera.x_fov"] = v["fov"]
    p.update()
    from mi_gems.ship.phonewire import prepare_scene
    prepare_scene(scene)                 # the ropes re-clamped for the moved camera
    return scene


_MASKS: dict = {}


def ship_mask(view: str, size) -> np.ndarray:
    """1 where a pixel centre sees the ship (the instance, sails or rigging), else 0."""
    key = (view, tuple(size))
    if key not in _MASKS:
        import drjit as dr
        import mitsuba as mi
        scene = load_ship_view(view, size, 1)
        w, h = size
        idx = dr.arange(mi.UInt32, w * h)
        uv = mi.Point2f((mi.Float(idx % w) + 0.5) / w, (mi.Float(idx // w) + 0.5) / h)
        ray, _ = scene.sensors()[0].sample_ray(0.0, 0.5, uv, mi.Point2f(0.5))
        si = scene.ray_intersect(ray)
        ids = [int(dr.reinterpret_array(mi.UInt32, mi.ShapePtr(s))[0])
               for s in scene.shapes() if s.id().startswith("ship")]
        sid = dr.reinterpret_array(mi.UInt32, si.shape)
        iid = dr.reinterpret_array(mi.UInt32, si.instance)
        m = mi.Bool(False)
        for u in ids:
            m |= (sid == u) | (iid == u)
        _MASKS[key] = np.array(m & si.is_valid(), np.float32).reshape(h, w)
    return _MASKS[key]


def _masked(view):
    def post(img):
        return img * ship_mask(view, (img.shape[1], img.shape[0]))[..., None]
    post.__qualname__ = f"ship_mask_{view}"
    return post


class ShipRender(Render):
    """A render of a ship view (``scene`` = the view's name) with ``integrator`` (a
    ``mi.load_dict`` dict; None: the scene's path tracer)."""

    def __init__(self, view, spp, size, integrator=None, max_depth=12, seed=0):
        key = (f"ship_lighting|{view}|{VIEWS[view]}|{LIGHT_SCENE}|{integrator}|{max_depth}|"
               f"{_digest()}")
        # scene = the file (the cache key digests it and the files it references); the
        # view and integrator are in the key
        super().__init__(scene="clear_sailing.xml", spp=spp, size=size,
                         params={"max_depth": max_depth, **LIGHT_SCENE}, seed=seed, key=key,
                         post=_masked(view))
        self.__dict__.update(view=view, integrator=integrator, max_depth=max_depth)

    def with_seed(self, seed: int) -> "ShipRender":
        return ShipRender(self.view, self.spp, self.size, self.integrator, self.max_depth, seed)

    def load(self):
        scene = load_ship_view(self.view, self.size, self.spp, self.max_depth)
        integ = None
        if self.integrator is not None:
            import mitsuba as mi
            integ = mi.load_dict(self.integrator)
        self.__dict__["_integ"] = integ
        return scene

    def run_loaded(self, scene):
        from mi_gems.render import render
        img = render(scene, spp=self.spp, seed=self.seed, integrator=self.__dict__.get("_integ"))
        return self.post(img)


def _shiplight(**kw):
    d = {"type": "shiplight", "inner": {"type": "path", "max_depth": 6}}
    d.update(kw)
    return d


def _lighting_extra(view, ref, size):
    def extra(quick: bool) -> dict:
        from mi_gems.validate import reference_image
        r = ref[1] if quick else ref[0]
        sz = size[1] if quick else size[0]
        ref_img, _ = reference_image(r)
        job = ShipRender(view, 4 if quick else 16, sz, _shiplight())
        scene = job.load()
        img = job.run_loaded(scene)
        m = ship_mask(view, sz) > 0
        integ = job.__dict__["_integ"]
        return {"ship_pixels": int(m.sum()),
                "mean_reference": ref_img[m, :3].mean(axis=0).tolist(),
                "mean_shiplight": img[m, :3].mean(axis=0).tolist(),
                "ratio": (img[m, :3].mean(axis=0) / np.maximum(ref_img[m, :3].mean(axis=0), 1e-9)).tolist(),
                "shiplight": {k: v for k, v in integ.last.items()}}
    return extra


def lighting_cases():
    size, qsize = (192, 108), (128, 72)
    out = []
    for view in VIEWS:
        ref = ShipRender(view, 2048, size)
        qref = ShipRender(view, 512, qsize)

        def pts(sz, full, view=view):
            p = [Point(family="shiplight", label=f"four lights {s} spp", x={"spp": s},
                       job=ShipRender(view, s, sz, _shiplight()))
                 for s in ((1, 4, 16) if full else (1, 4))]
            p += [Point(family="shadow map", label=f"{r}^2 map, pcf {k}, 4 spp",
                        x={"spp": 4, "shadow_resolution": r},
                        job=ShipRender(view, 4, sz, _shiplight(shadow_resolution=r, pcf=k)))
                  for r, k in (((128, 2), (512, 1), (512, 3), (2048, 2)) if full else ((128, 2),))]
            p += [Point(family="ambient", label=f"ambient {a:g}, 4 spp", x={"spp": 4, "ambient": a},
                        job=ShipRender(view, 4, sz, _shiplight(ambient=a)))
                  for a in ((0.01, 0.03) if full else ())]
            p += [Point(family="path", label=f"path {s} spp", x={"spp": s},
                        job=ShipRender(view, s, sz, {"type": "path", "max_depth": 6}))
                  for s in ((4, 16, 64, 256) if full else (4, 32))]
            return p
        out.append(Case(
            name=f"ship_lighting_{view}",
            description=f"The ship under Clear Sailing's four lights (shiplight: sun with a "
                        f"depth-map shadow, SH9 sky + prefiltered sky specular, constant "
                        f"ambient, the sea's light from a probe) against the path-traced ship "
                        f"under the same sunsky and sea (path, max_depth 12), ship pixels "
                        f"only; view '{view}'.  Competitor: path tracing at low spp.",
            reference=ref, quick_reference=qref, points=pts(size, True),
            quick_points=pts(qsize, False), x_axis="time",
            extra=_lighting_extra(view, (ref, qref), (size, qsize))))
    return out
