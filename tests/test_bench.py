"""sonofem.bench and "model only what a scene requires" (issue 7).

Expected values: the quick benchmark of the thesis inclusion scene (its numbers in
docs/bench-tradeoff.md, command there), identities of the linear model, and the
Rayleigh statistics of fully developed speckle (imaging.metrics).
"""

import contextlib
import dataclasses
import io
import json
import warnings

import numpy as np
import pytest

import fem
import phantoms as ph
from imaging import metrics
from sonofem import bench, cli, pipeline

from .conftest import EXAMPLES

pytestmark = pytest.mark.filterwarnings(
    # dolfinx 0.5.2's FFCx JIT leaves its cache file open while compiling a new form
    "ignore:Exception ignored in.*libffcx:pytest.PytestUnraisableExceptionWarning"
)


def fast(scene):
    return dataclasses.replace(scene, fem=dataclasses.replace(scene.fem, preset="fast"))


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    # `sonofem bench SCENE --quick`: ~15 s (4 solves, each configuration in its own process)
    out = tmp_path_factory.mktemp("bench") / "out"
    # stdout as the user sees it (not print() calls: the form compiler's own prints, on a
    # cold cache, must be kept off stdout by fem.compat.quiet_jit -- issue 11)
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert cli.main(["bench", str(EXAMPLES / "thesis_inclusion.json"), "-o", str(out),
                         "--quick"]) == 0
    results = bench.load_results(out / "results.json")
    return out, printed.getvalue().rstrip("\n"), {r.config.label: r for r in results}


def test_quick_bench_numbers(quick_run):
    # reference: P2 on the fast mesh at half its sizes (35,721 dofs, quarter model).
    # P2 fast: ~15 um RMS / 54 um max of the 2.5 mm push (measured); P1 locks at nu 0.49
    # (docs/bench-fem.md: force +59%, ~300 um); its image decorrelates (NCC 0.59 vs 0.997)
    out, _, rows = quick_run
    p1, p2, cg = rows["P1 fast mumps"], rows["P2 fast mumps"], rows["P2 fast cg-gamg"]
    assert p2.dofs == cg.dofs == 13_923 and p1.dofs == 2_079  # the fast quarter mesh
    assert p2.max_um < 88.0  # fem/presets.py: fast is ~90 um on the thesis scene
    assert p1.max_um > 3 * p2.max_um and p1.force_n > 1.3 * p2.force_n
    assert p2.ncc > 0.99 and p1.ncc < p2.ncc
    # the inclusion's top edge on the image: within one RF sample of the reference's
    assert abs(p2.inclusion_error_mm) < 0.05 and 7.0 < p2.inclusion_mm < 10.5
    # CG-GAMG (rtol 1e-10) solves the same discrete system as MUMPS
    assert cg.rms_um == pytest.approx(p2.rms_um, abs=0.01)
    assert cg.force_n == pytest.approx(p2.force_n, rel=1e-6)
    assert all(r.peak_mb > 100 and r.wall_s > 0 for r in rows.values())  # imports alone ~200 MB


def test_quick_bench_outputs(quick_run):
    out, text, rows = quick_run
    assert (out / "pareto.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert text.startswith((out / "bench.md").read_text().rstrip("\n"))
    assert text.endswith(str(out / "pareto.png"))
    table = [line for line in text.splitlines() if line.startswith(("| P", "| reference"))]
    assert len(table) == len(rows) + 1  # one row per configuration and the reference
    assert "SamplesPerCell" in text and "zone W x D mm" in text


def test_cli_bench_needs_an_indentation(tmp_path, capsys):
    data = json.loads((EXAMPLES / "thesis_homogeneous.json").read_text())
    data.pop("Indentation")
    data["Force"] = 0.5
    scene = tmp_path / "force.json"
    scene.write_text(json.dumps(data))
    assert cli.main(["bench", str(scene), "-o", str(tmp_path / "b"), "--quick"]) == 2
    assert "Indentation: the benchmark needs a scene with an Indentation" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == [scene]  # refused: no output folder, no staging left


def test_cli_bench_keeps_an_existing_folder_unless_overwrite(tmp_path, capsys):
    # as run and sweep (README: an existing OUTDIR is refused unless --overwrite): before,
    # bench wrote its files into any existing folder as it went
    out = tmp_path / "b"
    out.mkdir()
    (out / "mine.txt").write_text("keep")
    scene = str(EXAMPLES / "thesis_homogeneous.json")
    assert cli.main(["bench", scene, "-o", str(out), "--quick"]) == 2
    assert f"-o: {out} exists: choose another -o folder or pass --overwrite" in \
        capsys.readouterr().err
    assert [p.name for p in tmp_path.iterdir()] == ["b"] and (out / "mine.txt").exists()


def test_pareto_front_and_ncc():
    # pure functions: the front keeps what nothing beats on both axes; NCC of a field
    # with itself is 1, of independent Rayleigh speckle ~0 (sd 1 / sqrt(N) = 0.003)
    def result(wall, err):
        return bench.Result(bench.Config("fast", "P2"), 1, wall, 0.0, 0.0, err, err, 1.0,
                            np.nan, np.nan)

    a, b, c, d = result(1, 100), result(2, 10), result(3, 50), result(10, 1)
    same_but_slower = result(4, 9.995)  # within the 1% tolerance of b: round-off
    assert bench.pareto_front([a, b, c, d, same_but_slower]) == [a, b, d]
    rng = np.random.default_rng(0)
    x, y = rng.rayleigh(size=(300, 400)), rng.rayleigh(size=(300, 400))
    assert metrics.ncc(x, x) == pytest.approx(1.0, abs=1e-12)
    assert abs(metrics.ncc(x, y)) < 0.015
    with pytest.raises(ValueError, match="different shapes"):
        metrics.ncc(x, y[:10])


def test_density_study_reaches_rayleigh_speckle():
    # imaging-notes.md: >= ~10 scatterers per resolution cell (243 per 1 mm cell with the
    # default PSF) gives fully developed speckle, SNR 1.913 within 8% (notebook 03); the
    # homogeneous region excludes the bright cube (speckle_region)
    scene = ph.load_scene(EXAMPLES / "thesis_inclusion.json")
    rows = bench.density_study(scene, (1, 243))
    assert rows[1]["snr"] == pytest.approx(metrics.RAYLEIGH_SNR, rel=0.08)
    assert rows[0]["snr"] < 1.0  # 1 per cell: far from developed (measured 0.27)
    sizes = bench.image_size_study(scene, ((6, 7.5), (12, 15), (30, 15)))
    assert [r["pixels"] for r in sizes] == [(60, 75), (120, 150)]  # 30 mm leaves the block
    assert sizes[1]["scatterers"] == pytest.approx(4 * sizes[0]["scatterers"], rel=0.05)



def test_density_study_of_a_zone_without_speckle_region_has_no_snr():
    # issue 25's matrix: a 4 x 4 mm zone over a 3 mm ball leaves no tissue 1 mm from the
    # ball and the face (speckle_region empty): the study reports no SNR ("-") instead of
    # stopping `sonofem bench` after its solves with "envelope needs at least 2 values"
    data = json.loads((EXAMPLES / "thesis_inclusion.json").read_text())
    data["Grid"]["Dimension"] = {"x": 10, "y": 6, "z": 10}
    data["Grid"]["WeightingObject"] = {"Type": "Phantom", "Background": {"Value": 1}, "GeomObj": [
        {"Type": "Sphere", "Position": {"x": 5, "y": 3, "z": 5}, "Size": 1.5, "Value": 5}]}
    data["AcquisitionZone"]["Dimension"] = {"Width": 4, "Height": 1, "Depth": 4}
    data["AcquisitionZone"]["Position"] = {"x": 5, "y": 6, "z": 5}
    scene = ph.parse_scene(data)
    rows = bench.density_study(scene, (4,))
    assert np.isnan(rows[0]["snr"]) and rows[0]["scatterers"] > 0
    assert "| 4 | " in bench.density_table(rows) and " | - | " in bench.density_table(rows)

# -- model only what a scene requires --------------------------------------------------------

def test_no_force_no_depth_never_meshes_or_solves(monkeypatch):
    # a scene with neither Force nor Indentation: no mesh, no solve (issue 7)
    def refuse(*args, **kwargs):
        raise AssertionError("the FEM was called for a scene that asks for no deformation")

    for name in ("solve", "build"):
        monkeypatch.setattr(fem, name, refuse)
    monkeypatch.setattr(fem.Volume, "__init__", refuse)
    scene = dataclasses.replace(ph.load_scene(EXAMPLES / "thesis_inclusion.json"),
                                indentation_mm=None, force_n=None)
    frame = pipeline.simulate(scene)
    assert frame.deformation is None and frame.depth_mm == 0.0 and frame.force_n == 0.0
    reference = pipeline.simulate(scene, deform=False, depth_mm=0.0)
    assert np.array_equal(frame.image.bmode_db, reference.image.bmode_db)
    assert pipeline.sweep(scene, [0.0])[0].deformation is None


def test_objects_outside_the_block_are_ignored_with_a_warning(tmp_path):
    # phantoms.load: an object not touching the block is dropped with a SceneWarning;
    # end to end the frame is bit-identical to the scene without it
    data = json.loads((EXAMPLES / "thesis_inclusion.json").read_text())
    data["FEM"] = {"Preset": "fast"}
    plain = tmp_path / "plain.json"
    plain.write_text(json.dumps(data))
    data["Grid"]["WeightingObject"]["GeomObj"].append({
        "Type": "Sphere", "Name": "far", "Position": {"x": 100, "y": 100, "z": 100},
        "Size": 3, "Value": 50, "E": 5000, "nu": 0.3})
    extra = tmp_path / "extra.json"
    extra.write_text(json.dumps(data))
    with pytest.warns(ph.SceneWarning, match=r"GeomObj\[2\] \(Sphere\) lies outside the block"):
        with_far = ph.load_scene(extra)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        without = ph.load_scene(plain)
    assert len(with_far.phantom.objects) == len(without.phantom.objects) == 2
    a, b = pipeline.simulate(with_far), pipeline.simulate(without)
    assert a.force_n == b.force_n
    assert np.array_equal(a.image.bmode_db, b.image.bmode_db)
