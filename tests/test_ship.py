"""The Clear Sailing ship (mi_gems.ship): a closed, outward, symmetric hull; the bundled
files are what the generator writes; ports, deck, rig; the declared boat floats at the
design waterline."""
import json
import math

import numpy as np
import pytest

from mi_gems.paths import SCENES_DIR
from mi_gems.ship import FILES, HullForm, Ship, hull_mesh, write_ship
from mi_gems.ship.mesh import area_vector_sum, closed_volume, read_ply, tubes
from mi_gems.sim.boat import Boat, BoatParams, Hull


@pytest.fixture(scope="module")
def ship():
    return Ship()


def test_hull_is_closed_outward_and_symmetric(ship):
    m = ship.hull_mesh()
    areas = m.face_areas().sum()
    assert np.linalg.norm(area_vector_sum(m)) < 1e-12 * areas
    vol, c = closed_volume(m)
    assert vol > 0
    # origin-independent (closed): the same volume after a translation
    moved = m.transformed(np.array([[1, 0, 0, 30.0], [0, 1, 0, -7.0], [0, 0, 1, 3.0], [0, 0, 0, 1]]))
    assert closed_volume(moved)[0] == pytest.approx(vol, rel=1e-10)
    mirrored = m.vertices * [-1, 1, 1]
    assert np.allclose(np.sort(mirrored[:, 0]), np.sort(m.vertices[:, 0]), atol=1e-12)
    assert abs(c[0]) < 1e-3 * ship.form.beam
    # shading normals point outward: on average along the face normals
    fn = np.cross(*(m.vertices[m.faces[:, k]] - m.vertices[m.faces[:, 0]] for k in (1, 2)))
    vn = m.normals[m.faces].mean(axis=1)
    assert np.mean(np.einsum("ij,ij->i", fn, vn) > 0) > 0.99
    # keel at the origin, deck at the declared height, beam as declared
    assert m.vertices[:, 2].min() == pytest.approx(0.0, abs=1e-12)
    assert ship.deck_height(0.0) == pytest.approx(ship.form.depth)
    assert 2 * m.vertices[:, 0].max() == pytest.approx(ship.form.beam, rel=1e-3)


def test_displacement_grows_with_draught_at_the_waterplane_rate(ship):
    # dV/dz = water-plane area > 0; the hull displaces its whole volume when submerged
    hull = Hull(ship.hull.vertices, ship.hull.faces)
    zs = np.linspace(0.5, 4.0, 8)
    v = np.array([hull.displacement(z)[0] for z in zs])
    assert np.all(np.diff(v) > 0)
    top = hull.vertices[:, 2].max()
    assert hull.displacement(top + 1.0)[0] == pytest.approx(closed_volume(ship.hull)[0], rel=1e-10)
    assert hull.draught_for_volume(v[3]) == pytest.approx(zs[3], abs=1e-9)


def test_bundled_files_are_what_the_generator_writes(ship, tmp_path):
    from mi_gems.hair.curvefile import read_curves
    out = write_ship(tmp_path, ship)
    for part, name in FILES.items():
        assert (SCENES_DIR / "data" / name).stat().st_size < 5e6
        if name.endswith(".txt"):
            a, b = read_curves(out[part]), read_curves(SCENES_DIR / "data" / name)
            assert len(a) == len(b) and all(np.abs(x - y).max() < 1e-5 for x, y in zip(a, b)), part
            continue
        a, b = read_ply(out[part]), read_ply(SCENES_DIR / "data" / name)
        assert a.vertices.shape == b.vertices.shape and np.array_equal(a.faces, b.faces), part
        assert np.abs(a.vertices - b.vertices).max() < 1e-5, part
        assert b.colors is not None and np.abs(a.colors - b.colors).max() < 1e-6, part


def test_cannon_ports_on_the_hull_sides(ship):
    cp = ship.cannon_ports()
    n = 2 * ship.ports_per_side
    assert cp["position"].shape == (n, 3) and cp["direction"].shape == (n, 3)
    assert np.allclose(np.linalg.norm(cp["direction"], axis=1), 1.0)
    assert np.all(np.sign(cp["direction"][:, 0]) == cp["side"])          # outward
    assert np.all(np.sign(cp["port_centre"][:, 0]) == cp["side"])
    y = cp["port_centre"][:, 1]
    z = cp["port_centre"][:, 2]
    assert np.all(z > ship.form.draught + 0.3) and np.all(z < ship.deck_height(y))
    # the port centres lie on the hull surface: the nearest hull vertex is close
    V = ship.hull.vertices
    d = np.linalg.norm(V[None, :, :] - cp["port_centre"][:, None, :], axis=2).min(axis=1)
    assert d.max() < 0.35


def test_rig_masts_yards_bowsprit(ship):
    rig = ship.rig
    assert len(rig.masts) == 3
    for i, m in enumerate(rig.masts):
        assert m.top[2] > m.deck_z + 10 and abs(m.base[0]) < 1e-12
        for y in rig.square_yards(i):
            s, p = y.ends
            assert s[0] > 0 > p[0] and m.deck_z < y.centre[2] < m.top[2]
    assert len(rig.gaffs) == 1
    b0, b1 = rig.bowsprit
    assert b1[1] > ship.hull.vertices[:, 1].max() and b1[2] > b0[2]
    area, ce = float(ship.sails.areas().sum()), ship.sails.centre_of_effort()
    assert 200 < area < 800 and ce[2] > ship.deck_height(ce[1]) + 4
    assert np.all(np.isfinite(rig.mesh.vertices))


def test_declared_boat_floats_at_the_design_waterline(ship):
    decl = json.loads((SCENES_DIR / "clear_sailing.anim.json").read_text())
    boat = [s for s in decl["simulations"] if s["type"] == "boat"][0]
    assert boat["hull"] == {"mesh": "data/" + FILES["hull"]}
    p = boat["params"]
    expect = ship.boat_params()
    assert p["mass"] == pytest.approx(expect["mass"], rel=1e-6)
    hull = Hull.from_declaration(boat["hull"], str(SCENES_DIR))
    b = Boat(hull, params=BoatParams(**{k: tuple(v) if isinstance(v, list) else v
                                         for k, v in p.items()}))
    assert b.archimedes_draught() == pytest.approx(ship.form.draught, abs=2e-3)
    # stable: positive roll and pitch stiffness (centre of mass below the metacentre)
    assert np.all(b.critical_damping() > 1e3)


@pytest.mark.parametrize("heel_deg", [0.0, 25.0])
def test_submerged_volume_of_the_real_hull_against_ray_columns(ship, heel_deg):
    # independent of the clipped-mesh integrals: vertical rays through the hull traced by
    # Mitsuba, inside length of each column below the waterline (bench ship_buoyancy
    # runs it on a 700 x 2400 grid: 4e-5)
    from mi_gems.sim.boat import rotation_xyz, submerged
    from mi_gems.validation.bench_ship import _columns
    R = rotation_xyz(0.0, math.radians(heel_deg), 0.0)
    V = ship.hull.vertices @ R.T
    d = ship.form.draught
    vol, c = submerged(V, ship.hull.faces, d - V[:, 2])
    ((L, Mz),), X, Y, cell = _columns(V, ship.hull.faces, [d], 120, 400)
    vr = L.sum() * cell
    assert vol == pytest.approx(vr, rel=2e-3)                   # measured 7e-4 at this grid
    cr = np.array([(L * X).sum(), (L * Y).sum(), Mz.sum()]) * cell / vr
    assert np.abs(c - cr).max() < 0.015                          # metres (measured 0.004)
    assert (c[0] > 0.2 * ship.form.beam) == (heel_deg > 0)     # moved to the low side


def test_bad_hull_form_raises():
    from mi_gems.params import ParamError
    with pytest.raises(ParamError, match="draught"):
        hull_mesh(HullForm(draught=9.0))
    with pytest.raises(ParamError, match="beam"):
        hull_mesh(HullForm(beam=-1.0))
    with pytest.raises(ValueError, match="radii"):
        tubes([0, 0, 0], [0, 0, 1], -1.0, 1.0)
