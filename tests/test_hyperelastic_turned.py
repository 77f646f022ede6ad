"""Issue 26: the neo-Hookean model presses a probe turned about the surface normal.

The turned probe's mesh is the aligned probe's twisted (fem/mesh/turn.py); the rounded
face's gap is measured along the footprint's own edges (fem/mesh/probe_face.py) at the
world positions of the top dofs, and the result lives on the aligned lattice
(``point_map``), as the linear model's. Scene: tests/test_probe_poses.py's homogeneous
12 x 6 x 12 mm block (10 kPa, nu 0.3), 6 x 2 mm footprint at its top centre, ``fast``
preset, full model (11,025 P2 dofs), 2 mm edge radius unless said otherwise. Each
neo-Hookean solve takes about 2 s. Convergence under refinement on the thesis scene:
benchmarks/bench_poses.py --model neo-hookean (docs/bench-hyperelastic.md).
"""

from dataclasses import replace

import numpy as np
import pytest
from mpi4py import MPI

import fem
import phantoms as ph
from fem import models
from fem.mesh.volume import Volume
from phantoms.pose import push_pose
from tests.test_probe_poses import BASE, _turn, _zone_points, block_scene

COMM = MPI.COMM_SELF
pytestmark = pytest.mark.filterwarnings(
    # dolfinx 0.5.2's FFCx JIT leaves its cache file open while compiling a new form
    "ignore:Exception ignored in.*libffcx:pytest.PytestUnraisableExceptionWarning"
)
DEPTH_MM = 0.3


def neo_hookean(rotation, **keys):
    """The block scene under ``rotation`` with the neo-Hookean model (2 mm edges)."""
    keys = {"EdgeRadius": 2.0, **keys}
    return block_scene(rotation, Model="neo-hookean", Symmetry=False, **keys)


def _build(scene, depth_mm, probe=None):
    """:func:`fem.models.build_hyperelastic`, optionally with another probe on its mesh."""
    m = models.hyperelastic_mesh(scene, depth_mm)
    volume = Volume(scene.grid, scene.phantom, probe or m["probe"], m["sizes"],
                    symmetry=m["symmetry"], axes_mm=m["axes"], comm=COMM)
    return m["cls"](volume, element=m["element"], contact=m["resolved"].contact,
                    edge_radius_mm=m["radius"])


def test_turned_path_at_zero_degrees_is_the_aligned_result():
    # every turned code path (the twisted mesh, its lattice map and snapping, the face's
    # gap in the footprint's axes, point_map queries) with a zero angle: turn_deg 1e-300
    # (phantoms.pose snaps a scene's turn below 6e-5 deg to 0, so the probe is made here)
    # gives cos = 1 and a sine below every coordinate's last bit. The mesh may then differ
    # from the aligned one by roundoff only: expected 1e-12 in displacement and force
    # (measured 8e-17 mm at 40 zone points, equal forces, the same 74 top points in contact)
    scene = neo_hookean(BASE)
    aligned_model = _build(scene, DEPTH_MM)
    aligned = aligned_model.solve(DEPTH_MM)
    aligned_set = aligned_model._active.copy()
    aligned_model.release()
    probe = replace(models.hyperelastic_mesh(scene, DEPTH_MM)["probe"], turn_deg=1e-300)
    model = _build(scene, DEPTH_MM, probe)
    assert model.volume.point_map is not None  # the twisted path
    turned = model.solve(DEPTH_MM)
    assert np.array_equal(model._active, aligned_set) and model._active.any()
    model.release()
    assert turned.unit.point_map is not None and aligned.unit.point_map is None
    _, points = _zone_points(scene)
    np.testing.assert_allclose(turned.displacement_at(points), aligned.displacement_at(points),
                               rtol=0, atol=1e-12)
    assert turned.reaction_force_n == pytest.approx(aligned.reaction_force_n, rel=1e-12)
    assert turned.min_jacobian == pytest.approx(aligned.min_jacobian, abs=1e-12)
    # and a scene turned 0 degrees is the aligned scene: the same probe, the same code path
    zero = models.hyperelastic_mesh(neo_hookean(_turn(0)), DEPTH_MM)
    assert zero["probe"] == models.hyperelastic_mesh(scene, DEPTH_MM)["probe"]
    assert push_pose(neo_hookean(_turn(0)).zone).aligned


@pytest.mark.parametrize("turn_deg, element", [
    (0.0, None), (30.0, None),
    pytest.param(30.0, "TH", marks=pytest.mark.slow),  # the mixed model: 10 s per solve
])
def test_probe_turned_90_degrees_more_is_the_rotated_solution(turn_deg, element):
    # A square block centred on the probe is mapped onto itself by a 90-degree turn about
    # y, and so is its mesh: lateral along x is lateral along z with the axes swapped (the
    # Kuhn split mirrored about the probe's planes), twisted by the same angle about the
    # same axis. So the solution of turn + 90 must be the rotated one to the Newton
    # tolerance: force equal, u(R p) = R u(p) at 40 zone points, the same number of top
    # points in contact (expected 1e-10 mm; measured 4e-16 relative force and 1.2e-16 mm at
    # 30 / 120 degrees, equal forces and 1.9e-16 mm at 0 / 90; Taylor-Hood (11,597 dofs,
    # the mixed model's lattice gather on the twisted mesh) 1.6e-15 and 1.1e-16 mm).
    rot = ph.rotation_matrix(90.0, (0, 1, 0))
    runs = []
    for angle in (turn_deg, turn_deg + 90.0):
        scene = neo_hookean(_turn(angle), **({"Element": element} if element else {}))
        pose = push_pose(scene.zone)
        assert (pose.lateral_axis, pose.turn_deg) == ((2 if angle < 45 else 0),
                                                       pytest.approx(turn_deg))
        model = models.build_hyperelastic(scene, DEPTH_MM, comm=COMM)
        frame = model.solve(DEPTH_MM)
        runs.append((scene, frame, model.contact_check(DEPTH_MM)[0]))
        model.release()
    (s0, d0, n0), (s90, d90, n90) = runs
    assert d0.fem_model == d90.fem_model == "neo-hookean"
    assert d0.element == d90.element == (element or "P2")
    assert d90.reaction_force_n == pytest.approx(d0.reaction_force_n, rel=1e-9)
    assert n0 == n90
    local, p0 = _zone_points(s0)
    p90 = s90.zone.probe_to_world(local)  # the same probe-frame points, turned 90 degrees
    centre = np.array([6.0, 0.0, 6.0])  # the block's vertical axis
    np.testing.assert_allclose(p90 - centre, (p0 - centre) @ rot.T, atol=1e-12)
    np.testing.assert_allclose(d90.displacement_at(p90), d0.displacement_at(p0) @ rot.T,
                               atol=1e-10)
    assert d90.min_jacobian == pytest.approx(d0.min_jacobian, abs=1e-10)


def test_small_depth_neo_hookean_turned_equals_linear_turned():
    # linearisation: at a small depth the neo-Hookean solution of a probe turned 30 degrees
    # is the linear one of the same face up to O(depth) relative. Measured at 0.05 mm
    # (40 zone points; force, max |du| / max |u|), sharp patch against the linear
    # prescribed model: -0.145 % and 0.152 % (0.310 % and 0.299 % at 0.1 mm: linear in the
    # depth); 2 mm rounded face against the linear contact model (fem.linear.contact): -0.41 %
    # and 0.28 %. The aligned probe gives the same to 0.04 % (-0.145 %, 0.152 %; -0.37 %,
    # 0.29 %). A face gap measured on the world axes (the turned footprint's bounding box,
    # 6.2 x 4.7 mm instead of 6 x 2) would differ by tens of per cent.
    d = 0.05
    for radius, patch, force_tol, u_tol in ((0.0, "prescribed", 3e-3, 3e-3),
                                            (2.0, "contact", 8e-3, 6e-3)):
        nonlinear = fem.solve(neo_hookean(_turn(30), EdgeRadius=radius), depths=d, comm=COMM)
        linear = fem.solve(block_scene(_turn(30), Model="linear", Patch=patch,
                                       EdgeRadius=radius, Symmetry=False), depths=d, comm=COMM)
        assert nonlinear.fem_model == "neo-hookean"
        assert getattr(linear, "fem_model", "linear") == "linear"
        _, points = _zone_points(block_scene(_turn(30)))
        u_n, u_l = nonlinear.displacement_at(points), linear.displacement_at(points)
        assert abs(nonlinear.reaction_force_n / linear.reaction_force_n - 1) < force_tol
        assert np.abs(u_n - u_l).max() / np.abs(u_l).max() < u_tol


def test_turned_probe_frame_response_matches_the_aligned_one():
    # in the probe's own frame the turned probe sees nearly the same block (12 mm square,
    # 6 x 2 mm face, 2 mm edges, 0.3 mm): the same force and zone displacement as the
    # aligned probe within what the block's corners change. Measured: +0.43 % in force,
    # 2.9 um (of 0.30 mm) at the worst of 40 zone points, min det F 0.8856 against 0.8870
    # (the linear model at 0.2 mm: 0.21 %, 1.4 um, tests/test_probe_poses.py)
    d0 = fem.solve(neo_hookean(BASE), depths=DEPTH_MM, comm=COMM)
    turned = neo_hookean(_turn(30))
    d30 = fem.solve(turned, depths=DEPTH_MM, comm=COMM)
    assert d30.reaction_force_n == pytest.approx(d0.reaction_force_n, rel=1e-2)
    straight = neo_hookean(BASE)
    local, p0 = _zone_points(straight)
    u0 = d0.displacement_at(p0) @ straight.zone.rotation  # probe-frame components
    u30 = d30.displacement_at(turned.zone.probe_to_world(local)) @ turned.zone.rotation
    np.testing.assert_allclose(u30, u0, atol=6e-3)
    assert d30.min_jacobian == pytest.approx(d0.min_jacobian, abs=0.01)
