"""Issue 28: examples/organ_scale.json validates and plans the iterative route (no mesh).

Expected values: the example's tensor mesh (its node axes, fem.mesh.axes.build_axes):
67 x 33 x 68 nodes, 3 x 133 x 65 x 135 = 3,501,225 P2 dofs (regenerate: ``sonofem
validate examples/organ_scale.json``, the ``solver`` line); MUMPS is predicted far beyond
this machine (145 GB) so ``auto`` takes CG + BoomerAMG for both the linear model and the
neo-Hookean tangent. The full runs are benchmarks (docs/organ-scale.md).
"""

from dataclasses import replace

import numpy as np
import pytest

import phantoms as ph
from fem import presets
from fem.mesh.probe import Probe
from fem.mesh.symmetry import detect_symmetry
from fem.mesh.volume import build_axes
from fem.plan import make_plan
from fem.solvers import memory
from fem.solvers.limits import tensor_mesh_dofs
from sonofem import cli
from tests.conftest import EXAMPLES

ORGAN = EXAMPLES / "organ_scale.json"


def test_organ_scene_is_the_organ_sized_block_with_a_linear_array_face():
    scene = ph.load_scene(ORGAN)
    assert scene.grid.dimension_mm == (100.0, 60.0, 100.0)
    r = presets.resolve(scene.fem)
    assert r.footprint_mm == (38.0, 8.0) and scene.fem.preset == "accurate"
    probe = Probe.from_zone(scene.zone, scene.grid, r.footprint_mm)
    symmetry = detect_symmetry(scene, probe)
    assert symmetry == (False, False)  # the lesions are off-centre: the full block is meshed
    axes = build_axes(scene.grid, scene.phantom, probe, r.sizes, symmetry)
    assert [len(a) for a in axes] == [67, 33, 68]
    assert tensor_mesh_dofs(axes, "P2") == 3_501_225 >= 2_000_000
    assert np.isclose(min(np.diff(axes[0]).min(), np.diff(axes[2]).min()), 0.0619, atol=1e-3)


GB = 1e9


def test_organ_scene_plans_the_iterative_solvers(capsys, monkeypatch):
    # this machine's 24.7 GB available: MUMPS predicted ~145 GB, BoomerAMG (auto's iterative
    # solver) 3,501,225 x 3.6 kB + 0.15 GB (one rank) = 12.8 GB <= 0.85 x 24.7 GB
    # (fem.solvers.memory.ITERATIVE_BYTES_PER_DOF, docs/organ-scale.md)
    monkeypatch.setattr(memory, "available_bytes", lambda: 24.7 * GB)
    scene = ph.load_scene(ORGAN)
    plan = make_plan(scene)
    assert plan.solver.value.startswith("cg-hypre")
    assert "3,501,225 P2 dofs" in plan.solver.reason
    assert "iterative cg-hypre (predicted 12.8 GB)" in plan.solver.reason
    neo = make_plan(scene, model="neo-hookean")
    assert "cg-hypre" in neo.solver.reason  # Newton-Krylov: the tangent is not factorised
    assert cli.main(["validate", str(ORGAN)]) == 0
    out = capsys.readouterr().out
    assert "scene is valid" in out and "neo-Hookean model if auto switches: 3,501,225" in out


def test_organ_scene_is_refused_where_the_iterative_memory_does_not_fit(monkeypatch):
    # a 16 GB node: BoomerAMG's 12.8 GB <= 0.85 x 16 GB fits
    monkeypatch.setattr(memory, "available_bytes", lambda: 16 * GB)
    assert make_plan(ph.load_scene(ORGAN)).solver.value.startswith("cg-hypre")
    # GAMG asked for explicitly: 3,501,225 x 5.8 kB + 0.15 GB = 20.5 GB > 0.85 x 16 GB
    gamg = ph.load_scene(ORGAN)
    gamg = replace(gamg, fem=replace(gamg.fem, solver="cg-gamg"))
    with pytest.raises(ph.SceneError, match="FEM.Solver") as err:
        make_plan(gamg)
    assert "20.5 GB with solver cg-gamg" in str(err.value)
    # an 8 GB node: 12.8 GB > 0.85 x 8 GB = 6.8 GB; refused before the mesh with the nodes
    # it would need: ceil(12.8 / 6.8) = 2
    monkeypatch.setattr(memory, "available_bytes", lambda: 8 * GB)
    with pytest.raises(ph.SceneError, match="FEM.Solver") as err:
        make_plan(ph.load_scene(ORGAN))
    assert "needs about 2 nodes like this one" in str(err.value)
