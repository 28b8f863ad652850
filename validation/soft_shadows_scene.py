"""Data of the bundled scene ``scenes_xml/soft_shadows.xml`` and the constants its
references share with the approximations' materials (not their shadows).

``python -m mi_gems.validation.soft_shadows_scene`` writes

* ``data/soft_shadows_arm.obj``: Timbury's arm control mesh (:func:`mi_gems.geometry.models.arm`)
  posed by dual quaternion skinning (:mod:`mi_gems.anim`): elbow bent up by
  :data:`ELBOW_DEG`, the hand bent down by :data:`HAND_DEG`;
* ``data/soft_shadows_cos.exr``: the spot light's projected texture ``cos θ`` over its uv,
  so that the spot light (``cutoff_angle`` :data:`CUTOFF_DEG`) emits ``I cos θ`` -- the
  intensity of a Lambertian disc of radiance ``I / (π a²)``, the area light of the
  reference: the two lights differ only in their size.

:func:`skin_rd` is the diffuse reflectance of a semi-infinite medium of Jensen et al.'s
(2001) skin (dipole, total diffuse reflectance); :func:`skin_plastic_reflectance` the
``diffuse_reflectance`` of the approximations' ``roughplastic`` skin (the reference's
boundary: α = :data:`SKIN_ALPHA`, η = :data:`SKIN_ETA`) whose diffuse albedo at normal
incidence, measured from Mitsuba's BSDF, is the dipole's ``F_t(0) R_d (1 - F_dr,ext)``
(Jensen's S_d with its two Fresnel transmissions), so that the approximations' skin has the
subsurface reference's overall colour and the comparison is about the shadows.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["ELBOW_DEG", "HAND_DEG", "CUTOFF_DEG", "SKIN_SIGMA_S", "SKIN_SIGMA_A", "SKIN_ETA",
           "SEAM_SEGMENT", "posed_arm", "spot_cos_profile", "skin_rd", "skin_plastic_reflectance", "SKIN_ALPHA", "write_data"]

ELBOW_DEG = 50.0
#: the body's UV seam runs along ring vertex SEAM_SEGMENT (of 8; 2: the top of the arm,
#: where the camera sees it cross the shadows)
SEAM_SEGMENT = 2
#: gap (uv units) between the body's UV island and the texture's left and right edges
UV_GUTTER = 0.01
HAND_DEG = -35.0
CUTOFF_DEG = 60.0
#: Jensen et al. 2001, Table 2, skin 1: reduced scattering and absorption, mm^-1 (R, G, B)
SKIN_SIGMA_S = (0.74, 0.88, 1.01)
SKIN_SIGMA_A = (0.032, 0.17, 0.48)
SKIN_ETA = 1.4
SKIN_ALPHA = 0.5


def posed_arm():
    """The arm's control mesh, posed (see the module docstring)."""
    from mi_gems.anim.skinning import Skeleton, dqs, quat_axis_angle, segment_weights
    from mi_gems.geometry.models import arm
    m = arm()
    heads = [[0.0, 0, 0], [0.31, 0, 0], [0.565, 0, 0]]
    tails = [[0.31, 0, 0], [0.565, 0, 0], [0.74, 0, 0]]
    sk = Skeleton(["upper", "fore", "hand"], [-1, 0, 1], heads)
    idx, w = segment_weights(m.points, sk, tails, power=4.0)
    R = np.stack([quat_axis_angle([0, 0, 1], 0.0),
                  quat_axis_angle([0, -1, 0], math.radians(ELBOW_DEG)),
                  quat_axis_angle([0, -1, 0], math.radians(HAND_DEG))])
    m.points = dqs(m.points, idx, w, sk.skin_matrices(R))
    m.face_uvs = _move_seam(m, SEAM_SEGMENT)
    return m


def _move_seam(m, k0: int, segments: int = 8, gutter: float = UV_GUTTER) -> np.ndarray:
    """Face-corner UVs with the body's cylindrical seam moved from u = 0 to ring vertex
    ``k0`` (u -> u - k0/n, wrapped per quad) and the body's island kept ``gutter`` away
    from the texture's left and right edges, as UV layouts pad their islands (the caps,
    v < 0.25, keep theirs)."""
    uv = m.face_uvs.reshape(-1, 4, 2).copy()
    body = np.all(uv[:, :, 1] >= 0.25 - 1e-9, 1)
    u = uv[body, :, 0] - k0 / segments
    u[np.min(u, 1) < -1e-9] += 1.0
    uv[body, :, 0] = gutter + (1.0 - 2.0 * gutter) * u
    return uv.reshape(-1, 2)


def spot_cos_profile(n: int = 64, cutoff_deg: float = CUTOFF_DEG) -> np.ndarray:
    """(n, n) cos θ over a spot light's texture uv (uv = 1/2 + tan-plane / (2 tan cutoff))."""
    t = math.tan(math.radians(cutoff_deg))
    c = ((np.arange(n) + 0.5) / n - 0.5) * 2.0 * t
    X, Y = np.meshgrid(c, c)
    return (1.0 / np.sqrt(1.0 + X * X + Y * Y)).astype(np.float32)


def skin_rd(eta: float = SKIN_ETA) -> tuple:
    """Dipole total diffuse reflectance R_d(α') of the skin medium (Jensen et al. 2001,
    eq. 5 integrated: R_d = α'/2 (1 + exp(-4/3 A sqrt(3(1 - α')))) exp(-sqrt(3(1 - α'))),
    A = (1 + F_dr) / (1 - F_dr), F_dr = -1.440/η² + 0.710/η + 0.668 + 0.0636 η)."""
    fdr = -1.440 / eta ** 2 + 0.710 / eta + 0.668 + 0.0636 * eta
    A = (1 + fdr) / (1 - fdr)
    out = []
    for s, a in zip(SKIN_SIGMA_S, SKIN_SIGMA_A):
        alb = s / (s + a)
        k = math.sqrt(3.0 * (1.0 - alb))
        out.append(0.5 * alb * (1.0 + math.exp(-4.0 / 3.0 * A * k)) * math.exp(-k))
    return tuple(out)


def _plastic_diffuse_albedo(rho: float, n: int = 1 << 18) -> float:
    """Diffuse-lobe albedo of Mitsuba's roughplastic at normal incidence (cosine-sampled)."""
    import drjit as dr
    import mitsuba as mi
    b = mi.load_dict({"type": "roughplastic", "alpha": SKIN_ALPHA, "int_ior": SKIN_ETA,
                      "diffuse_reflectance": {"type": "rgb", "value": [rho] * 3}})
    ctx = mi.BSDFContext()
    ctx.component = 1                              # the diffuse lobe
    si = dr.zeros(mi.SurfaceInteraction3f, n)
    si.wi = mi.Vector3f(0, 0, 1)
    si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
    rng = mi.PCG32(n)
    wo = mi.warp.square_to_cosine_hemisphere(mi.Point2f(rng.next_float32(), rng.next_float32()))
    return float(np.mean(np.array(b.eval(ctx, si, wo))[0]) * math.pi)


def skin_plastic_reflectance(eta: float = SKIN_ETA) -> tuple:
    """The roughplastic ``diffuse_reflectance`` matching the dipole (module docstring); the
    plastic's diffuse albedo is linear in it (``nonlinear=false``)."""
    ft0 = 1.0 - ((eta - 1.0) / (eta + 1.0)) ** 2
    fdr_int = -1.440 / eta ** 2 + 0.710 / eta + 0.668 + 0.0636 * eta
    t_out = (1.0 - fdr_int) * eta ** 2           # 1 - F_dr,ext (reciprocity)
    k = _plastic_diffuse_albedo(0.5) / 0.5
    return tuple(ft0 * rd * t_out / k for rd in skin_rd(eta))


def write_data(folder=None) -> list:
    from mi_gems import io as mio
    from mi_gems.geometry.models import write_obj
    from mi_gems.paths import SCENES_DIR
    folder = SCENES_DIR / "data" if folder is None else folder
    out = [write_obj(folder / "soft_shadows_arm.obj", posed_arm())]
    path = folder / "soft_shadows_cos.exr"
    mio.write_exr(path, spot_cos_profile()[..., None])
    out.append(str(path))
    return out


if __name__ == "__main__":
    for p in write_data():
        print("wrote", p)
    print("skin R_d =", ", ".join(f"{x:.4f}" for x in skin_rd()))
    print("roughplastic diffuse_reflectance =",
          ", ".join(f"{x:.4f}" for x in skin_plastic_reflectance()))
