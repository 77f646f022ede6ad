"""Scene parsing: the thesis's scenes, the overlap rule, and malformed scenes.

Expected values come from the thesis (Tables 4.1 and 4.9, section 4.1.1) and from
SCUS's documented conventions (../shared/reference/scus.md).
"""

import copy
import json
import re
import subprocess
import sys
import warnings

import numpy as np
import pytest

from phantoms import SceneError, SceneWarning, load_scene, parse_scene
from phantoms.summary import expected_scatterers
from phantoms.zone import zone_intersects_boxes

from .conftest import EXAMPLES, ROOT


def test_breast_layers_as_in_thesis_table_4_9():
    scene = load_scene(EXAMPLES / "breast_tumour.json")
    pts = np.array([[12.5, 24.5, 12.5], [12.5, 23.5, 12.5], [12.5, 12.5, 12.5], [3, 5, 3]])
    # skin 1 mm over fat 1 mm over soft tissue; tumour at the centre (Table 4.9)
    np.testing.assert_array_equal(scene.phantom.weight(pts), [100, 5, 3, 20])
    np.testing.assert_array_equal(scene.phantom.youngs_modulus_kpa(pts), [200, 1.5, 40, 10])


def test_inclusion_wins_over_enclosing_cube_table_4_1():
    scene = load_scene(EXAMPLES / "thesis_inclusion.json")
    pts = np.array([[12.5, 12.5, 12.5], [12.5, 14.4, 12.5], [12.5, 14.6, 12.5]])
    # 4 mm cube (Value 10, 500 kPa) inside the 25 mm cube (Value 1, 50 kPa)
    np.testing.assert_array_equal(scene.phantom.weight(pts), [10, 10, 1])
    np.testing.assert_array_equal(scene.phantom.youngs_modulus_kpa(pts), [500, 500, 50])


def test_thesis_zone_pose_and_expected_count():
    scene = load_scene(EXAMPLES / "thesis_homogeneous.json")
    z = scene.zone
    # SCUS: Angle -90 about z makes the depth axis world -y (scus.md)
    np.testing.assert_allclose(z.depth_direction, [0, -1, 0], atol=1e-15)
    np.testing.assert_allclose(z.lateral_direction, [0, 0, 1], atol=1e-15)
    # 12 x 1 x 15 mm^3 at 27 per mm^3 = 4860; the thesis's Table 4.7 reports 4858
    assert expected_scatterers(scene) == pytest.approx(4860, rel=1e-9)


def test_probe_frame_round_trip():
    z = load_scene(EXAMPLES / "thesis_homogeneous.json").zone
    rng = np.random.default_rng(1)
    pts = rng.uniform(0, 25, (100, 3))
    np.testing.assert_allclose(z.probe_to_world(z.world_to_probe(pts)), pts, atol=1e-12)
    # the probe-face centre is (0, 0, 0) in the probe frame, 15 mm down is depth 15
    np.testing.assert_allclose(z.world_to_probe([[12.5, 10, 12.5]]), [[0, 0, 15]], atol=1e-12)


def test_zone_box_intersection_matches_dense_sampling():
    rng = np.random.default_rng(3)
    z = load_scene(EXAMPLES / "thesis_homogeneous.json").zone
    from dataclasses import replace

    z = replace(z, angle_deg=-70.0, axis=(0.3, 0.2, 1.0))
    lo = rng.uniform(0, 24, (400, 3))
    hi = lo + 1.0
    exact = zone_intersects_boxes(z, lo, hi)
    # dense lattice of points in each box: any inside the zone implies intersection
    t = np.linspace(0, 1, 9)
    grid = np.stack(np.meshgrid(t, t, t, indexing="ij"), -1).reshape(-1, 3)
    sampled = np.array([z.contains(a + grid).any() for a in lo])
    assert np.all(exact[sampled])  # never a false negative
    # lattice misses only thin slivers: at most a few percent disagree
    assert np.mean(exact != sampled) < 0.05


BAD_CASES = [
    # (mutation, expected substrings)
    (
        lambda d: d.__setitem__("Acquisition Zone", d.pop("AcquisitionZone")),
        ["AcquisitionZone", "found 'Acquisition Zone'"],
    ),
    (lambda d: d["Grid"].__setitem__("Sampler", "DT"), ["Grid.Sampler", "DT", "dart"]),
    (lambda d: d["Grid"].__setitem__("CellDim", 0), ["Grid.CellDim", "> 0"]),
    (lambda d: d["Grid"].__setitem__("CellDim", -1), ["Grid.CellDim", "> 0"]),
    (lambda d: d["Grid"].__setitem__("CellDim", 0.7), ["Grid.CellDim", "does not divide"]),
    (lambda d: d["Grid"].__setitem__("CellDim", "one"), ["Grid.CellDim", "must be a number"]),
    (lambda d: d["Grid"].__setitem__("SamplesPerCell", 0), ["Grid.SamplesPerCell", ">= 1"]),
    (lambda d: d["Grid"].__setitem__("SamplesPerCell", 2.5), ["SamplesPerCell", "whole number"]),
    (lambda d: d["Grid"]["Dimension"].__setitem__("y", -25), ["Grid.Dimension.y", "> 0"]),
    (lambda d: d["Grid"]["Dimension"].pop("z"), ["Grid.Dimension.z", "missing"]),
    (lambda d: d["Grid"].pop("Dimension"), ["Grid.Dimension", "missing"]),
    (
        lambda d: d["Grid"]["WeightingObject"]["GeomObj"][0].__setitem__("nu", 0.5),
        ["GeomObj[0].nu", "TH"],
    ),
    (
        lambda d: d["Grid"]["WeightingObject"]["GeomObj"][0].__setitem__("nu", 0.7),
        ["GeomObj[0].nu", "(-1, 0.5)"],
    ),
    (
        lambda d: d["Grid"]["WeightingObject"]["GeomObj"][1].__setitem__("E", 0),
        ["GeomObj[1].E", "> 0 kPa"],
    ),
    (
        lambda d: d["Grid"]["WeightingObject"]["GeomObj"][2].__setitem__("Size", 0),
        ["GeomObj[2].Size", "> 0"],
    ),
    (
        lambda d: d["Grid"]["WeightingObject"]["GeomObj"][3].__setitem__("Type", "Ball"),
        ["GeomObj[3].Type", "Sphere"],
    ),
    (
        lambda d: d["Grid"]["WeightingObject"].__setitem__("GeomObj", []),
        ["WeightingObject.GeomObj", "is empty", "Background"],
    ),
    (
        lambda d: d["AcquisitionZone"]["Position"].__setitem__("y", 80),
        ["AcquisitionZone", "misses the grid"],
    ),
    (
        lambda d: d["AcquisitionZone"]["Dimension"].__setitem__("Depth", 0),
        ["AcquisitionZone.Dimension.Depth", "> 0"],
    ),
    (
        lambda d: d["AcquisitionZone"]["Rotation"].__setitem__("Axis", {"x": 0, "y": 0, "z": 0}),
        ["Rotation.Axis", "zero vector"],
    ),
    (lambda d: d.__setitem__("Force", 1.0), ["Force", "not both"]),
    (lambda d: d.__setitem__("Indentation", -1), ["Indentation", ">= 0"]),
    (lambda d: d.__setitem__("Indentation", 30), ["Indentation", "not smaller than the block"]),
    (
        lambda d: d.__setitem__("Imaging", {"CentreFrequency": 0}),
        ["Imaging.CentreFrequency", "> 0"],
    ),
    (lambda d: d.__setitem__("Imaging", {"Bandwidth": 2.5}), ["Imaging.Bandwidth", "(0, 2)"]),
    (lambda d: d.__setitem__("Imaging", {"DynamicRange": -3}), ["Imaging.DynamicRange", "> 0"]),
    (
        lambda d: d.__setitem__("Imaging", {"Pixels": {"Lateral": 0}}),
        ["Imaging.Pixels.Lateral", ">= 1"],
    ),
    (lambda d: d.__setitem__("FEM", {"Element": "P3"}), ["FEM.Element", "P1"]),
    (  # SCUS's Dicom weighting needs its slice files (issue 17)
        lambda d: d["Grid"]["WeightingObject"].__setitem__("Type", "Dicom"),
        ["Grid.WeightingObject.Files", "missing required key"],
    ),
    (lambda d: d.__setitem__("Grid", [1, 2]), ["Grid", "JSON object"]),
    (lambda d: d["Grid"].__setitem__("UseRot", "yes"), ["Grid.UseRot", "true or false"]),
]


@pytest.mark.parametrize("mutate, expected", BAD_CASES)
def test_malformed_scene_message(breast_dict, mutate, expected):
    data = copy.deepcopy(breast_dict)  # the breast scene has Indentation 2.5 mm
    mutate(data)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SceneWarning)
        with pytest.raises(SceneError) as info:
            parse_scene(data, source="scene.json")
    message = str(info.value)
    assert message.startswith("scene.json: ")
    for part in expected:
        assert part in message, message


def test_unknown_key_is_a_warning_with_suggestion_when_lenient(breast_dict):
    # typos of known keys are errors (issue 12, tests/test_first_hour.py); "Lenient"
    # turns them back into warnings
    breast_dict["Grid"]["Samplr"] = "dart"
    breast_dict["Indentaton"] = 3
    breast_dict["Lenient"] = True
    with pytest.warns(SceneWarning) as record:
        parse_scene(breast_dict, source="s.json")
    text = " | ".join(str(w.message) for w in record)
    assert "Grid.Samplr: unknown key" in text and "'Sampler'" in text
    assert "Indentaton" in text and "'Indentation'" in text


def test_object_outside_block_is_ignored_with_warning(breast_dict):
    breast_dict["Grid"]["WeightingObject"]["GeomObj"].append(
        {"Type": "Sphere", "Position": {"x": 60, "y": 60, "z": 60}, "Size": 2, "Value": 3}
    )
    with pytest.warns(SceneWarning, match="outside the block"):
        scene = parse_scene(breast_dict)
    assert len(scene.phantom.objects) == 4


def test_nu_half_accepted_with_taylor_hood(breast_dict):
    breast_dict["FEM"] = {"Element": "TH"}
    breast_dict["Grid"]["WeightingObject"]["GeomObj"][2]["nu"] = 0.5
    scene = parse_scene(breast_dict)
    assert scene.phantom.poisson_ratio([[12.5, 5, 12.5]])[0] == 0.5


def test_scus_settings_read_unchanged():
    scene = load_scene(EXAMPLES / "scus_sphere.json")
    # SCUS: Sphere weighs 10 inside, 1 outside (scus.md)
    w = scene.phantom.weight([[12.5, 17.5, 12.5], [12.5, 21.0, 12.5]])
    np.testing.assert_array_equal(w, [10, 1])
    assert scene.force_n is None and scene.indentation_mm is None and not scene.deforms


def _cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "sonofem.cli", *args], capture_output=True, text=True, cwd=ROOT
    )


def test_cli_validate_prints_summary():
    out = _cli("validate", str(EXAMPLES / "breast_tumour.json"))
    assert out.returncode == 0, out.stderr
    assert "expected in zone ~4,860" in out.stdout
    assert "tumour" in out.stdout and "E 40 kPa" in out.stdout


def test_cli_bad_scene_exit_2_without_traceback(tmp_path, breast_dict):
    breast_dict["Grid"]["Sampler"] = "DT"
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(breast_dict))
    out = _cli("validate", str(bad))
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    assert "Grid.Sampler" in out.stderr


def test_cli_invalid_json_reports_line_and_column(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{\n  "Grid": {\n    "CellDim": 1,\n  }\n}\n')
    out = _cli("validate", str(bad))
    assert out.returncode == 2
    assert "bad.json" in out.stderr and "Traceback" not in out.stderr
    # the mistake is the trailing comma (line 3, column 17) before the "}" (line 4, column 3):
    # Python 3.11's json points at the "}", 3.13's at the comma; either is where to look
    found = re.search(r"line (\d+), column (\d+)", out.stderr)
    assert found, out.stderr
    assert (3, 17) <= (int(found[1]), int(found[2])) <= (4, 3)
