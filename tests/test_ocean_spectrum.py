"""Wind seas (mi_gems.ocean.spectrum): the oceanographers' figures, spreading, no loops."""
import math

import numpy as np
import pytest

import mi_gems  # noqa: F401
import mitsuba as mi

from mi_gems.ocean import spectrum as S

G = 9.81
LOAD_ERR = (ValueError, RuntimeError)


@pytest.mark.parametrize("U", [5.0, 10.0, 20.0])
def test_pierson_moskowitz_significant_height_and_peak(U):
    """Hs = 0.21 U^2 / g and omega_p = 0.877 g / U (Pierson & Moskowitz 1964)."""
    w, info = S.sample_waves(U, 0.0, 45, return_info=True)
    hs = S.significant_height(w.amplitude)
    # the set carries the spectrum's energy in [omega_lo, omega_hi] exactly ...
    assert hs == pytest.approx(4 * math.sqrt(info["m0_sampled"]), rel=1e-12)
    # ... which is all but < 0.5 % of it (the 1 m high-frequency cut)
    assert info["m0_sampled"] / info["m0_total"] > 0.995
    # the spectrum's own m0 against the closed form alpha g^2 / (4 beta omega_0^4)
    m0 = 8.1e-3 * G ** 2 / (4 * 0.74 * (G / U) ** 4)
    assert info["m0_total"] == pytest.approx(m0, rel=1e-4)
    assert hs == pytest.approx(0.21 * U * U / G, rel=0.01)
    # peak: the spectrum's maximum (fine grid) and the wave set's densest band
    wgrid = np.linspace(0.2, 3.0, 200001) * G / U
    wp = wgrid[np.argmax(S.pierson_moskowitz(wgrid, U))]
    assert wp == pytest.approx(0.877 * G / U, rel=1e-3)
    edges = info["edges"]
    density = w.amplitude ** 2 / np.diff(edges)        # a^2 / d omega = 2 S
    k = int(np.argmax(density))
    assert edges[k - 1] <= wp <= edges[k + 2]           # within one band of omega_p
    # the peak period T_p = 2 pi / omega_p = 7.16 U / g
    assert 2 * math.pi / info["omega_p"] == pytest.approx(7.16 * U / G, rel=2e-3)


def test_jonswap_peak_energy_and_fetch_cap():
    U, F = 10.0, 3e4
    alpha, wp = S.jonswap_parameters(U, F)
    assert wp == pytest.approx(22 * (G * G / (U * F)) ** (1 / 3), rel=1e-12)
    wgrid = np.linspace(0.5, 2.0, 200001) * wp
    assert wgrid[np.argmax(S.jonswap(wgrid, U, F))] == pytest.approx(wp, rel=1e-3)
    w, info = S.sample_waves(U, 0.0, 45, kind="jonswap", fetch=F, return_info=True)
    assert info["omega_p"] == wp
    assert S.significant_height(w.amplitude) == pytest.approx(4 * math.sqrt(info["m0_sampled"]))
    assert info["m0_sampled"] / info["m0_total"] > 0.995
    # peak enhancement: gamma = 3.3 holds more energy than gamma = 1 (same alpha, omega_p)
    e33 = S._trapz(S.jonswap(wgrid, U, F, 3.3), wgrid)
    e1 = S._trapz(S.jonswap(wgrid, U, F, 1.0), wgrid)
    assert 1.2 < e33 / e1 < 2.0
    # the growth law Hs = 1.6e-3 U sqrt(F / g), to within the fits' own inconsistency
    hs_law = 1.6e-3 * U * math.sqrt(F / G)
    assert 1.0 < 4 * math.sqrt(info["m0_total"]) / hs_law < 1.45
    # an endless fetch stops at full development: the peak of Pierson-Moskowitz
    assert S.jonswap_parameters(U, 1e7)[1] == pytest.approx(S.pm_peak_frequency(U), rel=1e-9)


def test_spreading_normalised_and_sampled():
    th = np.linspace(-math.pi, math.pi, 20001)
    for s in (1.0, 10.0, 80.0):
        assert S._trapz(S.spreading(th, s), th) == pytest.approx(1.0, abs=1e-6)
    # many waves, constant s: the directions follow D; E[cos theta] = s / (s + 1)
    s = 10.0
    w = S.sample_waves(10.0, 30.0, 2048, spread="cos2s", spread_exponent=s, seed=4)
    ang = np.arctan2(w.direction[:, 1], w.direction[:, 0]) - math.radians(30.0)
    assert np.mean(np.cos(ang)) == pytest.approx(s / (s + 1), abs=0.01)
    # Hasselmann: narrowest at the peak, broader away from it
    sp = S.spreading_exponent("hasselmann", np.array([0.6, 1.0, 3.0]), 1.0, 10.0 * 1.0 / 0.877)
    assert sp[1] > sp[0] and sp[1] > sp[2]


def test_no_loops_and_choppiness():
    for U in (5.0, 20.0, 40.0):
        w = S.sample_waves(U, 0.0, 45, choppiness=1.0, seed=1)
        assert w.loop_sum() <= 1.0 and not w.clamped
        assert np.allclose(w.steepness, w.steepness[0])          # one lambda for all
    w, info = S.sample_waves(10.0, 0.0, 45, choppiness=0.5, return_info=True)
    assert not info["choppiness_clamped"] and w.steepness[0] == pytest.approx(0.5)
    w, info = S.sample_waves(40.0, 0.0, 45, choppiness=1.0, return_info=True)
    assert info["choppiness_clamped"] and w.loop_sum() == pytest.approx(1.0, abs=1e-9)


def test_deterministic_and_bad_input():
    a = S.sample_waves(10.0, 0.0, 45, seed=3)
    b = S.sample_waves(10.0, 0.0, 45, seed=3)
    c = S.sample_waves(10.0, 0.0, 45, seed=4)
    assert np.array_equal(a.wavelength, b.wavelength) and np.array_equal(a.phase, b.phase)
    assert not np.array_equal(a.phase, c.phase)
    with pytest.raises(ValueError, match="wind_speed"):
        S.sample_waves(0.0)
    with pytest.raises(ValueError, match="min_wavelength"):
        S.sample_waves(2.0, min_wavelength=50.0)
    with pytest.raises(ValueError, match="unknown spectrum"):
        S.sample_waves(10.0, kind="bretschneider")


def test_gerstner_takes_a_wind():
    sh = mi.load_dict({"type": "gerstner", "wind_speed": 12.0, "wind_direction": 40.0,
                       "spectrum": "jonswap", "fetch": 5e4, "seed": 7, "resolution": 8})
    ref = S.sample_waves(12.0, 40.0, 45, kind="jonswap", fetch=5e4, choppiness=0.7, seed=7)
    assert np.allclose(sh.waves.amplitude, ref.amplitude)
    assert np.allclose(sh.waves.direction, ref.direction)
    with pytest.raises(LOAD_ERR, match="'median_wavelength' has no effect with 'wind_speed'"):
        mi.load_dict({"type": "gerstner", "wind_speed": 12.0, "median_wavelength": 30.0})
    with pytest.raises(LOAD_ERR, match="'fetch' needs 'wind_speed'"):
        mi.load_dict({"type": "gerstner", "fetch": 5e4})
    with pytest.raises(LOAD_ERR, match="'wind_speed' has no effect with 'waves_file'"):
        mi.load_dict({"type": "gerstner", "wind_speed": 12.0,
                      "waves_file": "data/clear_sailing_waves.csv"})
