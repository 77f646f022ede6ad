"""The neo-Hookean model under MPI: the distributed load path equals the serial one.

Run: OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 mpirun -n 2 \
     .venv/bin/python tests/mpi_pytest.py tests/test_hyperelastic_mpi.py
Each rank also solves the same problem alone (MPI.COMM_SELF): the serial reference.
"""

import numpy as np
import pytest
from mpi4py import MPI

from fem import MeshSizes, Volume
from fem.hyperelastic.model import HyperelasticFEM
from tests.mpi_pytest import MPI_TEST_MARKS
from tests.test_fem import block, quarter_block_volume

pytestmark = MPI_TEST_MARKS
WORLD = MPI.COMM_WORLD


def _solve(comm, radius):
    # 8 x 4 x 8 mm block, 2 x 2 mm footprint (quarter model), pushed 0.4 and 0.8 mm:
    # a non-homogeneous large deformation with a growing contact set when radius > 0
    vol = quarter_block_volume(comm)
    model = HyperelasticFEM(vol, edge_radius_mm=radius)
    frames = model.solve_path([0.4, 0.8])
    model.release()
    return frames


@pytest.mark.parametrize("radius", [0.0, 2.0])
def test_parallel_path_equals_serial(radius):
    parallel = _solve(WORLD, radius)
    serial = _solve(MPI.COMM_SELF, radius)
    pts = np.random.default_rng(3).uniform(-0.5, 8.5, (3000, 3))
    for par, ser in zip(parallel, serial, strict=True):
        u_par, u_ser = par.displacement_at(pts), ser.displacement_at(pts)
        assert np.array_equal(np.isnan(u_par), np.isnan(u_ser))
        inside = ~np.isnan(u_ser[:, 0])
        err = np.abs(u_par[inside] - u_ser[inside]).max() / np.abs(u_ser[inside]).max()
        # issue 13: mpirun -n 2 equals serial to 1e-8 (force and displacement_at)
        assert WORLD.allreduce(err, op=MPI.MAX) < 1e-8
        f_rel = abs(par.reaction_force_n / ser.reaction_force_n - 1.0)
        assert WORLD.allreduce(f_rel, op=MPI.MAX) < 1e-8
        assert par.reaction_force_n > 0


def _off_centre(comm):
    # 12 x 4 x 4 mm block (whole, no symmetry plane), uniform 1 mm elements, a 2 x 2 mm
    # footprint at x = 1..3 mm with R = 1 mm: the rounded face touches only x < 4 mm,
    # while the graph partitioner cuts the long block near its middle (x ~ 6 mm)
    grid, phantom, probe = block(dim=(12.0, 4.0, 4.0), e_kpa=10.0, nu=0.45,
                                 footprint=(2.0, 2.0), centre=(2.0, 4.0, 2.0))
    vol = Volume(grid, phantom, probe, MeshSizes(1.0, 1.0, 1.3), symmetry=(False, False),
                 comm=comm)
    model = HyperelasticFEM(vol, edge_radius_mm=1.0)
    frames = model.solve_path([0.3, 0.6])
    push, flat = model._face(0.6)
    candidates = int((np.isfinite(push) & ~flat).sum())  # owned and ghost top y-dofs
    changes = model.contact_changes
    model.release()
    return frames, candidates, changes


def test_contact_set_changing_on_one_rank_only():
    # the active set grows (and may release) on the rank that holds the probe only: the
    # other rank holds none of the rounded face's candidate dofs, not even as ghosts, and
    # changes none, so the Krylov mode's refactorisation and the active-set decision must
    # be collective (a one-rank refactorisation failed with MUMPS INFO(1) = -3, 5df9bfb)
    parallel, candidates, changes = _off_centre(WORLD)
    serial, _, serial_changes = _off_centre(MPI.COMM_SELF)
    assert sorted(WORLD.allgather(candidates))[0] == 0  # the precondition (the partition)
    changed = WORLD.allgather(changes)
    assert sorted(changed)[0] == 0 and sum(changed) > 0
    pts = np.random.default_rng(5).uniform(0.0, 4.0, (2000, 3))
    for par, ser in zip(parallel, serial, strict=True):
        u_par, u_ser = par.displacement_at(pts), ser.displacement_at(pts)
        err = np.nanmax(np.abs(u_par - u_ser)) / np.nanmax(np.abs(u_ser))
        # issue 13: mpirun -n 2 equals serial to 1e-8 (force and displacement_at)
        assert WORLD.allreduce(err, op=MPI.MAX) < 1e-8
        f_rel = abs(par.reaction_force_n / ser.reaction_force_n - 1.0)
        assert WORLD.allreduce(f_rel, op=MPI.MAX) < 1e-8
    assert serial_changes > 0  # the serial path's contact set changes too


def test_turned_probe_parallel_path_equals_serial():
    # issue 26: a probe turned 30 degrees, the aligned mesh twisted (fem.mesh.turn): each
    # rank maps its slab of points, the top dofs' face gap is taken on their world
    # positions and the field gathered onto the aligned lattice (point_map). 12 x 6 x 12 mm
    # block of tests/test_hyperelastic_turned.py, 2 mm edges, 0.3 mm, full model
    from fem import models
    from tests.test_hyperelastic_turned import neo_hookean
    from tests.test_probe_poses import _turn, _zone_points

    scene = neo_hookean(_turn(30))
    frames = []
    for comm in (WORLD, MPI.COMM_SELF):
        model = models.build_hyperelastic(scene, 0.3, comm=comm)
        frames.append(model.solve(0.3))
        model.release()
    par, ser = frames
    assert par.unit.point_map is not None
    _, pts = _zone_points(scene)
    u_par, u_ser = par.displacement_at(pts), ser.displacement_at(pts)
    err = np.abs(u_par - u_ser).max() / np.abs(u_ser).max()
    assert WORLD.allreduce(err, op=MPI.MAX) < 1e-8  # as the aligned probe's (issue 13)
    f_rel = abs(par.reaction_force_n / ser.reaction_force_n - 1.0)
    assert WORLD.allreduce(f_rel, op=MPI.MAX) < 1e-8
