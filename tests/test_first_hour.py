"""Issue 12, the first hour of a new user: mistakes are errors, the probe's axes are printed.

Each test reproduces one report of the issue. Expected values come from the scene
convention (phantoms/pose.py, README "Axes"): with the default Rotation (-90 degrees
about z) the probe looks along world -y, lateral is world +z, elevation world +x.
"""

import json
import re
import subprocess
import sys
import warnings

import numpy as np
import pytest

from phantoms import SceneError, SceneWarning, parse_scene
from phantoms.pose import POSES, check_push_pose, push_pose
from phantoms.zone import AcquisitionZone

from .conftest import ROOT


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "sonofem.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=ROOT)


def _write(tmp_path, data, name="scene.json"):
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return path


# -- unknown keys -------------------------------------------------------------------------------

def test_misspelt_material_key_is_an_error_naming_E(breast_dict):
    breast_dict["Grid"]["WeightingObject"]["GeomObj"][3]["Youngs"] = 80
    with pytest.raises(SceneError) as info:
        parse_scene(breast_dict, source="s.json")
    message = str(info.value)
    assert message.startswith("s.json: Grid.WeightingObject.GeomObj[3].Youngs: unknown key")
    assert "did you mean 'E'?" in message and '"Lenient": true' in message


def test_lenient_scene_warns_and_keeps_the_background_modulus(breast_dict):
    tumour = breast_dict["Grid"]["WeightingObject"]["GeomObj"][3]
    tumour["Youngs"] = tumour.pop("E")
    breast_dict["Lenient"] = True
    with pytest.warns(SceneWarning, match=r"GeomObj\[3\]\.Youngs: unknown key, ignored"):
        scene = parse_scene(breast_dict)
    # the tumour falls back to the background's 50 kPa (the default Background, README);
    # that silent change of physics is why the default is strict
    assert scene.phantom.youngs_modulus_kpa([[12.5, 12.5, 12.5]])[0] == pytest.approx(50.0)


@pytest.mark.parametrize("section", ["FEM", "Imaging", "Background", "AcquisitionZone"])
def test_unknown_key_in_a_physics_section_is_an_error(breast_dict, section):
    if section == "Background":
        breast_dict["Grid"]["WeightingObject"]["Background"] = {"Value": 1, "Stiff": 3}
    elif section in ("FEM", "Imaging"):
        breast_dict[section] = {"Stiff": 3}
    else:
        breast_dict[section]["Stiff"] = 3
    with pytest.raises(SceneError, match=r"\.?Stiff: unknown key"):
        parse_scene(breast_dict)


def test_top_level_typo_is_an_error_far_key_a_warning(breast_dict):
    breast_dict["Indentaton"] = 3
    with pytest.raises(SceneError, match="Indentaton: unknown key, did you mean 'Indentation'"):
        parse_scene(dict(breast_dict))
    del breast_dict["Indentaton"]
    breast_dict["Author"] = "me"  # not close to any key: metadata, kept as a warning
    with pytest.warns(SceneWarning, match="Author: unknown key, ignored"):
        parse_scene(breast_dict)


def test_cli_lenient_flag(tmp_path, breast_dict):
    breast_dict["Grid"]["WeightingObject"]["GeomObj"][3]["Youngs"] = 80
    scene = _write(tmp_path, breast_dict)
    strict = _cli("validate", scene)
    assert strict.returncode == 2 and "did you mean 'E'?" in strict.stderr
    lenient = _cli("validate", scene, "--lenient")
    assert lenient.returncode == 0, lenient.stderr
    assert "unknown key, ignored" in lenient.stderr


# -- where the probe looks ----------------------------------------------------------------------

def test_validate_prints_world_axes_and_footprint_extent(breast_dict, tmp_path):
    out = _cli("validate", _write(tmp_path, breast_dict))
    assert out.returncode == 0, out.stderr
    # default Rotation -90 about z (README Axes): lateral world +z, elevation world +x
    assert ("depth (push) along world -y, lateral (Width) along world +z, "
            "elevation (Height) along world +x") in out.stdout
    # footprint line: x and z ranges on the top face y = 25 mm
    m = re.search(r"footprint .*: x \[([\d.]+), ([\d.]+)\] mm, z \[([\d.]+), ([\d.]+)\] mm "
                  r"at y = 25 mm", out.stdout)
    assert m, out.stdout
    x0, x1, z0, z1 = map(float, m.groups())
    # centred on (12.5, 12.5); lateral (z) extent wider than elevation (x), both on the face
    assert (x0 + x1) / 2 == pytest.approx(12.5) and (z0 + z1) / 2 == pytest.approx(12.5)
    assert z1 - z0 > x1 - x0 and x0 >= 0 and z1 <= 25


def test_lateral_along_x_pose_worked_example():
    # README worked example: Rotation -120 degrees about (1, -1, 1) turns the probe so that
    # lateral is world +x; a lesion 2 mm lateral and 5 mm deep sits at (x + 2, y - 5, z)
    angle, axis = POSES["x"]
    zone = AcquisitionZone(12, 1, 15, (12.5, 25.0, 12.5), angle, axis)
    assert check_push_pose(zone) == 0
    np.testing.assert_allclose(zone.lateral_direction, [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(zone.world_to_probe([[14.5, 20.0, 12.5]]), [[2, 0, 5]],
                               atol=1e-12)
    default = AcquisitionZone(12, 1, 15, (12.5, 25.0, 12.5))
    # the default pose: the same world point is 2 mm in *elevation*, 0 lateral
    np.testing.assert_allclose(default.world_to_probe([[14.5, 20.0, 12.5]]), [[0, 2, 5]],
                               atol=1e-12)


@pytest.mark.parametrize("angle, axis, wrong", [
    (-80.0, (0, 0, 1), "10 degrees off world -y"),
])
def test_unpushable_pose_names_rotation_and_a_writable_fix(breast_dict, angle, axis, wrong):
    zone = AcquisitionZone(12, 1, 15, (12.5, 25.0, 12.5), angle, axis)
    with pytest.raises(SceneError) as info:
        check_push_pose(zone)
    message = str(info.value)
    assert message.startswith("AcquisitionZone.Rotation: ") and wrong in message, message
    # the fix is scene text: paste the first suggested Rotation and the pose is accepted
    fix = re.search(r'write ("Rotation": \{.*?\}\})', message).group(1)
    breast_dict["AcquisitionZone"]["Rotation"] = json.loads("{" + fix + "}")["Rotation"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert check_push_pose(parse_scene(breast_dict).zone) == 2


def test_turned_pose_is_pushable_as_one_rotation_or_a_list(breast_dict):
    # issue 16: -90 about z then 45 about y (as one axis-angle, scipy Rotation.as_rotvec):
    # depth -y, lateral (0.707, 0, 0.707): the footprint is turned 45 degrees from world z
    zone = AcquisitionZone(12, 1, 15, (12.5, 25.0, 12.5), 98.42105811814942,
                           (-0.35740674, 0.35740674, -0.86285621))
    pose = push_pose(zone)
    assert (pose.lateral_axis, pose.turn_deg, pose.tilt_deg) == (2, pytest.approx(45.0, abs=1e-6),
                                                                 0.0)
    breast_dict["AcquisitionZone"]["Rotation"] = [
        {"Angle": -90, "Axis": {"x": 0, "y": 0, "z": 1}},
        {"Angle": 45, "Axis": {"x": 0, "y": 1, "z": 0}}]
    listed = parse_scene(breast_dict).zone
    # the same rotation matrix to the 8 digits of the rotvec above
    np.testing.assert_allclose(listed.rotation, zone.rotation, atol=1e-7)


# -- fail before the expensive work -------------------------------------------------------------

def _thesis(**edits):
    data = json.loads((ROOT / "examples" / "thesis_homogeneous.json").read_text())
    data.setdefault("FEM", {})["Preset"] = "fast"
    data["FEM"]["Model"] = "linear"  # the numbers checked here are the linear model's
    for key, value in edits.items():
        node = data
        *path, last = key.split("__")
        for p in path:
            node = node[p]
        if value is None:
            del node[last]
        else:
            node[last] = value
    return data


@pytest.mark.parametrize("edits, message", [
    ({"AcquisitionZone__Rotation__Angle": -50}, "AcquisitionZone.Rotation: "),  # 40 deg tilt
    ({"AcquisitionZone__Position__z": 3}, "AcquisitionZone.Position: the probe footprint spans"),
    ({"AcquisitionZone__Dimension__Width": 30, "FEM__Footprint": None},
     "AcquisitionZone.Dimension: the probe footprint spans z = [-2.5, 27.5] mm"),
], ids=["pose", "footprint-off-face", "zone-wider-than-block"])
def test_validate_and_run_refuse_before_the_solve(tmp_path, edits, message):
    scene = _write(tmp_path, _thesis(**edits))
    validate = _cli("validate", scene)
    assert validate.returncode == 2 and message in validate.stderr, validate.stderr
    run = _cli("run", scene, "-o", tmp_path / "out")
    assert run.returncode == 2 and message in run.stderr, run.stderr
    # refused before any FEM stage: the first progress line is never printed
    assert "solving the deformation" not in run.stderr
    assert not (tmp_path / "out").exists()


def test_impossible_outdir_refused_up_front_with_a_true_message(tmp_path):
    scene = _write(tmp_path, _thesis())
    run = _cli("run", scene, "-o", "/proc/x")
    assert run.returncode == 2
    # /proc exists and root may write there, yet mkdir fails (ENOENT): say so, not "not found"
    assert "cannot create -o /proc/x: /proc refuses new folders" in run.stderr, run.stderr
    assert "solving the deformation" not in run.stderr
    (tmp_path / "file").write_text("x")
    run = _cli("sweep", scene, "--depths", "1", "-o", tmp_path / "file" / "out")
    assert run.returncode == 2 and "is a file" in run.stderr, run.stderr


def test_size_guard_estimates_and_refuses_above_the_limit(tmp_path):
    from phantoms import preflight

    scene = parse_scene(_thesis(Grid__SamplesPerCell=100_000))
    size = preflight.estimate(scene)
    # 12 x 1 x 15 mm zone x 100000 per 1 mm^3 cell = 18,000,000 (analytic)
    assert size.scatterers_per_frame == pytest.approx(18e6, rel=1e-9)
    assert size.memory_bytes == pytest.approx(18e6 * preflight.BYTES_PER_SCATTERER, rel=1e-9)
    with pytest.raises(SceneError, match="above the limit of 10,000,000 .*--allow-large"):
        preflight.check(scene)
    preflight.check(scene, allow_large=True)  # opted in: no error
    path = _write(tmp_path, _thesis(Grid__SamplesPerCell=100_000))
    run = _cli("run", path, "-o", tmp_path / "out")
    assert run.returncode == 2 and "Grid.SamplesPerCell" in run.stderr, run.stderr
    assert "solving the deformation" not in run.stderr
    ok = _cli("validate", path, "--allow-large")
    assert ok.returncode == 0 and "~18,000,000 scatterers per frame" in ok.stdout


@pytest.mark.parametrize("dims, cell", [((40, 30, 40), 0.7), ((25, 25, 25), 0.3),
                                        ((13, 25, 25), 0.4)])
def test_celldim_suggestions_are_accepted(dims, cell):
    data = _thesis(Grid__CellDim=cell,
                   Grid__Dimension={"x": dims[0], "y": dims[1], "z": dims[2]})
    data["AcquisitionZone"]["Position"] = {"x": dims[0] / 2, "y": dims[1], "z": dims[2] / 2}
    data["Grid"]["WeightingObject"]["GeomObj"] = data["Grid"]["WeightingObject"]["GeomObj"][:1]
    with pytest.raises(SceneError) as info:
        parse_scene(data)
    text = re.search(r"divides every dimension: (.*) mm$", str(info.value)).group(1)
    values = [float(v) for v in re.split(r", | or ", text)]
    assert len(values) >= 2
    for v in values:  # every suggestion, as printed, is accepted (the 0.7018 was not)
        data["Grid"]["CellDim"] = v
        assert parse_scene(data).grid.cell_dim_mm == v


def test_celldim_within_relative_1e9_of_a_divisor_is_accepted():
    from phantoms import celldim

    # 30 / (2/3) = 45 cells exactly; 1e-9 relative is the documented tolerance
    assert celldim.divides(30, 2 / 3 * (1 + 0.9e-9))
    assert not celldim.divides(30, 2 / 3 * (1 + 2e-9))
    assert celldim.divides(30, 0.666666666667)


def test_sweep_reports_progress_per_frame(breast_dict):
    from sonofem import pipeline

    messages = []
    scene = parse_scene(breast_dict)
    frames = pipeline.sweep(scene, [0, 1, 2], deform=False, progress=messages.append)
    assert len(frames) == 3
    assert [m.split(":")[0] for m in messages] == ["frame 1/3", "frame 2/3", "frame 3/3"]


# -- sonofem bench: memory first, true solver errors, meaningful columns ------------------------

def test_bench_dof_and_memory_estimates_match_measurements():
    from phantoms import load_scene
    from sonofem import bench

    scene = load_scene(ROOT / "examples" / "thesis_homogeneous.json")
    # dofs measured by the solves (docs/bench-tradeoff.md, quarter model): exact counts
    assert bench.estimated_dofs(scene, bench.Config("balanced", "P2")) == 27_531
    assert bench.estimated_dofs(scene, bench.Config("balanced", "TH")) == 28_851
    dofs = bench.estimated_dofs(scene, bench.Config("accurate", "P2"))
    assert dofs == 148_995
    # accurate P2: 2.3 GB peak RSS measured (docs/bench-fem.md) minus ~150 MB of imports
    assert bench.estimated_memory_mb(dofs) == pytest.approx(2300 - 150, rel=0.10)


def test_bench_reference_coarsened_or_refused_by_memory():
    from phantoms import load_scene
    from sonofem import bench

    scene = load_scene(ROOT / "examples" / "thesis_homogeneous.json")
    configs = bench.configurations()
    ref = bench.reference_config()
    need = bench.estimated_memory_mb(bench.estimated_dofs(scene, ref))  # ~6.6 GB (x0.5)
    chosen, kept, notes = bench.plan_memory(scene, configs, ref, available_mb=2 * need)
    assert chosen == ref and len(kept) == len(configs) and not notes
    # 6 GB available (4.2 GB budget): x0.5 (6.5 GB) and x0.625 (4.3 GB) do not fit, x0.75
    # (3.4 GB) does; configurations not coarser than it are dropped, with a note
    chosen, kept, notes = bench.plan_memory(scene, configs, ref, available_mb=6000)
    assert chosen.preset == "accurate" and chosen.resolution == 0.75
    assert "skipped" in notes[0] and len(kept) < len(configs)
    with pytest.raises(SceneError, match=r"no reference fits in memory .*GB available"):
        bench.plan_memory(scene, configs, ref, available_mb=500)


def test_mumps_out_of_memory_is_reported_as_such():
    import dataclasses

    from fem import FemSolverError
    from fem.linear.build import build
    from fem.linear.model import FEM
    from phantoms import load_scene

    scene = load_scene(ROOT / "examples" / "thesis_homogeneous.json")
    scene = dataclasses.replace(scene, fem=dataclasses.replace(scene.fem, preset="fast"))
    model = build(scene)
    # ICNTL(23) = 1 MB of working memory: MUMPS returns INFOG(1) = -19 (user's guide)
    starved = FEM(model.volume, element="P2", petsc_options={"mat_mumps_icntl_23": 1})
    with pytest.raises(FemSolverError) as info:
        starved.solve(1.0)
    message = str(info.value)
    assert "MUMPS ran out of memory" in message and "INFOG(1) = -19" in message
    assert "E > 0" not in message  # not blamed on the materials
    starved.release()
    model.release()


def test_inclusion_column_only_where_meaningful(breast_dict):
    from phantoms import load_scene
    from sonofem import bench

    # thesis inclusion: Value 10 cube 10.5 mm below the probe (thesis Table 4.1): measured
    assert bench.has_bright_inclusion(load_scene(ROOT / "examples" / "thesis_inclusion.json"))
    # the same cube moved out of the 1 mm slice (elevation is world x): nothing to measure
    data = json.loads((ROOT / "examples" / "thesis_inclusion.json").read_text())
    data["Grid"]["WeightingObject"]["GeomObj"][1]["Position"]["x"] = 20
    assert not bench.has_bright_inclusion(parse_scene(data))
    # breast: the brightest object is the skin under the probe face, not an inclusion
    assert not bench.has_bright_inclusion(parse_scene(breast_dict))
    ref = bench.Reference("P2", np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((2, 2)),
                          float("nan"), 1.0, 10, 0.5)
    table = bench.result_table([], ref)
    assert "inclusion" not in table and table.splitlines()[1] == "|" + "---|" * 8


# -- sweep warnings: only swept depths, in order, once each, at the user's line -----------------

def test_sweep_linear_range_warnings_once_per_depth_in_order_at_the_call():
    import fem
    from sonofem import pipeline

    scene = parse_scene(_thesis(Indentation=3.0))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        pipeline.sweep(scene, [1.0, 2.0])
    # 1 and 2 mm are in the linear range (min det 0.56 at 2.5 mm, tests/test_extremes.py):
    # nothing about the scene's own 3 mm, which is not swept
    assert not [w for w in caught if issubclass(w.category, fem.LinearRangeWarning)]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        pipeline.sweep(scene, [0.0, 3.5, 4.0, 4.5])  # the fast mesh: min det < 0.2 from 3.5 mm
    lin = [w for w in caught if issubclass(w.category, fem.LinearRangeWarning)]
    depths = [float(re.search(r"at ([\d.]+) mm depth", str(w.message)).group(1)) for w in lin]
    assert depths == [3.5, 4.0, 4.5]  # once each, in the order swept
    assert {w.filename for w in lin} == {__file__}  # stacklevel: this line, not fem/


# -- small frictions ----------------------------------------------------------------------------

def test_overwrite_flag_and_deprecated_force(tmp_path):
    scene = _write(tmp_path, _thesis())
    out = tmp_path / "out"
    out.mkdir()
    again = _cli("run", scene, "-o", out, "--no-deform", "--quiet")
    assert again.returncode == 2 and "pass --overwrite" in again.stderr
    ok = _cli("run", scene, "-o", out, "--no-deform", "--quiet", "--overwrite")
    assert ok.returncode == 0, ok.stderr
    old = _cli("run", scene, "-o", out, "--no-deform", "--quiet", "--force")
    assert old.returncode == 0 and "--force is deprecated" in old.stderr, old.stderr
    # the collision of the issue: --force 0.5 meant the probe force
    clash = _cli("run", scene, "-o", out, "--force", "0.5")
    assert clash.returncode == 2 and "--forces" in clash.stderr, clash.stderr


def test_sweep_by_force_cli(tmp_path):
    scene = _write(tmp_path, _thesis())
    res = _cli("sweep", scene, "--forces", "0:1:0.5", "-o", tmp_path / "f", "--quiet")
    assert res.returncode == 0, res.stderr
    table = np.loadtxt(tmp_path / "f" / "force_depth.csv", delimiter=",", skiprows=1)
    # the forces asked for come back (linear model: depth = F / k, one solve)
    np.testing.assert_allclose(table[:, 1], [0.0, 0.5, 1.0], atol=1e-5)
    # depth proportional to force; thesis scene: 0.926 N at 2.5 mm (fast P2,
    # docs/bench-fem.md) -> 1 N at about 2.70 mm
    assert table[0, 0] == 0 and table[2, 0] == pytest.approx(2 * table[1, 0], rel=1e-5)
    assert table[2, 0] == pytest.approx(2.5 / 0.926, rel=0.02)


def test_empty_geomobj_with_background_is_a_homogeneous_block(breast_dict):
    import fem

    homogeneous = json.loads((ROOT / "examples" / "thesis_homogeneous.json").read_text())
    homogeneous["FEM"]["Preset"] = "fast"
    homogeneous["FEM"]["Model"] = "linear"  # forces of the linear model
    block = json.loads(json.dumps(homogeneous))
    block["Grid"]["WeightingObject"] = {"Type": "Phantom", "GeomObj": [],
                                        "Background": {"Value": 1, "E": 50, "nu": 0.49}}
    scene = parse_scene(block)
    assert scene.phantom.objects == ()
    # the thesis's "homogeneous" scene is a 50 kPa cube filling the block: the same
    # physics, so the same force up to the fast mesh's discretisation (its cube refines
    # the mesh differently; measured 0.933 vs 0.926 N, 0.8 %; README: fast ~ +5 % vs
    # the converged 0.88 N)
    f_block = fem.solve(scene, depths=2.5).reaction_force_n
    f_cube = fem.solve(parse_scene(homogeneous), depths=2.5).reaction_force_n
    assert f_block == pytest.approx(f_cube, rel=0.015)
    del block["Grid"]["WeightingObject"]["Background"]
    with pytest.raises(SceneError, match="GeomObj: is empty: .*Background"):
        parse_scene(block)


def test_depth_zero_frame_has_force_zero(tmp_path, breast_dict):
    from sonofem import pipeline
    from sonofem.io import frame as frame_io

    scene = parse_scene(breast_dict)
    frame = pipeline.sweep(scene, [0.0], deform=False)[0]
    assert frame.force_n == 0.0  # the same 0 as force_depth.csv (was None)
    import h5py

    path = frame_io.write_frame_h5(frame, tmp_path / "f.h5")
    with h5py.File(path) as h5:
        assert h5.attrs["force_N"] == 0.0


def _white_columns(path) -> float:
    import matplotlib.image as mpimg

    pixels = mpimg.imread(path)  # (H, W) for a grey PNG, (H, W, 3|4) in colour
    white = (pixels > 0.99) if pixels.ndim == 2 else (pixels[..., :3] > 0.99).all(-1)
    return float(white.all(0).mean())


def test_bmode_png_without_blank_canvas_and_montage_colour_bar(tmp_path, breast_dict):
    from sonofem import pipeline
    from sonofem.io import frame as frame_io

    scene = parse_scene(breast_dict)
    frames = pipeline.sweep(scene, [0.0, 1.0], deform=False)
    png = frame_io.write_frame_png(frames[0], tmp_path / "bmode.png")
    # before: 32.5 % of the columns were blank (12 x 15 mm image on a 6.4 x 4.8 in canvas);
    # cropped, only the gaps between the labels, the image and the colour bar are (12 %)
    assert _white_columns(png) < 0.15
    pixels, titles = frame_io.frame_grid_pixels(
        frame_io.montage_rows(frames, positions_mm=[-1.0, 2.0]))
    # 2 panels of 2.8 x 3.5 in and the 0.8 in colour bar strip, at 100 dpi
    assert pixels.shape == (350, 2 * 280 + 80)
    assert "probe -1.00 mm lateral" in titles[0][0] and "probe +2.00 mm lateral" in titles[0][1]
    # one dB colour bar: a column of the strip runs from white (0 dB) down to black
    strip = pixels[:, 2 * 280:].astype(int)
    column = strip[:, np.argmax(np.ptp(strip[40:-40], axis=0))][40:-40]
    bar = column[(column > 0) & (column < 255)]
    assert np.ptp(column) == 255 and np.all(np.diff(bar) <= 0)  # darker downwards


def test_default_footprint_is_a_linear_array_face(breast_dict):
    import fem
    from phantoms.pose import DEFAULT_ELEVATION_MM

    del breast_dict["FEM"]
    scene = parse_scene(breast_dict)
    # zone Width 12 mm x 5 mm element height (MUST L11-5v / L12-3v, phantoms/probes.py)
    assert scene.fem.footprint_mm == (12.0, DEFAULT_ELEVATION_MM) and scene.fem.footprint_default
    # bounded to the top face: a probe 1.5 mm from the x = 0 edge presses x in [0, 3]
    breast_dict["AcquisitionZone"]["Position"]["x"] = 1.5
    assert parse_scene(breast_dict).fem.footprint_mm == (12.0, 3.0)
    # why: the thesis's 12 x 1 mm face at 3 mm crushes the tissue under it (min det 0.28,
    # measured, balanced P2); the 12 x 5 mm face stays linear (0.87)
    data = _thesis(FEM__Footprint=None, FEM__Preset="balanced")
    wide = fem.solve(parse_scene(data), depths=3.0)
    assert wide.min_jacobian > 0.8
    thesis = fem.solve(parse_scene(_thesis(FEM__Preset="balanced")), depths=3.0)
    assert thesis.min_jacobian < 0.35
