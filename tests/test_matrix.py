"""Issue 25's combination matrix: every cell a user reaches runs or is refused up front.

The table and its rules are in tests/combination_matrix.py (source x model x patch x pose x
preset x command: 3 x 3 x 2 x 4 x 3 x 6 = 1296 cells). Two checks:

- every cell goes through ``sonofem`` (in process) with the mesh constructor replaced by a
  trap: a refused cell must exit 2 with one ``sonofem: error: SCENE: FIELD: ...`` line
  naming a field of :func:`expected` before the trap is reached (no mesh, no solve) and
  leave no output; an accepted cell must reach the trap (it was not refused);
- the cells of :func:`covering_cells` (every pair of factor levels that a runnable cell has,
  plus the scene defaults under each solving command) are run for real, and their output
  records the model :func:`expected` names. Skipped, and why: :func:`runnable` (the
  ``accurate`` preset's rounded-face band meshes, 488,835 dofs on this block).

Under ``mpirun -n 2``: tests/test_matrix_mpi.py runs a few of the same cells.
"""

import contextlib
import io
import json

import h5py
import pytest

from sonofem import cli
from tests.combination_matrix import (
    all_cells,
    argv,
    cell_cost,
    covering_cells,
    error_prefix,
    expected,
    fix_machine_memory,
    scene_dict,
    write_inputs,
)


class MeshBuilt(Exception):
    """Raised by the trap that replaces dolfinx's mesh constructor."""


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    return write_inputs(tmp_path_factory.mktemp("matrix-inputs"))


def _main(args):
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        status = cli.main(args)
    return status, err.getvalue()


def test_every_cell_is_refused_up_front_or_reaches_the_mesh(tmp_path, inputs, monkeypatch):
    import dolfinx.mesh

    def trap(*args, **kwargs):
        raise MeshBuilt

    monkeypatch.setattr(dolfinx.mesh, "create_mesh", trap)
    fix_machine_memory(monkeypatch)
    monkeypatch.setenv("SONOFEM_CACHE_DIR", str(tmp_path / "cache"))  # no response cached
    wrong = []
    cells = all_cells()
    for cell in cells:
        scene = tmp_path / f"{cell.id}.json"
        scene.write_text(json.dumps(scene_dict(cell, inputs)))
        out = tmp_path / "out" / cell.id
        want = expected(cell)
        try:
            status, err = _main(argv(cell, scene, out))
        except MeshBuilt:
            if want.refused:
                wrong.append(f"{cell.id}: meshed, but must be refused naming {want.refused}")
            continue
        errors = [line for line in err.splitlines() if line.startswith("sonofem: error: ")]
        fields = [f for f in want.refused
                  if errors and errors[0].startswith(error_prefix(scene, f))]
        if not want.refused:
            wrong.append(f"{cell.id}: refused ({status}: {err.strip()[:160]}), must run")
        elif status != 2 or len(errors) != 1 or not fields or "Traceback" in err:
            wrong.append(f"{cell.id}: exit {status}, {err.strip()[:200]!r}; want exit 2 and "
                         f"one error line naming one of {want.refused}")
        elif out.exists() or any(p.name.startswith(".") for p in out.parent.glob("*")):
            wrong.append(f"{cell.id}: refused but left {out} or a staging folder")
    assert not wrong, f"{len(wrong)} of {len(cells)} cells wrong:\n" + "\n".join(wrong[:40])
    assert sum(bool(expected(c).refused) for c in cells) > 0.4 * len(cells)  # both outcomes


def _recorded_model(cell, out):
    if cell.command == "run":
        path = out / "frame.h5"
    elif cell.command == "elastography":
        path = out / "sequence.h5"
    else:
        path = sorted(out.glob("frame_*.h5"))[-1]  # the deepest frame (or the path's last)
    with h5py.File(path) as h5:
        return h5.attrs["fem_model"]


@pytest.mark.parametrize("cell", covering_cells(cell_cost), ids=lambda c: c.id)
def test_covering_cell_runs_and_records_its_model(cell, tmp_path, inputs, monkeypatch):
    monkeypatch.setenv("SONOFEM_CACHE_DIR", str(tmp_path / "cache"))
    fix_machine_memory(monkeypatch)
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps(scene_dict(cell, inputs)))
    out = tmp_path / "out"
    status, err = _main(argv(cell, scene, out))
    assert status == 0, err
    want = expected(cell)
    if want.fem_model is None:  # bench: the linear model's configurations, a table
        assert (out / "bench.md").stat().st_size > 0 and (out / "pareto.png").exists()
        return
    assert _recorded_model(cell, out) == want.fem_model
    assert not [p for p in tmp_path.rglob(".*") if p.is_dir()]  # no staging folder left
