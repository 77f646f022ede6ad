"""Issue 16: unilateral frictionless contact with the rigid rounded face (fem.linear.contact)."""

import numpy as np
import pytest
from mpi4py import MPI

import fem
from fem.linear import contact
from fem.linear.model import FEM
from fem.mesh import probe_face

from .test_probe_poses import BASE, _zone_points, block_scene

pytestmark = pytest.mark.filterwarnings(
    # dolfinx 0.5.2's FFCx JIT leaves its cache file open while compiling a new form
    "ignore:Exception ignored in.*libffcx:pytest.PytestUnraisableExceptionWarning"
)
COMM = MPI.COMM_SELF
ROCK_10 = [BASE, {"Angle": 10, "Axis": {"x": 1, "y": 0, "z": 0}}]
ROCK_30 = [BASE, {"Angle": 30, "Axis": {"x": 1, "y": 0, "z": 0}}]


def scene(rotation=BASE, **fem_keys):
    """16 x 8 x 16 mm block, E 10 kPa, nu 0.3, a 6 x 2 mm face (tests.test_probe_poses)."""
    return block_scene(rotation, dim=(16.0, 8.0, 16.0), footprint=(6.0, 2.0), **fem_keys)


@pytest.fixture(scope="module")
def level():
    """A level face with 0.5 mm edges at 0.1 and 0.3 mm, and the prescribed face at 0.1 mm,
    all on one mesh (the contact model's for ``fast``: the linear model's axes)."""
    s = scene(Patch="contact", EdgeRadius=0.5)
    model = contact.build(s, 0.3, comm=COMM)
    try:
        frames = [model.solve(0.1), model.solve(0.3)]
    finally:
        model.release()
    linear = FEM(model.volume, element="P2")
    prescribed = linear.solve(0.1)
    linear.release()
    return s, frames, prescribed


def test_linearised_gap_against_the_exact_gap(level):
    s, (_, deep), _ = level
    # the default gap="exact" updates the face's point and normal where the nodes are
    # (the exact-gap solution: equal to the augmented-Lagrangian Newton it replaced to
    # 3e-7, docs/bench-poses.md); gap="linearised" keeps them at the nodes' reference
    # positions. At 0.3 mm with 0.5 mm edges (the edge rolls far onto the tissue) measured
    # 1.2e-3 in force, 0.4 um in the zone, the same touching nodes, with 3 factorisations
    # against the exact gap's 8-11 (docs/bench-poses.md: 1.3 % / 95 um at 2.5 mm on the
    # thesis scene, hence not the default)
    model = contact.build(s, 0.3, comm=COMM, gap="linearised")
    try:
        linearised = model.solve(0.3)
    finally:
        model.release()
    assert deep.gap == "exact" and linearised.gap == "linearised"
    assert linearised.reaction_force_n == pytest.approx(deep.reaction_force_n, rel=3e-3)
    _, points = _zone_points(s)
    np.testing.assert_allclose(linearised.displacement_at(points), deep.displacement_at(points),
                               atol=2e-3)
    assert linearised.contact_width_mm == pytest.approx(deep.contact_width_mm, abs=1e-9)
    # the probe is convex: the tangent-plane condition keeps every node out of the face
    assert 0.0 <= linearised.max_penetration_mm <= contact.PENETRATION_TOL_MM
    assert linearised.pressure_force_n == pytest.approx(linearised.support_force_n, rel=1e-8)
    assert linearised.factorisations < deep.factorisations


def test_no_node_penetrates_and_the_pressure_integral_is_the_reaction(level):
    _, frames, _ = level
    for d in frames:
        # the limits: 1e-6 mm inside the face, pressure integral = support reaction
        # to 1e-8 (equilibrium at the Newton tolerance; measured 1e-13 to 2e-11)
        assert 0.0 <= d.max_penetration_mm <= contact.PENETRATION_TOL_MM
        assert d.pressure_force_n == pytest.approx(d.support_force_n, rel=1e-8)
        assert d.reaction_force_n == pytest.approx(d.pressure_force_n, rel=1e-12)
        assert d.contact_model == "contact" and 1 <= d.rounds <= contact.MAX_ROUNDS
        # one factorisation of K + springs per active-set round (over the gap updates)
        assert d.factorisations == d.rounds
        # the pressure samples are the touching top nodes, all compressive
        assert np.all(d.pressure_samples[:, 3] > 0)


def test_patch_grows_with_depth_beyond_the_footprint(level):
    _, (shallow, deep), _ = level
    # at 0.1 mm the surface beside the face sinks faster than the 0.5 mm edges curve away:
    # the patch is the 6 mm flat face (measured 6.000); at 0.3 mm the edges roll onto the
    # tissue (measured 6.46 mm, area 10.2 -> 13.6 mm^2)
    assert shallow.contact_width_mm == pytest.approx(6.0, abs=1e-9)
    assert deep.contact_width_mm > shallow.contact_width_mm + 0.3
    assert deep.contact_area_mm2 > 1.2 * shallow.contact_area_mm2
    # bounded by the geometric reach of the face, 6 + 2 sqrt(2 R d - d^2) mm
    assert deep.contact_width_mm <= 6.0 + 2 * np.sqrt(2 * 0.5 * 0.3 - 0.09) + 1e-9


def test_level_contact_equals_the_prescribed_face_where_the_whole_face_touches(level):
    s, (shallow, _), prescribed = level
    # at 0.1 mm the whole face touches and nothing beside it does (width 6.000 above): on
    # the same mesh the contact solution is the prescribed footprint's, up to the 1e-6 mm
    # penetration tolerance over a 0.1 mm push (measured 2.9e-5 in force, 4.6e-5 mm in the
    # zone)
    assert shallow.reaction_force_n == pytest.approx(prescribed.reaction_force_n, rel=1e-4)
    _, points = _zone_points(s)
    np.testing.assert_allclose(shallow.displacement_at(points), prescribed.displacement_at(points),
                               atol=1e-4)


def test_force_control_finds_the_depth_of_a_force(level):
    s, (_, deep), _ = level
    # the force of the 0.3 mm frame above (0.0205 N): the secant steps on the depth must
    # find 0.3 mm again (to the force rtol 1e-6 over a stiffness ~0.07 N/mm: 1e-5 mm)
    model = contact.build(s, 0.3, comm=COMM)
    try:
        frame = model.solve_force(deep.reaction_force_n)
    finally:
        model.release()
    assert frame.reaction_force_n == pytest.approx(deep.reaction_force_n, rel=1e-6)
    assert frame.depth_mm == pytest.approx(0.3, abs=1e-5)


def test_face_plane_prescribed_by_the_lagrangian_is_the_linear_prescribed_face():
    # patch "prescribed" holds the footprint on the (level) face plane: on the same mesh it
    # is fem.FEM's prescribed footprint, up to the 1e-6 mm tolerance of the multiplier
    # iterations (measured 3.5e-7 in force, 5e-8 mm in the zone)
    s = scene(Patch="contact", EdgeRadius=0.25)
    model = contact.build(s, 0.2, comm=COMM, patch="prescribed")
    try:
        d = model.solve(0.2)
    finally:
        model.release()
    linear = FEM(model.volume, element="P2")
    reference = linear.solve(0.2)
    linear.release()
    assert d.reaction_force_n == pytest.approx(reference.reaction_force_n, rel=1e-5)
    _, points = _zone_points(s)
    np.testing.assert_allclose(d.displacement_at(points), reference.displacement_at(points),
                               atol=1e-6)


def test_rocked_probe_touches_with_part_of_its_face():
    # rocked 10 degrees, 0.3 mm past first touch: only the low end of the 6 mm face touches
    # (measured 1.13 mm wide; 1.38 mm on the fast mesh), and the force is well below the
    # level prescribed face's at the same depth (measured 0.0061 N against 0.0194 N); a
    # coarse mesh (Resolution 2) keeps the test short
    s = scene(ROCK_10, Patch="contact", EdgeRadius=1.0, Resolution=2.0)
    d = fem.solve(s, depths=0.3, comm=COMM)
    level = fem.solve(scene(Resolution=2.0), depths=0.3, comm=COMM)
    assert 0.5 < d.contact_width_mm < 3.0
    assert 0.0 < d.reaction_force_n < 0.5 * level.reaction_force_n
    assert d.max_penetration_mm <= contact.PENETRATION_TOL_MM
    assert d.pressure_force_n == pytest.approx(d.support_force_n, rel=1e-8)


def test_rocked_30_degrees_deep_push_reaches_the_exact_gap_fixed_point():
    # issue 16: the thesis's 25 mm cube pressed 4.5 mm by its 12 x 1 mm face (edges 5 mm)
    # rocked 30 degrees (here E 10 kPa, nu 0.3, fast x Resolution 2: 14,025 dofs). The
    # plain update of the face's position across its axis shrank its change by only about
    # 0.66 per update here: 23 updates > GEOMETRY_UPDATES (20), FemSolverError "did not
    # settle" (the default preset's failure of docs/bench-pose-table.md in small). With
    # Anderson's mixing (fem/solvers/anderson.py) measured 9 updates, 20 factorisations.
    s = block_scene(ROCK_30, dim=(25.0, 25.0, 25.0), footprint=(12.0, 1.0), Patch="contact",
                    EdgeRadius=5.0, Resolution=2.0)
    model = contact.build(s, 4.5, comm=COMM)
    try:
        d = model.solve(4.5)
        g = model._exact_penetration(model._u.x.array.reshape(-1, 3)[model._top_blocks])
        _, lam, active = model._previous
    finally:
        model.release()
    # the fixed point: the same mesh with GEOMETRY_TOL_MM = 1e-9 gives 0.20688383 N, by the
    # plain update (57 updates) and by Anderson's (13) alike; at 1e-4 mm measured
    # 0.20688352 (-1.5e-6; the plain update stopped at 1e-4 would be +3.7e-5)
    assert d.reaction_force_n == pytest.approx(0.20688383, rel=1e-5)
    # Signorini's conditions at the top nodes (issue 16's figures): no node deeper than
    # 1e-6 mm in the face (measured 1.8e-15), the touching nodes on it (measured within
    # 2.7e-11 mm) and pushed, not pulled (lambda > 0), the others off it (measured >= 2.7
    # um), the pressure integral equal to the support reaction to 1e-8
    touching = active & (lam > 0)
    assert d.max_penetration_mm <= contact.PENETRATION_TOL_MM
    assert np.all(np.abs(g[touching]) <= contact.PENETRATION_TOL_MM)
    assert np.all(lam[active] >= 0.0) and touching.sum() > 50
    assert np.all(g[~touching] < 0.0)
    assert d.pressure_force_n == pytest.approx(d.support_force_n, rel=1e-8)
    assert d.factorisations <= 30  # measured 20 (the plain update: 33 at 23 updates)


def test_touch_offset_of_a_rocked_rounded_face():
    # the lowest point of the face (a corner of Q less R) reaches the surface when the
    # centre is R - (R + a sin 10) / cos 10 along n (for a level face: 0)
    frame = np.column_stack([[0, 0, 1.0], [1.0, 0, 0], [0, -1.0, 0]])
    assert probe_face.touch_offset_mm(frame, 3.0, 1.0, 1.0) == pytest.approx(0.0, abs=1e-15)
    t = np.radians(10)
    rocked = np.column_stack([[0, np.sin(t), np.cos(t)], [1.0, 0, 0],
                              [0, -np.cos(t), np.sin(t)]])
    expected = 1.0 - (1.0 + 3.0 * np.sin(t)) / np.cos(t)
    assert probe_face.touch_offset_mm(rocked, 3.0, 1.0, 1.0) == pytest.approx(expected, rel=1e-12)


def test_frame_attributes_of_a_contact_frame(level):
    from sonofem.io import frame as frame_io

    _, (_, deep), prescribed = level
    attrs = frame_io.fem_attrs(deep)
    # the frame.h5 attributes, the values of the deformation (measured above)
    assert attrs["contact_model"] == "contact"
    assert attrs["contact_width_mm"] == pytest.approx(deep.contact_width_mm, rel=1e-15)
    assert attrs["contact_area_mm2"] == pytest.approx(deep.contact_area_mm2, rel=1e-15)
    assert 0 <= attrs["max_penetration_mm"] <= contact.PENETRATION_TOL_MM
    assert frame_io.fem_attrs(prescribed)["contact_model"] == "prescribed"


@pytest.mark.parametrize("keys, message", [
    ({"EdgeRadius": 0}, "FEM.EdgeRadius: FEM.Patch \"contact\" presses a rounded face"),
    ({"Model": "neo-hookean"}, "FEM.Patch: FEM.Patch \"contact\" is solved for FEM.Model"),
], ids=["sharp-face", "neo-hookean"])
def test_contact_settings_refused_before_any_solve(keys, message):
    from phantoms import SceneError, preflight

    with pytest.raises(SceneError) as info:
        preflight.check(scene(Patch="contact", **keys))
    assert str(info.value).startswith(message), info.value


def test_rocked_prescribed_face_holds_the_footprint_on_the_face_plane():
    # FEM.Patch "prescribed" with a tilt (issue 16): the plane of the rocked face is imposed
    # on the footprint both ways, depth from the plane's first touch (0.53 mm before the
    # centre touches): at 1 mm the far end is still 0.06 mm above the surface and pulls, every
    # footprint node lies on the plane to 1e-6 mm, and the force is below the level face's
    # at 1 mm (measured 0.0303 N against 0.0647 N; the contact face with 1 mm edges, which
    # does not pull: 0.0397 N)
    s = scene(ROCK_10, Resolution=2.0)
    d = fem.solve(s, depths=1.0, comm=COMM)
    assert d.contact_model == "prescribed" and d.rounds == 1  # a fixed (bilateral) set
    level = fem.solve(scene(Resolution=2.0), depths=1.0, comm=COMM)
    assert 0.0 < d.reaction_force_n < level.reaction_force_n
    assert d.pressure_force_n == pytest.approx(d.support_force_n, rel=1e-8)


def test_bonded_contact_holds_the_touching_nodes_and_equals_the_bonded_footprint():
    # FEM.Contact "bonded" with the contact patch: a touching node moves straight along the
    # face axis onto the face and is held there (no slip across the axis). At 0.1 mm only
    # the flat face touches (width 6.000, as frictionless), so on the same mesh the solution
    # is fem.FEM's bonded prescribed footprint up to the 1e-6 mm tolerance of the nodal
    # springs (measured 1.0e-5 in force, 3.3e-5 mm in the zone); at 0.3 mm no node enters
    # the face and the touching nodes have no displacement across the axis (measured 0)
    s = scene(Patch="contact", EdgeRadius=0.5, Contact="bonded")
    model = contact.build(s, 0.3, comm=COMM)
    try:
        shallow, deep = model.solve(0.1), model.solve(0.3)
    finally:
        model.release()
    linear = FEM(model.volume, element="P2", contact="bonded")
    reference = linear.solve(0.1)
    linear.release()
    assert shallow.contact_width_mm == pytest.approx(6.0, abs=1e-9)
    assert shallow.reaction_force_n == pytest.approx(reference.reaction_force_n, rel=1e-4)
    _, points = _zone_points(s)
    np.testing.assert_allclose(shallow.displacement_at(points), reference.displacement_at(points),
                               atol=1e-4)
    assert 0.0 <= deep.max_penetration_mm <= contact.PENETRATION_TOL_MM
    assert deep.pressure_force_n == pytest.approx(deep.support_force_n, rel=1e-8)
    touching = deep.pressure_samples[:, :3]
    u = deep.displacement_at(touching)
    assert np.abs(u[:, [0, 2]]).max() <= 1e-6  # level face: across the axis is x and z
