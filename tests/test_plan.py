"""Issue 24: the one model decision, :func:`fem.plan.make_plan`, made before any mesh.

The small scene of tests/test_auto_model.py (10 x 6 x 10 mm, 50 kPa, nu 0.45, 4 x 1 mm
footprint, ``fast`` preset). Every expected route and refusal follows from the rules of
README "FEM.Model" (issue 13) and issue 24's defects; none needs a solve.
"""

import json
import subprocess
import sys

import numpy as np
import pytest

import phantoms as ph
from fem.plan import make_plan
from tests.conftest import EXAMPLES, ROOT
from tests.test_auto_model import TURN_30, small

ROCK_15 = [TURN_30[0], {"Angle": 15, "Axis": {"x": 1, "y": 0, "z": 0}}]  # rocked in plane


def plan_of(depth_mm=1.0, rotation=None, model=None, kind="frame", **fem_keys):
    return make_plan(ph.parse_scene(small(depth_mm, rotation, **fem_keys)), model=model,
                     kind=kind)


def labelled(tmp_path, nu, **fem_keys):
    """The small scene with one label (E 50 kPa, ``nu``) filling the block."""
    np.save(tmp_path / "one.npy", np.ones((20, 12, 20), np.uint8))
    data = small(1.0, **fem_keys)
    data["Grid"]["WeightingObject"]["GeomObj"] = [{
        "Type": "Volume", "Name": "vol", "File": str(tmp_path / "one.npy"),
        "Spacing": {"x": 0.5, "y": 0.5, "z": 0.5},
        "Labels": {"1": {"Name": "tissue", "Value": 1, "E": 50, "nu": nu}}}]
    return ph.parse_scene(data)


def test_routes_of_the_model_settings():
    # default (FEM.Model unset = auto): linear first, the runtime check may switch to P2
    auto = plan_of()
    assert (auto.requested, auto.route, auto.may_switch) == ("auto", "auto", True)
    assert (auto.element.value, auto.nonlinear_element, auto.keep_linear) == ("P2", "P2", None)
    assert auto.symmetry.value == (True, True)  # centred block, no objects: a quarter model
    assert plan_of(Model="linear").route == "linear"
    assert plan_of(model="neo-hookean").route == "neo-hookean"  # --model wins over the scene
    assert plan_of(Model="neo-hookean", model="linear").route == "linear"
    # issue 26: a probe turned about the normal (level) is pressed by the neo-Hookean model
    # too: auto may switch, an explicit neo-hookean is planned (a full model: no mirror plane)
    turned = plan_of(rotation=TURN_30, Symmetry=False)
    assert (turned.route, turned.may_switch, turned.keep_linear) == ("auto", True, None)
    assert turned.nonlinear_element == "P2" and turned.symmetry.value == (False, False)
    turned_nh = plan_of(rotation=TURN_30, model="neo-hookean")
    assert (turned_nh.route, turned_nh.model.value) == ("neo-hookean", "neo-hookean")
    assert turned_nh.pose.value == "turned +30 deg, tilted 0 deg"
    # auto where the neo-Hookean model cannot go: linear, with the reason it will say
    rocked = plan_of(rotation=ROCK_15)
    assert (rocked.route, rocked.may_switch) == ("contact", False)  # a tilted face
    assert rocked.keep_linear == ("the neo-Hookean model presses level probes only (this one "
                                  "is tilted 15 deg; turned about the normal is taken)")
    contact = plan_of(Patch="contact", EdgeRadius=1.0)
    assert contact.route == "contact"
    assert contact.keep_linear == 'FEM.Patch "contact" is solved with the linear model only'
    # issue 24 defect 1: P1 under auto keeps the linear model instead of failing later
    p1 = plan_of(Element="P1")
    assert (p1.route, p1.element.value) == ("linear", "P1")
    assert "uses P2 displacement (or TH), not P1" in p1.keep_linear
    # a real-time probe path: auto takes the precomputed neo-Hookean response past the linear
    # range (decided at run time, sonofem.realtime_reduced.path_model), linear is linear
    path = plan_of(kind="path")
    assert (path.route, path.model.value) == ("realtime", "auto")  # fem.reduced past the range
    assert "precomputed neo-Hookean response" in path.model.reason
    assert plan_of(kind="path", Model="linear").model.value == "linear"
    # the precomputed neo-Hookean response (fem/reduced/) slides an aligned probe only
    turned_path = plan_of(kind="path", rotation=TURN_30, Symmetry=False)
    assert turned_path.model.value == "linear"
    assert "slides probes aligned with the block only (this one is turned +30 deg)" in (
        turned_path.keep_linear)
    assert plan_of(0.0).route == "none"  # no load: the probe rests on the surface, no mesh


@pytest.mark.parametrize("keys, model, field", [
    ({"Element": "P1"}, "neo-hookean", "FEM.Element"),
    ({"Patch": "contact", "EdgeRadius": 1.0}, "neo-hookean", "FEM.Patch"),
    ({"rotation": ROCK_15}, "neo-hookean", "FEM.Model"),  # a tilted face
    ({"rotation": TURN_30, "kind": "path"}, "neo-hookean", "AcquisitionZone.Rotation"),
    ({}, "hyperelastic", "FEM.Model"),
])
def test_refused_before_any_mesh_naming_the_field(keys, model, field):
    with pytest.raises(ph.SceneError) as err:
        plan_of(model=model, **keys)
    assert err.value.field == field
    if "rotation" in keys:
        assert len(str(err.value).splitlines()) == 1


def test_validate_prints_the_neo_hookean_plan_of_a_turned_probe(tmp_path):
    # issue 26: sonofem validate on a turned scene prints the neo-Hookean plan (no refusal)
    # and its mesh (the aligned mesh twisted: the same axes as the aligned full model)
    path = tmp_path / "turned.json"
    path.write_text(json.dumps(small(1.0, TURN_30, Model="neo-hookean")))
    out = subprocess.run([sys.executable, "-m", "sonofem.cli", "validate", str(path)],
                         capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert "plan       frame, FEM.Model neo-hookean -> neo-hookean" in out.stdout, out.stdout
    assert ("  pose     turned +30 deg, tilted 0 deg: turned about the normal: the aligned mesh, "
            "twisted (fem.mesh.turn)") in out.stdout
    assert "  symmetry full model:" in out.stdout
    assert "mesh       neo-Hookean model: " in out.stdout
    path.write_text(json.dumps(small(1.0, TURN_30)))  # auto: may switch
    out = subprocess.run([sys.executable, "-m", "sonofem.cli", "validate", str(path)],
                         capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert "plan       frame, FEM.Model auto -> auto" in out.stdout, out.stdout
    assert "mesh       neo-Hookean model if auto switches: " in out.stdout


def test_force_sweep_of_the_contact_model_is_refused():
    with pytest.raises(ph.SceneError) as err:
        plan_of(kind="force-sweep", Patch="contact", EdgeRadius=1.0)
    assert err.value.field == "--forces"


def test_label_materials_choose_the_neo_hookean_element(tmp_path):
    # issue 24 defect 2: a labelled Volume's nu is read per label (Phantom.materials)
    assert make_plan(labelled(tmp_path, 0.45), model="neo-hookean").nonlinear_element == "P2"
    assert make_plan(labelled(tmp_path, 0.4995), model="neo-hookean").nonlinear_element == "TH"
    with pytest.raises(ph.SceneError) as err:
        make_plan(labelled(tmp_path, 0.4995, Element="P2"), model="neo-hookean")
    assert err.value.field == "vol.Labels.1 (tissue).nu"


def test_plan_needs_no_dolfinx_and_validate_prints_it():
    # fem.plan with dolfinx blocked (an import of it raises): the decision needs no mesh
    code = ("import sys\n"
            "for m in ('dolfinx', 'petsc4py', 'ufl', 'basix', 'ffcx'): sys.modules[m] = None\n"
            "import phantoms, fem.plan\n"
            f"s = phantoms.load_scene({str(EXAMPLES / 'thesis_homogeneous.json')!r})\n"
            "print(fem.plan.make_plan(s).route)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "auto"
    out = subprocess.run([sys.executable, "-m", "sonofem.cli", "validate",
                          str(EXAMPLES / "thesis_homogeneous.json")],
                         capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert "plan       frame, FEM.Model auto -> auto" in out.stdout
    assert "  symmetry quarter:" in out.stdout


def test_fem_solve_refuses_from_the_plan_without_meshing(monkeypatch):
    # the refusal comes from the plan: a mesh built first would fail this test
    import fem.linear.build
    import fem.models

    def no_mesh(*args, **kwargs):
        raise AssertionError("a mesh was built before the refusal")

    monkeypatch.setattr(fem.models, "Volume", no_mesh)
    monkeypatch.setattr(fem.linear.build, "Volume", no_mesh)
    import fem

    with pytest.raises(ph.SceneError) as err:
        fem.solve(ph.parse_scene(small(1.0, Element="P1")), model="neo-hookean")
    assert err.value.field == "FEM.Element"


def test_every_model_returns_the_one_result_protocol():
    # fem.solve of the small scene at 0.3 mm by each route: the same attributes, finite,
    # the force positive, J_min in (0, 1] (compressed under the probe), the displacement
    # under the probe downward; (the values themselves are each model's tests')
    import fem
    from fem.evaluation.deformation import DeformationResult
    from tests.test_auto_model import COMM, POINTS

    scenes = {
        "linear": small(0.3, Model="linear"),
        "contact": small(0.3, Model="linear", Patch="contact", EdgeRadius=1.0, Resolution=2.0),
        "neo-hookean": small(0.3, Model="neo-hookean"),
    }
    for route, data in scenes.items():
        scene = ph.parse_scene(data)
        assert make_plan(scene).route == route
        d = fem.solve(scene, comm=COMM)
        assert isinstance(d, DeformationResult), route
        assert d.fem_model == ("neo-hookean" if route == "neo-hookean" else "linear")
        assert d.depth_mm == pytest.approx(0.3) and d.reaction_force_n > 0, route
        assert 0.0 < d.min_jacobian <= 1.0, route
        u = d.displacement_at(POINTS)
        assert u.shape == (3, 3) and np.all(np.isfinite(u)) and u[0, 1] < 0, route
        assert d.max_abs_displacement_mm.shape == (3,)
        [same] = fem.solve(scene, depths=[0.3], comm=COMM)  # a sequence gives a list
        assert same.reaction_force_n == pytest.approx(d.reaction_force_n, rel=1e-9), route


def test_linear_dofs_count_the_turned_probes_mesh():
    # fem.plan.linear_dofs (the memory decision, before any mesh) against the mesh the
    # linear model builds for a probe turned 30 degrees: the aligned mesh twisted
    # (fem.mesh.volume.Volume, reference probe); expected: equal, no tolerance
    from mpi4py import MPI

    import fem
    from fem import plan as fem_plan

    scene = ph.parse_scene(small(0.1, TURN_30, Model="linear", Symmetry=False))
    solved = fem.solve(scene, comm=MPI.COMM_SELF)
    assert fem_plan.linear_dofs(scene) == solved.dofs
