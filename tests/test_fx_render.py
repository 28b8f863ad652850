"""Battle effects in Mitsuba: sprite coverage against the exact transmittance of the
Gaussian puffs, particles pushed through mi.traverse without recompiling, the battle
scene's sequence (events, pools, balls)."""
import gc
import os
import subprocess
import sys

import numpy as np
import pytest

import drjit as dr
import mitsuba as mi

import mi_gems  # noqa: F401
from mi_gems.jitutil import to_jit
from mi_gems.paths import SCENES_DIR
from mi_gems.render import kernel_stats, load_scene, render
from mi_gems.sim.sequence import Sequence, load_declaration
from mi_gems.validation import case_fx as C


def test_sprite_coverage_is_the_exact_transmittance():
    """Black 'puff' sprites on a white sky: the image is the product of the sprites'
    transparencies exp(-tau_i(b)), i.e. the exact transmittance of the sum of Gaussians
    (computed independently from line integrals).  The mask's pass-through is a 0/1
    sample of mean T, so the per-pixel squared error must be the Bernoulli variance
    T (1 - T) / spp (any bias adds to it) and the mean coverage must agree."""
    W, H, spp = 48, 24, 16
    T = C.exact_transmittance(W, H)[..., 0]
    img = C.SpriteJob((W, H), spp, lit=False, pattern="puff")()[..., 0]
    assert np.all(np.isfinite(img))
    assert T.min() < 0.05 and T.max() > 0.999 and 0.5 < T.mean() < 0.95  # smoke and sky in view
    cov, cov_ref = 1 - img.mean(), 1 - T.mean()
    assert cov == pytest.approx(cov_ref, rel=0.025)
    mse, var = np.mean((img - T) ** 2), np.mean(T * (1 - T)) / spp
    assert 0.75 < mse / var < 1.3, (mse, var)


def _tiny_scene(n):
    return {"type": "scene", "integrator": {"type": "volpath", "max_depth": 8},
            "camera": {"type": "perspective", "fov": 40,
                       "to_world": mi.ScalarTransform4f().look_at(origin=[0, -10, 1], target=[0, 0, 1], up=[0, 0, 1]),
                       "film": {"type": "hdrfilm", "width": 16, "height": 12}},
            "sky": {"type": "constant", "radiance": 1.0},
            "spr": {"type": "particles", "capacity": n, "sensor": {"type": "ref", "id": "camera"},
                    "bsdf": {"type": "mask", "opacity": {"type": "sprite", "pattern": "droplets", "frames": 4},
                             "material": {"type": "diffuse", "reflectance": 0.0}}},
            "deb": {"type": "particles", "kind": "triangles", "capacity": n,
                    "bsdf": {"type": "diffuse", "reflectance": {"type": "mesh_attribute", "name": "vertex_color"}}}}


def _frames_through_traverse():
    """Positions, sizes, fades, phases and orientations set every frame through
    mi.traverse: the same kernels every frame, the mesh where the particles are."""
    n = 32
    scene = mi.load_dict(_tiny_scene(n))
    params = mi.traverse(scene)
    rng = np.random.default_rng(0)
    frames, hashes = [], []
    for f in range(5):
        P = rng.normal(size=(n, 3)) * [2, 1, 1] + [0, 0, 1]
        live = rng.random(n) < 0.7
        params["spr.positions"] = to_jit(P, mi.Float)
        params["spr.sizes"] = to_jit(np.where(live, 0.4, 0.0), mi.Float)
        params["spr.fades"] = to_jit(np.full(n, 2.0), mi.Float)
        params["spr.phases"] = to_jit(rng.random(n), mi.Float)
        params["deb.positions"] = to_jit(P[::-1], mi.Float)
        params["deb.sizes"] = to_jit(np.full(n, 0.2), mi.Float)
        q = rng.normal(size=(n, 4))
        params["deb.orientations"] = to_jit(q / np.linalg.norm(q, axis=1, keepdims=True), mi.Float)
        gc.collect()                      # no finalizer of an earlier test inside the record
        dr.sync_thread()
        with kernel_stats() as ks:
            params.update()
            img = np.array(mi.render(scene, spp=2, seed=f))
        hashes.append(sorted(ks.launch_hashes))
        assert hashes[-1]
        assert np.all(np.isfinite(img))
        frames.append(img)
        # the mesh holds the sprites where they were put: a dead one has zero area
        V = np.array(params["spr.vertex_positions"]).reshape(n, 4, 3)
        assert np.allclose(V.mean(axis=1)[live], P[live], atol=1e-5)
        assert np.allclose(np.ptp(V[~live], axis=1), 0.0)
    # frames 1-4 launch the very same kernels (nothing baked per frame: no recompilation,
    # whatever the kernel cache holds; a value baked per frame changes every frame's list,
    # one kernel launched by another thread of the process can change one frame's)
    assert hashes[1] == hashes[2] == hashes[3] == hashes[4], hashes
    assert not np.allclose(frames[0], frames[1])
    with pytest.raises(Exception, match="particles.*positions"):
        params["spr.positions"] = to_jit(np.zeros(3 * n + 3), mi.Float)
        params.update()


def test_particles_pushed_through_traverse_recompile_nothing():
    """Run in a fresh interpreter: the kernel history of a long test process also holds
    kernels of earlier tests' leftovers (seen in the full suite), a fresh one only ours."""
    code = ("import sys; sys.path.insert(0, %r); import test_fx_render as T; "
            "T._frames_through_traverse(); print('ok')" % os.path.dirname(os.path.abspath(__file__)))
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0 and r.stdout.strip().endswith("ok"), r.stderr[-3000:]


def test_battle_scene_fires_splashes_and_hits():
    """The bundled battle: three guns fire (smoke), a ball strikes the sea (splash), one
    the hull (debris); the particles and the balls reach the scene through mi.traverse;
    a frame renders finite."""
    path = SCENES_DIR / "clear_sailing_battle.xml"
    decl = load_declaration(path)
    decl["settle"] = 0.25
    scene = load_scene(str(path), size=(16, 9), spp=1, tessellation="uniform", resolution=16)
    seq = Sequence(scene, decl, fps=24)
    battle = next(t for t in seq.tracks if type(t).__name__ == "BattleTrack")
    spray = next(t for t in seq.tracks if type(t).__name__ == "KeelSprayTrack")
    seq.advance_to(8)
    seq.apply()
    p = seq.params
    ball = np.array(p["ball_ours.to_world"].matrix).reshape(4, 4)
    assert ball[0, 0] == pytest.approx(0.075, rel=1e-4) and ball[2, 3] > 0   # in flight
    seq.advance_to(27)
    seq.apply()
    kinds = sorted(e[1] for e in battle.events)
    assert kinds == ["fire"] * 5 + ["hull", "sea"]
    for e in battle.events:
        if e[1] in ("sea", "hull"):
            assert 150 < e[3] < 400                      # impact speed, m/s
    counts = {k: pl.count for k, pl in battle.pools.items()}
    assert counts["droplets"] > 200 and counts["smoke"] > 150 and counts["debris"] > 100, counts
    for shape, kind in (("fx_droplets", "droplets"), ("fx_smoke", "smoke"), ("fx_debris", "debris")):
        sizes = np.array(p[f"{shape}.sizes"])
        assert (sizes > 0).sum() == counts[kind]
    assert np.array(p["ball_hull.to_world"].matrix)[2][3] < -50         # struck: hidden
    # the hull plunges into the waves (boat track): spray rises from the waterline
    assert spray.spray.last["max_plunge"] > spray.spray.p.threshold
    assert spray.pool.emitted > 100 and spray.pool.count > 0
    assert (np.array(p["fx_spray.sizes"]) > 0).sum() == spray.pool.count
    img = mi.render(scene, spp=1)
    assert np.all(np.isfinite(np.array(img)))


def test_battle_smoke_volume_carries_every_puff(tmp_path):
    """The battle track's ``smoke_volume`` option splats the smoke into a scene
    ``gridvolume`` every frame (the reference form of the smoke inside the scene): the
    grid's integral is the live puffs' total cross section (each puff's integral is its
    cross section, the box holds them all), and a frame with the medium renders finite."""
    path = SCENES_DIR / "clear_sailing_battle.xml"
    lo, hi, res = [-60.0, 20.0, -10.0], [80.0, 130.0, 50.0], (28, 22, 12)
    box = f"""
    <shape type="cube" id="smoke_box">
        <transform name="to_world"><scale x="{(hi[0]-lo[0])/2}" y="{(hi[1]-lo[1])/2}" z="{(hi[2]-lo[2])/2}"/>
            <translate x="{(hi[0]+lo[0])/2}" y="{(hi[1]+lo[1])/2}" z="{(hi[2]+lo[2])/2}"/></transform>
        <bsdf type="null"/>
        <medium type="heterogeneous" name="interior">
            <float name="albedo" value="0.9"/>
            <volume type="gridvolume" name="sigma_t">
                <transform name="to_world"><scale x="{hi[0]-lo[0]}" y="{hi[1]-lo[1]}" z="{hi[2]-lo[2]}"/>
                    <translate x="{lo[0]}" y="{lo[1]}" z="{lo[2]}"/></transform>
                <string name="filename" value="{tmp_path / 'zero.vol'}"/>
            </volume>
        </medium>
    </shape>
</scene>"""
    grid = mi.VolumeGrid(np.zeros((res[2], res[1], res[0], 1), np.float32))
    grid.write(str(tmp_path / "zero.vol"))
    xml = tmp_path / "battle_volume.xml"
    xml.write_text(path.read_text().replace("</scene>", box).replace('value="data/', f'value="{path.parent}/data/'))
    decl = load_declaration(path)
    decl["settle"] = 0.25
    battle = next(s for s in decl["simulations"] if s["type"] == "battle")
    key = "smoke_box.interior_medium.sigma_t.data"
    battle["smoke_volume"] = {"parameter": key, "bbox": [lo, hi]}
    scene = load_scene(str(xml), size=(16, 9), spp=1, tessellation="uniform", resolution=16)
    seq = Sequence(scene, decl, fps=24)
    track = next(t for t in seq.tracks if type(t).__name__ == "BattleTrack")
    seq.advance_to(20)
    seq.apply()
    pool = track.pools["smoke"]
    assert pool.count > 100
    sigma, C, _, _ = track.smoke_fields()
    a = pool.alive
    P = pool.x[a]
    assert np.all(P - 3.5 * sigma[a, None] > lo) and np.all(P + 3.5 * sigma[a, None] < hi)
    g = np.array(seq.params[key])
    cell = np.prod((np.array(hi) - np.array(lo)) / np.array(res))
    assert g.sum() * cell == pytest.approx(C[a].sum(), rel=1e-3)
    assert np.all(np.isfinite(np.array(mi.render(scene, spp=1))))
