"""
Lookup-table Marschner hair BSDF (:monosp:`marschner_table`)
------------------------------------------------------------

Nalu's factorised Marschner (NVIDIA 2004; GPU Gems 2, ch. 23): the fibre BSDF of
:monosp:`marschner`, S = sum_p M_p(theta_h) N_p(theta_d, phi) / cos^2(theta_d), evaluated
with bilinear Dr.Jit texture lookups instead of the maths:

* the M table over (sin theta_i, sin theta_o) holds (M_R, M_TT, M_TRT, cos theta_d) (with
  ``energy_conserving``, the default, M_p / W_p(theta_i): the full model's normalised
  longitudinal factor);
* the N tables over (cos theta_d, cos phi) -- (cos theta_i, cos phi) when energy
  conserving, N taken on the specular cone -- hold N_R and the coloured N_TT (absorption
  baked in) -- Nalu's RGBA table -- and the coloured N_TRT, packed in one 8-channel
  texture fetched as one packet per texel.  N_R is stored divided by |cos(phi/2)| and
  multiplied back at lookup (it vanishes like a square root of 1 + cos(phi) at phi = pi,
  which bilinear filtering in cos(phi) cannot follow).  With ``nalu_compat`` the demo's
  simplification N_TRT ~= N_TT is used (4 channels, N_TRT never built).

The tables are built at load time from the very lobe functions of :monosp:`marschner`
(:mod:`mi_gems.hair.marschner`, through :mod:`mi_gems.hair.table`), every texel
prefiltered over its footprint (midpoint sub-samples, 4x4 for M, 2x4 for N), in a
handful of Dr.Jit kernels (``mi-gems bench marschner_table``: build).  Same parameters,
defaults, validation, frame convention (local +y = fibre tangent, z = normal; true
tangent on ``linearcurve``) and ``eval()`` convention (S cos(theta_o)) as
:monosp:`marschner`, plus ``resolution``, ``nalu_compat`` and ``mipmap``.  JIT rgb
variants only (``llvm_*_rgb``, ``cuda_*_rgb``).

Mip mapping: with ``mipmap`` (default) each table has a box-filtered mip chain and the
level follows the angle the pixel subtends at the hit (|dp/dx| / t, from
``si.duv_dx/duv_dy``; Mitsuba scales camera-ray differentials by 1/sqrt(spp)).  The BSDF
sets ``BSDFFlags::NeedsDifferentials``, so ``si.bsdf(ray)`` computes those partials --
but in Mitsuba 3.9.1 only for rays that still carry differentials and only outside
symbolic (megakernel) mode.  Measured: ``direct`` in wavefront mode
(``dr.JitFlag.SymbolicCalls`` and ``SymbolicLoops`` off) provides them on camera hits of
``bsplinecurve`` (and of meshes with uv, spheres); ``path`` and ``prb`` drop the ray
differentials; in the default symbolic mode no shipped integrator provides them; on
``linearcurve`` dp_du = dp_dv = 0.  A custom integrator may call
``si.compute_uv_partials(ray)`` itself.  Everywhere else the level is 0, and the second
mip level is then skipped (``dr.if_stmt``), so ``mipmap`` costs little where it does
nothing.

Sampling is table-driven and exact (sample() and pdf() read the same arrays): lobe
probabilities over sin theta_i from the full model's lobe-energy estimate, theta_o from the
full model's truncated, pole-warped lobe density (widened by the table's texel; every
sample is a valid direction), |phi| from a continuous piecewise-linear density per row of
cos theta_d (cos theta_i) proportional to the luminance of the N_p that eval uses (5 %
uniform over its support mixed in), its bin drawn by Walker's alias method, so weights stay
bounded.  Mitsuba's chi2 (SphericalDomain, res 201) passes up to theta_i = 89 deg.  Single
lobes or narrow ones at coarse resolutions draw some directions where the tabulated lobe is
exactly zero (unbiased; ``python -m mi_gems.validation.case_marschner_table zero_valued``).

Changing a parameter through ``mi.traverse`` rebuilds only the tables it affects (alpha*
and beta* the M table; eta, sigma_a, eccentricity and the caustic parameters the N and
sampling tables; all of them when a lobe crosses ``lobe_threshold``), and nothing when no
value changed.  An elliptical fibre
(``eccentricity`` < 1) has N_TRT averaged over the half angle phi_h (the table has no
phi_h axis), which :monosp:`marschner` evaluates pointwise.

.. pluginparameters::

 * - eta
   - |float|
   - Index of refraction of the fibre interior (relative to the outside) (Default: 1.55). Accepted: [1.2, 3].
   - |exposed|

 * - alpha
   - |float|
   - Longitudinal shift of the R lobe in degrees (cuticle tilt; negative: toward the root) (Default: -7.5). Accepted: [-20, 20].
   - |exposed|

 * - alpha_tt
   - |float|
   - Longitudinal shift of TT in degrees (Default: -alpha/2) (Default: —). Accepted: [-30, 30].
   - |exposed|

 * - alpha_trt
   - |float|
   - Longitudinal shift of TRT in degrees (Default: -3 alpha/2) (Default: —). Accepted: [-45, 45].
   - |exposed|

 * - beta
   - |float|
   - Longitudinal width (standard deviation) of R in degrees (Default: 7.5). Accepted: [0.5, 30].
   - |exposed|

 * - beta_tt
   - |float|
   - Longitudinal width of TT in degrees (Default: beta/2) (Default: —). Accepted: [0.25, 30].
   - |exposed|

 * - beta_trt
   - |float|
   - Longitudinal width of TRT in degrees (Default: 2 beta) (Default: —). Accepted: [0.5, 60].
   - |exposed|

 * - sigma_a
   - |rgb|
   - Absorption coefficient per unit fibre radius (exclusive with the melanin parameters; Default when no absorption is given: (0.15, 0.25, 0.45), blond) (Default: —). Accepted: [0, 10000].
   - |exposed|

 * - eumelanin
   - |float|
   - Eumelanin concentration, Mitsuba hair's mapping (with pheomelanin) (Default: —). Accepted: [0, 100].

 * - pheomelanin
   - |float|
   - Pheomelanin concentration, Mitsuba hair's mapping (with eumelanin) (Default: —). Accepted: [0, 100].

 * - melanin
   - |float|
   - Melanin amount, Blender Cycles' principled-hair mapping (with melanin_redness) (Default: —). Accepted: [0, 1].

 * - melanin_redness
   - |float|
   - Fraction of pheomelanin, Cycles' mapping (with melanin) (Default: —). Accepted: [0, 1].

 * - eccentricity
   - |float|
   - Axis ratio of the elliptical cross section (TRT only, paper 4.4; 1: circular) (Default: 1). Accepted: [0.85, 1].
   - |exposed|

 * - glint
   - |float|
   - Glint scale factor k_G of the TRT caustic (paper 4.3) (Default: 0.5). Accepted: [0.5, 5].
   - |exposed|

 * - caustic_width
   - |float|
   - Azimuthal width w_c of the caustic lobe in degrees (Default: 15). Accepted: [10, 25].
   - |exposed|

 * - caustic_fade
   - |float|
   - Fade range (Delta eta') over which the caustic fades out above eta' = 2 (Default: 0.3). Accepted: [0.2, 0.4].
   - |exposed|

 * - caustic_limit
   - |float|
   - Caustic intensity limit Delta h_M (Default: 0.5). Accepted: [0.05, 1].
   - |exposed|

 * - normalize
   - |boolean|
   - Divide M_p by 2 so that it has unit area over theta_o (false: the printed model; needs energy_conserving=false) (Default: True).

 * - energy_conserving
   - |boolean|
   - The fibre never reflects more than it receives: each M_p normalised over theta_o with the 1/cos^2(theta_d) weight, N_p taken on the specular cone (theta_i), the TRT glint capped at the energy of TRT without caustic (false: the paper's S, whose albedo reaches 1.05 at default parameters and more with a strong glint; see mi_gems.hair.marschner_energy) (Default: True).

 * - lobes
   - |string|
   - Enabled lobes, any subset of r,tt,trt (a disabled lobe is never computed) (Default: 'r,tt,trt').

 * - lobe_threshold
   - |float|
   - A requested TT or TRT lobe whose directional albedo is below this fraction of R's at every theta_i is not computed (decided at load and on every update from eta, the absorption and the glint; energy_conserving only; 0: compute every requested lobe) (Default: 0.0001). Accepted: [0, 0.01].

 * - resolution
   - |integer|
   - Texels per table axis (M table over (sin theta_i, sin theta_o), N tables over (cos theta_d, cos phi)) (Default: 128). Accepted: [16, 1024].

 * - nalu_compat
   - |boolean|
   - Reproduce the demo's N_TRT ~= N_TT (one N table for both; not energy conserving: blond albedo 1.37 at theta_i = 0, clear 1.79, so multiple scattering brightens) (Default: False).

 * - mipmap
   - |boolean|
   - Mip chain of each table; the level follows the ray footprint where Mitsuba provides ray differentials (camera rays), level 0 otherwise (Default: True).

 * - fix_tangent
   - |boolean|
   - Replace the shading frame by the segment's true tangent on linearcurve hits (Default: True).

Example (XML)::

    <bsdf type="marschner_table">
        <integer name="resolution" value="128"/>
        <rgb name="sigma_a" value="0.15, 0.25, 0.45"/>
    </bsdf>

Example (Python)::

    bsdf = mi.load_dict({"type": "marschner_table", "resolution": 128,
                         "sigma_a": {"type": "rgb", "value": [0.15, 0.25, 0.45]}})
"""
from __future__ import annotations

import math

import drjit as dr
import mitsuba as mi

from mi_gems.hair import frames as _frames
from mi_gems.hair import marschner as _mm
from mi_gems.hair import marschner_sampler as _ms
from mi_gems.hair import table as _tab
from mi_gems.hair.params import FRAME_SPEC, SPEC, FibreState, MarschnerParams, resolve
from mi_gems.params import Param, parse_props
from mi_gems.registry import register_plugin

TABLE_SPEC = [
    Param("resolution", int, 128, "Texels per table axis (M table over (sin theta_i, sin theta_o), "
          "N tables over (cos theta_d, cos phi))", range=(16, 1024)),
    Param("nalu_compat", bool, False, "Reproduce the demo's N_TRT ~= N_TT (one N table for both; not energy "
          "conserving: blond albedo 1.37 at theta_i = 0, clear 1.79, so multiple scattering brightens)"),
    Param("mipmap", bool, True, "Mip chain of each table; the level follows the ray footprint where "
          "Mitsuba provides ray differentials (camera rays), level 0 otherwise"),
]

#: which parameters each table depends on (a traverse update rebuilds only those tables)
_M_KEYS = ("alpha", "alpha_tt", "alpha_trt", "beta", "beta_tt", "beta_trt")
_N_KEYS = ("eta", "sigma_a", "eccentricity", "glint", "caustic_width", "caustic_fade", "caustic_limit")
#: phi_h sub-samples over which N_TRT of an elliptical fibre is averaged (the table has no phi_h axis)
ECC_PHI_H_SAMPLES = 8
_NEEDS_DIFFERENTIALS = 0x20000        # mi::BSDFFlags::NeedsDifferentials (not exported to Python)


class MarschnerTable(mi.BSDF):
    def __init__(self, props):
        super().__init__(props)
        values = parse_props("marschner_table", props, SPEC + TABLE_SPEC + FRAME_SPEC)
        prm = resolve(values, "marschner_table")
        self.resolution = values["resolution"]
        self.nalu_compat = values["nalu_compat"]
        self.mipmap = values["mipmap"]
        self.fix_tangent = values["fix_tangent"]
        self.normalize = prm.normalize
        self.state = FibreState("marschner_table", prm)     # the traversable parameters
        self.tables = None
        self.sampling = None
        self.build_count = {"m": 0, "n": 0}
        self._signature = None
        self._rebuild()
        flags = _frames.fibre_bsdf_flags()
        self.m_components = [flags]
        self.m_flags = (int(flags) | _NEEDS_DIFFERENTIALS) if self.mipmap else flags

    # -- parameters and tables ------------------------------------------------------------
    @property
    def lobes(self):
        """The lobes computed (the requested ones less those below ``lobe_threshold``)."""
        return self.state.lobes

    @property
    def lobe_names(self):
        return tuple(_tab.LOBES[p] for p in self.state.lobes)

    def _values(self) -> dict:
        return self.state.values()

    def _prm(self) -> MarschnerParams:
        """Model parameters as opaque Dr.Jit values (a traverse update recompiles nothing)."""
        return self.state.params()

    def _n_fn(self, prm):
        conserving = prm.energy_conserving

        def n_fn(p, theta, phi):
            # theta: theta_d (paper), or theta_i (energy conserving: N on the specular cone)
            if p == 2 and prm.use_eccentricity:
                # no phi_h axis in the table: N_TRT averaged over phi_h in [0, pi) ([M03] 4.4)
                acc = mi.Color3f(0.0)
                for k in range(ECC_PHI_H_SAMPLES):
                    phi_h = (k + 0.5) * math.pi / ECC_PHI_H_SAMPLES
                    acc += _mm.N(2, theta, phi, prm, phi_h=mi.Float(phi_h))
                n = acc / ECC_PHI_H_SAMPLES
            else:
                n = _mm.N(p, theta, phi, prm)
            if p == 2 and conserving:
                n = n * _mm.lobe_factors(theta, prm)[1]          # the TRT glint cap c_TRT
            return n
        return n_fn

    def _m_fn(self, prm):
        def m_fn(p, theta_i, theta_o):
            return _mm.longitudinal(p, theta_i, theta_o, prm, _mm.lobe_factors(theta_i, prm))
        return m_fn

    def _rebuild(self):
        vals = self._values()
        sig_m = tuple(vals[k] for k in _M_KEYS)
        sig_n = tuple(vals[k] for k in _N_KEYS)
        which = []
        if self._signature is None or self._signature[2] != self.lobes:      # a lobe on/off: all tables
            which = ["m", "n"]
        if self._signature is None or self._signature[0] != sig_m:
            which.append("m")
        if self._signature is None or self._signature[1] != sig_n:
            which.append("n")
        which = sorted(set(which))
        if not which:
            return which
        prm = self._prm()
        conserving = prm.energy_conserving
        self.tables = _tab.LobeTables.build(
            self._m_fn(prm), self._n_fn(prm), self.resolution,
            lobes=self.lobe_names, nalu_compat=self.nalu_compat, mipmap=self.mipmap,
            which=which, previous=self.tables, n_at_theta_i=conserving)
        if "n" in which:
            import time
            t0 = time.perf_counter()
            self.sampling = _tab.build_sampling_tables(
                self._n_fn(prm), lambda ti: _lobe_energy_all(ti, prm), self.lobe_names,
                resolution=self.resolution, nalu_compat=self.nalu_compat, n_at_theta_i=conserving)
            self.tables.build_s["sampling"] = time.perf_counter() - t0
        for w in which:
            self.build_count[w] += 1
        self._signature = (sig_m, sig_n, self.lobes)
        self._ab = ([dr.opaque(mi.Float, math.radians(vals[k])) for k in ("alpha", "alpha_tt", "alpha_trt")],
                    [dr.opaque(mi.Float, math.radians(vals[k])) for k in ("beta", "beta_tt", "beta_trt")])
        return which

    def build_seconds(self) -> dict:
        """Wall time of the last build of each table (seconds): keys m, n, sampling."""
        return dict(self.tables.build_s)

    def traverse(self, cb):
        self.state.traverse(cb)

    def parameters_changed(self, keys=[]):
        self.state.validate()
        self.last_rebuild = self._rebuild()

    # -- BSDF interface -------------------------------------------------------------------
    def _local(self, si, active):
        return _frames.local_wi(si, active, self.fix_tangent)

    def _eval_local(self, si, wi, wo):
        level = _tab.footprint_level(si, self.resolution) if self.mipmap else None
        return self.tables.eval(wi, wo, level)

    def sample(self, ctx, si, sample1, sample2, active=True):
        if not ctx.is_enabled(mi.BSDFFlags.Glossy):
            return dr.zeros(mi.BSDFSample3f), mi.Color3f(0.0)
        frame, wi = self._local(si, active)
        wo, pdf, valid = _tab.sample_tables(self.sampling, wi, sample1, sample2, *self._ab)
        value = self._eval_local(si, wi, wo)
        weight = value / dr.maximum(pdf, 1e-30)
        weight = dr.select(valid & dr.isfinite(weight[0] + weight[1] + weight[2]), weight, 0.0)
        return _frames.glossy_sample(si, frame, wo, pdf, weight, valid, active)

    def _wo_in(self, si, frame, wo):
        return _frames.local_wo(si, frame, wo)

    def eval(self, ctx, si, wo, active=True):
        if not ctx.is_enabled(mi.BSDFFlags.Glossy):
            return mi.Color3f(0.0)
        frame, wi = self._local(si, active)
        return dr.select(active, self._eval_local(si, wi, self._wo_in(si, frame, wo)), 0.0)

    def pdf(self, ctx, si, wo, active=True):
        if not ctx.is_enabled(mi.BSDFFlags.Glossy):
            return mi.Float(0.0)
        frame, wi = self._local(si, active)
        p = _tab.pdf_tables(self.sampling, wi, self._wo_in(si, frame, wo), *self._ab)
        return dr.select(active, p, 0.0)

    def eval_pdf(self, ctx, si, wo, active=True):
        if not ctx.is_enabled(mi.BSDFFlags.Glossy):
            return mi.Color3f(0.0), mi.Float(0.0)
        frame, wi = self._local(si, active)
        wo_l = self._wo_in(si, frame, wo)
        v = self._eval_local(si, wi, wo_l)
        p = _tab.pdf_tables(self.sampling, wi, wo_l, *self._ab)
        return dr.select(active, v, 0.0), dr.select(active, p, 0.0)

    def to_string(self):
        v = self._values()
        return (f"MarschnerTable[resolution={self.resolution}, nalu_compat={self.nalu_compat}, "
                f"mipmap={self.mipmap}, eta={v['eta']:g}, alpha={v['alpha']:g}, beta={v['beta']:g}, "
                f"sigma_a={list(v['sigma_a'])}, lobes={self.lobe_names}]")


def _lobe_energy_all(theta_i, prm):
    """The full model's lobe-energy estimate, as a list indexed by lobe (0 for disabled)."""
    es = _ms.lobe_energies(theta_i, prm)
    out = [mi.Float(0.0)] * 3
    for p, e in zip(prm.lobes, es):
        out[p] = e
    return out


register_plugin("bsdf", "marschner_table", MarschnerTable,
                variants=lambda v: v is not None and "rgb" in v and not v.startswith("scalar"))
