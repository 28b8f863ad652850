"""
Marschner hair BSDF (:monosp:`marschner`)
-----------------------------------------

The far-field hair fibre model of Marschner, Jensen, Cammarano, Worley and Hanrahan,
"Light Scattering from Human Hair Fibers" (SIGGRAPH 2003): three lobes R, TT and TRT,
S = sum_p M_p(theta_h) N_p(theta_d, phi) / cos^2(theta_d), with the cubic azimuthal root
solve, Bravais indices, Fresnel, absorption along the physical chord (correcting the
printed erratum), the TRT caustic / glint treatment and elliptical fibres.  The maths
lives in :mod:`mi_gems.hair.marschner` (lobes), :mod:`~mi_gems.hair.marschner_solver`
(roots, fast maths), :mod:`~mi_gems.hair.marschner_sampler` (sampling) and
:mod:`~mi_gems.hair.marschner_energy` (energy conservation); this plugin is the Mitsuba
binding.  The model is checked against rays traced through the fibre's cross section
(:mod:`mi_gems.validation.ref_fibre_trace`, sharing no code with it).

Energy: by default (``energy_conserving``) each lobe's longitudinal factor is normalised
over theta_o, N_p is taken on the specular cone and the TRT glint never adds energy, so the
fibre never reflects more than it receives (albedo <= 0.976 for any theta_i without
absorption); ``energy_conserving=false`` is the paper's S, whose albedo is 1.053 at
theta_i = 60 deg and up to 1.47 with a strong glint
(``python -m mi_gems.validation.case_marschner furnace``).  Multiple-scattering references
should keep the default.  A TT or TRT lobe carrying less than ``lobe_threshold`` of R's
energy at every angle is not computed (dark hair: TRT), decided at load and on every
update.

Sampling: the lobe by its share of the albedo, theta_o from a truncated logistic of the
lobe's width (every sample is a valid direction, at every theta_i), phi from phi(p, h) for
uniform h (R, TT, with the solver's own phi) or a smooth TRT proposal; the pdf is exact,
bounded, and passes Mitsuba's chi2 (SphericalDomain, res 201) up to theta_i = 89 deg.

Drop-in replacement for Mitsuba's ``hair`` on ``bsplinecurve`` and ``linearcurve``
(same frame: local +y = fibre tangent, z = normal; ``eval()`` returns S cos(theta_o), so
its integral over the sphere is the fibre's directional albedo).  On ``linearcurve``
the true fibre tangent is taken from the segment's control points
(:mod:`mi_gems.hair.frames`), since Mitsuba 3.9.1's ``sh_frame`` is not aligned with it.
rgb variants only.

``mi.traverse`` exposes the *resolved* values (degrees for angles): ``alpha``, ``alpha_tt``,
``alpha_trt``, ``beta``, ``beta_tt``, ``beta_trt`` independently (changing ``alpha`` does not
re-derive ``alpha_tt``), ``sigma_a`` (whatever absorption description was given), ``eta``,
``eccentricity``, ``glint`` and the caustic parameters; updates are range-checked and do not
recompile kernels (the energy tables are refreshed in place), except switching
``eccentricity`` between 1 and < 1 (which decides whether the elliptical TRT term is traced
at all) and an update that moves a lobe across ``lobe_threshold``.  ``energy_conserving``
needs a JIT variant (its tables are built with vectorised kernels).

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

 * - solver
   - |string|
   - Azimuthal roots: 'cubic' (the paper's closed-form cubic) or 'exact' (cubic roots polished by Newton steps on the exact phi(p, h); reference images) (Default: 'cubic'). Accepted: one of 'cubic', 'exact'.

 * - fix_tangent
   - |boolean|
   - Replace the shading frame by the segment's true tangent on linearcurve hits (Default: True).

Example (XML)::

    <bsdf type="marschner">
        <float name="eta" value="1.55"/>
        <rgb name="sigma_a" value="0.15, 0.25, 0.45"/>
        <float name="alpha" value="-7.5"/>
        <float name="beta" value="7.5"/>
    </bsdf>

Example (Python)::

    bsdf = mi.load_dict({"type": "marschner", "eta": 1.55,
                         "sigma_a": {"type": "rgb", "value": [0.15, 0.25, 0.45]},
                         "alpha": -7.5, "beta": 7.5})
"""
from __future__ import annotations

import math

import drjit as dr
import mitsuba as mi

from mi_gems.hair import frames as _frames
from mi_gems.hair import marschner as _mm
from mi_gems.hair import marschner_sampler as _ms
from mi_gems.hair.params import FRAME_SPEC, SPEC, FibreState, resolve
from mi_gems.params import Param, ParamError, parse_props
from mi_gems.registry import register_plugin

EXTRA_SPEC = [
    Param("solver", str, "cubic", "Azimuthal roots: 'cubic' (the paper's closed-form cubic) or 'exact' "
          "(cubic roots polished by Newton steps on the exact phi(p, h); reference images)",
          choices=("cubic", "exact")),
]


class Marschner(mi.BSDF):
    def __init__(self, props):
        super().__init__(props)
        values = parse_props("marschner", props, SPEC + EXTRA_SPEC + FRAME_SPEC)
        prm = resolve(values, "marschner")
        if prm.energy_conserving and mi.variant().startswith("scalar"):
            raise ParamError("marschner", "energy_conserving", "= true needs a JIT variant (llvm_*_rgb, cuda_*_rgb: "
                             "its tables are built with vectorised kernels); set it to false in scalar variants")
        self.solver = values["solver"]
        self.fix_tangent = values["fix_tangent"]
        self.normalize = prm.normalize
        self.state = FibreState("marschner", prm, self.solver)     # the traversable parameters
        flags = _frames.fibre_bsdf_flags()
        self.m_components = [flags]
        self.m_flags = flags

    # -- parameters ---------------------------------------------------------------------
    @property
    def lobes(self):
        """The lobes computed (the requested ones less those below ``lobe_threshold``)."""
        return self.state.lobes

    @property
    def use_ecc(self):
        return self.state.use_eccentricity

    def _prm(self):
        return self.state.params()

    def traverse(self, cb):
        self.state.traverse(cb)

    def parameters_changed(self, keys=[]):
        self.state.validate()

    # -- BSDF interface -----------------------------------------------------------------
    def _local(self, si, active):
        return _frames.local_wi(si, active, self.fix_tangent)

    def _phi_ref(self, si, frame):
        """Azimuth of a fixed cross-section axis (world z projected normal to the fibre; x
        when the fibre is along z) in the local frame: the ellipse of an eccentric fibre
        keeps its orientation around the fibre instead of following the hit normal."""
        if not self.use_ecc:
            return None
        g = si.sh_frame.to_local(mi.Vector3f(0, 0, 1))
        if frame is not None:
            g = dr.select(frame[1], frame[0].to_local(mi.Vector3f(0, 0, 1)), g)
        alt = si.sh_frame.to_local(mi.Vector3f(1, 0, 0))
        if frame is not None:
            alt = dr.select(frame[1], frame[0].to_local(mi.Vector3f(1, 0, 0)), alt)
        deg = dr.square(g.x) + dr.square(g.z) < 1e-6
        g = dr.select(deg, alt, g)
        ok = dr.square(g.x) + dr.square(g.z) > 1e-12
        return dr.select(ok, dr.atan2(g.z, g.x), 0.0)

    def _wo_in(self, si, frame, wo):
        return _frames.local_wo(si, frame, wo)

    def sample(self, ctx, si, sample1, sample2, active=True):
        if not ctx.is_enabled(mi.BSDFFlags.Glossy):
            return dr.zeros(mi.BSDFSample3f), mi.Color3f(0.0)
        frame, wi = self._local(si, active)
        wo, pdf, weight, lobe, valid = _ms.sample_local(wi, sample1, sample2, self._prm(), self.solver,
                                                        self._phi_ref(si, frame))
        return _frames.glossy_sample(si, frame, wo, pdf, weight, valid, active)

    def eval(self, ctx, si, wo, active=True):
        if not ctx.is_enabled(mi.BSDFFlags.Glossy):
            return mi.Color3f(0.0)
        frame, wi = self._local(si, active)
        v = _mm.eval_local(wi, self._wo_in(si, frame, wo), self._prm(), self.solver, self._phi_ref(si, frame))
        return dr.select(active, v, 0.0)

    def pdf(self, ctx, si, wo, active=True):
        if not ctx.is_enabled(mi.BSDFFlags.Glossy):
            return mi.Float(0.0)
        frame, wi = self._local(si, active)
        _, p = _ms.eval_pdf_local(wi, self._wo_in(si, frame, wo), self._prm(), False, True, self.solver,
                                  self._phi_ref(si, frame))
        return dr.select(active, p, 0.0)

    def eval_pdf(self, ctx, si, wo, active=True):
        if not ctx.is_enabled(mi.BSDFFlags.Glossy):
            return mi.Color3f(0.0), mi.Float(0.0)
        frame, wi = self._local(si, active)
        v, p = _ms.eval_pdf_local(wi, self._wo_in(si, frame, wo), self._prm(), True, True, self.solver,
                                  self._phi_ref(si, frame))
        return dr.select(active, v, 0.0), dr.select(active, p, 0.0)

    def to_string(self):
        v = self.state.values()
        return (f"Marschner[eta={v['eta']:g}, alpha={v['alpha']:g}, beta={v['beta']:g}, "
                f"sigma_a={list(v['sigma_a'])}, lobes={self.lobes}, "
                f"normalize={self.normalize}, eccentricity={v['eccentricity']:g}, solver={self.solver}]")


register_plugin("bsdf", "marschner", Marschner, variants=lambda v: v is not None and "rgb" in v)
