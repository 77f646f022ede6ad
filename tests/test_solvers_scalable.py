"""Issue 28: the iterative solvers (CG + AMG), ``FEM.Solver "auto"`` and their failures.

The scene is tests/test_auto_model.py's small block (10 x 6 x 10 mm, 50 kPa, nu 0.45, a
4 x 1 mm footprint, ``fast`` preset). The iterative solvers stop at a relative residual
of ``fem.solvers.iterative.KSP_RTOL`` = 1e-10; the solution then agrees with the direct
one to about ``cond(A) x 1e-10``: measured 1.9e-9 (cg-gamg, 67 iterations) and 3.0e-9
(cg-hypre, 36) relative on its 2,079 P2 dofs, asserted 1e-7.
The MPI counterpart (rank-count equality) is tests/test_solvers_scalable_mpi.py.
"""

import json
import subprocess
import sys
from dataclasses import replace

import h5py
import numpy as np
import pytest
from mpi4py import MPI

import fem
import phantoms as ph
from fem import plan as fem_plan
from fem.solvers import iterative, memory
from tests.conftest import ROOT
from tests.test_auto_model import small

COMM = MPI.COMM_SELF
POINTS = np.random.default_rng(3).uniform([0, 0, 0], [10, 6, 10], (200, 3))
GB = 1e9


def scene(**fem_keys):
    """The small block at 0.1 mm, ``FEM.Model "linear"`` unless given."""
    return ph.parse_scene(small(0.1, **{"Model": "linear", **fem_keys}))


def relative_difference(a, b):
    """max |a - b| over max |b| (displacements at :data:`POINTS`)."""
    return float(np.nanmax(np.abs(a - b)) / np.nanmax(np.abs(b)))


@pytest.mark.parametrize("solver", ["cg-gamg", "cg-hypre"])
def test_iterative_equals_direct_to_the_solver_tolerance(solver):
    direct = fem.solve(scene(Solver="mumps"), comm=COMM)
    cg = fem.solve(scene(Solver=solver), comm=COMM)
    assert cg.fem_solver == solver and direct.fem_solver == "mumps"
    assert direct.krylov_iterations == 0 and 5 <= cg.krylov_iterations < iterative.KSP_MAX_IT
    rel = relative_difference(cg.displacement_at(POINTS), direct.displacement_at(POINTS))
    assert rel < 1e-7, rel  # ksp_rtol 1e-10 x cond(A); measured 1.9e-9 and 3.0e-9
    assert cg.reaction_force_n == pytest.approx(direct.reaction_force_n, rel=1e-7)


def test_neo_hookean_newton_krylov_equals_the_factorised_newton():
    # both Newton solves stop at the same acceptance test (rtol 1e-8 on the out-of-balance
    # force): measured 5 Newton iterations each, force 8e-11 and displacement 1.4e-10 apart
    base = dict(Model="neo-hookean", EdgeRadius=0)
    direct = fem.solve(ph.parse_scene(small(0.5, Solver="mumps", **base)), comm=COMM)
    krylov = fem.solve(ph.parse_scene(small(0.5, Solver="cg-gamg", **base)), comm=COMM)
    assert direct.fem_solver in ("cholmod", "mumps") and krylov.fem_solver == "gmres-gamg"
    assert krylov.krylov_iterations > 0
    assert krylov.reaction_force_n == pytest.approx(direct.reaction_force_n, rel=1e-8)
    rel = relative_difference(krylov.displacement_at(POINTS), direct.displacement_at(POINTS))
    assert rel < 1e-8, rel


def test_auto_takes_the_direct_solver_where_it_fits(monkeypatch):
    # the small block's fast mesh: 2,079 P2 dofs, MUMPS predicted 0.16 GB (mostly the rank)
    monkeypatch.setattr(memory, "available_bytes", lambda: 20 * GB)
    p = fem_plan.make_plan(scene(Model="auto"))
    assert p.solver.value == "mumps, then Newton if switched"
    assert "direct (mumps) predicted" in p.solver.reason and "20.0 GB available" in p.solver.reason
    decision = fem_plan.linear_solver(scene())
    assert decision.solver == "mumps"
    dofs = fem_plan.linear_dofs(scene())
    assert decision.predicted_gb == pytest.approx(memory.predicted_bytes(dofs) / GB)


def test_auto_switches_to_cg_beyond_the_direct_fraction(monkeypatch, capsys):
    dofs = fem_plan.linear_dofs(scene())
    direct = memory.predicted_bytes(dofs, "P2", "mumps")
    auto_iterative = memory.ITERATIVE[0]
    iterative_need = memory.predicted_bytes(dofs, "P2", auto_iterative)
    # available memory between the iterative need / 0.85 and the direct need / 0.4
    available = 0.5 * (direct / memory.DIRECT_FRACTION
                       + iterative_need / memory.ITERATIVE_FRACTION)
    assert iterative_need / memory.ITERATIVE_FRACTION < available < direct / memory.DIRECT_FRACTION
    monkeypatch.setattr(memory, "available_bytes", lambda: available)
    p = fem_plan.make_plan(scene())
    assert p.solver.value == auto_iterative
    assert p.solver.reason.startswith(f"auto: {dofs:,} P2 dofs, direct (mumps) predicted")
    assert f"iterative {auto_iterative}" in p.solver.reason
    # the linear model takes the plan's decision, saying so in one stderr line
    capsys.readouterr()
    solved = fem.solve(scene(), comm=COMM)
    assert solved.fem_solver == auto_iterative and solved.krylov_iterations > 0
    said = [line for line in capsys.readouterr().err.splitlines() if "FEM.Solver" in line]
    assert said == [f"sonofem: FEM.Solver {p.solver.reason}"]


def test_a_scene_too_large_even_iteratively_is_refused_with_the_figures(monkeypatch):
    dofs = fem_plan.linear_dofs(scene())
    need = memory.predicted_bytes(dofs, "P2", memory.ITERATIVE[0])
    monkeypatch.setattr(memory, "available_bytes", lambda: need / 3)  # a third of it
    with pytest.raises(ph.SceneError, match="FEM.Solver") as err:
        fem_plan.make_plan(scene())
    text = str(err.value)
    # 0.85 x (need / 3) available: ceil(need / (0.85 need / 3)) = 4 nodes like this one
    assert f"{dofs:,} P2 dofs need about {need / GB:.1f} GB with solver {memory.ITERATIVE[0]}" \
        in text
    assert "needs about 4 nodes like this one (4 ranks: mpirun -n 4 with a hostfile)" in text
    assert "\n" not in text


def test_memory_model_figures():
    # the MUMPS fit of sonofem bench: 242 MB at 27,531 P2 dofs (+ one rank's imports);
    # x 1.2 for TH; the iterative model is linear in the dofs
    assert memory.predicted_bytes(27_531) == pytest.approx(242e6 + memory.RANK_BYTES)
    assert (memory.predicted_bytes(27_531, "TH") - memory.RANK_BYTES) == pytest.approx(1.2 * 242e6)
    big = memory.predicted_bytes(2_500_000) / GB
    assert 85 < big < 95  # issue 28: "about 90 GB at 2.5 M dofs"
    two = memory.predicted_bytes(2_000_000, solver="cg-gamg", ranks=2)
    per_dof = memory.ITERATIVE_BYTES_PER_DOF["cg-gamg"]
    assert two == pytest.approx(2 * memory.RANK_BYTES + 2e6 * per_dof)
    with pytest.raises(ValueError, match="no memory model"):
        memory.predicted_bytes(1000, solver="lu")


def test_th_has_no_iterative_route():
    with pytest.raises(ph.SceneError, match="TH's saddle point is indefinite"):
        fem_plan.make_plan(scene(Element="TH", Solver="cg-hypre"))
    with pytest.raises(ph.SceneError, match="does not solve the mixed"):
        fem_plan.tangent_solver(10_000, "TH", "cg-gamg")


def test_a_krylov_solve_that_does_not_converge_says_so_in_one_line():
    model = fem.build(scene(Solver="cg-gamg"), comm=COMM)
    model._user_options["ksp_max_it"] = 3
    with pytest.raises(fem.FemSolverError) as err:
        model.solve(0.1)
    text = str(err.value)
    assert text.startswith("the P2 linear system: cg-gamg did not converge: 3 iterations "
                           "(limit 3) reached a relative residual of ")
    assert f"not 1e-10, on {model.dofs:,} dofs" in text and "\n" not in text
    model.release()


def test_cli_refuses_an_oversized_scene_before_the_mesh(tmp_path):
    # 0.002 x the fast preset's element sizes: 3,762,569,475 P2 dofs (fem.plan.linear_dofs),
    # about 9.8 TB with CG + AMG: beyond any one machine's memory
    path = tmp_path / "huge.json"
    path.write_text(json.dumps(small(0.1, Resolution=0.002)))
    res = subprocess.run([sys.executable, "-m", "sonofem.cli", "run", str(path), "-o",
                          str(tmp_path / "out"), "--quiet"], capture_output=True, text=True,
                         cwd=ROOT, timeout=300)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "FEM.Solver" in lines[0] and "GB available" in lines[0], lines
    assert "Traceback" not in res.stderr and not (tmp_path / "out").exists()


def test_frame_records_solver_dofs_and_krylov_iterations(tmp_path):
    path = tmp_path / "small.json"
    path.write_text(json.dumps(small(0.1, Model="linear", Solver="cg-gamg")))
    out = tmp_path / "run"
    res = subprocess.run([sys.executable, "-m", "sonofem.cli", "run", str(path), "-o", str(out),
                          "--quiet"], capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert res.returncode == 0, res.stderr
    dofs = fem_plan.linear_dofs(ph.parse_scene(small(0.1)))
    with h5py.File(out / "frame.h5") as h5:
        assert h5.attrs["fem_solver"] == "cg-gamg"
        assert h5.attrs["fem_dofs"] == dofs
        assert 5 <= h5.attrs["krylov_iterations"] < iterative.KSP_MAX_IT


def test_settings_list_the_solvers():
    assert ph.FemSettings().solver is None
    assert set(memory.ITERATIVE) | set(memory.DIRECT) | {"auto"} == set(ph.scene.SOLVERS)
    assert replace(ph.FemSettings(), solver="auto").solver == "auto"


def test_auto_takes_boomeramg_for_nearly_incompressible_p2(monkeypatch):
    # fem.plan.NEAR_INCOMPRESSIBLE_SOLVER: at nu = 0.4999 GAMG did not converge in 1,000
    # iterations on the thesis scene, BoomerAMG did in 906 (docs/bench-fem.md)
    data = small(0.1, Model="linear", Element="P2")
    data["Grid"]["WeightingObject"]["Background"]["nu"] = 0.4995
    stiff = ph.parse_scene(data)
    dofs = fem_plan.linear_dofs(stiff)
    available = 0.5 * (memory.predicted_bytes(dofs) / memory.DIRECT_FRACTION
                       + memory.predicted_bytes(dofs, "P2", "cg-hypre") / memory.ITERATIVE_FRACTION)
    monkeypatch.setattr(memory, "available_bytes", lambda: available)
    assert fem_plan.make_plan(stiff).solver.value == "cg-hypre"
    assert fem_plan.make_plan(scene()).solver.value == memory.ITERATIVE[0] == "cg-hypre"


MPIRUN_ENV = {"OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
              "OMPI_MCA_rmaps_base_oversubscribe": "1", "OMPI_MCA_btl_tcp_if_include": "lo"}


def _organ_frame(tmp_path, name, ranks, solver):
    """examples/organ_scale.json at FEM.Resolution 128 (39,123 dofs), linear, 5 mm: frame.h5."""
    import os

    data = json.loads((ROOT / "examples" / "organ_scale.json").read_text())
    data["FEM"].update({"Resolution": 128, "Solver": solver})
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(data))
    out = tmp_path / name
    cmd = [sys.executable, "-m", "sonofem", "run", str(path), "--model", "linear", "-o",
           str(out), "--quiet"]
    if ranks > 1:  # more ranks than cores: OpenMPI 5 needs the flag (4 honours the variable too)
        cmd = ["mpirun", "--oversubscribe", "-n", str(ranks), *cmd]
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=600,
                         env={**os.environ, **MPIRUN_ENV})
    assert res.returncode == 0, res.stderr[-2000:]
    with h5py.File(out / "frame.h5") as f:
        return dict(f.attrs)


def test_boomeramg_converges_on_four_ranks(tmp_path):
    # With hypre's default smoother (hybrid symmetric Gauss-Seidel) and strong threshold 0.7,
    # CG broke down on this mesh under mpirun -n 4 after 3 iterations (relative residual
    # 0.255; 114k dofs: 9-12 iterations, also on 8 ranks); the l1-scaled SOR/Jacobi smoother
    # of fem.solvers.iterative.AMG converges on any rank count (docs/organ-scale.md, "More
    # than two ranks"). Expected: the direct solve of the same mesh, to CG's 1e-10 residual
    # (measured 1e-9 relative in force on these meshes: asserted 1e-7).
    direct = _organ_frame(tmp_path, "mumps", 1, "mumps")
    four = _organ_frame(tmp_path, "hypre4", 4, "cg-hypre")
    assert four["fem_solver"] == "cg-hypre"
    assert 0 < four["krylov_iterations"] <= 150  # 79-101 on the organ ladder
    assert four["force_N"] == pytest.approx(direct["force_N"], rel=1e-7)
