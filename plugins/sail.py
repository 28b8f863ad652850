"""
Sailcloth (:monosp:`sail`)
--------------------------

A thin two-sided canvas: diffuse reflection rho / pi on the side of the light, diffuse
transmission tau / pi through it, the same from both sides, so a sail glows faintly with
the sun behind it and shows no seam when the sun crosses its plane (both terms go to 0
edge-on).  Reciprocal; albedo rho + tau <= 1 (checked at load).  Importance-sampled:
the side with probability mean(rho) : mean(tau), then a cosine-distributed direction.
The maths is :mod:`mi_gems.ship.sailcloth`.

.. pluginparameters::

 * - reflectance
   - |rgb|
   - diffuse reflectance rho of either side (Default: (0.62, 0.58, 0.5)). Accepted: [0, 1].
   - |exposed|

 * - transmittance
   - |rgb|
   - diffuse transmittance tau through the cloth (rho + tau <= 1 per channel) (Default: (0.26, 0.23, 0.17)). Accepted: [0, 1].
   - |exposed|

Example (XML)::

    <shape type="ply" id="sails">
        <string name="filename" value="data/ship_sails.ply"/>
        <bsdf type="sail">
            <rgb name="reflectance" value="0.62, 0.58, 0.5"/>
            <rgb name="transmittance" value="0.26, 0.23, 0.17"/>
        </bsdf>
    </shape>

Example (Python)::

    bsdf = mi.load_dict({"type": "sail", "reflectance": [0.62, 0.58, 0.5],
                         "transmittance": [0.26, 0.23, 0.17]})
"""
from __future__ import annotations

import drjit as dr
import mitsuba as mi

from mi_gems.params import ParamError, parse_props
from mi_gems.registry import register_plugin
from mi_gems.ship import sailcloth as SC
import mi_gems.ship.track  # noqa: F401  (registers the "ship_rig" kind of *.anim.json)

SPEC = SC.sail_spec()


class Sail(mi.BSDF):
    is_sail = True

    def __init__(self, props: mi.Properties):
        super().__init__(props)
        p = parse_props("sail", props, SPEC)
        msg = SC.check_energy(p["reflectance"], p["transmittance"])
        if msg:
            raise ParamError("sail", "transmittance", msg)
        self.rho = mi.Color3f(*p["reflectance"])
        self.tau = mi.Color3f(*p["transmittance"])
        dr.make_opaque(self.rho, self.tau)
        refl = mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide | mi.BSDFFlags.BackSide
        trans = mi.BSDFFlags.DiffuseTransmission | mi.BSDFFlags.FrontSide | mi.BSDFFlags.BackSide
        self.m_components = [refl, trans]
        self.m_flags = refl | trans

    def _enabled(self, ctx):
        return (ctx.is_enabled(mi.BSDFFlags.DiffuseReflection, 0),
                ctx.is_enabled(mi.BSDFFlags.DiffuseTransmission, 1))

    def _p_reflect(self, ctx):
        has_r, has_t = self._enabled(ctx)
        if has_r and has_t:
            return SC.reflect_probability(self.rho, self.tau)
        return mi.Float(1.0 if has_r else 0.0)

    def sample(self, ctx, si, sample1, sample2, active=True):
        cos_i = mi.Frame3f.cos_theta(si.wi)
        pr = self._p_reflect(ctx)
        reflect = sample1 < pr
        wo = mi.warp.square_to_cosine_hemisphere(sample2)
        # on the viewer's side for a reflection, on the other side for a transmission
        side = dr.select(cos_i >= 0, 1.0, -1.0) * dr.select(reflect, 1.0, -1.0)
        wo = mi.Vector3f(wo.x, wo.y, wo.z * side)
        bs = mi.BSDFSample3f()
        bs.wo = wo
        bs.eta = 1.0
        bs.pdf = dr.select(reflect, pr, 1.0 - pr) * dr.abs(wo.z) * dr.inv_pi
        bs.sampled_component = dr.select(reflect, mi.UInt32(0), mi.UInt32(1))
        bs.sampled_type = dr.select(reflect, mi.UInt32(+mi.BSDFFlags.DiffuseReflection),
                                    mi.UInt32(+mi.BSDFFlags.DiffuseTransmission))
        # weight f |cos| / pdf = rho / pr or tau / (1 - pr)
        w = dr.select(reflect, self.rho / dr.maximum(pr, 1e-30), self.tau / dr.maximum(1.0 - pr, 1e-30))
        ok = active & (bs.pdf > 0) & (cos_i != 0)
        return bs, dr.select(ok, w, 0.0)

    def eval(self, ctx, si, wo, active=True):
        has_r, has_t = self._enabled(ctx)
        cos_i, cos_o = mi.Frame3f.cos_theta(si.wi), mi.Frame3f.cos_theta(wo)
        rho = self.rho if has_r else mi.Color3f(0.0)
        tau = self.tau if has_t else mi.Color3f(0.0)
        return dr.select(active, SC.sail_value(cos_i, cos_o, rho, tau), 0.0)

    def pdf(self, ctx, si, wo, active=True):
        cos_i, cos_o = mi.Frame3f.cos_theta(si.wi), mi.Frame3f.cos_theta(wo)
        pr = self._p_reflect(ctx)
        p = dr.select(cos_i * cos_o > 0, pr, 1.0 - pr) * dr.abs(cos_o) * dr.inv_pi
        return dr.select(active & (cos_i != 0), p, 0.0)

    def eval_pdf(self, ctx, si, wo, active=True):
        return self.eval(ctx, si, wo, active), self.pdf(ctx, si, wo, active)

    def eval_diffuse_reflectance(self, si, active=True):
        return self.rho

    def traverse(self, cb):
        cb.put("reflectance", self.rho, mi.ParamFlags.Differentiable)
        cb.put("transmittance", self.tau, mi.ParamFlags.Differentiable)

    def parameters_changed(self, keys):
        dr.make_opaque(self.rho, self.tau)

    def to_string(self):
        return f"Sail[reflectance={self.rho}, transmittance={self.tau}]"


register_plugin("bsdf", "sail", Sail)
