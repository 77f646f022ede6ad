"""The parallel mesh build (fem.mesh.slabs) under MPI: the same mesh and solution as serial.

Run: mpirun -n 2 .venv/bin/python tests/mpi_pytest.py tests/test_mesh_mpi.py
Every rank builds its own slab of cells and points; nothing is built on rank 0 alone.
Expected values: the block's volume (analytic, its dimensions), the Kuhn split's 6 cells per
box, and the same problem solved by each rank alone (MPI.COMM_SELF) in the same process:
to 1e-8 with the direct solver, to the CG tolerance with the iterative one.
"""

import dolfinx.fem
import numpy as np
import pytest
import ufl
from mpi4py import MPI

import fem
from fem.mesh.slabs import slab
from tests.mpi_pytest import MPI_TEST_MARKS
from tests.test_fem import quarter_block_volume, thesis_scene
from tests.test_probe_poses import _turn, block_scene

pytestmark = MPI_TEST_MARKS
WORLD = MPI.COMM_WORLD


def _volume_mm3(msh):
    one = dolfinx.fem.Constant(msh, 1.0)
    form = dolfinx.fem.form(one * ufl.dx(domain=msh))  # the same call on 0.5.2 and 0.9
    return msh.comm.allreduce(dolfinx.fem.assemble_scalar(form), op=MPI.SUM)


def test_each_rank_builds_its_share_and_the_mesh_is_the_serial_one():
    par, ser = quarter_block_volume(WORLD), quarter_block_volume(MPI.COMM_SELF)
    n = par.cells_per_axis
    # the input each rank gave create_mesh: its slab, not the whole mesh on rank 0
    cells, points = slab(par.axes_mm, par.reflect, WORLD.size, WORLD.rank)
    shares = WORLD.allgather(len(cells))
    assert sum(shares) == 6 * int(np.prod(n)) and min(shares) > 0
    assert max(shares) <= 6 * n[1] * n[2] * -(-n[0] // WORLD.size)
    assert WORLD.allreduce(len(points), op=MPI.SUM) == int(np.prod([k + 1 for k in n]))
    for vol in (par, ser):
        cmap = vol.mesh.topology.index_map(3)
        assert cmap.size_global == 6 * int(np.prod(n))
        assert vol.mesh.topology.index_map(0).size_global == int(np.prod([k + 1 for k in n]))
    box = np.prod(par.bounds_mm[1] - par.bounds_mm[0])  # 4 x 4 x 4 mm quarter block
    assert abs(_volume_mm3(par.mesh) - box) < 1e-9 * box
    assert abs(_volume_mm3(ser.mesh) - box) < 1e-9 * box
    assert np.array_equal(par.cell_counts, ser.cell_counts)


@pytest.mark.parametrize("solver, tol", [("mumps", 1e-8), ("cg-gamg", 1e-6)])
def test_parallel_solution_equals_serial(solver, tol):
    # cg-gamg stops at ksp_rtol 1e-10 on the residual; 1e-6 on u leaves room for the
    # condition number of this nu = 0.49 system (measured: about 1e-8)
    scene = thesis_scene(preset="fast", solver=solver)
    parallel = fem.solve(scene, comm=WORLD)
    serial = fem.solve(scene, comm=MPI.COMM_SELF) if solver == "mumps" else fem.solve(
        thesis_scene(preset="fast", solver="mumps"), comm=MPI.COMM_SELF)
    pts = np.random.default_rng(7).uniform(0.0, 25.0, (3000, 3))
    u_par, u_ser = parallel.displacement_at(pts), serial.displacement_at(pts)
    err = np.nanmax(np.abs(u_par - u_ser)) / np.nanmax(np.abs(u_ser))
    assert WORLD.allreduce(err, op=MPI.MAX) < tol
    f_rel = abs(parallel.reaction_force_n / serial.reaction_force_n - 1.0)
    assert WORLD.allreduce(f_rel, op=MPI.MAX) < tol


def test_turned_probe_mesh_in_parallel_equals_serial():
    # a turned footprint maps each rank's slab of points (fem.mesh.turn.TurnMap)
    scene = block_scene(_turn(30.0), Solver="mumps")
    parallel = fem.solve(scene, comm=WORLD)
    serial = fem.solve(scene, comm=MPI.COMM_SELF)
    pts = np.random.default_rng(5).uniform([0, 0, 0], [12, 6, 12], (2000, 3))
    u_par, u_ser = parallel.displacement_at(pts), serial.displacement_at(pts)
    err = np.nanmax(np.abs(u_par - u_ser)) / np.nanmax(np.abs(u_ser))
    assert WORLD.allreduce(err, op=MPI.MAX) < 1e-8
