"""Issue 25 under ``mpirun -n 2``: an input error is printed once, by rank 0.

Run by `make test-mpi` (tests/mpi_pytest.py under mpirun -n 2).
"""

import tempfile
from pathlib import Path

import pytest
from mpi4py import MPI

from sonofem import cli

from .test_failure_paths import error_lines, small_scene

pytestmark = pytest.mark.mpi


def test_an_error_is_printed_once_under_mpirun(capsys):
    """Every rank refuses the same 97.5 % push (exit 2); only rank 0 says so (was: once per
    rank)."""
    comm = MPI.COMM_WORLD
    base = Path(comm.bcast(tempfile.mkdtemp() if comm.rank == 0 else None))
    scene = small_scene(base, depth_mm=9.75) if comm.rank == 0 else base / "scene.json"
    comm.Barrier()
    out = base / "out"
    code = cli.main(["run", str(scene), "-o", str(out), "--quiet"])
    lines = error_lines(capsys.readouterr().err)
    counts = comm.allgather(len(lines))
    assert code == cli.EXIT_USAGE and counts == [1] + [0] * (comm.size - 1)
    assert not out.exists()
