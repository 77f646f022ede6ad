"""Issue 25: failure paths exercised on purpose.

Each test provokes one failure (a deep push, a Newton divergence, a factorisation failure,
a read-only or full target, Ctrl-C) and asserts what the user sees: one line on stderr
naming the cause, the exit status (2 for a refused input, 130 for an interrupt) and that
nothing is left under a final output name. Scenes are small (a 10 mm block, the fast
preset) so each solve takes seconds.
"""

from __future__ import annotations

import json

import pytest

from sonofem import cli

from .conftest import EXAMPLES


def small_scene(tmp_path, *, block_mm=10.0, depth_mm=1.0, model="linear", name="scene.json",
                preset="fast", **fem):
    """The thesis homogeneous scene shrunk to a ``block_mm`` cube (fast preset), as a file."""
    data = json.loads((EXAMPLES / "thesis_homogeneous.json").read_text())
    half = block_mm / 2
    data["Grid"]["Dimension"] = {"x": block_mm, "y": block_mm, "z": block_mm}
    tissue = data["Grid"]["WeightingObject"]["GeomObj"][0]
    tissue.update(Position={"x": half, "y": half, "z": half}, Size=block_mm)
    data["Grid"]["WeightingObject"]["GeomObj"] = [tissue]
    data["AcquisitionZone"]["Position"] = {"x": half, "y": block_mm, "z": half}
    data["AcquisitionZone"]["Dimension"] = {"Width": 6, "Height": 1, "Depth": 5}
    data["FEM"] = {"Footprint": {"Width": 6, "Height": 1}, "Preset": preset, "Model": model,
                   **fem}
    data["Indentation"] = depth_mm
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return path


def error_lines(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.startswith("sonofem: error:")]


# -- depth sanity (finding 3) ---------------------------------------------------------------

@pytest.mark.parametrize("depth_mm", [9.0, 9.75])
def test_validate_refuses_a_push_to_90_percent_of_the_block(tmp_path, capsys, depth_mm):
    """A 10 mm block pushed >= 9 mm (90 %, fixed bottom) is refused before any mesh, saying
    why (issue 25: a 20 mm block pushed 19.5 mm ran 314 s, then a traceback)."""
    scene = small_scene(tmp_path, depth_mm=depth_mm)
    assert cli.main(["validate", str(scene)]) == cli.EXIT_USAGE
    err = capsys.readouterr().err
    assert len(error_lines(err)) == 1 and "Traceback" not in err
    assert f"{depth_mm:g} mm is {10 * depth_mm:.1f} % of the 10 mm block height" in err
    assert "squeezed to nothing" in err and "Indentation" in err


def test_run_refuses_the_deep_push_before_the_solve(tmp_path, capsys):
    out = tmp_path / "out"
    scene = small_scene(tmp_path, depth_mm=9.5)
    assert cli.main(["run", str(scene), "-o", str(out), "--quiet"]) == cli.EXIT_USAGE
    err = capsys.readouterr().err
    assert len(error_lines(err)) == 1 and "refuses depths >= 90 %" in err
    assert not out.exists() and list(tmp_path.iterdir()) == [scene]


@pytest.mark.parametrize(("depth_mm", "warned"), [(4.0, False), (4.5, True), (8.5, True)])
def test_validate_warns_above_40_percent(tmp_path, capsys, depth_mm, warned):
    """40 % of the 10 mm block is 4 mm: 4 mm passes silently, 4.5 and 8.5 mm warn once."""
    scene = small_scene(tmp_path, depth_mm=depth_mm)
    assert cli.main(["validate", str(scene)]) == 0
    err = capsys.readouterr().err
    warnings = [line for line in err.splitlines() if "of the 10 mm block height" in line]
    assert len(warnings) == int(warned)
    if warned:
        assert warnings[0].startswith(f"sonofem: warning: depth {depth_mm:g} mm is "
                                      f"{10 * depth_mm:.0f} %")
