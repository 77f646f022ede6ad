"""Issue 28 under MPI: the iterative solvers give the serial direct solution on any rank count.

Run: OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 mpirun -n 2 \
     .venv/bin/python tests/mpi_pytest.py tests/test_solvers_scalable_mpi.py
Each rank also solves the scene alone with MUMPS (MPI.COMM_SELF): the serial reference,
in the same process. The distributed CG + AMG solution must equal it to the solver's
tolerance (ksp_rtol 1e-10 x cond(A): asserted 1e-7 relative, as in the serial
tests/test_solvers_scalable.py), on every rank; the near-nullspace is built from each
rank's owned dofs (fem.solvers.iterative.rigid_body_modes).
"""

import numpy as np
import pytest
from mpi4py import MPI

import fem
import phantoms as ph
from tests.mpi_pytest import MPI_TEST_MARKS
from tests.test_auto_model import small
from tests.test_solvers_scalable import POINTS, relative_difference, scene

pytestmark = MPI_TEST_MARKS
WORLD = MPI.COMM_WORLD


@pytest.mark.parametrize("solver", ["cg-gamg", "cg-hypre"])
def test_parallel_iterative_equals_serial_direct(solver):
    serial = fem.solve(scene(Solver="mumps"), comm=MPI.COMM_SELF)
    parallel = fem.solve(scene(Solver=solver), comm=WORLD)
    assert parallel.fem_solver == solver and parallel.krylov_iterations > 0
    # every rank holds the same gathered field, so the same iteration count and answer
    assert WORLD.allgather(parallel.krylov_iterations) == [parallel.krylov_iterations] * WORLD.size
    rel = relative_difference(parallel.displacement_at(POINTS), serial.displacement_at(POINTS))
    assert rel < 1e-7, rel
    assert parallel.reaction_force_n == pytest.approx(serial.reaction_force_n, rel=1e-7)


def test_parallel_newton_krylov_equals_serial_factorised_newton():
    base = dict(Model="neo-hookean", EdgeRadius=0)
    serial = fem.solve(ph.parse_scene(small(0.5, Solver="mumps", **base)), comm=MPI.COMM_SELF)
    parallel = fem.solve(ph.parse_scene(small(0.5, Solver="cg-gamg", **base)), comm=WORLD)
    assert parallel.fem_solver == "gmres-gamg"
    assert parallel.reaction_force_n == pytest.approx(serial.reaction_force_n, rel=1e-8)
    rel = relative_difference(parallel.displacement_at(POINTS), serial.displacement_at(POINTS))
    assert rel < 1e-8, rel
    assert np.isfinite(parallel.min_jacobian)
