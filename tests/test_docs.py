"""The documentation site's generators (docs/_ext): the scene-key reference and the tutorials.

The site itself is built by `make docs` (Sphinx -W -n, run by `make test-here`); these
check the two generated parts that could silently go wrong: a scene reference that
misses or invents keys, and a tutorial rendered from a stale executed notebook.
"""

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "docs" / "_ext"))

scene_keys = pytest.importorskip("scene_keys")


def test_scene_keys_are_read_off_the_reader():
    from phantoms.scene import DEFAULT_MODEL, MODELS, PATCHES

    keys = scene_keys.read_keys(ROOT)
    model = keys["FEM.Model"]
    # the reader's own choices and default (phantoms/scene.py), not a copy
    assert model.kind == "choice"
    assert tuple(model.info["choices"]) == tuple(MODELS)
    assert model.info["default"] == DEFAULT_MODEL
    assert tuple(keys["FEM.Patch"].info["choices"]) == tuple(PATCHES)
    # branches the bundled examples alone do not take: SCUS weighting types, volumes,
    # rotation lists, Force
    assert "Grid.WeightingObject.Radius" in keys
    assert "Grid.WeightingObject.Height" in keys
    assert "Grid.WeightingObject.Files" in keys
    assert "Grid.WeightingObject.GeomObj[i].Labels.<label>.E" in keys
    assert "AcquisitionZone.Rotation.Axis" in keys
    assert keys["Grid.CellDim"].info["unit"] == "mm"
    assert "Force" in keys and "Indentation" in keys


def test_scene_reference_reports_missing_and_unknown_meanings(tmp_path):
    meanings = (ROOT / "docs" / "scene-keys.toml").read_text(encoding="utf-8")
    lines = [line for line in meanings.splitlines() if not line.startswith('"FEM.Model"')]
    lines.append('"FEM.Modell" = "a key the reader does not read"')
    toml = tmp_path / "scene-keys.toml"
    toml.write_text("\n".join(lines) + "\n", encoding="utf-8")
    text, problems = scene_keys.render(ROOT, toml)
    assert any("'FEM.Model'" in p and "has no meaning" in p for p in problems), problems
    assert any("'FEM.Modell'" in p and "not a key" in p for p in problems), problems
    assert "| `Model` | one of `\"auto\"`" in text


def test_committed_meanings_match_the_reader():
    _, problems = scene_keys.render(ROOT, ROOT / "docs" / "scene-keys.toml")
    assert problems == []


def test_tutorial_uses_outputs_only_of_the_current_notebook(tmp_path, monkeypatch):
    pytest.importorskip("sphinx")
    jupytext = pytest.importorskip("jupytext")
    nbformat = pytest.importorskip("nbformat")
    import sonofem_docs

    src = tmp_path / "01_tiny.py"
    src.write_text("# %% [markdown]\n# # Tiny\n#\n# text\n\n# %%\nprint(6 * 7)\n",
                   encoding="utf-8")
    executed = tmp_path / "executed"
    executed.mkdir()
    nb = jupytext.read(src)
    nb.cells[1].outputs = [nbformat.v4.new_output("stream", name="stdout", text="42\n")]
    nb.metadata["sonofem"] = {"source_sha256": sonofem_docs.source_sha256(src)}
    nbformat.write(nb, executed / "01_tiny.ipynb")
    monkeypatch.setattr(sonofem_docs, "EXECUTED", executed)
    out = tmp_path / "tutorials"
    title, status = sonofem_docs.render_notebook(src, out)
    page = (out / "01_tiny.md").read_text(encoding="utf-8")
    assert (title, status) == ("Tiny", "executed")
    assert "```text\n42\n```" in page
    src.write_text(src.read_text(encoding="utf-8") + "print(1)\n", encoding="utf-8")  # edited
    title, status = sonofem_docs.render_notebook(src, out)
    page = (out / "01_tiny.md").read_text(encoding="utf-8")
    assert status == "not executed"
    assert "42" not in page and "Shown without outputs" in page
