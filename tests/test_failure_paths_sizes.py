"""Issue 25: a probe path whose precompute does not fit the memory is refused before the mesh.

``sonofem sweep --path`` at ``accurate`` on the combination matrix's 10 x 6 x 10 mm block ran
a 24 GB machine out of memory in the condensed probe response's precompute. Now the
precompute's memory is predicted from the plan (fem/realtime/memory.py, fitted to the peak
RSS of benchmarks/bench_precompute_memory.py, docs/benchmarks.md) and the path refused in
one line naming ``FEM.Preset``, exit 2, before any mesh, by ``sweep`` and ``validate
--path`` alike. The machine's available memory is fixed at 24 GB here (the machine the
failure was met on), so the outcome does not depend on the load.
"""

from __future__ import annotations

import json

import pytest

from sonofem import cli
from tests.combination_matrix import Cell, scene_dict

AVAILABLE = 24e9


class MeshBuilt(Exception):
    """Raised by the trap that replaces dolfinx's mesh constructor."""


@pytest.fixture
def machine(monkeypatch, tmp_path):
    """24 GB available, an empty probe-response cache, dolfinx's mesh constructor trapped."""
    import dolfinx.mesh

    from fem.realtime import memory
    from fem.solvers import memory as solver_memory

    def trap(*args, **kwargs):
        raise MeshBuilt

    # both readers of the free memory (the realtime precompute's and the solvers'): the
    # machine's own, read while other jobs run, made FEM.Solver "auto" refuse at times
    monkeypatch.setattr(memory, "available_bytes", lambda: AVAILABLE)
    monkeypatch.setattr(solver_memory, "available_bytes", lambda: AVAILABLE)
    monkeypatch.setattr(dolfinx.mesh, "create_mesh", trap)
    monkeypatch.setenv("SONOFEM_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path


def block_scene(folder, preset="accurate", pose="aligned", model="linear"):
    path = folder / f"{preset}-{pose}.json"
    cell = Cell("primitives", model, "prescribed", pose, preset, "sweep-path")
    path.write_text(json.dumps(scene_dict(cell, {})))
    return path


PATH = ["--path=-0.5:0.5:0.5", "--depths", "1"]


def _refusal(err, scene):
    lines = [line for line in err.splitlines() if line.startswith("sonofem: error:")]
    assert len(lines) == 1 and "Traceback" not in err, err
    line = lines[0]
    assert line.startswith(f"sonofem: error: {scene}: FEM.Preset: the probe response of this "
                           "path (578,421 dofs, 2,737 top dofs) needs about "), line
    # the fix, and the budget: 0.7 x the 24 GB given
    assert "more than 0.7 x the 24.0 GB available" in line
    assert 'use FEM.Preset "balanced"' in line and "`sonofem run`" in line
    return line


@pytest.mark.parametrize("pose", ["aligned", "turned"])
def test_sweep_path_at_accurate_is_refused_before_the_mesh(machine, capsys, pose):
    # 578,421 dofs (half model) aligned, 1,141,209 turned (fem.realtime.plan.ResponsePlan
    # .estimate on this block): predicted 26 GB and 117 GB, above 0.7 x 24 GB
    scene, out = block_scene(machine, pose=pose), machine / "out"
    status = cli.main(["sweep", str(scene), "-o", str(out), *PATH, "--quiet"])
    err = capsys.readouterr().err
    assert status == cli.EXIT_USAGE
    if pose == "aligned":
        _refusal(err, scene)
    else:
        assert f"{scene}: FEM.Preset: the probe response of this path (1,141,209 dofs" in err
    assert not out.exists() and not (machine / "cache").exists()


def test_validate_path_shows_the_same_refusal(machine, capsys):
    scene = block_scene(machine)
    assert cli.main(["validate", str(scene), *PATH]) == cli.EXIT_USAGE
    captured = capsys.readouterr()
    _refusal(captured.err, scene)
    assert "scene is valid" not in captured.out


def test_validate_path_prints_the_prediction_when_it_fits(machine, capsys):
    # balanced: 45,315 dofs, 205 top dofs (ResponsePlan.estimate); its measured peak is
    # 0.65 GB (docs/benchmarks.md), far below 0.7 x 24 GB
    scene = block_scene(machine, preset="balanced")
    assert cli.main(["validate", str(scene), *PATH]) == 0
    out = capsys.readouterr().out
    line = next(ln for ln in out.splitlines() if ln.startswith("precompute "))
    assert line.startswith("precompute 45,315 dofs, 205 top dofs: about ")
    assert "24.0 GB available" in line and "scene is valid" in out


@pytest.mark.parametrize(("preset", "pose", "measured_gb"), [
    ("fast", "turned", 0.56), ("balanced", "aligned", 0.65), ("balanced", "turned", 1.54)])
def test_estimate_is_near_the_measured_peak(tmp_path, preset, pose, measured_gb):
    # peak RSS of the whole `sonofem sweep --path=-0.5:0.5:0.5 --depths 1` measured by
    # benchmarks/bench_precompute_memory.py (docs/benchmarks.md, "Precompute memory"):
    # the fit's predictions are -10 % to +36 % of the measured peaks
    import phantoms
    from fem.realtime.memory import precompute_estimate
    from sonofem import realtime

    scene = phantoms.load_scene(block_scene(tmp_path, preset=preset, pose=pose))
    est = precompute_estimate(scene, realtime.footprint_centres(scene, [-0.5, 0, 0.5]), 1.0)
    assert 0.85 * measured_gb <= est["peak_bytes"] / 1e9 <= 1.3 * measured_gb


@pytest.mark.parametrize(("pose", "dofs"), [("turned", "1,930,149"), ("aligned", "488,835")])
def test_validate_shows_the_contact_models_direct_size_refusal(machine, capsys, pose, dofs):
    # the contact model at accurate: the turned probe's banded mesh has 1,930,149 P2 dofs, the
    # aligned one 488,835 (fem.solvers.limits.tensor_mesh_dofs of fem.linear.contact
    # .contact_mesh's axes): refused above MAX_DIRECT_DOFS (1,000,000) as `run` refuses it
    path = machine / f"contact-{pose}.json"
    cell = Cell("primitives", "linear", "contact", pose, "accurate", "run")
    path.write_text(json.dumps(scene_dict(cell, {})))
    status = cli.main(["validate", str(path)])
    captured = capsys.readouterr()
    if pose == "turned":
        assert status == cli.EXIT_USAGE
        lines = [ln for ln in captured.err.splitlines() if ln.startswith("sonofem: error:")]
        assert len(lines) == 1 and lines[0].startswith(
            f"sonofem: error: {path}: FEM.Preset: the contact mesh of FEM.Preset 'accurate'")
        assert f"{dofs} P2 dofs, more than the 1,000,000" in lines[0]
    else:
        assert status == 0
        assert f"mesh       contact model: {dofs} P2 dofs at 1 mm" in captured.out


@pytest.mark.parametrize("solver", ["mumps", "auto"])
def test_validate_shows_the_neo_hookean_tangents_size(machine, capsys, solver):
    # finding 4's scene: the thesis homogeneous scene at accurate, neo-Hookean, the default
    # 5 mm rounded face: 1,940,715 P2 dofs (tests/test_failure_paths.py, the same figure
    # run refuses with FEM.Solver "mumps"); under "auto" it is the iterative tangent
    from .conftest import EXAMPLES

    data = json.loads((EXAMPLES / "thesis_homogeneous.json").read_text())
    data["FEM"].update(Preset="accurate", Model="neo-hookean", Solver=solver)
    path = machine / f"nh-{solver}.json"
    path.write_text(json.dumps(data))
    status = cli.main(["validate", str(path)])
    captured = capsys.readouterr()
    if solver == "mumps":
        assert status == cli.EXIT_USAGE
        lines = [ln for ln in captured.err.splitlines() if ln.startswith("sonofem: error:")]
        assert len(lines) == 1 and "1,940,715 P2 dofs, more than the 1,000,000" in lines[0]
        assert "rounded face" in lines[0] and "scene is valid" not in captured.out
    else:
        assert status == 0
        line = next(ln for ln in captured.out.splitlines() if ln.startswith("mesh "))
        assert line.startswith("mesh       neo-Hookean model: 1,940,715 P2 dofs at 2.5 mm; "
                               "tangent cg-"), line
