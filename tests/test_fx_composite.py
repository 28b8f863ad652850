"""The sprite pass (``spritepass``, mi_gems.fx.composite): per-particle light against closed
forms, the blended transmittance against the exact one of the Gaussian puffs, the
nested render untouched where there are no sprites, the sprites restored, no
recompilation from frame to frame, one-line errors."""
import gc
import math
import os
import subprocess
import sys

import numpy as np
import pytest

import drjit as dr
import mitsuba as mi

import mi_gems  # noqa: F401
from mi_gems.errors import one_line
from mi_gems.fx import composite as CP
from mi_gems.fx.laws import PUFF_HALF_WIDTH
from mi_gems.jitutil import to_jit
from mi_gems.render import kernel_stats, load_scene, render
from mi_gems.validation import case_fx as C

SUN_TOWARDS = np.array([0.0, -1.0, 0.0])        # the sun behind the camera, on its axis


def _scene(lights, n=2, fade=1.5, wall=False):
    T = mi.ScalarTransform4f
    d = {"type": "scene",
         "integrator": {"type": "spritepass", "light_samples": 16, "octaves": 1,
                        "nested": {"type": "volpath", "max_depth": 4}},
         "camera": {"type": "perspective", "fov": 30,
                    "to_world": T().look_at(origin=[0, -20, 0], target=[0, 0, 0], up=[0, 0, 1]),
                    "film": {"type": "hdrfilm", "width": 24, "height": 16, "rfilter": {"type": "box"}}},
         "spr": {"type": "particles", "capacity": n, "sensor": {"type": "ref", "id": "camera"},
                 "bsdf": {"type": "mask", "opacity": {"type": "sprite", "pattern": "puff"},
                          "material": {"type": "diffuse", "reflectance": 0.8}}}}
    if "sky" in lights:
        d["sky"] = {"type": "constant", "radiance": 0.5}
    if "sun" in lights:
        d["sun"] = {"type": "directional", "direction": (-SUN_TOWARDS).tolist(), "irradiance": 2.0}
    if wall:                       # an opaque card between the particles and the sun
        d["wall"] = {"type": "rectangle", "to_world": T().translate([0, -6, 0]) @ T().rotate([1, 0, 0], 90),
                     "bsdf": {"type": "diffuse"}}
    scene = load_scene(d)
    params = mi.traverse(scene)
    # particle 0 at the origin, particle 1 between it and the sun (and the camera)
    P = np.zeros((n, 3))
    P[1:2] = [0.0, -3.0, 0.0]
    params["spr.positions"] = to_jit(P, mi.Float)
    params["spr.sizes"] = to_jit(np.full(n, 1.0), mi.Float)
    params["spr.fades"] = to_jit(np.full(n, fade), mi.Float)
    params.update()
    return scene, params


def _pattern_opacity(fade):
    """The puff sprite's opacity table 1 - exp(-fade P) (what the texture interpolates)."""
    from mi_gems.fx.sprites import puff_pattern
    return 1.0 - np.exp(-fade * puff_pattern(64)[0])


def _centre_opacity(fade):
    """The opacity at a quad's middle, uv = (0.5, 0.5): between the four middle texels."""
    from mi_gems.fx.sprites import puff_pattern
    return 1.0 - math.exp(-fade * puff_pattern(64)[0][31:33, 31:33].mean())


@pytest.mark.parametrize("lights", [("sky",), ("sun",)])
def test_light_of_a_lone_particle_is_the_closed_form(lights):
    """One particle under a uniform sky L: S = 4 pi L / (4 pi) = L; under a sun of
    irradiance E: S = E p; both exact per sample (no noise), with an HG phase too."""
    scene, _ = _scene(lights, n=1)
    S = CP.sprite_set(scene)
    for g in (0.0, 0.6):
        got = np.array(CP.particle_radiance(scene, S, 8, g=g))[:, 0]
        if lights == ("sky",):
            want = 0.5 if g == 0.0 else None
        else:
            v = np.array([0.0, -1.0, 0.0])              # towards the eye
            cos = float(np.dot(-SUN_TOWARDS, v))        # light travels -SUN_TOWARDS
            want = 2.0 * (1 - g * g) / (4 * math.pi * (1 + g * g - 2 * g * cos) ** 1.5)
        if want is None:                                 # HG integrates to 1 over the sphere
            got_sky = np.array(CP.particle_radiance(scene, S, 20000, g=g))[:, 0]
            assert got_sky == pytest.approx(0.5, rel=0.03)
        else:
            assert got == pytest.approx(want, rel=1e-5)


def test_light_is_shadowed_through_the_other_sprites():
    """The sun behind particle 1 on the axis: particle 0 gets E (1 - alpha_1)/(4 pi) with
    alpha_1 the opacity at the middle of sprite 1 (octaves: sum a_n exp(-b_n tau)), an
    opaque card in the way gives 0, and particle 1 itself is unshadowed."""
    fade = 1.5
    scene, _ = _scene(("sun",), n=2, fade=fade)
    S = CP.sprite_set(scene)
    a1 = _centre_opacity(fade)
    tau = -math.log(1 - a1)
    got = np.array(CP.particle_radiance(scene, S, 4))[0]
    E4pi = 2.0 / (4 * math.pi)
    assert got[1] == pytest.approx(E4pi, rel=1e-5)
    assert got[0] == pytest.approx(E4pi * (1 - a1), rel=0.01)
    oct = [(1.0, 1.0, 1.0), (0.5, 0.5, 0.5), (0.25, 0.25, 0.25)]
    got = np.array(CP.particle_radiance(scene, S, 4, octaves=oct))[0]
    want = E4pi * sum(a * math.exp(-b * tau) for a, b, _ in oct)
    assert got[0] == pytest.approx(want, rel=0.01) and got[1] == pytest.approx(1.75 * E4pi, rel=1e-5)
    walled, _ = _scene(("sun",), n=2, fade=fade, wall=True)
    got = np.array(CP.particle_radiance(walled, CP.sprite_set(walled), 4))[0]
    assert np.all(got == 0.0)


def test_blended_transmittance_is_the_exact_one():
    """Black 'puff' sprites on a white sky blended by the pass: the image is the product
    of the sprites' transparencies, i.e. the exact transmittance of the Gaussians
    (independent line integrals) up to the sprites' rim and perspective; no stochastic
    pass-through, so the error falls with the rays per pixel only through antialiasing
    and stays far below the path-traced sprites' (Bernoulli) noise."""
    W, H = 48, 24
    T = C.exact_transmittance(W, H)[..., 0]
    errs = []
    for spp in (1, 16):
        img = C.SpriteJob((W, H), spp, lit=False, pattern="puff", octaves=1)()[..., 0]
        assert np.all(np.isfinite(img))
        assert 1 - img.mean() == pytest.approx(1 - T.mean(), rel=0.02)
        errs.append(np.mean((img - T) ** 2))
    var16 = np.mean(T * (1 - T)) / 16                     # path-traced sprites at 16 spp
    assert errs[1] < errs[0] and errs[1] < 0.1 * var16, (errs, var16)


def test_no_sprites_renders_the_nested_integrator_untouched():
    d = {"type": "scene", "integrator": {"type": "spritepass", "nested": {"type": "path"}},
         "camera": {"type": "perspective", "film": {"type": "hdrfilm", "width": 12, "height": 8}},
         "sky": {"type": "constant", "radiance": 0.7},
         "ball": {"type": "sphere", "to_world": mi.ScalarTransform4f().translate([0, 0, 4])}}
    scene = load_scene(d)
    a = render(scene, spp=4, seed=3)
    b = render(scene, spp=4, seed=3, integrator=scene.integrator().nested)
    assert np.array_equal(a, b)


def test_one_sprite_sends_its_light_times_its_coverage():
    """One diffuse sprite (rho = 0.8) lit by a sun behind the camera, on a black
    background, fully in view at distance 20: the image's sum times a pixel's area at
    that distance is rho S int alpha dA, with S = E / 4 pi and int alpha dA the pattern's
    mean opacity times the quad's area (2 x 2); the sprites are back where they were."""
    scene, params = _scene(("sun",), n=1)
    before = np.array(params["spr.vertex_positions"])
    img = render(scene, spp=256)[..., :3]
    assert np.array_equal(np.array(params["spr.vertex_positions"]), before)
    assert np.all(np.isfinite(img)) and img.min() >= 0.0
    w = 2 * 20 * math.tan(math.radians(15))
    h = w * 16 / 24
    got = img[..., 0].sum() * (w / 24) * (h / 16)
    want = 0.8 * (2.0 / (4 * math.pi)) * 4.0 * _pattern_opacity(1.5).mean()
    assert got == pytest.approx(want, rel=0.02)
    last = scene.integrator().last
    assert set(last) >= {"light_s", "nested_s", "blend_s"}


def test_extreme_particles_stay_finite():
    """Huge, tiny and coincident particles, a grazing sun, strong forward scattering."""
    scene, params = _scene(("sky", "sun"), n=2)
    for P, s in (([[0, 0, 0], [0, 0, 0]], [1e-6, 1e-6]), ([[0, 0, 0], [0, 1e-7, 0]], [1e4, 1e4]),
                 ([[1e6, 0, 0], [-1e6, 0, 0]], [3.0, 0.0])):
        params["spr.positions"] = to_jit(np.array(P, float), mi.Float)
        params["spr.sizes"] = to_jit(np.array(s, float), mi.Float)
        params.update()
        phi = np.array(CP.particle_radiance(scene, CP.sprite_set(scene), 8, g=0.95))
        assert np.all(np.isfinite(phi))
        assert np.all(np.isfinite(render(scene, spp=2)))


def test_bad_parameters_give_one_line():
    with pytest.raises(Exception, match=r"spritepass: parameter 'octaves' = 0 is out of range \[1, 8\]"):
        mi.load_dict({"type": "spritepass", "octaves": 0})
    with pytest.raises(Exception) as e:
        mi.load_dict({"type": "spritepass", "a": {"type": "path"}, "b": {"type": "path"}})
    assert one_line(e.value).startswith("spritepass: parameter 'integrator' needs exactly one")
    scene, _ = _scene(("sky",), n=1)
    integ = mi.load_dict({"type": "spritepass", "shapes": "smoke, spr"})
    with pytest.raises(Exception) as e:
        render(scene, spp=1, integrator=integ)
    msg = one_line(e.value)              # what the command line prints
    assert msg.startswith("spritepass: parameter 'shapes' names 'smoke', which is not"), msg


def _frames_recompile_nothing():
    """Five frames of moving, dying and reborn sprites blended by the pass: frames 1-4
    launch the very same kernels."""
    scene, params = _scene(("sky", "sun"), n=24)
    rng = np.random.default_rng(1)
    hashes = []
    for f in range(5):
        params["spr.positions"] = to_jit(rng.normal(size=(24, 3)) * [3, 1, 2], mi.Float)
        params["spr.sizes"] = to_jit(np.where(rng.random(24) < 0.6, 0.8, 0.0), mi.Float)
        params["spr.fades"] = to_jit(rng.uniform(0.5, 3.0, 24), mi.Float)
        params.update()
        gc.collect()
        dr.sync_thread()
        with kernel_stats() as ks:
            img = render(scene, spp=2, seed=f)
        hashes.append(sorted(ks.launch_hashes))
        assert np.all(np.isfinite(img))
    assert hashes[1] == hashes[2] == hashes[3] == hashes[4], hashes


def test_frames_recompile_nothing():
    """In a fresh interpreter (a long test process's kernel history holds leftovers)."""
    code = ("import sys; sys.path.insert(0, %r); import mitsuba as mi; mi.set_variant('llvm_ad_rgb'); "
            "import test_fx_composite as T; T._frames_recompile_nothing(); print('ok')"
            % os.path.dirname(os.path.abspath(__file__)))
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0 and r.stdout.strip().endswith("ok"), r.stderr[-3000:]
