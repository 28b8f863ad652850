"""Ocean wave spectra, and the Gerstner wave sets sampled from them (numpy, float64).

A wind of speed U blowing long enough over deep water raises a sea whose energy is
distributed over frequency by an empirical spectrum S(omega) (m^2 s) and over direction
by a spreading function D(theta; omega) (1/rad, integrating to 1 over [-pi, pi]).
:func:`sample_waves` turns S D into N Gerstner waves (:class:`mi_gems.ocean.waves.Waves`):

* frequency bands: N bands evenly spaced in log omega over [omega_lo, omega_hi],
  omega_lo = ``LOW_CUT`` omega_p (below it S holds < 1e-5 of the energy: 6e-5 of a
  Pierson-Moskowitz sea, less for JONSWAP) and omega_hi = sqrt(2 pi g / min_wavelength)
  (deep-water dispersion omega^2 = g k; the shortest wave the surface carries);
* each wave's amplitude from its band's energy, a_i = sqrt(2 int_band S d omega), so that
  the set's significant height 4 sqrt(sum a_i^2 / 2) = 4 sqrt(m0) is the spectrum's over
  [omega_lo, omega_hi] (the integral is evaluated numerically, 64 points per band);
* its frequency uniformly at random inside the band (log omega; no two waves lock in
  phase), its wavelength 2 pi g / omega_i^2, its phase uniform in [0, 2 pi);
* its direction sampled from D(theta; omega_i) around the wind by inverting the
  tabulated CDF at a golden-ratio sequence of quantiles (well spread over the set);
* its Gerstner steepness Q_i = lambda, Tessendorf's choppiness: the horizontal excursion
  is lambda times the linear wave's, and lambda = 1 is the trochoid.  lambda is lowered to
  1 / sum k_i a_i when it exceeds that (the no-loop limit, sum Q_i k_i a_i <= 1).

Spectra (omega in rad/s; U in m/s; F fetch in m):

* Pierson & Moskowitz 1964, fully developed sea, U at 19.5 m above the sea:
  S(omega) = alpha g^2 omega^-5 exp(-beta (omega_0 / omega)^4), alpha = 8.1e-3,
  beta = 0.74, omega_0 = g / U.  Peak omega_p = (4 beta / 5)^(1/4) g / U = 0.877 g / U,
  significant height Hs = 4 sqrt(alpha / (4 beta)) U^2 / g = 0.209 U^2 / g.
* JONSWAP (Hasselmann et al. 1973), fetch-limited, U at 10 m:
  S(omega) = alpha g^2 omega^-5 exp(-5/4 (omega_p / omega)^4) gamma^r,
  r = exp(-(omega - omega_p)^2 / (2 sigma^2 omega_p^2)), sigma = 0.07 (omega <= omega_p)
  or 0.09, alpha = 0.076 (U^2 / (F g))^0.22, omega_p = 22 (g^2 / (U F))^(1/3), gamma = 3.3
  (the parameterisation of Horvath 2015, "Empirical directional wave spectra for computer
  graphics").  The fetch is capped where omega_p reaches Pierson-Moskowitz's (full
  development, g F / U^2 ~ 1.6e4).  These fits and JONSWAP's energy growth law
  Hs = 1.6e-3 U sqrt(F / g) are not mutually consistent: the integrated spectrum gives
  1.07-1.43 x that Hs for g F / U^2 from 250 to 4e4.

Spreading (theta measured from the wind direction):

* ``cos2s``: D = N(s) cos^(2s)(theta / 2), N(s) = Gamma(s + 1) / (2 sqrt(pi) Gamma(s + 1/2)),
  with a constant s;
* ``hasselmann`` (Hasselmann et al. 1980): the same form with s(omega) =
  6.97 (omega / omega_p)^4.06 for omega < 1.05 omega_p and 9.77 (omega / omega_p)^mu
  above, mu = -2.33 - 1.45 (U omega_p / g - 1.17).
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["G", "SPECTRA", "SPREADINGS", "LOW_CUT", "pierson_moskowitz", "jonswap",
           "spectrum", "peak_frequency", "pm_significant_height", "pm_peak_frequency",
           "jonswap_parameters", "full_development_fetch", "spreading_exponent", "spreading", "band_edges",
           "sample_waves", "significant_height", "omega_max"]

G = 9.81
SPECTRA = ("pierson_moskowitz", "jonswap")
SPREADINGS = ("hasselmann", "cos2s")
LOW_CUT = 0.5            # omega_lo / omega_p
PM_ALPHA, PM_BETA = 8.1e-3, 0.74
_GOLDEN = 0.6180339887498949


def _check(name, v, lo=None, hi=None, open_lo=False):
    v = float(v)
    if not math.isfinite(v) or (lo is not None and (v <= lo if open_lo else v < lo)) or \
            (hi is not None and v > hi):
        rng = f"{'(' if open_lo else '['}{lo}, {hi}]"
        raise ValueError(f"spectrum: {name} = {v:g} is out of range {rng}")
    return v


# ---------------------------------------------------------------------------------------
# frequency spectra S(omega)
# ---------------------------------------------------------------------------------------
def pm_peak_frequency(wind_speed: float) -> float:
    """Peak angular frequency of a Pierson-Moskowitz sea: (4 beta / 5)^(1/4) g / U."""
    return (0.8 * PM_BETA) ** 0.25 * G / _check("wind_speed", wind_speed, 0.0, open_lo=True)


def pm_significant_height(wind_speed: float) -> float:
    """Hs = 4 sqrt(m0) of the (untruncated) Pierson-Moskowitz spectrum: 0.209 U^2 / g."""
    u = _check("wind_speed", wind_speed, 0.0, open_lo=True)
    return 4.0 * math.sqrt(PM_ALPHA / (4.0 * PM_BETA)) * u * u / G


def pierson_moskowitz(omega, wind_speed: float):
    """S(omega) of a fully developed sea (U at 19.5 m), m^2 s."""
    u = _check("wind_speed", wind_speed, 0.0, open_lo=True)
    w = np.maximum(np.asarray(omega, np.float64), 1e-9)
    w0 = G / u
    return PM_ALPHA * G * G * w ** -5.0 * np.exp(-PM_BETA * (w0 / w) ** 4)


def full_development_fetch(wind_speed: float) -> float:
    """The fetch at which JONSWAP's peak reaches Pierson-Moskowitz's, 0.877 g / U:
    chi = g F / U^2 = (22 / 0.877)^3 ~ 1.6e4.  A sea grows no further: longer fetches are
    capped there."""
    u = _check("wind_speed", wind_speed, 0.0, open_lo=True)
    return (22.0 / ((0.8 * PM_BETA) ** 0.25)) ** 3 * u * u / G


def jonswap_parameters(wind_speed: float, fetch: float) -> tuple[float, float]:
    """(alpha, omega_p) of a JONSWAP sea of wind U (at 10 m) over fetch F (m; capped at
    :func:`full_development_fetch`)."""
    u = _check("wind_speed", wind_speed, 0.0, open_lo=True)
    f = min(_check("fetch", fetch, 0.0, open_lo=True), full_development_fetch(u))
    alpha = 0.076 * (u * u / (f * G)) ** 0.22
    omega_p = 22.0 * (G * G / (u * f)) ** (1.0 / 3.0)
    return alpha, omega_p


def jonswap(omega, wind_speed: float, fetch: float, gamma: float = 3.3):
    """S(omega) of a fetch-limited JONSWAP sea (U at 10 m, fetch in m), m^2 s."""
    g_ = _check("gamma", gamma, 1.0, 20.0)
    alpha, wp = jonswap_parameters(wind_speed, fetch)
    w = np.maximum(np.asarray(omega, np.float64), 1e-9)
    sigma = np.where(w <= wp, 0.07, 0.09)
    r = np.exp(-((w - wp) ** 2) / (2.0 * sigma * sigma * wp * wp))
    return alpha * G * G * w ** -5.0 * np.exp(-1.25 * (wp / w) ** 4) * g_ ** r


def peak_frequency(kind: str, wind_speed: float, fetch: float = 1e5) -> float:
    """omega_p of spectrum ``kind``."""
    if kind == "pierson_moskowitz":
        return pm_peak_frequency(wind_speed)
    if kind == "jonswap":
        return jonswap_parameters(wind_speed, fetch)[1]
    raise ValueError(f"spectrum: unknown spectrum {kind!r} (one of {', '.join(SPECTRA)})")


def spectrum(kind: str, omega, wind_speed: float, fetch: float = 1e5, gamma: float = 3.3):
    """S(omega) of spectrum ``kind`` ('pierson_moskowitz' or 'jonswap')."""
    if kind == "pierson_moskowitz":
        return pierson_moskowitz(omega, wind_speed)
    if kind == "jonswap":
        return jonswap(omega, wind_speed, fetch, gamma)
    raise ValueError(f"spectrum: unknown spectrum {kind!r} (one of {', '.join(SPECTRA)})")


# ---------------------------------------------------------------------------------------
# directional spreading D(theta; omega)
# ---------------------------------------------------------------------------------------
def spreading_exponent(kind: str, omega, omega_p: float, wind_speed: float,
                       s: float = 10.0):
    """The cos^2s exponent s(omega) of spreading ``kind``."""
    w = np.asarray(omega, np.float64) / float(omega_p)
    if kind == "cos2s":
        return np.full_like(w, _check("spread_exponent", s, 0.0, 1e4))
    if kind == "hasselmann":
        mu = -2.33 - 1.45 * (float(wind_speed) * float(omega_p) / G - 1.17)
        return np.where(w < 1.05, 6.97 * w ** 4.06, 9.77 * w ** mu)
    raise ValueError(f"spectrum: unknown spreading {kind!r} (one of {', '.join(SPREADINGS)})")


def spreading(theta, s):
    """cos^2s spreading D(theta) = N(s) |cos(theta / 2)|^(2 s) (1/rad) on [-pi, pi]."""
    th = np.asarray(theta, np.float64)
    s = np.asarray(s, np.float64)
    ln = np.vectorize(math.lgamma, otypes=[np.float64])
    log_norm = ln(s + 1.0) - ln(s + 0.5) - math.log(2.0 * math.sqrt(math.pi))
    c = np.abs(np.cos(0.5 * th))
    return np.exp(log_norm + 2.0 * s * np.log(np.maximum(c, 1e-300)))


def _trapz(y, x):
    """Trapezoid rule along the last axis."""
    return np.sum(0.5 * (y[..., 1:] + y[..., :-1]) * np.diff(x, axis=-1), axis=-1)


# ---------------------------------------------------------------------------------------
# sampling a wave set
# ---------------------------------------------------------------------------------------
def omega_max(min_wavelength: float) -> float:
    """Angular frequency of the shortest carried wave, sqrt(2 pi g / L_min)."""
    return math.sqrt(2.0 * math.pi * G / _check("min_wavelength", min_wavelength, 0.0,
                                                open_lo=True))


def band_edges(n: int, omega_lo: float, omega_hi: float) -> np.ndarray:
    """n + 1 band edges evenly spaced in log omega."""
    return np.exp(np.linspace(math.log(omega_lo), math.log(omega_hi), int(n) + 1))


def significant_height(amplitudes) -> float:
    """Hs = 4 sqrt(sum a_i^2 / 2) of a wave set (4 x the RMS height of the sum)."""
    a = np.asarray(amplitudes, np.float64)
    return 4.0 * math.sqrt(0.5 * float(np.sum(a * a)))


def sample_waves(wind_speed: float, wind_direction: float = 0.0, wave_count: int = 45,
                 kind: str = "pierson_moskowitz", fetch: float = 1e5, gamma: float = 3.3,
                 spread: str = "hasselmann", spread_exponent: float = 10.0,
                 min_wavelength: float = 1.0, choppiness: float = 1.0, seed: int = 0,
                 return_info: bool = False):
    """N Gerstner waves of a wind sea (see the module docstring for the construction).

    ``wind_direction``: degrees from +x towards +y, the direction the waves travel.
    ``choppiness``: Tessendorf's lambda in [0, 1] (Q_i), lowered to the no-loop limit.
    With ``return_info`` also returns a dict (omega_p, band edges, omega_i, lambda used,
    the truncated and the untruncated m0).
    """
    from .waves import Waves
    n = int(wave_count)
    if n < 1:
        raise ValueError("spectrum: wave_count must be >= 1")
    u = _check("wind_speed", wind_speed, 0.0, 100.0, open_lo=True)
    lam = _check("choppiness", choppiness, 0.0, 1.0)
    wdir = _check("wind_direction", wind_direction, -360.0, 360.0)
    wp = peak_frequency(kind, u, fetch)
    lo = LOW_CUT * wp
    hi = omega_max(min_wavelength)
    if hi <= lo * 1.05:
        raise ValueError(f"spectrum: min_wavelength = {min_wavelength:g} m is longer than "
                         f"the sea's longest waves ({2 * math.pi * G / lo ** 2:.3g} m at "
                         f"U = {u:g} m/s): lower it")
    edges = band_edges(n, lo, hi)
    # band energies by the trapezoid rule on 64 log-spaced points per band
    m = 64
    t = np.linspace(0.0, 1.0, m + 1)
    lw = np.log(edges[:-1, None]) + t[None, :] * np.diff(np.log(edges))[:, None]
    w = np.exp(lw)
    S = spectrum(kind, w, u, fetch, gamma)
    energy = _trapz(S * w, lw)                            # int S d omega = int S omega d ln omega
    energy = np.maximum(energy, 0.0)
    amp = np.sqrt(2.0 * energy)

    rng = np.random.default_rng(int(seed))
    omega = np.exp(np.log(edges[:-1]) + rng.random(n) * np.diff(np.log(edges)))
    phase = rng.uniform(0.0, 2.0 * math.pi, n)
    # directions: invert the tabulated CDF of D(theta; omega_i) at golden-ratio quantiles
    s_i = spreading_exponent(spread, omega, wp, u, spread_exponent)
    th = np.linspace(-math.pi, math.pi, 4097)
    Dm = spreading(th[None, :], s_i[:, None])
    cdf = np.concatenate([np.zeros((n, 1)), np.cumsum(0.5 * (Dm[:, 1:] + Dm[:, :-1]) *
                                                      np.diff(th)[None, :], axis=1)], axis=1)
    cdf /= cdf[:, -1:]
    q = np.mod(rng.random() + _GOLDEN * np.arange(n), 1.0)
    theta = np.array([np.interp(q[i], cdf[i], th) for i in range(n)])
    ang = math.radians(wdir) + theta
    k = omega * omega / G
    wavelength = 2.0 * math.pi / k
    slope_sum = float(np.sum(k * amp))
    lam_used = min(lam, 1.0 / slope_sum) if slope_sum > 0 else lam
    waves = Waves(amp, wavelength, np.stack([np.cos(ang), np.sin(ang)], axis=1),
                  np.full(n, lam_used * (1.0 - 1e-12)), phase, source="spectrum")
    if not return_info:
        return waves
    wf = np.exp(np.linspace(math.log(1e-3 * wp), math.log(1e3 * wp), 200001))
    full = _trapz(spectrum(kind, wf, u, fetch, gamma) * wf, np.log(wf))
    return waves, {"omega_p": wp, "edges": edges, "omega": omega, "spread_s": s_i,
                   "choppiness": lam_used, "choppiness_clamped": lam_used < lam,
                   "m0_sampled": float(np.sum(energy)), "m0_total": float(full)}
