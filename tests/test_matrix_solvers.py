"""The combination matrix's ``FEM.Solver`` factor (issue 28): every solver under every route.

tests/combination_matrix.py's :func:`solver_cells` (each ``FEM.Solver`` under the linear
and neo-Hookean routes of a ``run``, the contact route with an iterative one) run for real
on the matrix's small block (9 runs, 44 s at load 10 on the 2-core machine); the frame
records the model :func:`expected` names, the solver :func:`expected_solver` names, and an
iterative solve its Krylov iterations.
"""

import json

import h5py
import pytest

from fem.solvers import memory
from tests.combination_matrix import (
    expected,
    expected_solver,
    scene_dict,
    solver_cells,
    write_inputs,
)
from tests.test_matrix import _main


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    return write_inputs(tmp_path_factory.mktemp("matrix-inputs"))


@pytest.mark.parametrize("cell, solver", solver_cells(),
                         ids=lambda v: v if isinstance(v, str) else v.id)
def test_solver_cell_runs_and_records_its_solver(cell, solver, tmp_path, inputs, monkeypatch):
    monkeypatch.setenv("SONOFEM_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(memory, "available_bytes", lambda: 24e9)  # not the load: 24 GB
    data = scene_dict(cell, inputs)
    data["FEM"]["Solver"] = solver
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps(data))
    out = tmp_path / "out"
    status, err = _main(["run", str(scene), "-o", str(out), "--quiet"])
    assert status == 0, err
    with h5py.File(out / "frame.h5") as h5:
        assert h5.attrs["fem_model"] == expected(cell).fem_model
        assert h5.attrs["fem_solver"] in expected_solver(cell, solver)
        its = int(h5.attrs["krylov_iterations"])
        if h5.attrs["fem_solver"] in ("mumps", "cholmod"):  # direct; the Newton steps' FGMRES
            assert its == 0 or expected(cell).fem_model == "neo-hookean"  # on a kept factor
        else:
            assert its > 0
        assert h5.attrs["fem_dofs"] > 1000
