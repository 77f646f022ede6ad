"""``FEM.Model "auto"``, the default (issue 13): when it switches, when it stays linear, and
what it does where the neo-Hookean model cannot go (tilted probe, contact patch).

One small fast scene: a 10 x 6 x 10 mm block (50 kPa, nu 0.45) under a 4 x 1 mm footprint,
``FEM.Model`` unset. Its linear compression ``1 - min det(I + grad u)`` outside the rim layer
(fem.models.linear_out_of_range) is 0.0085 at 0.05 mm and 0.207 at 1 mm (measured,
``fast`` preset), either side of the 0.07 of fem.models.AUTO_MAX_COMPRESSION.
"""

import json
import subprocess
import sys

import h5py
import numpy as np
import pytest
from mpi4py import MPI

import fem
import phantoms as ph
from fem import models
from phantoms import preflight
from tests.conftest import EXAMPLES, ROOT

COMM = MPI.COMM_SELF
POINTS = np.array([[5.0, 5.5, 5.0], [5.5, 4.0, 6.0], [4.0, 3.0, 4.5]])  # in the zone, mm
TURN_30 = [{"Angle": -90, "Axis": {"x": 0, "y": 0, "z": 1}},
           {"Angle": 30, "Axis": {"x": 0, "y": 1, "z": 0}}]


def small(depth_mm, rotation=None, **fem_keys):
    """The small scene as a dict; ``FEM.Model`` only if given in ``fem_keys``."""
    data = json.loads((EXAMPLES / "thesis_homogeneous.json").read_text())
    data["Grid"]["Dimension"] = {"x": 10, "y": 6, "z": 10}
    data["Grid"]["WeightingObject"] = {"Type": "Phantom", "GeomObj": [],
                                       "Background": {"Value": 1, "E": 50, "nu": 0.45}}
    data["AcquisitionZone"]["Dimension"] = {"Width": 4, "Height": 1, "Depth": 4}
    data["AcquisitionZone"]["Position"] = {"x": 5, "y": 6, "z": 5}
    if rotation is not None:
        data["AcquisitionZone"]["Rotation"] = rotation
    data["FEM"] = {"Footprint": {"Width": 4, "Height": 1}, "Preset": "fast", **fem_keys}
    data["Indentation"] = depth_mm
    return data


def test_default_scene_switches_to_neo_hookean_at_depth(tmp_path):
    # sonofem run on the scene without FEM.Model at 1 mm: the linear solution compresses
    # 0.207 > 0.07, so one stderr line with that figure, then the neo-Hookean path;
    # frame.h5 says so. J_min (min det F outside the rim layer, rounded 5 mm face):
    # measured 0.9144 (2 load steps, 22 Newton iterations, 0.566 N); 0.02 allows for
    # the solver's contact-set rule. It must be less compressed than the linear 0.793.
    scene = tmp_path / "small.json"
    scene.write_text(json.dumps(small(1.0)))
    out = tmp_path / "run"
    res = subprocess.run([sys.executable, "-m", "sonofem.cli", "run", str(scene), "-o", str(out),
                          "--quiet"], capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 0, res.stderr
    lines = [line for line in res.stderr.splitlines() if "FEM.Model auto" in line]
    assert lines == ["sonofem: FEM.Model auto: linear compression 1 - min det(I + grad u) = "
                     "0.207 > 0.07 at 1 mm, solving neo-Hookean"], res.stderr
    with h5py.File(out / "frame.h5") as h5:
        assert h5.attrs["fem_model"] == "neo-hookean"
        assert h5.attrs["J_min"] == pytest.approx(0.9144, abs=0.02)
        assert h5.attrs["J_min"] > 1.0 - 0.207
        assert h5.attrs["load_steps"] >= 1 and h5.attrs["newton_iterations"] >= 2
        assert json.loads(h5.attrs["scene"])["fem"]["model"] == "auto"


def test_auto_stays_linear_and_bit_identical_at_a_shallow_depth(capsys):
    # 0.05 mm: linear compression 0.0085 <= 0.07 -> the linear solution itself (same solve:
    # equal to the last bit), nothing said on stderr
    auto = fem.solve(ph.parse_scene(small(0.05)), comm=COMM)
    linear = fem.solve(ph.parse_scene(small(0.05, Model="linear")), comm=COMM)
    assert ph.parse_scene(small(0.05)).fem.model == "auto"  # phantoms.scene.DEFAULT_MODEL
    assert getattr(auto, "fem_model", "linear") == "linear"
    assert 1.0 - auto.min_jacobian == pytest.approx(0.0085, abs=5e-4)
    assert np.array_equal(auto.displacement_at(POINTS), linear.displacement_at(POINTS))
    assert auto.reaction_force_n == linear.reaction_force_n
    assert "FEM.Model auto" not in capsys.readouterr().err


def test_auto_with_a_turned_probe_switches_to_neo_hookean(capsys):
    # issue 26: a probe turned 30 degrees on the skin is pressed by the neo-Hookean model
    # (the aligned mesh twisted), so auto switches as for the aligned probe: its linear
    # compression at 1 mm, measured 0.208 (the aligned probe's 0.207), exceeds 0.07
    turned = ph.parse_scene(small(1.0, TURN_30, Symmetry=False))
    preflight.check(turned)
    plan = "\n".join(fem.make_plan(turned).lines())  # what sonofem validate prints
    assert "plan       frame, FEM.Model auto -> auto" in plan
    auto = fem.solve(turned, comm=COMM)
    err = capsys.readouterr().err
    assert auto.fem_model == "neo-hookean"
    assert ("FEM.Model auto: linear compression 1 - min det(I + grad u) = 0.208 > 0.07 at 1 mm, "
            "solving neo-Hookean") in err
    explicit = fem.solve(ph.parse_scene(small(1.0, TURN_30, Model="neo-hookean")), comm=COMM)
    assert auto.reaction_force_n == pytest.approx(explicit.reaction_force_n, rel=1e-12)
    assert np.abs(auto.displacement_at(POINTS) - explicit.displacement_at(POINTS)).max() < 1e-12


def test_auto_with_a_tilted_probe_keeps_linear_and_says_why(capsys):
    # a probe rocked 15 degrees in its plane: the neo-Hookean face is level
    # (fem.plan.linear_only), so auto is not refused (validate passes) and keeps the
    # linear solution of the tilted face (fem.linear.contact's bilateral variant,
    # bit-identical to "linear"), saying why when it is out of its range at 1 mm
    rock = [TURN_30[0], {"Angle": 15, "Axis": {"x": 1, "y": 0, "z": 0}}]
    tilted = ph.parse_scene(small(1.0, rock, Resolution=2.0))
    preflight.check(tilted)  # an explicit neo-hookean is refused here (test_probe_poses)
    plan = "\n".join(fem.make_plan(tilted).lines())
    assert "auto, linear here: the neo-Hookean model presses level probes only" in plan
    auto = fem.solve(tilted, comm=COMM)
    err = capsys.readouterr().err
    linear = fem.solve(ph.parse_scene(small(1.0, rock, Resolution=2.0, Model="linear")),
                       comm=COMM)
    assert getattr(auto, "fem_model", "linear") == "linear"
    assert np.array_equal(auto.displacement_at(POINTS), linear.displacement_at(POINTS))
    assert err.count("FEM.Model auto") == 1
    assert "but the neo-Hookean model presses level probes only (this one is tilted 15 deg; " \
        "turned about the normal is taken): keeping the linear model" in err


def test_auto_with_the_contact_patch_keeps_linear_and_says_why(capsys):
    # FEM.Patch "contact" is solved with the linear model only (fem.linear.contact): auto is not
    # refused by validate (an explicit neo-hookean is, tests/test_contact.py) and keeps
    # the contact solution (the explicit linear one's force to 1e-12), saying why when it is
    # out of range; 0.8 mm with a 1 mm edge radius compresses > 0.07 (checked below)
    keys = {"Patch": "contact", "EdgeRadius": 1.0, "Resolution": 2.0}
    scene = ph.parse_scene(small(0.8, **keys))
    preflight.check(scene)
    assert 'auto, linear here: FEM.Patch "contact" is solved' in "\n".join(
        fem.make_plan(scene).lines())
    auto = fem.solve(scene, comm=COMM)
    err = capsys.readouterr().err
    linear = fem.solve(ph.parse_scene(small(0.8, Model="linear", **keys)), comm=COMM)
    assert getattr(auto, "fem_model", "linear") == "linear"
    assert 1.0 - auto.min_jacobian > models.AUTO_MAX_COMPRESSION
    assert auto.reaction_force_n == pytest.approx(linear.reaction_force_n, rel=1e-12)
    assert err.count("FEM.Model auto") == 1
    assert ('but FEM.Patch "contact" is solved with the linear model only: keeping the linear '
            "model") in err


@pytest.mark.filterwarnings("ignore:element P1 locks")  # nu 0.45: said by fem.linear.model
def test_auto_with_element_p1_keeps_linear_and_says_why(capsys):
    # issue 24, defect 1: FEM.Element "P1" under auto solved linear, then the switch built the
    # neo-Hookean model and died ("the neo-Hookean model uses P2"). The neo-Hookean model is
    # P2 or Taylor-Hood, so auto keeps the P1 solution (bit-identical to "linear") and says
    # why; P1's compression at 1 mm, measured 0.279 (> 0.07: the line is printed)
    auto = fem.solve(ph.parse_scene(small(1.0, Element="P1")), comm=COMM)
    err = capsys.readouterr().err
    linear = fem.solve(ph.parse_scene(small(1.0, Element="P1", Model="linear")), comm=COMM)
    assert getattr(auto, "fem_model", "linear") == "linear"
    assert 1.0 - auto.min_jacobian == pytest.approx(0.279, abs=2e-3)
    assert np.array_equal(auto.displacement_at(POINTS), linear.displacement_at(POINTS))
    assert err.count("FEM.Model auto") == 1
    assert "0.279 > 0.07 at 1 mm, but" in err and "P1" in err and "keeping the linear model" in err


def test_label_volume_under_the_neo_hookean_model(tmp_path):
    # issue 24, defect 2: a labelled Volume under auto died in the neo-Hookean model's nu check
    # ('LabelVolume' has no poisson_ratio). One label (E 50 kPa, nu 0.45) filling the small
    # block is the homogeneous small scene: auto at 1 mm switches (compression 0.207) and
    # the neo-Hookean solution is the homogeneous one to round-off (every cell takes the
    # label's material by the majority rule; no interface inside the block)
    np.save(tmp_path / "one.npy", np.ones((20, 12, 20), np.uint8))  # 0.5 mm voxels
    data = small(1.0)
    data["Grid"]["WeightingObject"]["GeomObj"] = [{
        "Type": "Volume", "Name": "vol", "File": str(tmp_path / "one.npy"),
        "Spacing": {"x": 0.5, "y": 0.5, "z": 0.5},
        "Labels": {"1": {"Name": "tissue", "Value": 1, "E": 50, "nu": 0.45}}}]
    labelled = fem.solve(ph.parse_scene(data), comm=COMM)
    plain = fem.solve(ph.parse_scene(small(1.0)), comm=COMM)
    assert labelled.fem_model == plain.fem_model == "neo-hookean"
    np.testing.assert_allclose(labelled.displacement_at(POINTS), plain.displacement_at(POINTS),
                               rtol=0, atol=1e-9)
    assert labelled.reaction_force_n == pytest.approx(plain.reaction_force_n, rel=1e-9)
    # a label the displacement-only element locks on is refused naming the label's nu
    data["Grid"]["WeightingObject"]["GeomObj"][0]["Labels"]["1"]["nu"] = 0.4995
    data["FEM"]["Element"] = "P2"
    with pytest.raises(ph.SceneError, match=r"vol\.Labels\.1 \(tissue\)\.nu"):
        fem.solve(ph.parse_scene(data), model="neo-hookean", comm=COMM)
