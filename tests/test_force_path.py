"""Force sweeps with the neo-Hookean model: one load path through every force (issue 13)."""

import subprocess
import sys

import numpy as np
import pytest
from mpi4py import MPI

import fem
import phantoms as ph
from fem.hyperelastic.force_path import walk_forces
from sonofem import pipeline
from tests.conftest import ROOT
from tests.test_hyperelastic import _small_scene

COMM = MPI.COMM_SELF
pytestmark = pytest.mark.filterwarnings(
    "ignore:Exception ignored in.*libffcx:pytest.PytestUnraisableExceptionWarning"
)
PTS = np.array([[5 + x, 6 - y, 5 + z] for x in (0, 1, 2) for y in (0.2, 1, 2) for z in (0, 0.5)])


def test_force_sweep_equals_single_force_solves(tmp_path):
    # small 10 x 6 x 10 mm scene, sharp patch (no contact set: the solution at a depth does
    # not depend on the steps taken to it). A sweep of 0, 0.05, 0.12 N walks one path; each
    # frame equals the single-force solve (HyperelasticFEM.solve_force) of its force:
    # measured depth 1e-8 relative, displacement 4e-9 mm (both searches stop at 1e-6 force)
    scene = ph.load_scene(_small_scene(tmp_path, EdgeRadius=0, Model="neo-hookean"))
    frames = pipeline.sweep_forces(scene, [0.0, 0.05, 0.12], comm=COMM)
    assert frames[0].depth_mm == 0.0 and frames[0].force_n == 0.0
    for f, frame in zip([0.05, 0.12], frames[1:], strict=True):
        assert abs(frame.force_n / f - 1.0) < 1e-6
        assert frame.deformation.fem_model == "neo-hookean"
        single = fem.solve(scene, forces=f, comm=COMM)
        assert abs(frame.depth_mm / single.depth_mm - 1.0) < 1e-5
        assert np.abs(frame.deformation.displacement_at(PTS)
                      - single.displacement_at(PTS)).max() < 1e-6
    # the neo-Hookean block is softer than the linear one here: 0.12 N takes 0.5965 mm
    # (linear 0.5839 mm, measured), the sweep's frames are not scaled copies
    linear = fem.solve(scene, forces=0.12, comm=COMM, model="linear")
    assert frames[2].depth_mm > 1.01 * linear.depth_mm
    assert frames[2].deformation.newton_iterations > frames[1].deformation.newton_iterations


def test_walk_forces_any_order_and_bad_force(tmp_path):
    # forces in any order, repeated: one walk, results in the order asked (the rounded face,
    # R = 2 mm, with its growing contact set); depth grows with the force
    scene = ph.load_scene(_small_scene(tmp_path, EdgeRadius=2, Model="neo-hookean"))
    hyper = fem.models.build_hyperelastic(scene, 0.3, comm=COMM)
    out = walk_forces(hyper, [0.05, 0.02, 0.05])
    with pytest.raises(ph.SceneError, match="Force"):
        walk_forces(hyper, [0.05, -1.0])
    hyper.release()
    np.testing.assert_allclose([d.reaction_force_n for d in out], [0.05, 0.02, 0.05], rtol=1e-6)
    assert out[0].depth_mm == out[2].depth_mm > out[1].depth_mm > 0


def test_cli_sweep_forces_auto_switches_to_neo_hookean(tmp_path):
    # sonofem sweep --forces with --model auto (a neo-Hookean force sweep stopped with "does
    # not scale" before): the linear solution at the strongest force, 0.12 N, compresses the
    # small scene by 0.110 > 0.07 (fem.models.AUTO_MAX_COMPRESSION), so one neo-Hookean path;
    # force_depth.csv has the forces asked for and the 0.12 N depth of the sweep above
    # (0.5965 mm, measured by test_force_sweep_equals_single_force_solves)
    scene = _small_scene(tmp_path, EdgeRadius=0)
    out = tmp_path / "f"
    res = subprocess.run([sys.executable, "-m", "sonofem.cli", "sweep", str(scene), "--forces",
                          "0:0.12:0.06", "--model", "auto", "-o", str(out)],
                         capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 0, res.stderr
    assert "FEM.Model auto: linear compression 1 - min det(I + grad u) = 0.110" in res.stderr
    table = np.loadtxt(out / "force_depth.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(table[:, 1], [0.0, 0.06, 0.12], rtol=1e-6, atol=1e-12)
    assert table[2, 0] == pytest.approx(0.59651, abs=1e-4)


def test_auto_force_sweep_stays_linear_in_range(tmp_path, capsys):
    # FEM.Model auto decides on the linear solution at the strongest force: 0.01 N
    # compresses the small scene by 0.009 < 0.07 -> linear, depth = F / k (exactly
    # proportional), nothing said on stderr; the switch is in the CLI test above
    scene = ph.load_scene(_small_scene(tmp_path, EdgeRadius=0, Model="auto"))
    soft = fem.solve(scene, forces=[0.005, 0.01], comm=COMM)
    assert [getattr(d, "fem_model", "linear") for d in soft] == ["linear", "linear"]
    assert soft[1].depth_mm == pytest.approx(2.0 * soft[0].depth_mm, rel=1e-12)
    assert 1.0 - soft[1].min_jacobian == pytest.approx(0.009, abs=0.001)
    assert "neo-Hookean" not in capsys.readouterr().err
