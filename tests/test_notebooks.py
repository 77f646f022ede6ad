"""The thesis's chapter 4 notebooks (notebooks/*.py) run top to bottom and make their figures.

Each notebook asserts its own key numbers (with tolerances and their sources, see
the notebooks); here each one runs in a fresh interpreter, as ``make test`` and a
user would run it, and must exit 0 and leave its PNGs in ``SONOFEM_NOTEBOOK_OUT``.
Measured run times on the shared 2-core machine: 01 about 8 s, 02 about 5 s, 03 15-27 s
(about 40 s for the file).
"""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ROOT / "notebooks"
TIMEOUT_S = 300

EXPECTED = {
    "01_homogeneous_vs_inclusion.py": [
        "fig4_3_bmode.png",
        "fig4_4_displacement_magnitude.png",
        "fig4_5_deformed_configurations.png",
        "fig4_6_probe_to_inclusion.png",
        "fig4_8_cell_counts.png",
        "force_depth.png",
        "displacement_profile.png",
    ],
    "02_breast_tumour.py": ["fig4_11_bmode.png", "breast_depth_profiles.png"],
    "03_speed_accuracy.py": ["speed_accuracy.png"],
    "04_realtime_view.py": ["realtime_d0.0_x+0.0.png", "realtime_d2.5_x+3.0.png"],
}
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def run_notebook(name: str, out: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, SONOFEM_NOTEBOOK_OUT=str(out), MPLBACKEND="Agg",
               PYVISTA_OFF_SCREEN="true", SONOFEM_CACHE_DIR=str(out / "cache"))
    return subprocess.run([sys.executable, str(NOTEBOOKS / name)], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=TIMEOUT_S)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_notebook_runs_and_writes_its_figures(name, tmp_path):
    result = run_notebook(name, tmp_path)
    assert result.returncode == 0, (
        f"{name} failed:\n{result.stdout[-3000:]}\n{result.stderr[-5000:]}"
    )
    assert "done in" in result.stdout  # reached its last cell
    for png in EXPECTED[name]:
        path = tmp_path / png
        assert path.is_file(), f"{name} did not write {png}"
        # A real image: the PNG signature and more than a blank canvas (the
        # smallest of ours is ~30 kB; an empty 400x300 PNG is ~1-2 kB).
        data = path.read_bytes()
        assert data[:8] == PNG_MAGIC
        assert len(data) > 10_000, (png, len(data))


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_notebook_converts_to_ipynb(name, tmp_path):
    jupytext = pytest.importorskip("jupytext")
    notebook = jupytext.read(NOTEBOOKS / name)
    # Percent format with its header: the markdown and code cells survive the round
    # trip (01 has 25 cells, 02 has 13, 03 has 11: a title and at least 5 code cells).
    kinds = [cell.cell_type for cell in notebook.cells]
    assert kinds[0] == "markdown" and kinds.count("code") >= 5, kinds
    assert notebook.metadata["jupytext"]["text_representation"]["format_name"] == "percent"
    target = tmp_path / (Path(name).stem + ".ipynb")
    jupytext.write(notebook, target)
    assert len(jupytext.read(target).cells) == len(notebook.cells)
