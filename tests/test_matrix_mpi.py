"""Issue 25's combination matrix under ``mpirun -n 2`` (tests/combination_matrix.py).

A few cells of the table on both ranks: refused cells exit 2 on every rank with the error
printed once (by rank 0), before any mesh; cells that run record the model
:func:`expected` names, written once by rank 0. The cells: the cheapest of each command
that solves (linear, contact, neo-Hookean), and one refusal of each rule.
"""

import contextlib
import io
import json
import tempfile
from pathlib import Path

import h5py
import pytest
from mpi4py import MPI

from sonofem import cli
from tests.combination_matrix import (
    Cell,
    argv,
    error_prefix,
    expected,
    fix_machine_memory,
    scene_dict,
    write_inputs,
)

pytestmark = pytest.mark.mpi

RUNS = [
    Cell("primitives", "linear", "prescribed", "aligned", "fast", "run"),
    Cell("volume", "neo-hookean", "prescribed", "aligned", "fast", "run"),
    Cell("dicom", "auto", "contact", "turned", "fast", "sweep"),
    Cell("primitives", "linear", "prescribed", "rocked", "fast", "elastography"),
    Cell("volume", "neo-hookean", "prescribed", "turned", "fast", "sweep"),  # issue 26
]
REFUSALS = [
    Cell("primitives", "neo-hookean", "contact", "aligned", "fast", "run"),
    Cell("volume", "neo-hookean", "prescribed", "rocked", "fast", "sweep"),
    Cell("primitives", "auto", "prescribed", "rocked", "fast", "sweep-forces"),
    Cell("dicom", "linear", "contact", "aligned", "fast", "sweep-path"),
    Cell("primitives", "linear", "prescribed", "aligned", "accurate", "sweep-path"),  # memory
]


def _shared_dir(comm):
    return Path(comm.bcast(tempfile.mkdtemp() if comm.rank == 0 else None))


def _main(args):
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        status = cli.main(args)
    return status, err.getvalue()


@pytest.fixture(scope="module")
def inputs():
    comm = MPI.COMM_WORLD
    base = _shared_dir(comm)
    made = write_inputs(base / "in") if comm.rank == 0 else None
    return comm.bcast(made)


@pytest.mark.parametrize("cell", REFUSALS, ids=lambda c: c.id)
def test_refused_cell_under_mpi_says_it_once(cell, inputs, monkeypatch):
    import dolfinx.mesh

    comm = MPI.COMM_WORLD

    def trap(*args, **kwargs):
        raise AssertionError("a refused cell built a mesh")

    monkeypatch.setattr(dolfinx.mesh, "create_mesh", trap)
    fix_machine_memory(monkeypatch)
    base = _shared_dir(comm)
    monkeypatch.setenv("SONOFEM_CACHE_DIR", str(base / "cache"))
    scene = base / "scene.json"
    if comm.rank == 0:
        scene.write_text(json.dumps(scene_dict(cell, inputs)))
    comm.barrier()
    status, err = _main(argv(cell, scene, base / "out"))
    assert comm.allgather(status) == [2] * comm.size
    errors = comm.allgather([line for line in err.splitlines() if "error" in line])
    assert sum(len(e) for e in errors) == 1, errors  # printed once, by rank 0
    assert any(errors[0][0].startswith(error_prefix(scene, f)) for f in expected(cell).refused)
    assert not (base / "out").exists()


@pytest.mark.parametrize("cell", RUNS, ids=lambda c: c.id)
def test_cell_under_mpi_runs_and_records_its_model(cell, inputs, monkeypatch):
    comm = MPI.COMM_WORLD
    base = _shared_dir(comm)
    monkeypatch.setenv("SONOFEM_CACHE_DIR", str(base / "cache"))
    scene = base / "scene.json"
    if comm.rank == 0:
        scene.write_text(json.dumps(scene_dict(cell, inputs)))
    comm.barrier()
    out = base / "out"
    status, err = _main(argv(cell, scene, out))
    assert comm.allgather(status) == [0] * comm.size, err
    comm.barrier()
    if comm.rank == 0:
        name = {"run": "frame.h5", "elastography": "sequence.h5"}.get(cell.command)
        path = out / name if name else sorted(out.glob("frame_*.h5"))[-1]
        with h5py.File(path) as h5:
            assert h5.attrs["fem_model"] == expected(cell).fem_model
