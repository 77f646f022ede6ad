"""Issue 17: mechanics from labels -- a sphere given as a label volume against the Sphere object."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from phantoms import SceneWarning, parse_scene
from phantoms.phantom import CELL_SUBSAMPLES, Background, GeomObject, Phantom
from phantoms.volume.voxels import LabelMaterial, LabelVolume, VoxelArray

from .volume_files import sphere_labels

CENTRE, RADIUS = (12.5, 19.0, 12.5), 3.0  # a stiff ball 3 mm under the probe


def ball_scene(geom):
    """25 mm block (50 kPa, nu 0.49), 12 x 1 mm probe pushed 2.5 mm, default FEM preset,
    linear model (docs/bench-volumes.md's figures are the linear model's)."""
    return {
        "Grid": {"Dimension": {"x": 25, "y": 25, "z": 25}, "CellDim": 1, "SamplesPerCell": 27,
                 "WeightingObject": {"Type": "Phantom", "GeomObj": [geom],
                                     "Background": {"Value": 1, "E": 50, "nu": 0.49}}},
        "AcquisitionZone": {"Dimension": {"Width": 12, "Height": 1, "Depth": 15},
                            "Position": {"x": 12.5, "y": 25, "z": 12.5}},
        "Indentation": 2.5,
        "FEM": {"Footprint": {"Width": 12, "Height": 1},  # the thesis's face, explicitly
                "Model": "linear"},
    }


def test_cell_material_rule_on_two_tetrahedra():
    # label 1 (E 500) fills x < 1 mm of a 2 mm volume; tetrahedron A lies in x < 1,
    # tetrahedron B has 3 of its 4 vertices at x = 2: most of it (by volume) is label 0
    lab = np.zeros((4, 1, 1), np.uint8)
    lab[:2] = 1
    vox = VoxelArray(lab, np.diag([0.5, 10.0, 10.0, 1.0]) + np.array(
        [[0, 0, 0, 0.25], [0, 0, 0, 5], [0, 0, 0, 5], [0, 0, 0, 0]]))
    vol = LabelVolume(vox, (LabelMaterial(1, "stiff", 1.0, 500.0, 0.45),), "v",
                      dimension_mm=(2.0, 10.0, 10.0))
    ph = Phantom((vol,), (2.0, 10.0, 10.0), Background(1.0, 50.0, 0.49))
    a = [[0.1, 1, 1], [0.9, 1, 1], [0.1, 9, 1], [0.1, 1, 9]]
    b = [[0.5, 1, 1], [1.9, 1, 1], [1.9, 9, 1], [1.9, 1, 9]]
    e, nu = ph.cell_materials(np.array([a, b], float))
    # A: every sub-sample in label 1; B: x < 1 holds ((1 - 0.5) / 1.4)^3 = 4.6 % of B's
    # volume, so label 0 (the Background) covers most of it
    np.testing.assert_allclose(e, [500.0, 50.0])
    np.testing.assert_allclose(nu, [0.45, 0.49])
    assert CELL_SUBSAMPLES == 21


def test_without_volumes_cells_take_the_midpoint_value():
    # the primitives' historical rule, bit-identical: E at the vertex mean
    cube = GeomObject("Cube", (1.0, 1.0, 1.0), 1.0, 1.0, 200.0, 0.3, "c")
    ph = Phantom((cube,), (2.0, 2.0, 2.0), Background())
    rng = np.random.default_rng(3)
    v = rng.uniform(0, 2, (50, 4, 3))
    e, nu = ph.cell_materials(v)
    np.testing.assert_array_equal(e, ph.youngs_modulus_kpa(v.mean(axis=1)))
    np.testing.assert_array_equal(nu, ph.poisson_ratio(v.mean(axis=1)))


@pytest.mark.slow
def test_sphere_as_labels_matches_the_sphere_object(tmp_path):
    import fem

    sphere = {"Type": "Sphere", "Name": "ball", "Position": dict(zip("xyz", CENTRE, strict=True)),
              "Size": RADIUS, "Value": 10, "E": 500, "nu": 0.49}
    h = 0.5  # voxel size, mm: 50^3 voxels
    np.save(tmp_path / "ball.npy", sphere_labels((50, 50, 50), CENTRE, RADIUS, (h, h, h)))
    volume = {"Type": "Volume", "Name": "ball", "File": str(tmp_path / "ball.npy"),
              "Spacing": {"x": h, "y": h, "z": h},
              "Labels": {"1": {"Name": "ball", "Value": 10, "E": 500, "nu": 0.49}}}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SceneWarning)
        ref_scene, lab_scene = parse_scene(ball_scene(sphere)), parse_scene(ball_scene(volume))
    lat, dep = np.meshgrid(np.linspace(-6, 6, 25), np.linspace(0.2, 15, 30))
    pts = ref_scene.zone.probe_to_world(np.stack([lat.ravel(), 0 * lat.ravel(), dep.ravel()], 1))
    ref, lab = fem.solve(ref_scene), fem.solve(lab_scene)
    # issue 17's target: same force within 2 %, same zone displacements within 30 um
    # (measured 2026-12-14: +0.12 %, 6.5 um; docs/bench-volumes.md has the voxel sweep)
    assert lab.reaction_force_n == pytest.approx(ref.reaction_force_n, rel=0.02)
    du = np.linalg.norm(lab.displacement_at(pts) - ref.displacement_at(pts), axis=1)
    assert du.max() <= 0.030
    assert du.max() > 0  # the two models are different (the rule is exercised)


def test_label_smaller_than_the_mesh_warns(tmp_path):
    from fem import presets
    from fem.mesh.probe import Probe
    from fem.mesh.volume import Volume

    lab = np.zeros((50, 50, 50), np.uint8)
    lab[10, 5, 10] = 1  # one 0.1 mm voxel near the bottom corner: below h_min, unresolvable
    np.save(tmp_path / "speck.npy", lab)
    volume = {"Type": "Volume", "Name": "vol", "File": str(tmp_path / "speck.npy"),
              "Spacing": {"x": 0.1, "y": 0.1, "z": 0.1},
              "Labels": {"1": {"Name": "speck", "Value": 10, "E": 500, "nu": 0.49}}}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SceneWarning)
        scene = parse_scene(ball_scene(volume))
    r = presets.resolve(scene.fem)
    probe = Probe.from_zone(scene.zone, scene.grid, r.footprint_mm)
    with pytest.warns(SceneWarning, match=r"vol: label 1 \(speck, box \[0.1, 0.1, 0.1\] mm\) is "
                      "not resolved by the mesh"):
        Volume(scene.grid, scene.phantom, probe, r.sizes)
