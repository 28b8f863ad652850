"""The validation harness: metrics, noise correction, caching (keys and concurrent
writers), flags, ranking and report, on its real case (direct vs path) and on synthetic
images whose truth is known."""
import json
import os
import shutil
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from mi_gems import metrics, refcache, validate
from mi_gems.paths import SCENES_DIR, scene_path
from mi_gems.refcache import ReferenceCache
from mi_gems.validate import Case, Computed, Point, Render


def _tiny_case():
    size = (16, 16)
    pts = [Point("path", f"spp={s}", Render("cornell_box.xml", spp=s, size=size,
                                            params={"integrator": "path"}), {"spp": s})
           for s in (1, 8)]
    pts.append(Point("direct", "spp=8", Render("cornell_box.xml", spp=8, size=size,
                                               params={"integrator": "direct"}), {"spp": 8}))
    return Case("tiny_direct_path", "test", Render("cornell_box.xml", spp=128, size=size,
                                                   params={"integrator": "path"}), pts)


def test_harness_runs_caches_and_reports(tmp_path, cache_tmp, monkeypatch, capsys):
    monkeypatch.setattr(validate, "discover_cases", lambda names=None: ([_tiny_case()], {}))
    validate.STATS.update(reference_renders=0, reference_cache_hits=0)
    res = validate.run_cases(quick=False, out=tmp_path / "rep", log=lambda *a: None)
    assert validate.STATS["reference_renders"] == 2             # reference + noise seed
    case = res["cases"][0]
    by = {(p["family"], p["label"]): p for p in case["points"]}
    # path tracing converges: more spp, less error; direct misses indirect light (biased)
    assert by[("path", "spp=8")]["relmse"] < by[("path", "spp=1")]["relmse"]
    assert by[("direct", "spp=8")]["flip"] > by[("path", "spp=8")]["flip"]
    for p in case["points"]:
        assert p["time_s"] > 0 and p["first_s"] > 0 and np.isfinite(p["ciede2000"])
        assert p["relmse_corrected_se"] > 0 and np.isfinite(p["relmse_corrected"])
    assert case["noise"]["relmse"] > 0
    # direct's missing indirect light is far above the 128-spp reference's noise
    d = by[("direct", "spp=8")]
    assert d["relmse_corrected"] > 10 * d["relmse_corrected_se"] and not d["below_noise"]
    assert case["ranking"]["pairs"] == 3
    # report files
    rep = tmp_path / "rep"
    data = json.loads((rep / "results.json").read_text())
    assert data["cases"][0]["name"] == "tiny_direct_path"
    assert "relmse_corrected_se" in data["cases"][0]["points"][0]
    html = (rep / "report.html").read_text()
    assert "tiny_direct_path" in html and "error_vs_time.png" in html and "relMSE*" in html
    assert (rep / "tiny_direct_path" / "error_vs_time.png").is_file()
    assert (rep / "tiny_direct_path" / "p00_flip.png").is_file()
    table = validate.summary_table(res)
    assert "relMSE* ± SE" in table and "ranking tiny_direct_path" in table
    # a second run with nothing changed renders no reference
    validate.run_cases(quick=False, out=tmp_path / "rep2", log=lambda *a: None)
    assert validate.STATS["reference_renders"] == 2
    assert validate.STATS["reference_cache_hits"] == 2


def test_cache_key_follows_scene_content(tmp_path):
    scene = tmp_path / "s.xml"
    src = scene_path("cornell_box.xml").read_text()
    scene.write_text(src)
    k1 = Render(str(scene), spp=4).cache_key()
    assert Render(str(scene), spp=4).cache_key() == k1
    assert Render(str(scene), spp=8).cache_key() != k1
    assert Render(str(scene), spp=4, seed=1).cache_key() != k1
    assert Render(str(scene), spp=4, params={"integrator": "direct"}).cache_key() != k1
    scene.write_text(src.replace("0.23", "0.25"))
    assert Render(str(scene), spp=4).cache_key() != k1


def test_cache_key_follows_referenced_files(tmp_path):
    """A file the scene references (hair strands, waves, textures) is part of the key."""
    data = tmp_path / "data"
    data.mkdir()
    shutil.copy(SCENES_DIR / "nalu_hair.xml", tmp_path / "h.xml")
    for f in (SCENES_DIR / "data").iterdir():
        shutil.copy(f, data / f.name)
    k1 = Render(str(tmp_path / "h.xml"), spp=4).cache_key()
    strands = data / "nalu_hair_strands.txt"
    strands.write_bytes(strands.read_bytes() + b"\n")
    assert Render(str(tmp_path / "h.xml"), spp=4).cache_key() != k1


def _installed_copy(tmp_path):
    """mi_gems, its plugins and validation cases copied the way a regular install lays
    them out (plugins and validation inside the package)."""
    site = tmp_path / "site"
    for name, root in refcache.source_roots():
        shutil.copytree(root, site.joinpath(*name.split(".")), dirs_exist_ok=True,
                        ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    return site


def test_cache_key_follows_every_source_file(tmp_path):
    """In a copy of the installed package, changing one byte of ANY source file (maths
    modules, plugins, cases) changes the key of every render and computed reference;
    restoring it restores the keys.  The copy (another place, another layout) has the
    keys of this checkout."""
    site = _installed_copy(tmp_path)
    scenes = [str(SCENES_DIR / s) for s in ("nalu_hair.xml", "clear_sailing.xml", "timbury_hdr.xml")]
    script = textwrap.dedent(f"""
        import json, os
        import mi_gems
        from mi_gems import refcache
        from mi_gems.validate import Computed, Render
        assert mi_gems.__file__.startswith({str(site)!r}), mi_gems.__file__
        def keys():
            return [Render(s, spp=4, size=(8, 8)).cache_key() for s in {scenes!r}] + \\
                   [Computed(lambda: 0, "k").cache_key(), refcache.source_key("a", 1)]
        k0, d0 = keys(), refcache.source_digest()
        files = [f for _, f in refcache._source_files(refcache.source_roots())]
        # the modules the issue found unhashed, a plugin and a case: every key changes
        named = {"hair/marschner.py", "hair/frames.py", "hair/osm.py", "ocean/grid.py",
                 "ocean/water.py", "ocean/waves.py", "post/chain.py", "post/common.py",
                 "post/jit.py", "plugins/marschner.py", "validation/case_post.py"}
        unchanged, keys_unchanged, checked = [], [], []
        for f in files:
            data = f.read_bytes()
            if not data:
                continue
            i = len(data) // 2
            f.write_bytes(data[:i] + bytes([data[i] ^ 1]) + data[i + 1:])
            try:
                if refcache.source_digest() == d0:
                    unchanged.append(str(f))
                if any(str(f).endswith("/mi_gems/" + n) for n in named):
                    checked.append(str(f))
                    if any(a == b for a, b in zip(k0, keys())):
                        keys_unchanged.append(str(f))
            finally:
                f.write_bytes(data)
        print(json.dumps({{"files": [str(f) for f in files], "unchanged": unchanged,
                          "keys_unchanged": keys_unchanged, "checked": checked,
                          "restored": keys() == k0, "keys": k0}}))
    """)
    env = dict(os.environ, PYTHONPATH=str(site))
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env,
                       cwd=tmp_path, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    names = {os.path.relpath(f, site) for f in out["files"]}
    for must in ("mi_gems/hair/frames.py", "mi_gems/post/jit.py", "mi_gems/ocean/waves.py",
                 "mi_gems/plugins/marschner.py", "mi_gems/validation/case_direct_path.py"):
        assert must in names
    assert out["unchanged"] == [] and out["keys_unchanged"] == [] and out["restored"]
    assert len(out["checked"]) >= 8
    here = [Render(s, spp=4, size=(8, 8)).cache_key() for s in scenes] + \
        [Computed(lambda: 0, "k").cache_key(), refcache.source_key("a", 1)]
    assert out["keys"] == here


def test_computed_keys_carry_source_and_seed(monkeypatch, tmp_path):
    det = Computed(lambda: np.zeros(3), key="k")
    noisy = Computed(lambda seed: np.zeros(3) + seed, key="k", deterministic=False)
    assert det.cache_key() != noisy.cache_key()
    assert noisy.cache_key() != noisy.with_seed(1).cache_key()
    assert det.cache_key() == det.with_seed(1).cache_key()        # no seed, no noise
    site = _installed_copy(tmp_path)
    roots = [(n, site.joinpath(*n.split("."))) for n, _ in refcache.source_roots()]
    monkeypatch.setattr(refcache, "source_roots", lambda: roots)
    k0 = det.cache_key()
    f = site / "mi_gems" / "sim" / "particles.py"
    f.write_bytes(f.read_bytes().replace(b"Jakobsen", b"jakobsen", 1))
    assert det.cache_key() != k0


def test_nondeterministic_computed_needs_a_seed():
    with pytest.raises(TypeError, match="seed"):
        Computed(lambda: np.zeros(3), key="x", deterministic=False)


def test_below_noise_flag_and_second_seed(tmp_path, cache_tmp, monkeypatch):
    """A noisy computed reference is computed with two seeds; the truth itself is below
    its noise (flagged), an error of 20 % is not, and its relMSE* is the true relMSE."""
    truth = (0.2 + np.random.default_rng(0).random((32, 32, 3))).astype(np.float32)
    seeds = []

    def noisy(seed):
        seeds.append(seed)
        n = np.random.default_rng(100 + seed).normal(size=truth.shape)
        return (truth + 0.05 * n).astype(np.float32)

    far = truth * 1.2
    case = Case("flag", "t", Computed(noisy, key="flag-test", deterministic=False),
                [Point("truth", "truth", lambda: truth), Point("far", "x1.2", lambda: far),
                 Point("far", "again", lambda: far.copy())])
    monkeypatch.setattr(validate, "discover_cases", lambda names=None: ([case], {}))
    res = validate.run_cases(out=tmp_path / "r", log=lambda *a: None)
    c = res["cases"][0]
    assert sorted(seeds) == [0, 1]                      # really two seeds
    assert c["noise"]["relmse"] > 1e-3
    same, off, _ = c["points"]
    assert same["relmse"] > 1e-3                        # the raw figure is the noise ...
    assert abs(same["relmse_corrected"]) < 2 * same["relmse_corrected_se"]   # ... corrected away
    assert same["below_noise"] == ["relmse", "flip"]
    assert off["below_noise"] == []
    true_far = float(np.mean((far - truth) ** 2 / (truth ** 2 + metrics.RELMSE_EPS)))
    assert abs(off["relmse_corrected"] - true_far) < 3 * off["relmse_corrected_se"] + 0.01 * true_far
    assert off["relmse"] > true_far                     # raw overstates it by the noise
    assert c["ranking"]["readable"] and c["ranking"]["order"][0] == "truth truth"
    assert c["ranking"]["identical"] == [{"a": "x1.2", "a_family": "far", "b": "again",
                                          "b_family": "far"}]       # a tie, not noise


def _synthetic(seed=1, H=40, W=40):
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:H, 0:W] / H
    t = np.stack([0.5 + 0.4 * np.sin(3 * xx) * np.cos(2 * yy), 0.6 + 0.3 * xx, 0.4 + 0.5 * yy], -1)

    def noise(sig):        # correlated over 3x3 pixels and across channels, like a render
        z = rng.normal(size=(H + 2, W + 2, 1)) * [1.0, 0.9, 1.1] + 0.5 * rng.normal(size=(H + 2, W + 2, 3))
        return sig * sum(z[i:i + H, j:j + W] for i in range(3) for j in range(3)) / 3
    bias = 0.03 * (1.2 + np.sin(7 * xx + 2 * yy))[..., None] * t     # a mostly one-signed error
    a = t + bias + noise(0.01)
    b = t + 0.5 * bias + noise(0.01)
    return t, a, b, noise


@pytest.mark.parametrize("sig,tol", [(0.01, 0.01), (0.02, 0.01), (0.05, 0.1)])
def test_noise_correction_is_unbiased_and_its_se_calibrated(sig, tol):
    """Against a known truth, over 400 independent reference pairs: relMSE* is unbiased
    (to ``tol``: the bias left is second order in the reference's relative noise, 5 % at
    the noisiest), its standard error matches its spread, and so for the difference of
    two points.  ``pytest -s tests/test_validate.py -k noise_correction`` prints the
    figures quoted in mi_gems.metrics."""
    t, a, b, noise = _synthetic()
    eps = metrics.RELMSE_EPS
    ta = float(np.mean((a - t) ** 2 / (t * t + eps)))
    tb = float(np.mean((b - t) ** 2 / (t * t + eps)))
    V, S, D, DS, plain, nz = [], [], [], [], [], []
    for _ in range(400):
        r1, r2 = t + noise(sig), t + noise(sig)
        v, se = metrics.relmse_corrected(a, r1, r2)
        d, dse = metrics.relmse_difference(a, b, r1, r2)
        m = 0.5 * (r1 + r2)
        plain.append(np.mean((a - r1) * (a - r2) / (m * m + eps)))
        nz.append(0.5 * metrics.relmse(r2, r1))
        V.append(v), S.append(se), D.append(d), DS.append(dse)
    V, D = np.array(V), np.array(D)
    print(f"\nreference noise relMSE {np.mean(nz):.2g}: true relMSE {ta:.4g}; relMSE* mean "
          f"{V.mean():.4g} ({V.mean() / ta - 1:+.1%}), plain product {np.mean(plain) / ta - 1:+.1%}; "
          f"spread/SE {V.std() / np.mean(S):.3f}; difference {D.mean() / (ta - tb) - 1:+.1%}, "
          f"spread/SE {D.std() / np.mean(DS):.3f}")
    assert abs(V.mean() - ta) < 3 * V.std() / 20 + tol * ta
    assert abs(D.mean() - (ta - tb)) < 3 * D.std() / 20 + 0.01 * (ta - tb)
    assert 0.85 < V.std() / np.mean(S) < 1.2
    assert 0.85 < D.std() / np.mean(DS) < 1.2
    if sig >= 0.02:
        assert np.mean(plain) / ta - 1 > 0.03           # the first-order term matters
    # noise-free references: relMSE* is relMSE
    assert metrics.relmse_corrected(a, t, t) == (pytest.approx(metrics.relmse(a, t), rel=1e-12), 0.0)


def test_cache_entries_are_checked_and_rewritten(cache_tmp):
    c = ReferenceCache()
    calls = []
    img = np.arange(48, dtype=np.float32).reshape(4, 4, 3)
    got, meta = c.get_or_compute("k1", lambda: calls.append(1) or img)
    assert not meta["cached"] and np.array_equal(got, img)
    got, meta = c.get_or_compute("k1", lambda: calls.append(1) or img)
    assert meta["cached"] and np.array_equal(got, img) and len(calls) == 1
    exr, js, _ = c.paths("k1")
    exr.write_bytes(exr.read_bytes()[:-10])               # a torn image is never accepted
    assert c.get("k1") is None
    got, meta = c.get_or_compute("k1", lambda: calls.append(1) or img)
    assert not meta["cached"] and len(calls) == 2 and c.get("k1") is not None


_WRITER = textwrap.dedent("""
    import sys, time, numpy as np
    from mi_gems.refcache import ReferenceCache
    folder, log = sys.argv[1], sys.argv[2]
    def compute():
        with open(log, "a") as f:
            f.write("computed\\n")
        time.sleep(1.0)
        return np.full((8, 8, 3), 7.0, np.float32)
    img, meta = ReferenceCache(folder).get_or_compute("shared", compute)
    assert img.shape == (8, 8, 3) and float(img.mean()) == 7.0
    print("cached" if meta["cached"] else "computed")
""")


def test_concurrent_writers_compute_once(tmp_path):
    """Three processes ask for the same key at once: one computes, two wait and read."""
    log = tmp_path / "log.txt"
    procs = [subprocess.Popen([sys.executable, "-c", _WRITER, str(tmp_path / "c"), str(log)],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(3)]
    outs = [p.communicate(timeout=120) for p in procs]
    assert all(p.returncode == 0 for p in procs), [o[1][-2000:] for o in outs]
    assert sorted(o[0].strip() for o in outs) == ["cached"] * 2 + ["computed"]
    assert log.read_text().count("computed") == 1


def test_metrics_basics():
    rng = np.random.default_rng(3)
    a = rng.random((16, 16, 3))
    assert metrics.relmse(a, a) == 0 and metrics.rmse(a, a) == 0
    assert metrics.flip(a, a)[0] == pytest.approx(0, abs=1e-6)
    assert metrics.ciede2000(a, a) == pytest.approx(0, abs=1e-9)
    b = a * 1.5
    assert metrics.rmse(b, a) == pytest.approx(np.sqrt(np.mean((0.5 * a) ** 2)))
    assert metrics.flip(b, a)[0] > 0.01 and metrics.ciede2000(b, a) > 1
    nan = a.copy()
    nan[0, 0, 0] = np.nan
    assert np.isfinite(metrics.relmse(nan, a))


def test_a_measured_point_leaves_no_scene_behind():
    """A point's scene (a Render's, or one a job keeps and gives back with release())
    is gone once the point is measured: a live scene keeps its plugins in every later
    kernel's virtual calls and slows the points measured after it.  Watched through a
    Python BSDF of the scene that counts its own deletion."""
    import mitsuba as mi
    from mi_gems.render import load_scene, render
    made, gone = [], []

    class Counted(mi.BSDF):
        def __init__(self, props):
            super().__init__(props)
            self.m_flags = mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide
            made.append(1)

        def eval(self, ctx, si, wo, active=True):
            return mi.Color3f(0.1) * mi.Frame3f.cos_theta(wo)

        def pdf(self, ctx, si, wo, active=True):
            return mi.Float(0.0)

        def sample(self, ctx, si, s1, s2, active=True):
            return dr.zeros(mi.BSDFSample3f), mi.Color3f(0.0)

        def traverse(self, cb):
            pass

        def __del__(self):
            gone.append(1)

    import drjit as dr
    mi.register_bsdf("_mi_gems_counted", lambda props: Counted(props))

    def scene_dict():
        return {"type": "scene", "integrator": {"type": "path", "max_depth": 3},
                "camera": {"type": "perspective", "film": {"type": "hdrfilm", "width": 8, "height": 6}},
                "sky": {"type": "constant"},
                "ball": {"type": "sphere", "to_world": mi.ScalarTransform4f().translate([0, 0, 4]),
                         "bsdf": {"type": "_mi_gems_counted"}}}

    class Keeps:
        def __init__(self):
            self.scene = None

        def __call__(self):
            if self.scene is None:
                self.scene = load_scene(scene_dict())
            return render(self.scene, spp=2)

        def release(self):
            self.scene = None

    for job in (Keeps(), Render(scene_dict, spp=2, size=(8, 6))):
        img, timing = validate._job_image(job, repeats=1)
        assert np.all(np.isfinite(img)) and timing["time_s"] > 0
        assert len(made) >= 1 and len(gone) == len(made), (made, gone)
