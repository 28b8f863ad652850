"""Foam (mi_gems.ocean.foam): the Jacobian, the decay law, coverage against wind and
steepness, the gerstner attribute, the ``foam`` sequence kind and the wake."""
import math

import numpy as np
import pytest

import mi_gems  # noqa: F401
import drjit as dr
import mitsuba as mi

from mi_gems.ocean import spectrum as S
from mi_gems.ocean.foam import FoamField, FoamParams, decay_factor, monahan_coverage
from mi_gems.ocean.waves import Waves, displace, jacobian


def test_analytic_jacobian_matches_finite_differences():
    """J = det d(x, y)/d(x0, y0) of the displaced surface (central differences, h = 1 mm)."""
    w = S.sample_waves(12.0, 20.0, 45, choppiness=0.9, seed=2)
    rng = np.random.default_rng(0)
    x0, y0 = rng.uniform(-100, 100, 2000), rng.uniform(-100, 100, 2000)
    t, h = 3.7, 1e-3
    J = jacobian(w, x0, y0, t)
    px1, px0 = displace(w, x0 + h, y0, t)[0], displace(w, x0 - h, y0, t)[0]
    py1, py0 = displace(w, x0, y0 + h, t)[0], displace(w, x0, y0 - h, t)[0]
    dx = (px1 - px0) / (2 * h)
    dy = (py1 - py0) / (2 * h)
    J_fd = dx[:, 0] * dy[:, 1] - dx[:, 1] * dy[:, 0]
    assert np.abs(J - J_fd).max() < 1e-6
    assert J.min() < 0.8 and J.max() > 1.1            # the sample spans compression and stretch


def test_single_wave_jacobian_folds_at_the_no_loop_limit():
    """One wave: J = 1 - Q k A sin(theta), exactly 0 on the crest when Q k A = 1."""
    L, A = 10.0, 0.8
    k = 2 * math.pi / L
    w = Waves([A], [L], [[0.6, 0.8]], [1.0 / (k * A)], [0.0])
    s = np.linspace(0, L, 401)
    x0, y0 = 0.6 * s, 0.8 * s
    J = jacobian(w, x0, y0, 0.0)
    assert np.allclose(J, 1.0 - np.sin(k * s), atol=1e-9)
    assert J.min() == pytest.approx(0.0, abs=1e-6)


def _flat():
    return Waves([0.0], [10.0], [[1.0, 0.0]], [0.0])


def test_decay_law_and_accumulation_are_cresting_law():
    """No source: foam *= max(0, 1 - fade dt) every step; a constant source s = coverage - J
    accumulates as rate dt s (1 - d^n) / (1 - d), clamped to 1."""
    p = FoamParams(coverage=-1.0, rate=5.0, fade=0.8, size=8.0, resolution=8)
    f = FoamField(_flat(), p)
    f.state = mi.Float(np.full(64, 0.7, np.float32))
    dt = 1.0 / 30.0
    for n in range(1, 31):
        f.step(n * dt, dt)
    assert np.allclose(f.as_numpy(), 0.7 * (1 - 0.8 * dt) ** 30, rtol=1e-5)
    f.step(2.0, 2.0)                                    # fade dt > 1: max(0, ...) -> gone
    assert np.all(f.as_numpy() == 0.0) and decay_factor(0.8, 2.0) == 0.0
    # flat sea: J = 1 everywhere; coverage 1.05 -> source 0.05
    f = FoamField(_flat(), FoamParams(coverage=1.05, rate=5.0, fade=0.8, size=8.0, resolution=8))
    d = 1 - 0.8 * dt
    for n in range(1, 11):
        f.step(n * dt, dt)
    expect = 5.0 * dt * 0.05 * (1 - d ** 10) / (1 - d)
    assert np.allclose(f.as_numpy(), expect, rtol=1e-5)
    f = FoamField(_flat(), FoamParams(coverage=3.0, rate=50.0, fade=0.0, size=8.0, resolution=8))
    for n in range(1, 11):
        f.step(n * dt, dt)
    assert np.all(f.as_numpy() == 1.0)                  # clamped


def test_lattice_steps_do_not_depend_on_the_path():
    """Steps lie on the lattice k dt: reaching t = 10 s frame by frame or in one call gives
    the same foam; a fresh start differs only by the history it forgot, bounded by the
    decay over the warm-up, (1 - fade dt)^(warmup / dt)."""
    w = S.sample_waves(10.0, 0.0, 20, seed=1)
    p = FoamParams(size=64.0, resolution=32, dt=0.1, warmup=3.0)
    a, b, fresh = FoamField(w, p), FoamField(w, p), FoamField(w, p)
    a.advance_to(7.0)
    b.advance_to(7.0)
    a.advance_to(10.0)
    for t in np.arange(7.25, 10.01, 0.25):              # frames at 4 Hz
        b.advance_to(float(t))
    assert np.array_equal(a.as_numpy(), b.as_numpy())
    fresh.advance_to(10.0)                              # starts at 7 s with no foam
    bound = decay_factor(p.fade, p.dt) ** 30
    diff = np.abs(fresh.as_numpy() - a.as_numpy()).max()
    assert diff <= bound + 1e-6 and a.as_numpy().max() > 0.05


def _coverage(U, chop):
    w = S.sample_waves(U, 0.0, 45, choppiness=chop, seed=5)
    f = FoamField(w, FoamParams(size=128.0, resolution=128, dt=0.1, warmup=4.0))
    f.advance_to(20.0)
    return f.coverage_fraction()


def test_coverage_rises_with_wind_and_steepness():
    c = [_coverage(U, 0.7) for U in (6.0, 10.0, 16.0)]
    assert c[0] < c[1] < c[2], c
    assert _coverage(10.0, 0.4) < _coverage(10.0, 0.7)
    # Monahan & O'Muircheartaigh 1980 for scale (the table is in case ocean_foam)
    assert monahan_coverage(10.0) == pytest.approx(0.00987, rel=1e-3)


def test_gerstner_foam_attribute_and_sequence_track():
    from mi_gems.sim.sequence import Sequence
    T = mi.ScalarTransform4f
    d = {"type": "scene", "integrator": {"type": "path", "max_depth": 2},
         "camera": {"type": "perspective", "to_world": T().look_at([0, -30, 6], [0, 0, 0], [0, 0, 1]),
                    "film": {"type": "hdrfilm", "width": 16, "height": 12}},
         "sky": {"type": "constant"},
         "ocean": {"type": "gerstner", "wind_speed": 12.0, "resolution": 48, "size": 60.0,
                   "foam": True, "foam_size": 64.0, "foam_resolution": 64, "foam_dt": 0.1,
                   "foam_warmup": 2.0, "time": 5.0, "bsdf": {"type": "ocean_water"}},
         "hull": {"type": "shapegroup", "box": {"type": "cube", "to_world": T().scale([1.5, 4.0, 1.0])}},
         "ship": {"type": "instance", "shapegroup": {"type": "ref", "id": "hull"}}}
    scene = mi.load_dict(d)
    params = mi.traverse(scene)
    f0 = np.array(params["ocean.vertex_foam"])
    assert f0.shape == (48 * 48,) and f0.min() >= 0 and f0.max() <= 1 and f0.max() > 0
    decl = {"time_offset": 5.0, "time_params": ["ocean.time"],
            "simulations": [{"type": "foam", "ocean": "ocean",
                             "wake": {"shape": "ship", "half_beam": 1.5, "half_length": 4.0,
                                      "rate": 20.0, "radius": 0.5}}]}
    seq = Sequence(scene, decl, fps=10.0)
    field = scene.shapes()[[s.id() for s in scene.shapes()].index("ocean")].foam_field
    assert field.external
    foam_before = field.as_numpy().copy()
    # heave the hull: frames with a rising ship deposit foam on its waterline
    for frame in range(6):
        seq.advance_to(frame)
        params["ship.to_world"] = T().translate([0, 0, 0.3 * math.sin(frame)])
        seq.apply()
    after = field.as_numpy()
    n = field.n
    c = (np.arange(n) + 0.5) * field.texel - 32.0
    X, Y = np.meshgrid(c, c)
    ring = np.abs((X / 1.5) ** 2 + (Y / 4.0) ** 2 - 1.0) < 0.4
    assert after[ring].mean() > foam_before[ring].mean() + 0.05
    assert np.array(params["ocean.vertex_foam"]).max() <= 1.0


def test_foam_track_errors():
    from mi_gems.errors import UserError
    from mi_gems.sim.sequence import Sequence
    scene = mi.load_dict({"type": "scene", "ocean": {"type": "gerstner", "resolution": 8}})
    with pytest.raises(UserError, match="has no foam"):
        Sequence(scene, {"simulations": [{"type": "foam", "ocean": "ocean"}]})
    with pytest.raises(UserError, match="no gerstner shape with id 'sea'"):
        Sequence(scene, {"simulations": [{"type": "foam", "ocean": "sea"}]})
