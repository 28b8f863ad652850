"""Prefiltered environment maps (mi_gems.env): conventions, SH9, irradiance map, GGX levels,
split-sum table, fp16 storage, the cache and bad environments.  References are Mitsuba's own
envmap and BSDFs, closed-form irradiance, or a brute-force convolution."""
import math
import warnings

import numpy as np
import pytest

import drjit as dr
import mitsuba as mi

from mi_gems.env import latlong as ll, lut, maps as emaps, prefilter, sh, source
from mi_gems.env.ggx import d_ggx


def _dirs(n, seed=0):
    d = np.random.default_rng(seed).normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def _envmap_eval(emitter, d):
    si = dr.zeros(mi.SurfaceInteraction3f, len(d))
    si.wi = -mi.Vector3f(*(d[:, k].astype(np.float32) for k in range(3)))
    return np.array(emitter.eval(si)).T


def _field(fn, w=96, h=48):
    """A lat-long image of a function of the direction (Mitsuba's texel convention)."""
    return fn(ll.texel_directions(w, h)).astype(np.float32)


# ------------------------------------------------------------------ conventions
def test_lookup_is_mitsubas_envmap():
    img = np.random.default_rng(1).random((7, 12, 3)).astype(np.float32)
    em = mi.load_dict({"type": "envmap", "bitmap": mi.Bitmap(img)})
    d = _dirs(2000)
    assert np.abs(ll.lookup(img, d) - _envmap_eval(em, d)).max() < 1e-5


def test_texel_weights_and_resample_preserve_the_integral():
    assert ll.texel_weights(12, 7).sum() * 12 == pytest.approx(4 * math.pi, rel=1e-12)
    img = _field(lambda d: np.stack([1 + d[..., 0], 2 + d[..., 1] ** 3, np.exp(d[..., 2])], -1), 128, 64)
    full = (img * ll.texel_weights(128, 64)[:, None, None]).sum((0, 1))
    for w, h in ((64, 32), (32, 16), (256, 128)):
        r = ll.resample(img, w, h)
        assert np.allclose((r * ll.texel_weights(w, h)[:, None, None]).sum((0, 1)), full, rtol=2e-3)


# ------------------------------------------------------------------ irradiance
@pytest.mark.parametrize("case", ["linear", "quadratic"])
def test_sh9_and_map_reproduce_closed_form_irradiance(case):
    """Radiance with bands l <= 2 only: SH9 is exact, E(n) in closed form
    (L = c0 + c1 w.a: E = pi c0 + 2pi/3 c1 n.a;  L = (w.a)^2: E = pi/3 + pi/12 (3 (n.a)^2 - 1))."""
    a = np.array([0.3, 0.8, -0.52])
    a /= np.linalg.norm(a)
    if case == "linear":
        img = _field(lambda d: np.repeat((2.0 + 1.5 * (d @ a))[..., None], 3, -1), 256, 128)
        exact = lambda n: math.pi * 2.0 + 2 * math.pi / 3 * 1.5 * (n @ a)
    else:
        img = _field(lambda d: np.repeat(((d @ a) ** 2)[..., None], 3, -1), 256, 128)
        exact = lambda n: math.pi / 3 + math.pi / 12 * (3 * (n @ a) ** 2 - 1)
    n = _dirs(500, 3)
    M = sh.irradiance_matrix(sh.project_sh9(img))
    assert np.abs(sh.irradiance(M, n)[:, 0] / exact(n) - 1).max() < 2e-3
    E = prefilter.irradiance_map(img)
    assert np.abs(ll.lookup(E, n)[:, 0] / exact(n) - 1).max() < 5e-3
    # the Dr.Jit form of the quadratic form is the numpy one
    e_dr = sh.irradiance_dr(M, mi.Vector3f(*(n[:, k].astype(np.float32) for k in range(3))))
    assert np.allclose(np.array(e_dr.x), sh.irradiance(M, n)[:, 0], rtol=1e-5)


# ------------------------------------------------------------------ specular levels
def test_ggx_levels_match_a_brute_force_convolution():
    """Karis's importance-sampled levels against the deterministic kernel they estimate:
    sum_l L(l) D(h) (n.l) / sum_l D(h) (n.l) over every texel (v = n = R)."""
    from mi_gems.post.sky import timbury_sky
    env = timbury_sky(128, 64, sun_ratio=10.0)
    levels = prefilter.specular_levels(env, levels=5, resolution=64, samples=512)
    src = ll.resample(env, 128, 64)
    sd = ll.texel_directions(128, 64).reshape(-1, 3)
    sw = np.repeat(ll.texel_weights(128, 64), 128)
    for k in (2, 3, 4):
        a = (k / 4) ** 2
        h, w = levels[k].shape[:2]
        R = ll.texel_directions(w, h).reshape(-1, 3)[::7]
        nl = R @ sd.T
        hv = R[:, None, :] + sd[None]
        hv /= np.linalg.norm(hv, axis=-1, keepdims=True) + 1e-12
        K = np.where(nl > 0, d_ggx(np.einsum("ik,ijk->ij", R, hv), a) * nl, 0) * sw
        ref = (K @ src.reshape(-1, 3)) / K.sum(1, keepdims=True)
        got = levels[k].reshape(-1, 3)[::7]
        rel = np.abs(got / ref - 1)
        assert rel.mean() < 0.01 and rel.max() < 0.05, (k, rel.mean(), rel.max())


def test_phong_and_ggx_levels_of_a_constant_environment_are_constant():
    env = np.full((8, 16, 3), 0.7, np.float32)
    for lobe in ("ggx", "phong"):
        for lv in prefilter.specular_levels(env, levels=4, resolution=32, samples=64, lobe=lobe):
            assert np.allclose(lv, 0.7, rtol=1e-4)


@pytest.mark.parametrize("alpha,mu", [(0.04, 0.9), (0.25, 0.5), (0.64, 0.2), (1.0, 0.7)])
def test_split_sum_table_is_mitsubas_ggx_albedo(alpha, mu):
    """A + B (F = 1) against the directional albedo of Mitsuba's roughconductor (GGX, a
    perfect mirror Fresnel: eta 0, k 1e4), estimated with its own importance sampling."""
    T = lut.split_sum_lut()
    n = 1 << 18
    b = mi.load_dict({"type": "roughconductor", "distribution": "ggx", "alpha": alpha,
                      "eta": 0.0, "k": 1e4})
    si = dr.zeros(mi.SurfaceInteraction3f, n)
    si.wi = mi.Vector3f(float(math.sqrt(1 - mu * mu)), 0.0, float(mu))
    si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
    smp = mi.load_dict({"type": "independent"})
    smp.seed(7, n)
    _, w = b.sample(mi.BSDFContext(), si, smp.next_1d(), smp.next_2d())
    albedo = float(dr.mean(w.x)[0])
    r = math.sqrt(alpha) * (T.shape[0] - 1)
    j = mu * T.shape[1] - 0.5
    i0, j0 = min(int(r), T.shape[0] - 2), int(j)
    fi, fj = r - i0, j - j0
    ab = ((1 - fi) * ((1 - fj) * T[i0, j0] + fj * T[i0, j0 + 1])
          + fi * ((1 - fj) * T[i0 + 1, j0] + fj * T[i0 + 1, j0 + 1]))
    assert ab.sum() == pytest.approx(albedo, rel=6e-3)


# ------------------------------------------------------------------ storage and cache
def test_fp16_storage_rounds_and_clamps(cache_tmp):
    env = source.from_array(np.array([[[1e5, 0.1, 3.3]]], np.float32), report=False)
    h = emaps.build_maps(env, levels=2, resolution=16, samples=16, storage="half")
    f = emaps.build_maps(env, levels=2, resolution=16, samples=16, storage="float")
    assert h.info["fp16_clamped"] > 0 and np.all(np.isfinite(h.specular[0]))
    assert np.array_equal(h.specular[1], np.minimum(f.specular[1], emaps.FP16_MAX)
                          .astype(np.float16).astype(np.float32))
    assert h.specular[0].max() == emaps.FP16_MAX


def test_cache_memory_disk_and_damage(cache_tmp):
    env = source.from_array(np.random.default_rng(2).random((8, 16, 3)), report=False)
    kw = dict(levels=3, resolution=16, samples=32)
    a = emaps.build_maps(env, **kw)
    assert a.info["cached"] is False
    assert emaps.build_maps(env, **kw).info["cached"] == "memory"
    b = emaps.build_maps(env, memory=False, **kw)
    assert b.info["cached"] == "disk"
    for x, y in zip(a.specular + [a.irradiance, a.lut], b.specular + [b.irradiance, b.lut]):
        assert np.array_equal(x, y)
    folder = cache_tmp / "envlight" / a.info["key"]
    assert not [p for p in folder.parent.iterdir() if p.name.startswith(".")]   # no temp folders
    (folder / "specular_01.exr").write_bytes(b"broken")
    c = emaps.build_maps(env, memory=False, **kw)                               # rebuilt
    assert c.info["cached"] is False and np.array_equal(c.specular[1], a.specular[1])
    # another environment, another key
    env2 = source.from_array(np.random.default_rng(3).random((8, 16, 3)), report=False)
    assert emaps.build_maps(env2, **kw).info["key"] != a.info["key"]


# ------------------------------------------------------------------ bad environments
def test_nan_inf_texels_are_sanitised_and_counted():
    img = np.ones((6, 12, 3), np.float32)
    img[0, 0, 0] = np.nan
    img[2, 3, 1] = np.inf
    img[4, 5, 2] = -2.0
    with pytest.warns(RuntimeWarning, match=r"1 NaN, 1 Inf and 1 negative"):
        env = source.from_array(img, name="bad")
    assert env.counts["nan"] == 1 and env.counts["inf"] == 1 and env.counts["negative"] == 1
    m = emaps.build_maps(env, levels=3, resolution=16, samples=32, cache=False)
    for a in m.specular + [m.irradiance, m.sh9]:
        assert np.all(np.isfinite(a))


def test_black_and_single_texel_environments():
    with pytest.warns(RuntimeWarning, match="is black"):
        black = source.from_array(np.zeros((4, 8, 3)), name="black")
    m = emaps.build_maps(black, levels=3, resolution=16, samples=32, cache=False)
    assert all(not np.any(a) for a in m.specular + [m.irradiance, m.sh9])
    one = source.from_array(np.array([[[0.25, 0.5, 2.0]]]), name="one")
    assert one.data.shape[:2] == (3, 2)                  # padded as Mitsuba pads
    m = emaps.build_maps(one, levels=3, resolution=16, samples=32, cache=False)
    c = np.array([0.25, 0.5, 2.0])
    for lv in m.specular:
        assert np.allclose(lv, c, rtol=1e-3)
    assert np.allclose(m.irradiance, math.pi * c, rtol=2e-3)
    assert np.allclose(sh.irradiance(m.sh_matrix, _dirs(50)), math.pi * c, rtol=2e-3)


# ------------------------------------------------------------------ command line
def test_envmap_command_dumps_every_map(tmp_path, cache_tmp):
    from conftest import run_cli
    from mi_gems import io as mio
    src = tmp_path / "env.exr"
    img = np.random.default_rng(4).random((8, 16, 3)).astype(np.float32)
    img[0, 0, 0] = np.nan
    mio.write_exr(src, img, half=True)
    out = tmp_path / "maps"
    r = run_cli("envmap", str(src), "--out", str(out), "--levels", "3", "--resolution", "16",
                "--samples", "16", "--no-png")
    assert r.returncode == 0, r.stderr
    assert "built in" in r.stdout and "sanitised 1 NaN" in r.stdout
    names = sorted(p.name for p in out.iterdir())
    assert names == ["irradiance.exr", "lut.exr", "manifest.json", "sh9_irradiance.exr",
                     "specular_00.exr", "specular_01.exr", "specular_02.exr"]
    assert mio.read_exr_channels(out / "specular_01.exr")["R"].dtype == np.float16
    bad = run_cli("envmap", str(src), "--out", str(out), "--levels", "1")
    assert bad.returncode == 1 and bad.stderr.count("\n") == 1
    assert "parameter 'levels' = 1 is out of range [2, 16]" in bad.stderr
