"""The thesis's chapter 4 notebooks (notebooks/*.py), executed *as notebooks*.

Each jupytext script is converted with jupytext and run cell by cell by nbclient in
a real Jupyter kernel (the venv's ipykernel), as a user's "Run all" would; then one
extra cell reads the notebook's key numbers from the kernel and the test checks
them (tolerances and sources in KEY_NUMBERS). The notebooks assert their own
figures too; a failing cell fails the test with its traceback. Measured run times
on the shared 2-core machine: 01 about 10 s, 02 about 7 s, 03 15-30 s, 04 about 10 s.
"""

import json
import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ROOT / "notebooks"
TIMEOUT_S = 300
WIDGET_TIMEOUT_S = 20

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
    "05_imaging_vs_simus.py": ["beam_widths.png", "speckle_side_by_side.png"],
    "07_image_volume_phantom.py": ["volume_labels.png", "volume_bmode.png"],
    "08_probe_poses.py": ["probe_poses_pressure.png"],
}
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"

KEY_NUMBERS = {
    # code run in the kernel after the notebook's last cell: it prints one JSON object
    "01_homogeneous_vs_inclusion.py": (
        "{'hom_2_5': float(force['homogeneous'][1]), 'inc_2_5': float(force['inclusion'][1]),"
        " 'hom_ratio': float(force['homogeneous'][2] / force['homogeneous'][1])}"),
    "02_breast_tumour.py": "{'fat_0': float(fat[0]), 'tumour_0': float(centres[0])}",
    "03_speed_accuracy.py": (
        "{'p2_balanced_dofs': int(results['P2', 'balanced']['dofs']),"
        " 'p2_balanced_um': float(p2[1])}"),
    # in a kernel the last cell shows the sliders; the script branch's checks run here
    "04_realtime_view.py": (
        "(lambda t, f: {'frames': len(t), 'force_ratio': float(f[0] / f[1])})"
        "(render_to_png(notebook.output_dir()), force_check())"),
    "05_imaging_vs_simus.py": "{'lateral_15': float(ratio[2, 0]), 'axial_15': float(ratio[2, 1])}",
    "07_image_volume_phantom.py": (
        "{'labels': sorted(int(k) for k in counts), 'tumour_0': float(centres[0])}"),
    "08_probe_poses.py": "{'rows': [[float(v) for v in r] for r in rows]}",
}


def check_key_numbers(name: str, n: dict) -> None:
    """The expected values and where they come from."""
    if name.startswith("01"):
        # README "Measured figures": 0.90 N (homogeneous) and 0.92 N (stiff inclusion)
        # at 2.5 mm; linear model: 4.5 / 2.5 = 1.8 exactly
        assert n["hom_2_5"] == pytest.approx(0.90, rel=0.03)
        assert n["inc_2_5"] == pytest.approx(0.92, rel=0.03)
        assert n["hom_ratio"] == pytest.approx(1.8, abs=1e-9)
    elif name.startswith("02"):
        # thesis Table 4.9: 1 mm of fat under 1 mm of skin; the tumour's centre 12.5 mm
        # below the probe face at rest (the image's bright/dark extents, +- 0.3 mm)
        assert n["fat_0"] == pytest.approx(1.0, abs=0.05)
        assert n["tumour_0"] == pytest.approx(12.5, abs=0.3)
    elif name.startswith("03"):
        # docs/bench-tradeoff.md: 27,531 dofs; the balanced preset's 50 um target
        assert n["p2_balanced_dofs"] == 27_531
        assert n["p2_balanced_um"] < 50.0
    elif name.startswith("04"):
        # four PNGs; condensed vs full solve: same sizes, another mesh, within 1 %
        # (0.03 % apart in docs/bench-realtime.md)
        assert n["frames"] == 4
        assert n["force_ratio"] == pytest.approx(1.0, abs=0.01)
    elif name.startswith("05"):
        # docs/bench-simus.md: convolution / SIMUS point-target FWHM at the 15 mm focus,
        # within the 15 % (lateral and axial)
        assert n["lateral_15"] == pytest.approx(1.0, abs=0.15)
        assert n["axial_15"] == pytest.approx(1.0, abs=0.15)
    elif name.startswith("07"):
        # examples/make_breast_volume.py: labels 1-5 (skin, fat, septa, gland, tumour);
        # tumour centre at y = 13 mm in a 25 mm block: 12 mm below the face at rest
        assert n["labels"] == [1, 2, 3, 4, 5]
        assert n["tumour_0"] == pytest.approx(12.0, abs=0.2)
    elif name.startswith("08"):
        # rocking 0 / 15 / 30 degrees, 0.5 mm past first touch (regression on
        # `python notebooks/08_probe_poses.py`, 2026-12-15 after the active-set contact
        # solver on the linear axes (issue 16): contact 0.03751 / 0.01118 / 0.00821 N,
        # width 6.89 / 1.50 / 0.44 mm, prescribed face 0.03233 / -0.01832 / -0.07192 N);
        # issue 16: no node inside the face by more than 1e-6 mm, and the rocked contact
        # force below the level one
        deg, contact, width, penetration, prescribed = zip(*n["rows"], strict=True)
        assert deg == (0.0, 15.0, 30.0)
        assert contact == pytest.approx((0.03751, 0.01118, 0.00821), rel=0.02)
        assert width == pytest.approx((6.89, 1.50, 0.44), abs=0.05)
        assert prescribed == pytest.approx((0.03233, -0.01832, -0.07192), rel=0.02)
        assert max(penetration) <= 1e-6


def execute_notebook(name: str, out: Path, monkeypatch):
    """Convert ``notebooks/name`` with jupytext and run it in a kernel (nbclient)."""
    jupytext = pytest.importorskip("jupytext")
    nbclient = pytest.importorskip("nbclient")
    import nbformat

    notebook = jupytext.read(NOTEBOOKS / name)
    code = KEY_NUMBERS.get(name)
    if code:
        notebook.cells.append(nbformat.v4.new_code_cell(
            f"import json as _json\nprint('KEY_NUMBERS', _json.dumps({code}))"))
    for key, value in {"SONOFEM_NOTEBOOK_OUT": str(out), "SONOFEM_CACHE_DIR": str(out / "cache"),
                       "PYVISTA_OFF_SCREEN": "true"}.items():
        monkeypatch.setenv(key, value)
    monkeypatch.delenv("MPLBACKEND", raising=False)  # the kernel's inline backend, as a user's
    # The cell that shows 04's sliders (ipywidgets.interact) gets a short timeout: with
    # the long one nbclient sat idle after it for the whole timeout (measured 40 s of 40,
    # 300 of 300; the kernel had replied in 0.7 s), with 5 s it went straight on.
    # iopub_timeout: after a cell's reply nbclient waits this long for its outputs and, by
    # default, drops the late ones silently (4 s): CI once lost notebook 02's KEY_NUMBERS
    # line that way (StopIteration below). Wait longer and raise instead of dropping.
    client = nbclient.NotebookClient(
        notebook, timeout=TIMEOUT_S, kernel_name="python3", shutdown_kernel="immediate",
        iopub_timeout=60, raise_on_iopub_timeout=True,
        timeout_func=lambda cell: WIDGET_TIMEOUT_S if "interactive()" in cell.source
        else TIMEOUT_S,
        resources={"metadata": {"path": str(ROOT)}})
    client.execute()
    save_executed(name, notebook, len(notebook.cells) - (1 if code else 0), out)
    return notebook


def save_executed(name: str, notebook, cells: int, figures: Path) -> None:
    """Keep the executed notebook (its own cells) and the PNGs it wrote, for the docs site.

    ``make docs`` renders ``build/notebooks/NAME.ipynb`` with its outputs, and the
    figures in ``build/notebooks/NAME/``, when it carries the hash of the current
    ``notebooks/NAME.py`` (docs/_ext/sonofem_docs.py): the site shows them without
    running the notebooks a second time.
    """
    import copy
    import hashlib
    import shutil

    import nbformat

    out = Path(os.environ.get("SONOFEM_EXECUTED_NOTEBOOKS", ROOT / "build" / "notebooks"))
    stem = Path(name).stem
    keep = copy.deepcopy(notebook)
    keep.cells = keep.cells[:cells]
    keep.metadata["sonofem"] = {
        "source_sha256": hashlib.sha256((NOTEBOOKS / name).read_bytes()).hexdigest()}
    out.mkdir(parents=True, exist_ok=True)
    shutil.rmtree(out / stem, ignore_errors=True)
    (out / stem).mkdir()
    for png in sorted(figures.glob("*.png")):
        shutil.copy2(png, out / stem / png.name)
    tmp = out / f".{stem}.ipynb.tmp"
    nbformat.write(keep, tmp)
    tmp.replace(out / f"{stem}.ipynb")


def _texts(notebook) -> list[str]:
    out = []
    for cell in notebook.cells:
        for o in cell.get("outputs", []):
            if o.get("output_type") == "stream":
                out.append(o["text"])
            elif "data" in o and "text/plain" in o["data"]:
                out.append(o["data"]["text/plain"])
    return out


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_notebook_executes_in_a_kernel(name, tmp_path, monkeypatch):
    notebook = execute_notebook(name, tmp_path, monkeypatch)
    texts = _texts(notebook)
    joined = "".join(texts)
    # pyvista renders off screen through EGL (sonofem.notebook): no X server message
    assert "bad X server connection" not in joined
    lines = [t for text in texts for t in text.splitlines() if t.startswith("KEY_NUMBERS ")]
    assert lines, f"{name} printed no KEY_NUMBERS line; last outputs: {texts[-3:]}"
    line = lines[-1]
    check_key_numbers(name, json.loads(line.split(" ", 1)[1]))
    for png in EXPECTED[name]:
        path = tmp_path / png
        assert path.is_file(), f"{name} did not write {png}"
        # a real image: the PNG signature and more than a blank canvas (the smallest
        # of ours is ~30 kB; an empty 400x300 PNG is ~1-2 kB)
        data = path.read_bytes()
        assert data[:8] == PNG_MAGIC
        assert len(data) > 10_000, (png, len(data))
    if name.startswith("04"):  # the sliders: an ipywidgets view in the last cell's output
        widgets = [o for cell in notebook.cells for o in cell.get("outputs", [])
                   if "application/vnd.jupyter.widget-view+json" in o.get("data", {})]
        assert len(widgets) >= 1


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_notebook_converts_to_ipynb(name, tmp_path):
    jupytext = pytest.importorskip("jupytext")
    notebook = jupytext.read(NOTEBOOKS / name)
    # Percent format with its header: the markdown and code cells survive the round
    # trip (01 has 25 cells, 02 has 13, 03 has 11: a title and at least 5 code cells;
    # 08, the shortest, has 8 cells, 4 of them code).
    kinds = [cell.cell_type for cell in notebook.cells]
    assert kinds[0] == "markdown" and kinds.count("code") >= (4 if name.startswith("08") else 5)
    assert notebook.metadata["jupytext"]["text_representation"]["format_name"] == "percent"
    target = tmp_path / (Path(name).stem + ".ipynb")
    jupytext.write(notebook, target)
    assert len(jupytext.read(target).cells) == len(notebook.cells)


def test_make_notebooks_converts_and_starts_jupyter(tmp_path):
    # `make notebooks` with a stand-in for Jupyter: it must convert every notebook to
    # .ipynb (jupytext) and print the URL before starting the server
    import subprocess

    fake = tmp_path / "jupyter"
    fake.write_text("#!/bin/sh\necho \"fake jupyter $*\"\n")
    fake.chmod(0o755)
    res = subprocess.run(["make", "--no-print-directory", "notebooks",
                          f"JUPYTER={fake}", f"NOTEBOOK_DIR={tmp_path / 'ipynb'}"],
                         cwd=ROOT, capture_output=True, text=True, timeout=120,
                         env=dict(os.environ, SONOFEM_SKIP_SETUP="1"))
    assert res.returncode == 0, res.stdout + res.stderr
    made = sorted(p.name for p in (tmp_path / "ipynb").glob("*.ipynb"))
    assert made == sorted(Path(n).stem + ".ipynb" for n in
                          (p.name for p in NOTEBOOKS.glob("[0-9]*.py")))
    assert "http://127.0.0.1:8888/lab?token=" in res.stdout
    assert "fake jupyter lab" in res.stdout
