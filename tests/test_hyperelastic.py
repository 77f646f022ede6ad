"""Neo-Hookean model (issue 13): closed forms, the small-strain limit, the probe face, bad input."""

import json
from dataclasses import replace

import numpy as np
import pytest
from mpi4py import MPI
from scipy.optimize import brentq

import phantoms as ph
from fem import MeshSizes, Volume
from fem.hyperelastic.model import HyperelasticFEM, neo_hookean_energy  # noqa: F401 (public API)
from fem.mesh.probe_face import contact_margin_mm, face_gap_mm, prescribed_depth_mm
from fem.solvers.newton import NewtonFailure, walk
from tests.conftest import EXAMPLES
from tests.test_fem import block, thesis_scene

COMM = MPI.COMM_SELF
pytestmark = pytest.mark.filterwarnings(
    # dolfinx 0.5.2's FFCx JIT leaves its cache file open while compiling a new form
    "ignore:Exception ignored in.*libffcx:pytest.PytestUnraisableExceptionWarning"
)


def uniaxial_closed_form(stretch, e_n_per_mm2, nu):
    """Nominal (1st Piola-Kirchhoff) axial stress and lateral stretch of free uniaxial loading.

    For ``psi = mu/2 (I1 - 3) - mu ln J + lambda/2 (ln J)^2`` and
    ``F = diag(a, stretch, a)``: ``P = mu (F - F^-T) + lambda ln J F^-T``; the free
    lateral faces give ``P_xx = 0``, i.e. ``mu (a^2 - 1) + lambda ln(stretch a^2) = 0``
    (solved for ``a`` with SciPy), then ``P_yy = mu (stretch - 1/stretch) + lambda ln J / stretch``.
    """
    mu = e_n_per_mm2 / (2 * (1 + nu))
    lmbda = e_n_per_mm2 * nu / ((1 + nu) * (1 - 2 * nu))
    a = brentq(lambda a: mu * (a * a - 1) + lmbda * np.log(stretch * a * a), 0.2, 5.0, xtol=1e-15)
    jac = stretch * a * a
    return mu * (stretch - 1 / stretch) + lmbda * np.log(jac) / stretch, a


@pytest.mark.parametrize("nu", [0.3, 0.49])
def test_uniaxial_compression_matches_closed_form(nu):
    # 4 x 2 x 6 mm block, quarter model, sliding bottom, whole top face pushed
    # frictionlessly: homogeneous F = diag(a, 1 - d/H, a); 10, 20, 30 % compression
    grid, phantom, probe = block(e_kpa=10.0, nu=nu)
    vol = Volume(grid, phantom, probe, MeshSizes(0.5, 2.0, 1.5), symmetry=(True, True), comm=COMM)
    model = HyperelasticFEM(vol, bottom="sliding", edge_radius_mm=0.0)
    depths = [0.2, 0.4, 0.6]
    frames = model.solve_path(depths)
    area = 4.0 * 6.0
    for d, frame in zip(depths, frames, strict=True):
        stress, a = uniaxial_closed_form(1 - d / 2.0, 10.0e-3, nu)
        # issue 13: reaction force to 1e-8 relative of the closed form
        assert abs(frame.reaction_force_n / (-stress * area) - 1.0) < 1e-8
        # the free corner moves out by (a - 1) x its distance to the symmetry planes
        corner = frame.displacement_at([[4.0, 2.0, 6.0]])[0]
        np.testing.assert_allclose(corner, [(a - 1) * 2.0, -d, (a - 1) * 3.0], atol=1e-9)
        # det F = a^2 (1 - d/H) everywhere (the closed form's J)
        assert abs(frame.min_jacobian - a * a * (1 - d / 2.0)) < 1e-9
        assert frame.fem_model == "neo-hookean" and frame.newton_iterations > 0
    assert [s.residual <= 1e-8 for s in model.report.steps] == [True] * len(model.report.steps)
    model.release()


def test_small_depth_equals_linear():
    # issue 13: at 1e-3 mm the neo-Hookean displacement equals the linear one to 1e-3
    # relative (their difference is O(depth^2)); thesis scene, fast preset, sharp patch
    import fem
    from fem import models

    scene = thesis_scene(preset="fast", edge_radius_mm=0.0)
    linear = fem.solve(scene, depths=1e-3, comm=COMM, model="linear")
    hyper = models.build_hyperelastic(scene, 1e-3, comm=COMM)
    nonlinear = hyper.solve(1e-3)
    hyper.release()
    pts = np.array([[12.5, 25.0 - z, 12.5 + x] for z in (0.5, 2, 5, 10) for x in (0, 3, 6, 9)])
    u_lin, u_nl = linear.displacement_at(pts), nonlinear.displacement_at(pts)
    scale = np.abs(u_lin).max()
    assert np.abs(u_nl - u_lin).max() / scale < 1e-3
    assert abs(nonlinear.reaction_force_n / linear.reaction_force_n - 1.0) < 1e-3


def test_probe_face_profile():
    # analytic: gap(s) = R - sqrt(R^2 - s^2); contact half-width beyond the footprint
    # sqrt(2 R d - d^2); R = 0 is the sharp patch
    np.testing.assert_allclose(face_gap_mm([0.0, 3.0, 4.0], 5.0), [0.0, 1.0, 2.0], atol=1e-12)
    assert np.isinf(face_gap_mm([5.0], 5.0)[0]) and np.isinf(face_gap_mm([0.1], 0.0)[0])
    assert abs(contact_margin_mm(1.0, 5.0) - 3.0) < 1e-12
    assert contact_margin_mm(6.0, 5.0) == 5.0 and contact_margin_mm(2.0, 0.0) == 0.0
    grid, phantom, probe = block(dim=(10.0, 5.0, 10.0), footprint=(2.0, 2.0))
    pts = np.array([[5.0, 5.0, 5.0], [5.0, 5.0, 6.0], [5.0, 5.0, 9.0], [8.0, 5.0, 5.0]])
    contact, push = prescribed_depth_mm(probe, pts, 1.0, 5.0)
    # centre and footprint edge pushed 1 mm; 3 mm beyond the edge the gap is 1 mm (no
    # contact); 2 mm beyond it, 5 - sqrt(21) mm
    np.testing.assert_allclose(push, [1.0, 1.0, 0.0, 1.0 - (5 - np.sqrt(21))], atol=1e-12)
    assert contact.tolist() == [True, True, False, True]
    sharp_contact, sharp_push = prescribed_depth_mm(probe, pts, 1.0, 0.0)
    assert sharp_contact.tolist() == [True, True, False, False]
    np.testing.assert_allclose(sharp_push, [1.0, 1.0, 0.0, 0.0])


def test_walk_cuts_steps_and_names_the_depth_reached():
    # a fake solve that fails beyond 1.3 mm: the walk halves its steps down to the
    # minimum and reports the depth it reached (1.2 + 0.1: steps of 0.4 halved twice)
    calls = []

    def attempt(depth):
        calls.append(depth)
        if depth > 1.3 + 1e-12:
            raise NewtonFailure("diverged")
        return 3, 1e-12

    with pytest.raises(NewtonFailure, match=r"reached 1\.3 mm"):
        walk([2.0], attempt, first_step_mm=0.4, min_step_mm=0.05, max_step_mm=0.4)
    report = walk([0.5, 1.0], attempt, first_step_mm=0.3)
    assert [round(s.depth_mm, 12) for s in report.steps][-1] == 1.0
    assert 0.5 in [round(s.depth_mm, 12) for s in report.steps]  # every stop is a step


def test_bad_input_one_line():
    # nu >= 0.499 with P2 displacement: a SceneError naming the field and the mixed model
    grid, phantom, probe = block(nu=0.4995)
    vol = Volume(grid, phantom, probe, MeshSizes(1.0, 2.0, 1.5), symmetry=(True, True), comm=COMM)
    with pytest.raises(ph.SceneError, match=r"Background\.nu.*nu < 0\.499.*TH"):
        HyperelasticFEM(vol, bottom="sliding")
    # the scene keys: an unknown model names the field and the choices
    raw = json.loads((EXAMPLES / "thesis_homogeneous.json").read_text())
    raw["FEM"] = {"Model": "neo-Hookean"}
    with pytest.raises(ph.SceneError, match=r"FEM\.Model.*neo-hookean"):
        ph.parse_scene(raw)
    raw["FEM"] = {"Model": "neo-hookean", "EdgeRadius": -1}
    with pytest.raises(ph.SceneError, match=r"FEM\.EdgeRadius"):
        ph.parse_scene(raw)
    raw["FEM"] = {"Model": "auto", "EdgeRadius": 2.5}
    scene = ph.parse_scene(raw)
    assert scene.fem.model == "auto" and scene.fem.edge_radius_mm == 2.5
    # a neo-Hookean deformation does not scale with depth
    model = HyperelasticFEM(
        Volume(*block(e_kpa=10.0, nu=0.3), MeshSizes(1.0, 2.0, 1.5), symmetry=(True, True),
               comm=COMM), bottom="sliding")
    frame = model.solve(0.1)
    model.release()
    assert frame.scaled(1.0) is frame
    with pytest.raises(ValueError, match="does not scale"):
        frame.scaled(2.0)


def test_default_model_is_auto_and_replace_keeps_it():
    scene = ph.load_scene(EXAMPLES / "thesis_homogeneous.json")  # the file sets no FEM.Model
    assert scene.fem.model == "auto"  # phantoms.scene.DEFAULT_MODEL (issue 13)
    assert replace(scene.fem, model="neo-hookean").model == "neo-hookean"


def test_auto_decision_and_stays_linear_in_range(capsys):
    # fem.models.AUTO_MAX_COMPRESSION (0.07, docs/bench-hyperelastic.md) decides on the linear
    # solution's 1 - min det(I + grad u); at 0.5 mm the thesis scene's is 0.022 (the table)
    from types import SimpleNamespace

    import fem
    from fem import models

    assert models.linear_out_of_range(SimpleNamespace(min_jacobian=0.95)) == (False,
                                                                               pytest.approx(0.05))
    assert models.linear_out_of_range(SimpleNamespace(min_jacobian=0.9))[0] is True
    scene = thesis_scene(preset="fast", model="auto")
    frames = fem.solve(scene, depths=[0.25, 0.5], comm=COMM)
    assert [getattr(f, "fem_model", "linear") for f in frames] == ["linear", "linear"]
    assert 1.0 - frames[1].min_jacobian < models.AUTO_MAX_COMPRESSION
    assert "neo-Hookean" not in capsys.readouterr().err
    with pytest.raises(ph.SceneError, match="FEM.Model"):
        fem.make_plan(scene, model="hyperelastic")


def _small_scene(tmp_path, **fem_keys):
    """A 10 x 6 x 10 mm block, 4 x 1 mm zone/footprint, 0.5 mm push (written as JSON)."""
    data = json.loads((EXAMPLES / "thesis_homogeneous.json").read_text())
    data["Grid"]["Dimension"] = {"x": 10, "y": 6, "z": 10}
    data["Grid"]["WeightingObject"] = {"Type": "Phantom", "GeomObj": [
        {"Type": "Cube", "Position": {"x": 5, "y": 3, "z": 5}, "Size": 2, "Value": 10,
         "E": 50, "nu": 0.45}],
        "Background": {"Value": 1, "E": 50, "nu": 0.45}}
    data["AcquisitionZone"]["Dimension"] = {"Width": 4, "Height": 1, "Depth": 4}
    data["AcquisitionZone"]["Position"] = {"x": 5, "y": 6, "z": 5}
    data["FEM"] = {"Footprint": {"Width": 4, "Height": 1}, "Preset": "fast", **fem_keys}
    data["Indentation"] = 0.5
    path = tmp_path / "small.json"
    path.write_text(json.dumps(data))
    return path


def test_cli_run_neo_hookean_writes_model_attributes(tmp_path):
    # sonofem run --model neo-hookean: frame.h5 says which model, its Newton work and
    # min det F (> 0, < 1 under compression); the progress lines report every step
    import subprocess
    import sys

    import h5py

    from tests.conftest import ROOT

    scene = _small_scene(tmp_path, EdgeRadius=2)
    out = tmp_path / "run"
    res = subprocess.run([sys.executable, "-m", "sonofem.cli", "run", str(scene), "-o", str(out),
                          "--model", "neo-hookean"], capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 0, res.stderr
    assert "neo-Hookean step to 0.5 mm" in res.stderr and "relative residual" in res.stderr
    with h5py.File(out / "frame.h5") as h5:
        assert h5.attrs["fem_model"] == "neo-hookean"
        assert h5.attrs["newton_iterations"] >= 2 and h5.attrs["load_steps"] >= 1
        assert 0.0 < h5.attrs["J_min"] < 1.0
    assert (out / "displacement.xdmf").stat().st_size > 0
    bad = subprocess.run([sys.executable, "-m", "sonofem.cli", "run", str(scene), "-o",
                          str(tmp_path / "bad"), "--model", "hyperelastic"],
                         capture_output=True, text=True, cwd=ROOT)
    assert bad.returncode == 2 and not (tmp_path / "bad").exists()


def test_force_control_finds_the_depth_on_the_path():
    # uniaxial block (closed form above): the force of 20 % compression gives back 0.4 mm
    grid, phantom, probe = block(e_kpa=10.0, nu=0.3)
    vol = Volume(grid, phantom, probe, MeshSizes(0.5, 2.0, 1.5), symmetry=(True, True), comm=COMM)
    model = HyperelasticFEM(vol, bottom="sliding")
    stress, _ = uniaxial_closed_form(0.8, 10.0e-3, 0.3)
    frame = model.solve_force(-stress * 24.0)
    model.release()
    assert abs(frame.depth_mm - 0.4) < 1e-5  # force to 1e-6 relative; dF/dd ~ F/d
    assert abs(frame.reaction_force_n / (-stress * 24.0) - 1.0) < 1e-6


def _small_model():
    grid, phantom, probe = block(dim=(8.0, 4.0, 8.0), e_kpa=10.0, nu=0.45, footprint=(2.0, 2.0))
    vol = Volume(grid, phantom, probe, MeshSizes(0.5, 2.0, 1.6), symmetry=(True, True),
                 comm=MPI.COMM_SELF)
    return HyperelasticFEM(vol)


def test_mumps_workspace_option_reaches_the_factor_and_grows_after_out_of_memory(monkeypatch):
    """ICNTL(14) = 80 % reaches MUMPS (it stayed at the default 20 % before, and a 2-rank
    CI run ran out of memory, INFOG(1) = -9); an out-of-memory factorisation is redone
    from the step's start with twice the workspace and gives the same result."""
    from fem.solvers import newton

    # MUMPS factorises under MPI and after CHOLMOD fails (serial runs use CHOLMOD)
    monkeypatch.setattr(newton, "FACTOR_SOLVER", "mumps")
    model = _small_model()
    reference = model.solve_path([0.4])[0].reaction_force_n
    assert model.newton.factor_solver == "mumps"
    assert model.newton.workspace_percent() == newton.WORKSPACE_PERCENT == 80
    assert model.newton.workspace_grown == 0
    model.release()

    model = _small_model()
    real_once, real_infog = newton.NewtonSolver._solve_once, newton.mumps_errors.infog
    calls = {"n": 0}

    def fail_first(self, reuse):  # the first factorisation "runs out of memory"
        calls["n"] += 1
        if calls["n"] == 1:
            real_once(self, reuse)
            monkeypatch.setattr(newton.mumps_errors, "infog", lambda ksp: (-9, 46909))
            raise NewtonFailure("SNES reason -3 after 0 iterations")
        monkeypatch.setattr(newton.mumps_errors, "infog", real_infog)
        return real_once(self, reuse)

    monkeypatch.setattr(newton.NewtonSolver, "_solve_once", fail_first)
    force = model.solve_path([0.4])[0].reaction_force_n
    assert model.newton.workspace_grown == 1
    assert model.newton.workspace_percent() == 160
    assert model.report.cuts == 0  # the step was not cut: the same step, more memory
    assert abs(force / reference - 1) < 1e-10
    model.release()


def test_cholmod_factor_gives_the_mumps_solution(monkeypatch):
    """Serial runs factorise the tangent with CHOLMOD (fem.solvers.newton.FACTOR_SOLVER,
    faster than MUMPS: docs/bench-hyperelastic.md); both Debian builds of PETSc have it.
    The factor only preconditions GMRES, so the converged state is the same: both solves
    stop at the relative residual 1e-8 (fem.solvers.newton.RTOL) and agree to 1e-9."""
    from fem import compat
    from fem.solvers import newton

    assert compat.has_cholmod()
    pts = np.array([[1.0, 4.0, 1.0], [0.5, 3.5, 2.0], [3.0, 2.0, 3.0]])
    results = []
    for solver in ("auto", "mumps"):
        monkeypatch.setattr(newton, "FACTOR_SOLVER", solver)
        model = _small_model()
        frame = model.solve_path([0.4])[0]
        results.append((model.newton.factor_solver, frame.reaction_force_n,
                        frame.displacement_at(pts)))
        model.release()
    (name_a, force_a, u_a), (name_b, force_b, u_b) = results
    assert (name_a, name_b) == ("cholmod", "mumps")
    assert abs(force_a / force_b - 1) < 1e-9
    assert np.abs(u_a - u_b).max() < 1e-9 * 0.4  # mm, of the 0.4 mm push


def test_indefinite_tangent_falls_back_from_cholmod_to_mumps(capfd):
    """CHOLMOD's LL^T stops on a tangent that is not positive definite (PETSc error 81);
    the solve is redone with MUMPS's LDL^T, which the solver keeps until
    ``restore_factor_solver`` (after an accepted load step), and the next solve falls back
    again. Problem: the linear Helmholtz equation -lap u - k^2 u = 1 on the unit cube,
    u = 0 on its boundary, with k^2 = 45 between the first two Dirichlet eigenvalues
    3 pi^2 = 29.6 and 6 pi^2 = 59.2 (the operator is indefinite and regular); its solution
    from MUMPS alone is the reference (to 1e-10), and CHOLMOD prints nothing on either
    stream."""
    import dolfinx
    import dolfinx.fem
    import dolfinx.mesh
    import ufl

    from fem import compat
    from fem.solvers.newton import NewtonSolver

    msh = dolfinx.mesh.create_unit_cube(COMM, 8, 8, 8, dolfinx.mesh.CellType.tetrahedron)
    space = compat.scalar_space(msh, 1)
    facets = dolfinx.mesh.locate_entities_boundary(msh, 2, lambda x: np.full(x.shape[1], True))
    bc = dolfinx.fem.dirichletbc(0.0, dolfinx.fem.locate_dofs_topological(space, 2, facets),
                                 space)
    solutions = []
    for solver in ("cholmod", "mumps"):
        u = dolfinx.fem.Function(space)
        v, du = ufl.TestFunction(space), ufl.TrialFunction(space)
        residual = (ufl.inner(ufl.grad(u), ufl.grad(v)) - 45.0 * u * v - v) * ufl.dx
        newton = NewtonSolver(residual, ufl.derivative(residual, u, du), u,
                              factor_solver=solver,
                              petsc_options={"mat_cholmod_factor": "supernodal"})
        newton.set_bcs([bc])
        its, rel = newton.solve()
        assert rel <= 1e-8 and newton.factor_solver == "mumps"
        solutions.append(u.x.array.copy())
        if solver == "cholmod":  # back to CHOLMOD, which fails again on the next solve
            newton.restore_factor_solver()
            assert newton.factor_solver == "cholmod"
            u.x.array[:] = 0.0
            its, rel = newton.solve()
            assert rel <= 1e-8 and newton.factor_solver == "mumps"
            solutions.append(u.x.array.copy())
        newton.destroy()
    scale = np.abs(solutions[-1]).max()
    assert scale > 0
    for first in solutions[:-1]:
        assert np.abs(first - solutions[-1]).max() < 1e-10 * scale
    printed = capfd.readouterr()
    assert "CHOLMOD" not in printed.err and "CHOLMOD" not in printed.out


def test_rounded_face_contact_is_unilateral_and_path_independent(tmp_path):
    # the rounded face's active set releases points the face pulls (Signorini contact):
    # 10 x 6 x 10 mm scene, R = 2 mm, 0.5 mm in one step or in five 0.1 mm steps (before
    # the release: 0.1411 vs 0.1538 N, 8 % apart, one step over-adding points). Both
    # states satisfy the same discrete equations with the same contact set, each solved
    # to the relative residual 1e-8 (fem.solvers.newton.RTOL): measured 2e-16 apart; 1e-7
    # relative force and 1e-8 mm allow for the solver tolerance
    import phantoms as ph
    from fem import models

    scene = ph.load_scene(_small_scene(tmp_path, EdgeRadius=2, Model="neo-hookean"))
    pts = np.array([[5 + x, 6 - y, 5 + z] for x in (0, 1, 2, 3) for y in (0.05, 0.2, 1)
                    for z in (0, 0.5, 2.5)])
    runs = []
    for depths, step in (([0.5], 0.5), ([0.1, 0.2, 0.3, 0.4, 0.5], 0.1)):
        hyper = models.build_hyperelastic(scene, 0.5, comm=COMM)
        frame = hyper.solve_path(depths, first_step_mm=step, max_step_mm=step)[-1]
        points, min_reaction, penetration = hyper.contact_check(0.5)
        assert hyper.contact_changes > 0 and len(hyper.report.steps) == len(depths)
        runs.append((frame, hyper._active.copy(), points))
        # no tensile contact reaction, no penetration beyond fem.hyperelastic.model.CONTACT_TOL_MM
        assert min_reaction > 0.0 and penetration <= 1e-6
        if step == 0.5:
            # force control steps back and forth (regula falsi): the found depth's state
            # equals the path's at that depth (the step back released the deeper set)
            found = hyper.solve_force(0.12)
            direct = hyper.solve(found.depth_mm)
            assert abs(found.reaction_force_n / direct.reaction_force_n - 1) < 1e-7
            assert np.abs(found.displacement_at(pts) - direct.displacement_at(pts)).max() < 1e-8
        hyper.release()
    (one, set_one, n_one), (five, set_five, n_five) = runs
    assert np.array_equal(set_one, set_five) and n_one == n_five
    assert abs(one.reaction_force_n / five.reaction_force_n - 1) < 1e-7
    assert np.abs(one.displacement_at(pts) - five.displacement_at(pts)).max() < 1e-8
    # the footprint's 4 x 1 mm force on the softer-than-linear block: 0.1538 N (measured)
    assert one.reaction_force_n == pytest.approx(0.1538, rel=1e-3)
