"""Skinning and blend shapes: exact rigid binding, linear weights, the candy-wrapper test."""
import math

import numpy as np
import pytest

from mi_gems.anim.skinning import Skeleton, lbs, dqs, quat_axis_angle, segment_weights
from mi_gems.anim.blendshapes import BlendShapes
from mi_gems.geometry.models import tube


def _two_bones():
    return Skeleton(["a", "b"], [-1, 0], [[0, 0, 0], [1, 0, 0]])


@pytest.mark.parametrize("skin", [lbs, dqs])
def test_vertex_bound_to_one_bone_follows_it_exactly(skin):
    sk = _two_bones()
    rot = np.stack([quat_axis_angle([0, 0, 1], 0.4), quat_axis_angle([0.3, 1, 0.2], 1.1)])
    M = sk.skin_matrices(rot, [[0.1, -0.2, 0.3], [0, 0, 0]])
    P = np.random.default_rng(1).normal(size=(50, 3))
    idx = np.tile([1, 0], (50, 1))
    w = np.tile([1.0, 0.0], (50, 1))
    out = skin(P, idx, w, M)
    expect = P @ M[1, :3, :3].T + M[1, :3, 3]
    assert np.abs(out - expect).max() < 1e-12
    # the child inherits the parent's motion: its head moves with bone a
    head = sk.heads[1]
    assert np.allclose(M[1, :3, :3] @ head + M[1, :3, 3], M[0, :3, :3] @ head + M[0, :3, 3])


def test_blend_weights_are_linear():
    rng = np.random.default_rng(2)
    base = rng.normal(size=(30, 3))
    bs = BlendShapes.from_targets(base, base[None] + rng.normal(size=(2, 30, 3)))
    a, b = np.array([0.3, -0.7]), np.array([1.2, 0.4])
    lin = bs.apply(a + 2.5 * b) - base
    assert np.abs(lin - ((bs.apply(a) - base) + 2.5 * (bs.apply(b) - base))).max() < 1e-12
    assert np.abs(bs.apply([0, 0]) - base).max() == 0
    with pytest.raises(ValueError):
        bs.apply([np.nan, 0])


def _volume(P, F):
    a, b, c, d = (P[F[:, k]] for k in range(4))
    return (np.einsum("ij,ij->i", a, np.cross(b, c)) + np.einsum("ij,ij->i", a, np.cross(c, d))).sum() / 6


def candy_wrapper(angle_deg):
    """Volume of a unit-radius tube twisted by angle about its axis at the middle joint,
    relative to the rest volume: (LBS, DQS)."""
    prof = [(x, 0.25, 0.25) for x in np.linspace(0, 2, 21)]
    m = tube(prof, 16)
    P = m.points
    F = m.face_verts.reshape(-1, 4)
    sk = Skeleton(["a", "b"], [-1, 0], [[0, 0, 0], [1, 0, 0]])
    idx, w = segment_weights(P, sk, [[1, 0, 0], [2, 0, 0]], power=4)
    rot = np.stack([[1.0, 0, 0, 0], quat_axis_angle([1, 0, 0], math.radians(angle_deg))])
    M = sk.skin_matrices(rot)
    v0 = _volume(P, F)
    return _volume(lbs(P, idx, w, M), F) / v0, _volume(dqs(P, idx, w, M), F) / v0


def test_candy_wrapper_lbs_collapses_dqs_keeps_volume():
    l90, d90 = candy_wrapper(90)
    l180, d180 = candy_wrapper(180)
    assert 1 - l90 > 0.05 and 1 - l180 > 0.25            # LBS loses volume at the joint
    assert abs(1 - d90) < 0.25 * (1 - l90)
    assert abs(1 - d180) < 0.1 * (1 - l180)


def test_skinning_track_drives_the_arm():
    import mitsuba as mi
    from mi_gems.render import load_scene
    from mi_gems.sim.sequence import Sequence, load_declaration
    sc = load_scene("timbury_arm.xml", size=(32, 24), spp=1)
    seq = Sequence(sc, load_declaration("scenes_xml/timbury_arm.xml"), fps=4)
    arm = [s for s in sc.shapes() if s.id() == "arm"][0]
    # the still is posed by the same track at pose_time; the sequence skins the rest pose
    rest = np.asarray(arm.rest_points)
    loaded = np.array(seq.params["arm.control_points"]).reshape(-1, 3)
    from mi_gems.anim.track import SkinningTrack
    track = [t for t in seq.tracks if isinstance(t, SkinningTrack)][0]
    assert np.array_equal(track.rest, rest)
    assert np.abs(loaded - track.points(0.5)).max() < 1e-5         # pose_time = 0.5 (the XML)
    hand0 = rest[:, 0] > 0.6
    assert loaded[hand0, 2].mean() > rest[hand0, 2].mean() + 0.05  # posed at load, not straight
    seq.advance_to(2)
    seq.apply()
    P = np.array(seq.params["arm.control_points"]).reshape(-1, 3)
    assert np.all(np.isfinite(P))
    hand = rest[:, 0] > 0.6
    assert P[hand, 2].mean() > rest[hand, 2].mean() + 0.05        # the forearm is raised
    shoulder = rest[:, 0] < 0.05
    assert np.abs(P[shoulder] - rest[shoulder]).max() < 0.03
    assert arm.face_count() == arm.last_stats["triangles"]


def test_pose_parameter_errors_name_the_plugin():
    import mitsuba as mi
    from mi_gems.geometry.models import arm
    m = arm()
    d = {"type": "catmullclark", "mode": "uniform", "level": 1, "pose": "no_such.anim.json",
         "vertices": mi.TensorXf(m.points.astype(np.float32)),
         "faces": mi.TensorXf(m.face_verts.reshape(-1, 4).astype(np.float32))}
    with pytest.raises(Exception, match="catmullclark.*pose"):
        mi.load_dict(d)
