"""End to end: sweeps from one solve, depth 0 equals the reference, CLI outputs.

Expected values: identities of the linear model (a sweep frame equals an
independent solve at that depth; depth 0 is the undeformed reference), and the
output layout documented in issue 6 / README.
"""

import dataclasses
import json
import os
import subprocess
import sys

import h5py
import numpy as np
import pytest

from phantoms import load_scene
from sonofem import pipeline

from .conftest import EXAMPLES, ROOT


@pytest.fixture(scope="module")
def fast_scene():
    scene = load_scene(EXAMPLES / "thesis_homogeneous.json")  # linear-model numbers
    return dataclasses.replace(scene, fem=dataclasses.replace(scene.fem, preset="fast",
                                                              model="linear"))


@pytest.fixture(scope="module")
def sweep_frames(fast_scene):
    return pipeline.sweep(fast_scene, [0.0, 1.0, 2.5])


def test_depth_zero_is_bit_identical_to_no_deform(fast_scene, sweep_frames):
    reference = pipeline.simulate(fast_scene, deform=False, depth_mm=0.0)
    first = sweep_frames[0]
    assert first.depth_mm == 0.0 and first.force_n == 0.0  # = force_depth.csv (issue 12)
    assert np.array_equal(first.image.bmode_db, reference.image.bmode_db)
    assert np.array_equal(first.scatterers.positions_mm, reference.scatterers.positions_mm)


def test_sweep_frame_equals_independent_solve(fast_scene, sweep_frames):
    # linear elasticity: the 2.5 mm frame scaled from one solve equals a 2.5 mm solve
    direct = pipeline.simulate(fast_scene, depth_mm=2.5)
    swept = sweep_frames[2]
    assert swept.force_n == pytest.approx(direct.force_n, rel=1e-9)
    assert len(swept.scatterers) == len(direct.scatterers)
    np.testing.assert_allclose(swept.probe_positions_mm, direct.probe_positions_mm, atol=1e-9)


def test_force_is_linear_in_depth(sweep_frames):
    f1, f25 = sweep_frames[1].force_n, sweep_frames[2].force_n
    assert f25 / f1 == pytest.approx(2.5, rel=1e-9)  # one solve, scaled


def test_deformed_zone_moves_with_the_probe(sweep_frames):
    # frictionless push of 2.5 mm: the probe face goes down by exactly 2.5 mm (thesis step 4)
    moved = np.asarray(sweep_frames[2].zone.position_mm)
    np.testing.assert_allclose(moved, [12.5, 22.5, 12.5], atol=1e-6)


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "sonofem.cli", *args],
                          capture_output=True, text=True, cwd=ROOT)


def test_cli_run_writes_documented_outputs(tmp_path):
    out = tmp_path / "run"
    res = _cli("run", str(EXAMPLES / "thesis_homogeneous.json"), "-o", str(out),
               "--preset", "fast", "--quiet", "--model", "linear")  # auto: tests/test_auto_model.py
    assert res.returncode == 0, res.stderr
    assert res.stderr == ""  # --quiet
    for name in ("bmode.png", "frame.h5", "displacement.xdmf", "displacement.h5"):
        assert (out / name).stat().st_size > 0
    with h5py.File(out / "frame.h5") as h5:
        assert h5["bmode"].shape == (150, 120)  # thesis: 120 lateral x 150 axial pixels
        n = h5["scatterers/positions"].shape[0]
        assert h5["scatterers/amplitudes"].shape == (n,) and n > 4000
        assert h5.attrs["depth_mm"] == pytest.approx(2.5)
        assert h5.attrs["force_N"] > 0
        assert json.loads(h5.attrs["scene"])["grid"]["samples_per_cell"] == 27
    again = _cli("run", str(EXAMPLES / "thesis_homogeneous.json"), "-o", str(out))
    assert again.returncode == 2 and "--overwrite" in again.stderr
    assert "Traceback" not in again.stderr


def test_cli_sweep_outputs(tmp_path):
    out = tmp_path / "sweep"
    res = _cli("sweep", str(EXAMPLES / "thesis_inclusion.json"), "--depths", "0,1.5,3",
               "-o", str(out), "--preset", "fast", "--quiet", "--model", "linear")
    assert res.returncode == 0, res.stderr
    rows = np.loadtxt(out / "force_depth.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(rows[:, 0], [0, 1.5, 3])
    assert rows[0, 1] == 0 and rows[2, 1] / rows[1, 1] == pytest.approx(2.0, rel=1e-6)
    for name in ("montage.png", "sweep.gif", "force_depth.png", "frame_002.h5"):
        assert (out / name).stat().st_size > 0


def test_cli_sweep_along_a_path(tmp_path):
    out = tmp_path / "path"
    env_cache = {"SONOFEM_CACHE_DIR": str(tmp_path / "cache")}
    res = subprocess.run(
        [sys.executable, "-m", "sonofem.cli", "sweep", str(EXAMPLES / "thesis_homogeneous.json"),
         "--path=-2:2:2", "--depths", "2", "-o", str(out), "--preset", "fast", "--quiet",
         "--model", "linear"],  # auto at 2 mm trains fem.reduced (tests/test_reduced.py)
        capture_output=True, text=True, cwd=ROOT, env={**os.environ, **env_cache},
    )
    assert res.returncode == 0, res.stderr
    rows = np.loadtxt(out / "force_path.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(rows[:, 0], [-2, 0, 2], atol=1e-9)
    # the thesis block is symmetric about its centre plane: +-2 mm need the same force
    assert rows[0, 1] == pytest.approx(rows[2, 1], rel=1e-6)
    assert rows[1, 1] > rows[0, 1]  # further from the free side faces: stiffer


def test_cli_path_with_several_depths_is_refused(tmp_path):
    res = _cli("sweep", str(EXAMPLES / "thesis_homogeneous.json"), "--path", "0,1",
               "--depths", "1,2", "-o", str(tmp_path / "x"))
    assert res.returncode == 2 and "--depths" in res.stderr and "Traceback" not in res.stderr
