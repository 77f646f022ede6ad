"""Issue 16: probe poses under deformation (turned footprints, rotation lists, bad poses)."""

import json
import subprocess
import sys

import numpy as np
import pytest
from mpi4py import MPI

import fem
import phantoms as ph
from fem.mesh.probe import Probe
from fem.mesh.turn import TurnMap
from phantoms.pose import push_pose

from .conftest import ROOT

pytestmark = pytest.mark.filterwarnings(
    # dolfinx 0.5.2's FFCx JIT leaves its cache file open while compiling a new form
    "ignore:Exception ignored in.*libffcx:pytest.PytestUnraisableExceptionWarning"
)
BASE = {"Angle": -90, "Axis": {"x": 0, "y": 0, "z": 1}}


def _turn(deg):
    return [BASE, {"Angle": deg, "Axis": {"x": 0, "y": 1, "z": 0}}]


def block_scene(rotation, dim=(12.0, 6.0, 12.0), footprint=(6.0, 2.0), **fem_keys):
    """A homogeneous square block pressed 0.2 mm by a footprint at its top centre.

    ``FEM.Model`` is ``"linear"`` unless ``fem_keys`` says otherwise (the checks compare
    linear solutions; ``auto`` on a turned probe: tests/test_auto_model.py)."""
    data = {
        "Grid": {"Dimension": dict(zip("xyz", dim, strict=True)), "CellDim": 1,
                 "SamplesPerCell": 1,
                 "WeightingObject": {"Type": "Phantom", "GeomObj": [],
                                     "Background": {"Value": 1, "E": 10, "nu": 0.3}}},
        "AcquisitionZone": {"Dimension": {"Width": footprint[0], "Height": 1, "Depth": 4},
                            "Position": {"x": dim[0] / 2, "y": dim[1], "z": dim[2] / 2},
                            "Rotation": rotation},
        "FEM": {"Preset": "fast", "Footprint": {"Width": footprint[0], "Height": footprint[1]},
                "Model": "linear", **fem_keys},
        "Indentation": 0.2,
    }
    return ph.parse_scene(data)


def _zone_points(scene, n=40, seed=3):
    rng = np.random.default_rng(seed)
    z = scene.zone
    probe = rng.uniform([-z.width_mm / 2, -1.0, 0.1], [z.width_mm / 2, 1.0, z.depth_mm], (n, 3))
    return probe, z.probe_to_world(probe)


def test_probe_turned_90_degrees_is_the_rotated_solution():
    # A square block centred on the probe is mapped onto itself by a 90-degree turn about y;
    # the lateral-along-x mesh is the lateral-along-z one turned (the Kuhn split is invariant
    # under axis permutations and mirrored about the probe's planes), so the solution must be
    # the turned one to roundoff: force equal, u(R p) = R u(p) (expected: 1e-8 mm).
    straight, turned = block_scene(BASE), block_scene(_turn(90))
    assert push_pose(turned.zone).lateral_axis == 0
    d0, d90 = fem.solve(straight, comm=MPI.COMM_SELF), fem.solve(turned, comm=MPI.COMM_SELF)
    assert d90.reaction_force_n == pytest.approx(d0.reaction_force_n, rel=1e-8)
    local, p0 = _zone_points(straight)
    p90 = turned.zone.probe_to_world(local)  # the same probe-frame points
    rot = ph.rotation_matrix(90.0, (0, 1, 0))
    np.testing.assert_allclose(d90.displacement_at(p90), d0.displacement_at(p0) @ rot.T,
                               atol=1e-8)


def test_probe_turned_30_degrees_keeps_the_probe_frame_response():
    # The block is 2x the footprint's diagonal: the turned probe sees nearly the same block,
    # so in the probe frame its response must match the straight probe's within what the
    # block's corners change (measured 0.21 % in force, 1.4 um of 0.2 mm at the worst of 40
    # zone points);
    # the turned core is meshed exactly as the straight one (fem.mesh.turn).
    straight, turned = block_scene(BASE, Symmetry=False), block_scene(_turn(30),
                                                                      Symmetry=False)
    assert push_pose(turned.zone).turn_deg == pytest.approx(30.0)
    d0, d30 = fem.solve(straight, comm=MPI.COMM_SELF), fem.solve(turned, comm=MPI.COMM_SELF)
    assert d30.reaction_force_n == pytest.approx(d0.reaction_force_n, rel=5e-3)
    local, p0 = _zone_points(straight)
    u0 = d0.displacement_at(p0) @ straight.zone.rotation  # probe-frame components
    u30 = d30.displacement_at(turned.zone.probe_to_world(local)) @ turned.zone.rotation
    np.testing.assert_allclose(u30, u0, atol=2e-3)
    assert d30.min_jacobian == pytest.approx(d0.min_jacobian, abs=0.01)


def test_turn_map_is_inverted_exactly_and_its_jacobian_matches_finite_differences():
    probe = Probe((10.0, 8.0, 10.0), 6.0, 2.0, 2, 30.0)
    tmap = TurnMap.for_probe(probe, (20.0, 8.0, 20.0))
    rng = np.random.default_rng(0)
    ref = rng.uniform([0, 0, 0], [20, 8, 20], (500, 3))
    np.testing.assert_allclose(tmap.to_reference(tmap.to_world(ref)), ref, atol=1e-12)
    # the core turns rigidly by 30 degrees; outside r_out nothing moves
    core = np.array([[11.0, 8.0, 10.0]])
    np.testing.assert_allclose(tmap.to_world(core) - [10, 0, 10],
                               [[np.cos(np.pi / 6), 8.0, -np.sin(np.pi / 6)]], atol=1e-12)
    np.testing.assert_allclose(tmap.to_world([[0.0, 3.0, 0.5]]), [[0.0, 3.0, 0.5]], atol=0)
    # dX/dx against central differences of to_reference (expected: O(h^2) = 1e-8)
    world = tmap.to_world(ref)
    h, fd = 1e-5, np.empty((len(ref), 3, 3))
    for j in range(3):
        step = np.zeros(3)
        step[j] = h
        fd[:, :, j] = (tmap.to_reference(world + step) - tmap.to_reference(world - step)) / (2 * h)
    np.testing.assert_allclose(tmap.inverse_jacobian(ref), fd, atol=1e-7)


def test_rotation_list_is_applied_in_order_about_world_axes():
    # -90 about z, then 30 about y, then 15 about x: R = Rx(15) Ry(30) Rz(-90)
    scene = block_scene([BASE, {"Angle": 30, "Axis": {"x": 0, "y": 1, "z": 0}},
                         {"Angle": 15, "Axis": {"x": 1, "y": 0, "z": 0}}],
                        dim=(20.0, 6.0, 20.0), Patch="contact")
    r = ph.rotation_matrix
    expected = r(15, (1, 0, 0)) @ r(30, (0, 1, 0)) @ r(-90, (0, 0, 1))
    np.testing.assert_allclose(scene.zone.rotation, expected, atol=1e-14)


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "sonofem.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=ROOT)


def _thesis(rotation=None, **fem_keys):
    data = json.loads((ROOT / "examples" / "thesis_homogeneous.json").read_text())
    data.setdefault("FEM", {}).update(Preset="fast", **fem_keys)
    if rotation is not None:
        data["AcquisitionZone"]["Rotation"] = rotation
    return data


def test_validate_prints_the_turned_pose_and_its_axes(tmp_path):
    path = tmp_path / "scene.json"
    path.write_text(json.dumps(_thesis(_turn(30))))
    out = _cli("validate", path)
    assert out.returncode == 0, out.stderr
    # lateral = Ry(30) z = (sin 30, 0, cos 30); elevation = Ry(30) x = (cos 30, 0, -sin 30)
    assert "lateral (Width) along (+0.5000, +0.0000, +0.8660)" in out.stdout, out.stdout
    assert "elevation (Height) along (+0.8660, +0.0000, -0.5000)" in out.stdout
    assert "turned +30 deg about world +y from lateral along world z" in out.stdout


@pytest.mark.parametrize("rotation, fem_keys, message", [
    ([BASE, {"Angle": 10, "Axis": {"x": 0, "y": 0, "z": 0}}], {},
     "AcquisitionZone.Rotation[1].Axis: the rotation axis must not be the zero vector"),
    ([BASE, {"Angle": 31, "Axis": {"x": 1, "y": 0, "z": 0}}], {},
     'AcquisitionZone.Rotation: the FEM pushes the probe straight down (world -y) into the top '
     'face, but this rotation points the depth axis along'),
    ([BASE, {"Angle": 35, "Axis": {"x": 1, "y": 0, "z": 0}}], {"Patch": "contact"},
     "35 degrees off world -y; more than the 30 degrees of tilt"),
    ([BASE, {"Angle": 15, "Axis": {"x": 1, "y": 0, "z": 0}}], {"Model": "neo-hookean"},
     "FEM.Model: FEM.Model 'neo-hookean' presses a level probe only (turned about the surface "
     "normal by any angle, not tilted); this pose is tilted 15 deg"),
    ([], {}, "AcquisitionZone.Rotation: is an empty list"),
], ids=["zero-axis", "tilt-31-prescribed", "tilt-35-contact", "tilt-neo-hookean",
        "empty-list"])
def test_bad_poses_are_refused_by_validate_naming_the_key(tmp_path, rotation, fem_keys, message):
    path = tmp_path / "scene.json"
    path.write_text(json.dumps(_thesis(rotation, **fem_keys)))
    out = _cli("validate", path)
    assert out.returncode == 2 and message in out.stderr, out.stderr
    assert len(out.stderr.strip().splitlines()) == 1, out.stderr


def test_validate_takes_a_turned_neo_hookean_probe(tmp_path):
    # issue 26: the neo-Hookean model presses a turned (level) probe (tests/test_plan.py)
    path = tmp_path / "scene.json"
    path.write_text(json.dumps(_thesis(_turn(30), Model="neo-hookean")))
    out = _cli("validate", path)
    assert out.returncode == 0, out.stderr
    assert "plan       frame, FEM.Model neo-hookean -> neo-hookean" in out.stdout


def test_turned_probe_too_close_to_a_side_is_refused(tmp_path):
    data = _thesis(_turn(30))
    data["AcquisitionZone"]["Position"]["z"] = 8.0  # corners 6.5 mm out, 8 mm from z = 0
    path = tmp_path / "scene.json"
    path.write_text(json.dumps(data))
    out = _cli("validate", path)
    # r_in = 6.5 + 0.5, r_out = 8: the blend ring is 1 mm (allowed); at z = 7.5 it is 0.5 mm
    assert out.returncode == 0, out.stderr
    data["AcquisitionZone"]["Position"]["z"] = 7.5
    path.write_text(json.dumps(data))
    out = _cli("validate", path)
    assert out.returncode == 2 and "AcquisitionZone.Position: a probe turned +30 degrees" in (
        out.stderr), out.stderr


def test_turned_30_degrees_converges_with_the_contact_patch():
    # issue 16: a 30-degree turn converges under refinement (two finest meshes within 1 % in
    # force). With the sharp prescribed face it does not (its edge is singular: measured
    # +3.3 % between Resolution 1.4 and 1.0 on this block; 2.15 % on the thesis scene at
    # 66k / 136k dofs); with the contact patch's rounded face it does (measured +0.86 %
    # here; on the thesis scene 0.03 % in force, 27 um in the zone on the unbanded meshes,
    # `python benchmarks/bench_poses.py --turn 30 --patch contact`, and 0.47 %, 5.1 um on
    # the two finest banded contact meshes, `benchmarks/bench_contact_refinement.py`; both in
    # docs/bench-poses.md). 16 x 8 x 16 mm block,
    # 6 x 2 mm face with 1 mm edges, 0.5 mm, full model
    forces = {}
    for patch in ("contact", "prescribed"):
        for resolution in (1.4, 1.0):
            s = block_scene(_turn(30), dim=(16.0, 8.0, 16.0), footprint=(6.0, 2.0),
                            Patch=patch, EdgeRadius=1.0, Resolution=resolution,
                            Model="linear", Symmetry=False)
            forces[patch, resolution] = fem.solve(s, depths=0.5,
                                                  comm=MPI.COMM_SELF).reaction_force_n
    assert forces["contact", 1.4] == pytest.approx(forces["contact", 1.0], rel=0.01)
    assert abs(forces["prescribed", 1.4] / forces["prescribed", 1.0] - 1) > 0.02
