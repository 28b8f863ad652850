"""mi_gems.dist: animation frames and validation sweeps on a 2-worker Dask LocalCluster
(bit-identical frames, identical sweep results, a killed worker, one render per cache key)."""
import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

import mitsuba as mi  # noqa: E402

import mi_gems  # noqa: E402
from mi_gems import validate  # noqa: E402
from mi_gems.dist import animate as dist_animate  # noqa: E402
from mi_gems.dist import cluster as dist_cluster  # noqa: E402
from mi_gems.dist import validate as dist_validate  # noqa: E402
from mi_gems.io import read_exr  # noqa: E402
from mi_gems.paths import SCENES_DIR  # noqa: E402
from mi_gems.sim.sequence import animate, frame_paths  # noqa: E402

FRAMES = 6
KW = dict(spp=2, size=(24, 24), progress=False)


def test_import_mi_gems_does_not_import_dask():
    code = ("import sys, mi_gems, mi_gems.dist, mi_gems.cli; mi_gems.cli.build_parser(); "
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed')); "
            "assert not bad, bad")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    cache = tmp_path_factory.mktemp("dist_cache")
    old = os.environ.get("MI_GEMS_CACHE")
    os.environ["MI_GEMS_CACHE"] = str(cache)
    try:
        with dist_cluster.connect(workers=2) as c:
            yield c
    finally:
        if old is None:
            os.environ.pop("MI_GEMS_CACHE", None)
        else:
            os.environ["MI_GEMS_CACHE"] = old


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """nalu_swim with 40 control hairs and 60 fine hairs (test_sim_sequence), and its
    serial frames."""
    from test_sim_sequence import _tiny_decl
    d = tmp_path_factory.mktemp("tiny_anim")
    anim = _tiny_decl(d)
    serial = d / "serial"
    animate("nalu_swim.xml", FRAMES, 24, serial, anim=str(anim), **KW)
    return str(anim), serial


def _same_frames(a, b, frames):
    for f in range(frames):
        x, y = read_exr(frame_paths(a, f)[0]), read_exr(frame_paths(b, f)[0])
        assert x.shape == y.shape and np.array_equal(x, y), f"frame {f} differs"
        assert os.path.getsize(frame_paths(b, f)[1]) > 0


def test_animate_on_two_workers_is_bit_identical_and_split(tmp_path, client, tiny):
    anim, serial = tiny
    out = tmp_path / "dask"
    s = dist_animate.animate("nalu_swim.xml", 4, 24, out, anim=anim, client=client, **KW)
    assert s["rendered"] == 4 and s["skipped"] == 0
    _same_frames(serial, out, 4)
    assert len({t["pid"] for t in s["tasks"]}) == 2            # both workers rendered
    assert os.getpid() not in {t["pid"] for t in s["tasks"]}
    for f in range(4):                                          # geometry beside the frames
        assert os.path.isfile(dist_animate.geometry_path(out, f))
    # a re-run renders only what is missing (and the frames stay those of the serial run)
    os.remove(frame_paths(out, 2)[0])
    s2 = dist_animate.animate("nalu_swim.xml", FRAMES, 24, out, anim=anim, client=client, **KW)
    assert s2["skipped"] == 3 and s2["rendered"] == 3
    assert sorted(t["frame"] for t in s2["tasks"]) == [2, 4, 5]
    _same_frames(serial, out, FRAMES)


def test_kinds_that_change_the_scene_outside_its_parameters_are_refused(tmp_path):
    from mi_gems.errors import UserError
    from mi_gems.sim import sequence
    sequence.register_track("ship_rig_probe", lambda d, ctx: object())
    decl = {"simulations": [{"type": "ship_rig_probe"}]}
    anim = tmp_path / "probe.anim.json"
    anim.write_text(json.dumps(decl))
    try:
        with pytest.raises(UserError, match="ship_rig_probe.*without --workers"):
            dist_animate.animate("cornell_box.xml", 1, 24, tmp_path / "o", anim=str(anim),
                                 workers=2, **KW)
    finally:
        del sequence.TRACKS["ship_rig_probe"]


def _tiny_case():
    def pts(integ):
        return [validate.Point(integ, f"spp={n}", validate.Render(
            "cornell_box.xml", spp=n, size=(16, 16), params={"integrator": integ}), {"spp": n})
            for n in (1, 4)]
    return validate.Case(name="dist_tiny", description="tiny direct vs path",
                         reference=validate.Render("cornell_box.xml", spp=64, size=(16, 16),
                                                   params={"integrator": "path"}),
                         points=pts("path") + pts("direct"))


_TIMING = {"time_s", "first_s", "load_s", "compile_ms", "kernels_compiled", "wall_s", "date",
           "worker_pid", "cached"}


def _strip(x):
    if isinstance(x, dict):
        return {k: _strip(v) for k, v in x.items() if k not in _TIMING}
    if isinstance(x, list):
        return [_strip(v) for v in x]
    return x


def test_validation_sweep_on_two_workers_matches_serial(tmp_path, client, monkeypatch):
    case = _tiny_case()
    monkeypatch.setattr(validate, "discover_cases", lambda names=None: ([case], {}))
    serial = validate.run_cases(["dist_tiny"], quick=False, out=tmp_path / "a", log=lambda *a: None)
    dask = dist_validate.run_cases(["dist_tiny"], quick=False, out=tmp_path / "b",
                                   log=lambda *a: None, client=client, progress=False)
    assert not serial["errors"] and not dask["errors"]
    assert dask["cases"][0]["reference"]["cached"]             # the serial run's reference
    pids = {p["worker_pid"] for p in dask["cases"][0]["points"]}
    assert os.getpid() not in pids and len(pids) == 2
    assert _strip(serial) == _strip(dask)
    assert len(serial["cases"][0]["points"]) == 4


def test_two_workers_asking_for_one_key_render_it_once(tmp_path, client):
    case = validate.Case(name="dist_once", description="",
                         reference=validate.Render("cornell_box.xml", spp=512, size=(32, 32),
                                                   params={"integrator": "path"}))
    cache = str(tmp_path / "cache")
    ws = sorted(client.scheduler_info()["workers"])
    futs = [client.submit(dist_validate.reference_task, case, False, 0, mi.variant(), cache,
                          workers=[w], pure=False) for w in ws]
    res = client.gather(futs)
    assert sorted(m["cached"] for _, m in res) == [False, True]   # one rendered, one read
    assert np.array_equal(res[0][0], res[1][0])
    assert len([f for f in os.listdir(cache) if f.endswith(".exr")]) == 1


def test_killed_worker_loses_no_frame(tmp_path, client, tiny):
    """SIGKILL a worker while it holds a frame: Dask runs the frame elsewhere, and every
    frame is still the serial run's, bit for bit."""
    anim, serial = tiny
    out = tmp_path / "killed"
    result, killed = {}, {}
    pids = client.run(os.getpid)

    def run():
        result["stats"] = dist_animate.animate("nalu_swim.xml", FRAMES, 24, out, anim=anim,
                                               client=client, **KW)
    th = threading.Thread(target=run)
    th.start()
    t0 = time.time()
    while th.is_alive() and time.time() - t0 < 60 and not killed:
        busy = {w: ks for w, ks in client.processing().items() if ks}
        if busy:
            w = sorted(busy)[0]
            killed["tasks"] = list(busy[w])
            killed["done"] = sum(os.path.isfile(frame_paths(out, f)[0]) for f in range(FRAMES))
            os.kill(pids[w], signal.SIGKILL)
        time.sleep(0.005)
    th.join(120)
    assert killed and killed["done"] < FRAMES and killed["tasks"]
    assert result["stats"]["rendered"] == FRAMES
    assert pids[w] not in {t["pid"] for t in result["stats"]["tasks"]}
    _same_frames(serial, out, FRAMES)


def test_a_failing_task_reports_its_frame_in_one_line(client, capsys):
    tr = dist_cluster.Tracker(2, "animate", "frame", progress=False)
    tr.add(client.submit(int, "7", pure=False), 7, "frame 7")
    tr.add(client.submit(int, "boom", pure=False), 8, "frame 8")
    got = {}
    tr.finish(lambda label, value: got.setdefault(label, value))
    assert got == {7: 7}
    msg = "animate: frame 8 failed: ValueError: invalid literal for int() with base 10: 'boom'"
    assert tr.failures == [(8, msg)]
    assert capsys.readouterr().err.strip().splitlines() == [msg]
