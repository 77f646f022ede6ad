"""fem: bad input gives a clear SceneError / warning naming the cause, never a PETSc traceback."""

from dataclasses import replace

import numpy as np
import pytest
from mpi4py import MPI

import fem
import phantoms as ph
from fem import FEM, MeshSizes, Probe, Volume
from tests.test_fem import block, thesis_scene

pytestmark = pytest.mark.filterwarnings(
    # dolfinx 0.5.2's FFCx JIT leaves its cache file open while compiling a new form
    "ignore:Exception ignored in.*libffcx:pytest.PytestUnraisableExceptionWarning"
)
COMM = MPI.COMM_SELF
COARSE = MeshSizes(1.0, 2.0, 1.5)


def test_incompressible_needs_taylor_hood():
    grid, phantom, probe = block(nu=0.5)
    vol = Volume(grid, phantom, probe, COARSE, symmetry=(True, True), comm=COMM)
    with pytest.raises(ph.SceneError, match=r"Background\.nu.*TH"):
        FEM(vol, element="P2")
    FEM(vol, element="TH")  # accepted


def test_nonpositive_modulus_is_refused():
    grid, phantom, probe = block(e_kpa=0.0)
    vol = Volume(grid, phantom, probe, COARSE, symmetry=(True, True), comm=COMM)
    with pytest.raises(ph.SceneError, match=r"Background\.E"):
        FEM(vol)


def test_depth_larger_than_block():
    model = fem.build(thesis_scene(preset="fast"), comm=COMM)
    with pytest.raises(ph.SceneError, match="block height 25"):
        model.solve(30.0)
    with pytest.raises(ph.SceneError, match=">= 0 mm"):
        model.solve(-1.0)
    with pytest.raises(ph.SceneError, match="block height"):
        model.solve_force(1e6)  # needs far more than 25 mm of indentation


def test_footprint_off_the_top_face():
    scene = thesis_scene()
    off = replace(scene.zone, position_mm=(12.5, 25.0, 22.0))  # z spans 16..28 > 25
    with pytest.raises(ph.SceneError, match=r"AcquisitionZone\.Position.*off the top face"):
        Probe.from_zone(off, scene.grid)
    wide = replace(scene, fem=replace(scene.fem, footprint_mm=(30.0, 1.0)))
    with pytest.raises(ph.SceneError, match="off the top face"):
        fem.solve(wide, depths=1.0, comm=COMM)


def test_probe_not_touching_or_tilted():
    scene = thesis_scene()
    above = replace(scene.zone, position_mm=(12.5, 26.0, 12.5))
    with pytest.raises(ph.SceneError, match="does not touch"):
        Probe.from_zone(above, scene.grid)
    tilted = replace(scene.zone, angle_deg=-60.0)
    with pytest.raises(ph.SceneError, match="degrees off world -y"):
        Probe.from_zone(tilted, scene.grid)


def test_small_inclusion_warns_not_resolved():
    tiny = ph.GeomObject("Sphere", (12.5, 5.0, 12.5), 0.2, 1.0, 500.0, 0.49, name="speck")
    scene = thesis_scene(preset="fast")
    scene = replace(scene, phantom=replace(scene.phantom, objects=(*scene.phantom.objects, tiny)))
    probe = Probe.from_zone(scene.zone, scene.grid)
    with pytest.warns(ph.SceneWarning, match="speck.*not resolved"):
        Volume(scene.grid, scene.phantom, probe, fem.presets.fast.sizes, comm=COMM)


def test_singular_system_is_refused():
    # a sliding bottom without both symmetry planes leaves rigid motions: singular
    grid, phantom, probe = block()
    vol = Volume(grid, phantom, probe, COARSE, comm=COMM)
    with pytest.raises(ph.SceneError, match="singular"):
        FEM(vol, bottom="sliding")


def test_iterative_solver_failure_is_a_scene_error():
    grid, phantom, probe = block(nu=0.45, footprint=(2.0, 1.0))
    vol = Volume(grid, phantom, probe, COARSE, symmetry=(True, True), comm=COMM)
    model = FEM(vol, solver="cg-gamg", petsc_options={"ksp_max_it": 1})
    with pytest.raises(fem.FemSolverError, match="did not converge"):
        model.solve(0.1)


def test_iterative_solver_agrees_with_mumps():
    # the same system: CG + GAMG (rtol 1e-10) and MUMPS agree to 1e-8 mm
    grid, phantom, probe = block(nu=0.45, footprint=(2.0, 1.0))
    vol = Volume(grid, phantom, probe, COARSE, symmetry=(True, True), comm=COMM)
    direct = FEM(vol).solve(0.1)
    iterative = FEM(vol, solver="cg-gamg").solve(0.1)
    p = np.random.default_rng(0).uniform(0, 1, (100, 3)) * [4, 2, 6]
    np.testing.assert_allclose(iterative.displacement_at(p), direct.displacement_at(p), atol=1e-8)


def test_bad_settings_and_missing_load():
    scene = thesis_scene()
    with pytest.raises(ph.SceneError, match="FEM.Solver"):
        fem.solve(replace(scene, fem=replace(scene.fem, solver="cg-gamg", element="TH")),
                  comm=COMM)
    with pytest.raises(ph.SceneError, match="no deformation"):
        fem.solve(replace(scene, indentation_mm=None, force_n=None), comm=COMM)
    with pytest.raises(ph.SceneError, match="not both"):
        fem.solve(scene, depths=1.0, forces=1.0, comm=COMM)


def test_p1_at_high_nu_warns_locking():
    grid, phantom, probe = block(nu=0.49)
    vol = Volume(grid, phantom, probe, COARSE, symmetry=(True, True), comm=COMM)
    with pytest.warns(ph.SceneWarning, match="P1 locks"):
        FEM(vol, element="P1")
