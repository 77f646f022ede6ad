"""Issue 29: SCUS's own scenes, its regular lattice, its headers and files, side by side.

The SCUS numbers come from tests/data/scus_reference.json, written by running SCUS
(STORM-IRIT/scus at 6334625, built -O3 outside this repository):
    .venv/bin/python benchmarks/scus_reference.py --scus PATH
SCUS's example scenes are rewritten here key by key (docs/scus-scenes.md); no SCUS
file is part of the repository.
"""

from __future__ import annotations

import hashlib
import json
import warnings
from pathlib import Path

import numpy as np
import pytest

import scatterers as sc
import scatterers.scusfloat as scusfloat
from phantoms import AcquisitionZone, SceneError, parse_scene
from phantoms.errors import SceneWarning
from scatterers.textformat import format_row
from sonofem import cli

from .volume_files import write_dicom_series

REF = json.loads((Path(__file__).parent / "data" / "scus_reference.json").read_text())


def zone_of(d: dict) -> AcquisitionZone:
    dim, pos, rot = d["Dimension"], d["Position"], d["Rotation"]
    axis = rot["Axis"]
    return AcquisitionZone(dim["Width"], dim["Height"], dim["Depth"],
                           (pos["x"], pos["y"], pos["z"]), rot["Angle"],
                           (axis["x"], axis["y"], axis["z"]))


# -- the regular lattice --------------------------------------------------------------


def test_regular_lattice_is_scus_lattice_in_the_thesis_zone():
    # SCUS: 6480 scatterers (36 lateral x 4 elevation x 45 depth lattice planes, faces
    # included); every position line (6 significant digits) equal to SCUS's.
    ref = REF["regular_thesis"]
    scene = parse_scene(ref["scene"])
    s = sc.extract(scene.grid, scene.zone)
    rows = sorted(format_row(p) for p in s.positions_mm)
    assert len(rows) == ref["count"] == 6480
    assert rows[:10] == ref["first"] and rows[-10:] == ref["last"]
    assert hashlib.sha256("\n".join(rows).encode()).hexdigest() == ref["positions_sha256"]


# -- headers and files ----------------------------------------------------------------


@pytest.mark.parametrize("libm", [True, False])
def test_header_corners_are_scus_lines(monkeypatch, libm):
    # 14 poses (SCUS's two example poses, 12 random): all 1,120 corner lines as SCUS
    # writes them (single precision); also with sin/cos rounded from double precision.
    if not libm:
        monkeypatch.setattr(scusfloat, "_libm", lambda: None)
    for entry in REF["headers"]:
        mine = [format_row(c) for c in sc.element_box_corners(zone_of(entry["zone"]))]
        assert mine == entry["lines"], entry["name"]


@pytest.mark.parametrize("mode", ["SPACE", "PROJECTED", "RAW"])
def test_scus_files_round_trip_unchanged(tmp_path, mode):
    # A SCUS file (header and first 20 rows) read and written again by sonofem: the same text.
    files = REF["files"]
    scene = parse_scene(files["scene"])
    src = tmp_path / "scus.txt"
    src.write_text("\n".join(files[mode]) + "\n")
    s = sc.read(src, zone=scene.zone)
    assert len(s) == 20
    out = sc.write(tmp_path / "again.txt", s, scene.zone, mode,
                   grid_dimension_mm=scene.grid.dimension_mm)
    assert out.read_text() == src.read_text()


# -- SCUS's example scenes -----------------------------------------------------------


def scus_grid(dim, spc, seed, weighting):
    return {"Dimension": dict(zip("xyz", dim, strict=True)), "UseRot": True, "CellDim": 1.0,
            "SamplesPerCell": spc, "Sampler": "dart", "FixedSeed": seed,
            "WeightingObject": weighting}


def scus_zone(height, pos, angle, axis, kind=None):
    z = {"Dimension": {"Width": 50, "Height": height, "Depth": 60},
         "Position": dict(zip("xyz", pos, strict=True)),
         "Rotation": {"Angle": angle, "Axis": dict(zip("xyz", axis, strict=True))}}
    return z if kind is None else {"Type": kind, **z}


def example_scene(name: str, folder: Path) -> dict:
    """SCUS's settings/settings_<name>.json, key for key (its repository, commit 6334625)."""
    if name == "preview_tiltedCube":
        cube = {"Type": "Cube", "Position": {"x": 50, "y": 50, "z": 50}, "Side": 12.5}
        return {"Grid": scus_grid((100, 100, 100), 8, 19011998, cube),
                "AcquisitionZone": scus_zone(2.01, (20, 50, 50), 30, (2, 0, 1), "Single"),
                "OutFile": {"Mode": "SPACE", "Name": "../tiltedCubeScats_preview.dat"}}
    if name == "simu_sphere":
        sphere = {"Type": "Sphere", "Position": {"x": 50, "y": 50, "z": 50}, "Radius": 5.2}
        return {"Grid": scus_grid((100, 100, 100), 8, 20092013, sphere),
                "AcquisitionZone": scus_zone(1.01, (25, 50, 50), 0, (0, 0, 1)),
                "OutFile": {"Mode": "RAW", "Name": "../sphereScats.dat"}}
    # preview_projectedDICOM: 11 slices listed as tmp/file/path/to/dicom<i>.DCM; here
    # 14 x 14 pixels of 19 mm and 96/11 mm slices, covering the 266 x 96 x 266 mm block
    rng = np.random.default_rng(5)
    slices = list(rng.integers(0, 4000, (11, 14, 14)))
    paths = write_dicom_series(folder / "dicom", slices, (19.0, 19.0), 96 / 11)
    files = []
    for i, p in enumerate(paths):
        rel = Path("tmp/file/path/to") / f"dicom{i}.DCM"
        (folder / rel).parent.mkdir(parents=True, exist_ok=True)
        p.rename(folder / rel)
        files.append(str(rel))
    return {"Grid": scus_grid((266, 96, 266), 32, 19011998, {"Type": "Dicom", "Files": files}),
            "AcquisitionZone": scus_zone(2.01, (20, 50, 50), 30, (2, 0, 1)),
            "OutFile": {"Mode": "PROJECTED", "Name": "../preview_projectedDICOM.dat"}}


@pytest.mark.parametrize("name", ["preview_tiltedCube", "simu_sphere", "preview_projectedDICOM"])
def test_scus_example_scenes_validate_and_write(tmp_path, capsys, name):
    path = tmp_path / f"settings_{name}.json"
    path.write_text(json.dumps(example_scene(name, tmp_path)))
    assert cli.main(["validate", str(path)]) == 0
    assert "scene is valid" in capsys.readouterr().out
    out = tmp_path / "out.dat"
    assert cli.main(["scatterers", str(path), "-o", str(out)]) == 0
    mode = json.loads(path.read_text())["OutFile"]["Mode"]
    assert f"({mode})" in capsys.readouterr().out
    lines = out.read_text().splitlines()
    if mode == "RAW":
        assert len(lines[0].split()) == 4
        return
    dims = json.loads(path.read_text())["Grid"]["Dimension"]
    assert lines[:3] == [mode[0].lower(), f"{dims['x']} {dims['y']} {dims['z']}", "10"]
    if name == "preview_tiltedCube":
        ref = next(h for h in REF["headers"] if h["name"] == "tiltedCube")
        assert lines[3:83] == ref["lines"]
        # the zone lies inside the block: 50 x 2.01 x 60 mm^3 x 8 / mm^3 = 48,240 expected
        # (analytic); the stratified tile leaves only the clipped cells' share to chance:
        # within 0.1 %. SCUS writes 0.17 % fewer (48,160: its 0.7 mm probe lattice
        # misses clipped cells, reference/scus.md; docs/scus-scenes.md).
        assert abs(len(lines) - 83 - 48240) < 0.001 * 48240
        assert REF["counts"]["tiltedCube"] < 48240 * (1 - 0.001)


def test_a_push_still_needs_a_pushable_pose(tmp_path, capsys):
    # The FEM pose limits apply to a push only: SCUS's sphere pose with an Indentation
    # names the rotation (exit 2, one line).
    scene = example_scene("simu_sphere", tmp_path)
    scene["Indentation"] = 1.0
    path = tmp_path / "push.json"
    path.write_text(json.dumps(scene))
    assert cli.main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert "AcquisitionZone.Rotation" in err and "Traceback" not in err


# -- keys SCUS reads differently -------------------------------------------------------


def small_scene(**grid) -> dict:
    g = {"Dimension": {"x": 10, "y": 10, "z": 10}, "CellDim": 1, "SamplesPerCell": 8}
    g.update(grid)
    return {"Grid": g, "AcquisitionZone": scus_zone(1.5, (5, 10, 5), -90, (0, 0, 1))}


@pytest.mark.parametrize(("name", "canonical"), [
    ("Dart", "dart"), ("DART", "dart"), ("Regular", "regular"), ("UNIFORM", "uniform"),
    ("Cascaded", "cascaded"), ("rEgUlAr", "regular")])
def test_sampler_names_in_any_case(name, canonical):
    # SCUS reads "Dart", "DART" and "dart" alike (its sampler factory)
    assert parse_scene(small_scene(Sampler=name)).grid.sampler == canonical


def test_dt_is_still_refused_with_its_hint():
    with pytest.raises(SceneError, match='Grid.Sampler.*"DT" is not a SCUS sampler'):
        parse_scene(small_scene(Sampler="DT"))


def test_non_integer_dimension_is_truncated_with_a_warning(tmp_path):
    # SCUS stores Dimension as unsigned integers: 40.5 is read as 40 (and written "40")
    scene_dict = small_scene()
    scene_dict["Grid"]["Dimension"] = {"x": 40.5, "y": 40, "z": 40}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        scene = parse_scene(scene_dict)
    assert scene.grid.dimension_mm == (40.0, 40.0, 40.0)
    assert any(issubclass(w.category, SceneWarning) and "Grid.Dimension.x = 40.5 mm" in
               str(w.message) and "truncated to 40 mm" in str(w.message) for w in caught)
    s = sc.extract(scene.grid, scene.zone)
    out = sc.write(tmp_path / "s.txt", s, scene.zone, "SPACE",
                   grid_dimension_mm=scene.grid.dimension_mm)
    assert out.read_text().splitlines()[1] == "40 40 40"


def test_dimension_below_one_mm_is_refused():
    scene_dict = small_scene()
    scene_dict["Grid"]["Dimension"]["y"] = 0.5
    with pytest.raises(SceneError, match="Grid.Dimension.*at least 1 mm"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            parse_scene(scene_dict)


def test_zone_type_single_only():
    d = small_scene()
    d["AcquisitionZone"]["Type"] = "single"
    parse_scene(d)
    d["AcquisitionZone"]["Type"] = "Multi"
    with pytest.raises(SceneError, match='AcquisitionZone.Type.*"Single"'):
        parse_scene(d)


# -- the streamed command ------------------------------------------------------------


@pytest.mark.parametrize("mode", ["SPACE", "RAW"])
def test_command_writes_the_rows_of_extract(tmp_path, mode):
    # sonofem scatterers streams chunks (memory of one chunk): the same header and the
    # same rows as extract + write, in chunk order.
    scene_dict = {**REF["files"]["scene"], "OutFile": {"Mode": mode, "Name": "x.txt"}}
    path = tmp_path / "scene.json"
    path.write_text(json.dumps(scene_dict))
    out = tmp_path / "cmd.txt"
    assert cli.main(["scatterers", str(path), "-o", str(out)]) == 0
    scene = parse_scene(scene_dict)
    s = sc.extract(scene.grid, scene.zone, scene.phantom.weight)
    whole = sc.write(tmp_path / "whole.txt", s, scene.zone, mode,
                     grid_dimension_mm=scene.grid.dimension_mm)
    got, want = out.read_text().splitlines(), whole.read_text().splitlines()
    head = 83 if mode == "SPACE" else 0
    assert got[:head] == want[:head] and len(got) == len(want) > head + 1000
    assert sorted(got[head:]) == sorted(want[head:])


def test_command_imports_nothing_heavy(tmp_path):
    # sonofem scatterers starts as lightly as it can (docs/bench-scatterers.md): none of
    # dolfinx, matplotlib, numba (below AUTO_NUMBA_MIN_SCATTERERS), h5py, scipy or the
    # live view's asyncio/multiprocessing is imported on its way to the file.
    import subprocess
    import sys

    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps(REF["files"]["scene"]))
    heavy = ("dolfinx", "matplotlib", "numba", "h5py", "scipy", "ufl", "petsc4py", "mpi4py",
             "asyncio", "multiprocessing", "pymust", "PIL", "pyvista", "phantoms.interrupt",
             "scatterers.deform", "scatterers.analysis")
    code = ("import sys\nfrom sonofem import cli\n"
            f"code = cli.main(['scatterers', {str(scene)!r}, '-o', {str(tmp_path / 'o.txt')!r}])\n"
            f"print(code, [m for m in {heavy!r} if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=Path(__file__).parents[1]).stdout.split("\n")
    assert out[-2] == "0 []", out


def test_console_command_ends_after_the_file_with_its_output(tmp_path):
    # From the console (argv None) the process ends once the file is written, without
    # the interpreter's teardown (os._exit): the status, the stdout line and the warning
    # still arrive through pipes, and the file is the one cli.main(argv) writes.
    import subprocess
    import sys

    scene_dict = json.loads(json.dumps(REF["files"]["scene"]))
    scene_dict["Grid"]["Dimension"]["x"] += 0.5  # a warning on stderr
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps(scene_dict))
    console = tmp_path / "console.txt"
    code = ("import sys\nfrom sonofem.cli import main\n"
            f"sys.argv = ['sonofem', 'scatterers', {str(scene)!r}, '-o', {str(console)!r}]\n"
            "sys.exit(main())")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=Path(__file__).parents[1])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SceneWarning)
        assert cli.main(["scatterers", str(scene), "-o", str(tmp_path / "argv.txt")]) == 0
    count = len((tmp_path / "argv.txt").read_text().splitlines()) - 83
    assert done.returncode == 0, done.stderr
    assert done.stdout == f"{count} scatterers -> {console} (SPACE)\n"
    assert "is not a whole number: truncated" in done.stderr
    assert console.read_bytes() == (tmp_path / "argv.txt").read_bytes()
