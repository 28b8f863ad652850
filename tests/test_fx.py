"""Battle effects (mi_gems.fx): the exact motion model against an independent integrator,
pools over 1e4 steps (counts, lifetimes, energy), the splash height law, the smoke rise
and fade laws, dt from 1/240 to 1/15 s, determinism, keel spray, capacity warnings."""
import math
import warnings

import numpy as np
import pytest

from mi_gems.fx import emitters as E
from mi_gems.fx import laws as L
from mi_gems.fx.motion import advance, energy, quat_rotate, spin
from mi_gems.fx.pool import CapacityWarning, ParticlePool
from mi_gems.sim.boat import flat_surface

G = 9.81
DTS = (1 / 240, 1 / 60, 1 / 24, 1 / 15)


def _rk4(x, v, T, k, u, a, n=20000):
    """Independent reference: classical RK4 on dv/dt = -k (v - u) + a, dx/dt = v."""
    h = T / n

    def f(x, v):
        return v, -k[:, None] * (v - u) + a
    for _ in range(n):
        k1 = f(x, v)
        k2 = f(x + 0.5 * h * k1[0], v + 0.5 * h * k1[1])
        k3 = f(x + 0.5 * h * k2[0], v + 0.5 * h * k2[1])
        k4 = f(x + h * k3[0], v + h * k3[1])
        x = x + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        v = v + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    return x, v


def test_exact_motion_matches_rk4_for_any_step_sequence():
    rng = np.random.default_rng(3)
    n = 6
    x0 = rng.normal(size=(n, 3))
    v0 = 20 * rng.normal(size=(n, 3))
    k = np.array([0.0, 1e-7, 0.05, 0.9, 3.0, 12.0])
    u = np.array([2.0, -1.0, 0.0])
    a = np.array([0.0, 0.3, -G])
    T = 2.0
    xr, vr = _rk4(x0, v0, T, k, u, a)
    for dts in (DTS, (T,)):
        x, v, t = x0.copy(), v0.copy(), 0.0
        steps = rng.choice(dts, 4000) if len(dts) > 1 else np.array([T])
        for h in steps:
            h = min(h, T - t)
            if h <= 0:
                break
            x, v = advance(x, v, h, k, a, u)
            t += h
        if t < T:
            x, v = advance(x, v, T - t, k, a, u)
        assert np.allclose(x, xr, atol=1e-7 * (1 + np.abs(xr))), np.abs(x - xr).max()
        assert np.allclose(v, vr, atol=1e-7 * (1 + np.abs(vr)))


def test_motion_finite_for_extreme_inputs():
    x = np.zeros((4, 3))
    v = np.array([[1e6, 0, 0], [0, 0, -1e6], [0, 0, 0], [1, 1, 1]], float)
    for h in (0.0, 1e-12, 1 / 240, 1 / 15, 1e4):
        for k in (0.0, 1e-12, 1.0, 1e6):
            x2, v2 = advance(x, v, h, k, (0, 0, -G), (3, 0, 0))
            assert np.all(np.isfinite(x2)) and np.all(np.isfinite(v2))


def _droplet_source(pool, rng, t, h):
    n = rng.poisson(40 * h / (1 / 60))
    x = rng.normal(size=(n, 3)) * [2, 2, 0.1] + [0, 0, 0.5]
    v = rng.normal(size=(n, 3)) * [3, 3, 2] + [0, 0, 8]
    idx = pool.emit(x, v, age=h * rng.random(n), life=rng.uniform(0.5, 4.0, n),
                    drag=rng.uniform(0.0, 2.0, n), size0=0.2, size1=0.5, w0=1.0, fade_tau=1.5)
    return idx, x[:len(idx)], v[:len(idx)]


def test_pools_bounded_over_1e4_steps():
    """1e4 steps of random dt in [1/240, 1/15]: counts never exceed the capacity (the
    excess is counted and warned about once), no particle outlives its life, every
    particle's energy |v|^2/2 + g z stays at or below its value at emission (drag only
    removes energy; the pool sinks particles into a calm sea), and everything is finite."""
    rng = np.random.default_rng(0)
    pool = ParticlePool(300, name="test droplets")
    spinner = ParticlePool(50, spins=True, spin_drag=0.4, name="test debris")
    surf = flat_surface(0.0)
    e0 = np.full(pool.capacity, np.inf)
    w0 = np.zeros(spinner.capacity)
    t = 0.0
    max_count = 0
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for step in range(10_000):
            h = float(rng.uniform(1 / 240, 1 / 15))
            t += h
            pool.step(h, surf, t)
            spinner.step(h, surf, t)
            idx, xb, vb = _droplet_source(pool, rng, t, h)
            e0[idx] = energy(xb, vb, pool.accel)        # at birth
            if step % 50 == 0:
                n = int((~spinner.alive).sum())
                om = rng.normal(size=(n, 3)) * 20
                j = spinner.emit(rng.normal(size=(n, 3)) + [0, 0, 3], rng.normal(size=(n, 3)) * 5,
                                 life=5.0, omega=om, q=np.tile([1.0, 0, 0, 0], (n, 1)), size0=0.1)
                w0[j] = np.linalg.norm(om, axis=1)
            a = pool.alive
            max_count = max(max_count, int(a.sum()))
            assert a.sum() <= pool.capacity
            assert np.all(pool.age[a] < pool.life[a])
            assert np.all(pool.x[a, 2] >= -0.5)        # sunk ones are gone
            e = energy(pool.x[a], pool.v[a], pool.accel)
            assert np.all(e <= e0[a] + 1e-6 * (1 + np.abs(e0[a]))), (e - e0[a]).max()
            sa = spinner.alive
            assert np.allclose(np.linalg.norm(spinner.q[sa], axis=1), 1.0, atol=1e-9)
            assert np.all(np.linalg.norm(spinner.omega[sa], axis=1) <= w0[sa] + 1e-9)
    assert max_count == pool.capacity and pool.dropped > 0
    assert sum(issubclass(w.category, CapacityWarning) for w in caught) == 1
    for arr in (pool.x, pool.v, spinner.q, spinner.omega):
        assert np.all(np.isfinite(arr))


def test_apex_law_against_rk4_and_inverse():
    w0 = np.array([0.5, 3.0, 12.0, 40.0, 120.0])
    for k in (0.0, 0.3, 2.0):
        H = L.apex_height(w0, k)
        # independent: integrate vertical flight with RK4 and take the highest point
        z, w, zmax = np.zeros(5), w0.copy(), np.zeros(5)
        h = 1e-4
        for _ in range(int(13.0 / h)):
            def f(w):
                return -k * w - G
            k1 = f(w)
            k2 = f(w + 0.5 * h * k1)
            k3 = f(w + 0.5 * h * k2)
            k4 = f(w + h * k3)
            z_new = z + h * (w + h / 6 * (k1 + k2 + k3))
            w = w + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            z = z_new
            zmax = np.maximum(zmax, z)
        assert np.allclose(H, zmax, rtol=1e-4, atol=1e-6), (k, H, zmax)
        assert np.allclose(L.launch_speed_for_apex(H, k), w0, rtol=1e-8)


def _fly(burst, pool, dt, until=8.0, surface=None):
    surface = surface or flat_surface(0.0)
    t, zmax, nmax = burst.start, -np.inf, 0
    while t < burst.start + until:
        t += dt
        pool.step(dt, surface, t)
        burst.emit_due(pool, t)
        if pool.count:
            zmax = max(zmax, float(pool.x[pool.alive, 2].max()))
            nmax = max(nmax, pool.count)
    return zmax, nmax


def test_splash_height_rises_with_impact_speed_as_the_crater_law():
    """The simulated splash (droplets with air drag, emitted by the splash emitter and
    flown by the pool) reaches the law's height H(U) = jet_ratio R(U) of eq. (2), which
    rises as U^(1/2): measured slope of log H against log U."""
    speeds = np.array([40.0, 80.0, 160.0, 320.0])
    heights = []
    for U in speeds:
        pool = ParticlePool(5000, name="splash")
        b = E.splash(0.0, [0.0, 0.0, 0.0], U, E.event_rng(5, 0))
        zmax, _ = _fly(b, pool, 1 / 240)
        heights.append(zmax)
        assert zmax == pytest.approx(L.splash_height(U), rel=0.02)
    heights = np.array(heights)
    assert np.all(np.diff(heights) > 0)
    slope = np.polyfit(np.log(speeds), np.log(heights), 1)[0]
    assert slope == pytest.approx(0.5, abs=0.03)
    # and the law itself: energy balance (pi/12) eps rho_b D^3 U^2 = (pi/4) rho_w g R^4
    U, D, eps = 150.0, 0.15, 0.25
    R = L.crater_radius(U, D, efficiency=eps)
    assert math.pi / 12 * eps * L.RHO_IRON * D ** 3 * U ** 2 == pytest.approx(
        math.pi / 4 * L.RHO_WATER * G * R ** 4, rel=1e-12)


@pytest.mark.parametrize("dt", DTS)
def test_splash_independent_of_frame_step_and_finite(dt):
    pool = ParticlePool(5000)
    b = E.splash(0.0, [1.0, 2.0, 0.0], 200.0, E.event_rng(1, 0))
    zmax, nmax = _fly(b, pool, dt, until=3.0)
    ref_pool = ParticlePool(5000)
    zref, _ = _fly(E.splash(0.0, [1.0, 2.0, 0.0], 200.0, E.event_rng(1, 0)), ref_pool, 1 / 480, until=3.0)
    assert np.all(np.isfinite(pool.x)) and np.all(np.isfinite(pool.v))
    # births inside a step are moved to the step's end exactly: the apex is sampled at
    # the frames, so it can only be lower by at most g dt^2 / 8 per droplet
    assert zref - 0.5 * G * dt * dt <= zmax <= zref + G / 8 / 480 ** 2


def test_smoke_follows_its_analytic_rise_and_fade():
    """Puffs launched horizontally at v0 with drag k, buoyancy b and wind u: the closed
    form of dv/dt = -k (v - u) + b z (written here independently) for the position, the
    size law s(t) = s1 - (s1 - s0) exp(-t / tau_s) and the central optical depth
    C0 exp(-t / tau_f) / (2 pi s(t)^2)."""
    p = E.SmokeParams()
    k, b = p.drag, p.buoyancy
    u = np.array([1.5, -0.5, 0.0])
    pool = ParticlePool(8, accel=(0, 0, b), ambient=u, sinks=False, name="smoke")
    v0 = np.array([[30.0, 0, 0], [10.0, 5.0, 0], [2.0, 0, 1.0]])
    x0 = np.array([[0.0, 0, 2.0], [0, 0, 2.0], [5.0, 5.0, 1.0]])
    s0, s1, ts, C0, tf = 0.5, 4.0, p.growth_time, 3.0, p.fade
    pool.emit(x0, v0, life=60.0, drag=k, size0=s0, size1=s1, size_tau=ts, w0=C0, fade_tau=tf)
    rng = np.random.default_rng(2)
    t = 0.0
    while t < 10.0:
        h = float(rng.choice(DTS))
        pool.step(h)
        t += h
        a = pool.alive[:3]
        assert a.all()
        e = math.exp(-k * t)
        term = u + np.array([0.0, 0.0, b / k])              # terminal velocity
        x_ref = x0 + term * t + (v0 - term) * (1 - e) / k
        v_ref = term + (v0 - term) * e
        assert np.allclose(pool.x[:3], x_ref, rtol=1e-9, atol=1e-9)
        assert np.allclose(pool.v[:3], v_ref, rtol=1e-9, atol=1e-9)
        s_ref = s1 - (s1 - s0) * math.exp(-t / ts)
        assert np.allclose(pool.size()[:3], s_ref)
        assert np.allclose(L.puff_depth(pool.strength()[:3], pool.size()[:3] / L.PUFF_HALF_WIDTH),
                           C0 * math.exp(-t / tf) / (2 * math.pi * (s_ref / L.PUFF_HALF_WIDTH) ** 2))
    # the talk's description: fast at first, slow soon, then a slow rise and drift
    assert np.linalg.norm(pool.v[0] - u - [0, 0, b / k]) < 1e-6 * 30
    assert 0 < b / k < 0.5


@pytest.mark.parametrize("dt", DTS)
def test_every_effect_is_finite_and_deterministic_at_any_step(dt):
    def run(seed):
        drops = ParticlePool(4000)
        smoke = ParticlePool(400, accel=(0, 0, 0.35), ambient=(0, 8, 0), sinks=False)
        debris = ParticlePool(300, spins=True, spin_drag=0.3)
        bursts = [(drops, E.splash(0.1, [0, 0, 0], 250.0, E.event_rng(seed, 0))),
                  (smoke, E.smoke_burst(0.0, [0, 5, 1.5], [1, 0, 0.05], E.event_rng(seed, 1))),
                  (debris, E.debris_burst(0.2, [0, 5, 2.5], [1, 0, 0], [-1, 0, -0.05], E.event_rng(seed, 2)))]
        surf = flat_surface(0.0)
        t = 0.0
        for _ in range(int(round(1.5 / dt))):
            t += dt
            for pool, b in bursts:
                pool.step(dt, surf, t)
                b.emit_due(pool, t)
        return drops, smoke, debris
    a, b = run(11), run(11)
    c = run(12)
    for pa, pb, pc in zip(a, b, c):
        assert pa.count > 0
        for f in ("x", "v", "q", "omega", "age"):
            assert np.all(np.isfinite(getattr(pa, f)))
            assert np.array_equal(getattr(pa, f), getattr(pb, f))
        assert not np.array_equal(pa.x[pa.alive], pc.x[pc.alive]) or pa.count != pc.count


def test_debris_tumbles_with_decaying_spin():
    q = np.array([[1.0, 0, 0, 0]])
    om = np.array([[0.0, 0.0, 6.0]])
    qq, oo = q, om
    for _ in range(60):
        qq, oo = spin(qq, oo, 1 / 60, 0.5)
    # angle turned: omega0 (1 - e^{-k t}) / k about z
    ang = 6.0 * (1 - math.exp(-0.5)) / 0.5
    p = quat_rotate(qq, np.array([[1.0, 0.0, 0.0]]))[0]
    assert math.atan2(p[1], p[0]) == pytest.approx(math.atan2(math.sin(ang), math.cos(ang)), abs=1e-9)
    assert oo[0, 2] == pytest.approx(6.0 * math.exp(-0.5))


def _box_hull_samples():
    """A box 4 m wide, 10 m long, sides and bottom sampled on a 0.5 m grid (body frame,
    keel at z = 0)."""
    g = np.arange(-4.75, 5.0, 0.5)
    z = np.arange(0.25, 3.0, 0.5)
    Y, Z = np.meshgrid(g, z)
    side = np.stack([np.full(Y.size, 2.0), Y.ravel(), Z.ravel()], 1)
    P = np.concatenate([side, side * [-1, 1, 1]])
    N = np.concatenate([np.tile([1.0, 0, 0], (len(side), 1)), np.tile([-1.0, 0, 0], (len(side), 1))])
    return P, N, np.full(len(P), 0.25)


def _plunge(w, steps=30, dt=1 / 60, tilt=0.3):
    """Box hull sinking at w m/s while rolling (its sides move into the water)."""
    P, N, A = _box_hull_samples()
    spray = E.KeelSpray(P, N, A)
    pool = ParticlePool(20000)
    rng = np.random.default_rng(4)
    surf = flat_surface(0.0)
    total, zmax = 0, 0.0

    def M(t):
        th = tilt * w * t / 2.0                    # roll rate grows with w
        c, s = math.cos(th), math.sin(th)
        m = np.eye(4)
        m[:3, :3] = [[c, 0, s], [0, 1, 0], [-s, 0, c]]
        m[2, 3] = -1.5 - w * t
        return m
    for i in range(steps):
        t0, t1 = i * dt, (i + 1) * dt
        pool.step(dt, surf, t1)
        total += spray.emit(pool, rng, M(t0), M(t1), dt, t1, surf)
    for _ in range(240):
        pool.step(dt, surf, 1.0)
        if pool.count:
            zmax = max(zmax, float(pool.x[pool.alive, 2].max()))
    return total, zmax


def test_keel_spray_rises_higher_and_thicker_with_speed():
    counts, heights = zip(*[_plunge(w) for w in (0.2, 1.0, 2.0, 4.0)])
    assert counts[0] == 0                           # below the threshold: calm
    assert counts[1] < counts[2] < counts[3]
    assert heights[1] < heights[2] < heights[3]
    # launch speed ~ gain v_n: the apex grows faster than linearly in the plunge speed
    assert heights[3] / heights[2] > 2.0


def test_capacity_warning_names_the_pool():
    pool = ParticlePool(10, name="tiny pool")
    with pytest.warns(CapacityWarning, match="tiny pool: capacity 10"):
        idx = pool.emit(np.zeros((25, 3)), np.zeros(3), life=1.0)
    assert len(idx) == 10 and pool.dropped == 15 and pool.count == 10


def test_aim_reaches_the_target():
    x0, target = np.array([-200.0, -100, 6]), np.array([0.0, 60.0, 0.3])
    v0 = L.aim(x0, target, 1.2, 0.05)
    x, v = advance(x0[None], v0[None], 1.2, 0.05, (0, 0, -G))
    assert np.allclose(x[0], target, atol=1e-9)
