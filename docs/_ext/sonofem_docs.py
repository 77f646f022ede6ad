"""Sphinx extension writing sonofem's generated pages before a build reads its sources.

Written on ``config-inited`` (all are git-ignored, rewritten on every build):

- the scene-key reference, from the scene reader (:mod:`scene_keys`), put in place of
  the line ``<!-- generated: scene-keys -->`` of ``guide/scene.md`` as it is read;
- ``tutorials/*.md``: the notebooks (``notebooks/[0-9]*.py``). Where the test suite
  (``tests/test_notebooks.py``) has executed a notebook since its last edit, its
  executed copy in ``build/notebooks/`` (outputs and figures) is rendered; otherwise
  the notebook's cells without outputs, said at the top of the page. Nothing is
  executed here;
- ``api/*.md``: one page per package, autodoc of its public API (``__all__``);
- ``changelog.md``: from ``git log`` (one line per issue), after the deprecated names
  (:data:`DEPRECATED`);
- the tables of contents, in place of ``<!-- generated: toc-index -->`` (``index.md``)
  and ``<!-- generated: toc-guide -->`` (``guide/index.md``). Every ``docs/*.md`` page is listed
  (``bench-*.md`` under Benchmarks, ``architecture*.md`` under Architecture, ``live.md``
  in the user guide, any other under "More"), so pages added later need no edit here.

Problems found while generating (a scene key without a meaning) are Sphinx warnings:
errors under ``make docs`` (``-W``).
"""

from __future__ import annotations

import base64
import hashlib
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import scene_keys
from sphinx.util import logging

logger = logging.getLogger(__name__)
DOCS = Path(__file__).resolve().parents[1]
ROOT = DOCS.parent
EXECUTED = Path(os.environ.get("SONOFEM_EXECUTED_NOTEBOOKS", ROOT / "build" / "notebooks"))
PACKAGES = {
    "phantoms": "The scene: what the tissue is (reading, validating, volumes, poses).",
    "fem": "How it deforms: dolfinx elasticity (linear, neo-Hookean, contact, real time).",
    "scatterers": "What scatters and where it moved (SCUS's sampling, deformation).",
    "imaging": "What the probe sees: PSF convolution, SIMUS, B-mode, tracking.",
    "sonofem": "The pipeline, the command line and the notebooks' helpers.",
}
ANSI = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")
PROBLEMS: list[str] = []
INSERTS: dict[str, tuple[str, str]] = {}  # docname -> (marker line, generated Markdown)


def _write(path: Path, text: str) -> None:
    """Write only when changed (Sphinx then rebuilds only what changed)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.is_file() or path.read_text(encoding="utf-8") != text:
        path.write_text(text, encoding="utf-8")


# -- scene keys ------------------------------------------------------------------------------

def write_scene_keys() -> None:
    """Render the scene-key reference for ``guide/scene.md``."""
    text, problems = scene_keys.render(ROOT, DOCS / "scene-keys.toml")
    PROBLEMS.extend(problems)
    INSERTS["guide/scene"] = ("<!-- generated: scene-keys -->", text)


# -- tutorials -------------------------------------------------------------------------------

def source_sha256(path: Path) -> str:
    """The hash a notebook's executed copy carries (``tests/test_notebooks.py`` writes it)."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _fence(text: str, lang: str = "text", limit: int = 80) -> list[str]:
    lines = ANSI.sub("", text).rstrip("\n").splitlines()
    if len(lines) > limit:
        lines = [*lines[: limit // 2], f"... ({len(lines) - limit} lines left out) ...",
                 *lines[-limit // 2:]]
    ticks = "````" if any(line.startswith("```") for line in lines) else "```"
    return [ticks + lang, *lines, ticks, ""]


def _outputs(cell, name: str, index: int, files: Path) -> list[str]:
    out = []
    for j, o in enumerate(cell.get("outputs", [])):
        kind = o.get("output_type")
        if kind == "stream":
            out += _fence(o.get("text", ""))
        elif kind in ("display_data", "execute_result"):
            data = o.get("data", {})
            if "application/vnd.jupyter.widget-view+json" in data:
                out += ["*(Interactive sliders here in Jupyter: `make notebooks`.)*", ""]
            elif "image/png" in data:
                png = files / f"cell{index:02d}_{j}.png"
                png.parent.mkdir(parents=True, exist_ok=True)
                png.write_bytes(base64.b64decode(data["image/png"]))
                out += [f"![output of cell {index}]({files.name}/{png.name})", ""]
            elif "text/plain" in data:
                out += _fence(data["text/plain"])
        elif kind == "error":
            out += _fence("\n".join(o.get("traceback", [])))
    return out


def _saved_figure(name: str, png: str, files: Path, placed: set,
                  caption: str = "written by the cell above") -> list[str]:
    """A PNG the notebook saved (kept by the suite in ``build/notebooks/NAME/``), shown once."""
    source = EXECUTED / name / png
    if png in placed or not source.is_file():
        return []
    placed.add(png)
    files.mkdir(parents=True, exist_ok=True)
    shutil.copy2(source, files / png)
    return [f"![{png}]({files.name}/{png})", "", f"*`{png}`, {caption}.*", ""]


def render_notebook(py: Path, tutorials: Path) -> tuple[str, str]:
    """One notebook as a MyST page; returns (title, how it was rendered)."""
    import jupytext
    import nbformat

    name = py.stem
    executed = EXECUTED / f"{name}.ipynb"
    sha = source_sha256(py)
    nb, status = None, "not executed"
    if executed.is_file():
        candidate = nbformat.read(executed, as_version=4)
        if candidate.metadata.get("sonofem", {}).get("source_sha256") == sha:
            nb, status = candidate, "executed"
    if nb is None:
        nb = jupytext.read(py)
    files = tutorials / f"{name}_files"
    shutil.rmtree(files, ignore_errors=True)
    lines: list[str] = []
    placed: set[str] = set()
    title = name
    note = (f"Source: `notebooks/{py.name}` (a jupytext script: `python notebooks/{py.name}`, "
            "or `make notebooks` to open it in JupyterLab). ")
    if status == "executed":
        note += ("Rendered with the outputs of its run in the test suite "
                 f"(`tests/test_notebooks.py`, kernel of this build's machine); regenerate with "
                 f"`.venv/bin/python -m pytest tests/test_notebooks.py -k {name[:2]}` then "
                 "`make docs`.")
    else:
        note += ("**Shown without outputs**: the test suite has not executed this version of "
                 "it on this machine (`make test-here` executes the notebooks the suite runs, "
                 "then builds these pages with their figures; notebook 06 takes minutes and is "
                 "not run by the suite).")
    for i, cell in enumerate(nb.cells):
        src = cell.source.rstrip()
        if cell.cell_type == "markdown":
            if i == 0 and src.startswith("# "):
                first, _, rest = src.partition("\n")
                title = first[2:].strip()
                lines += [first, "", "```{note}", note, "```", "", rest, ""]
                continue
            lines += [src, ""]
        elif cell.cell_type == "code" and src:
            lines += _fence(src, "python", limit=10_000)
            lines += _outputs(cell, name, i, files)
            if status == "executed":  # the PNGs this cell saved (figures closed, not shown)
                for png in re.findall(r"[\"']([\w.+-]+\.png)[\"']", src):
                    lines += _saved_figure(name, png, files, placed)
    rest = sorted(p.name for p in (EXECUTED / name).glob("*.png")) if status == "executed" else []
    rest = [p for p in rest if p not in placed]
    if rest:
        lines += ["## Figures written by the notebook", ""]
        for png in rest:
            lines += _saved_figure(name, png, files, placed, "written by the notebook")
    if not lines or not lines[0].startswith("# "):
        lines = [f"# {title}", "", "```{note}", note, "```", "", *lines]
    text = "\n".join(lines) + "\n"
    text = re.sub(r"\]\((\.\./)?docs/([\w.-]+\.md)", r"](../\2", text)  # links to docs pages
    _write(tutorials / f"{name}.md", text)
    return title, status


def write_tutorials() -> None:
    """Render every notebook and the tutorials' index."""
    tutorials = DOCS / "tutorials"
    tutorials.mkdir(exist_ok=True)
    rows, names = [], []
    for py in sorted((ROOT / "notebooks").glob("[0-9]*.py")):
        title, status = render_notebook(py, tutorials)
        names.append(py.stem)
        rows.append(f"| [{py.stem[:2]}]({py.stem}.md) | {title} | {status} |")
    for stale in tutorials.glob("*.md"):
        if stale.stem not in names and stale.stem != "index":
            stale.unlink()
    _write(tutorials / "index.md", "\n".join([
        "# Tutorials", "",
        "The thesis's chapter 4 as notebooks (`notebooks/*.py`, jupytext scripts). The suite "
        "executes 01-05, 07 and 08 in a real kernel and checks their numbers "
        "(`tests/test_notebooks.py`); it keeps each executed copy in `build/notebooks/`, and "
        "`make docs` renders those copies with their figures. A notebook the suite has not "
        "run since its last edit is shown without outputs (last column). Open any of them in "
        "JupyterLab with `make notebooks`.", "",
        "| | notebook | this build |", "|---|---|---|", *rows, "",
        "```{toctree}", ":hidden:", "", *names, "```", ""]))


# -- API reference ---------------------------------------------------------------------------

def _modules(pkg: str) -> list[str]:
    """Every module of a package, dotted, in path order (``__init__`` as the package)."""
    base = ROOT / pkg
    out = []
    for f in sorted(base.rglob("*.py")):
        parts = f.relative_to(ROOT).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        if len(parts) > 1 and not any(p.startswith("_") for p in parts):
            out.append(".".join(parts))
    return out


def write_api() -> None:
    """One API page per package: its public API, then every module."""
    api = DOCS / "api"
    lines = ["# API reference", "",
             "Each package's public API (its `__all__`), then every module, from the NumPy-style "
             "docstrings. Imports flow phantoms -> fem -> scatterers -> imaging -> sonofem; "
             "only `fem` imports dolfinx.", "",
             "| package | what |", "|---|---|"]
    for pkg, what in PACKAGES.items():
        lines.append(f"| [`{pkg}`]({pkg}.md) | {what} |")
        body = [f"# `{pkg}`", "", what, "", "## Public API", "",
                "```{eval-rst}", f".. automodule:: {pkg}", "   :members:", "```", "",
                "## Modules", ""]
        for mod in _modules(pkg):
            body += [f"### `{mod}`", "", "```{eval-rst}", f".. automodule:: {mod}",
                     "   :members:", "```", ""]
        _write(api / f"{pkg}.md", "\n".join(body))
    lines += ["", "```{toctree}", ":hidden:", "", *PACKAGES, "```", ""]
    _write(api / "index.md", "\n".join(lines))


# -- changelog -------------------------------------------------------------------------------

DEPRECATED = (
    "2026-12-22, issue 24: the writers moved to `sonofem.io` (`sonofem.io.frame`, "
    "`sonofem.io.elastography`, `sonofem.io.output`, `sonofem.io.view`). `sonofem.frame_io` "
    "and `sonofem.elastography_io` still import, as aliases re-exporting the same names with "
    "a `DeprecationWarning`; they are removed in sonofem 0.2.0. The command line is "
    "unchanged.",
)
"""Changelog lines of deprecated names (git log names no removal), newest first."""


def write_changelog() -> None:
    """``changelog.md`` from ``git log``: the deprecated names, then one line per issue."""
    try:
        log = subprocess.run(["git", "log", "--format=%ad%x09%s", "--date=short"], cwd=ROOT,
                             capture_output=True, text=True, check=True, timeout=30).stdout
    except (OSError, subprocess.SubprocessError):
        log = ""
    issues: dict[int, dict] = {}
    other = 0
    for line in log.splitlines():
        date, _, subject = line.partition("\t")
        m = re.match(r"issues? (\d+)", subject)
        if not m:
            other += 1
            continue
        rec = issues.setdefault(int(m.group(1)), {"first": date, "last": date, "n": 0,
                                                  "subject": subject})
        rec["n"] += 1
        rec["first"], rec["subject"] = date, subject  # git log is newest first
    lines = ["# Changelog", "",
             "From `git log`, one line per issue (the work of an issue spans several commits; "
             "its first commit's subject is shown, shortened). Regenerated by every `make docs`. "
             f"{other} early commits name no issue.", "",
             "## Deprecated", "", *(f"- {line}" for line in DEPRECATED), "",
             "## Issues", "",
             "| issue | dates | commits | first commit |", "|---|---|---|---|"]
    for num in sorted(issues, reverse=True):
        r = issues[num]
        subj = r["subject"].split(":", 1)[-1].strip()
        subj = (subj[:117] + "...") if len(subj) > 120 else subj
        subj = subj.replace("|", "\\|").replace("`", "'").replace("*", "\\*").replace("_", "\\_")
        dates = r["first"] if r["first"] == r["last"] else f"{r['first']} - {r['last']}"
        lines.append(f"| {num} | {dates} | {r['n']} | {subj} |")
    _write(DOCS / "changelog.md", "\n".join(lines) + "\n")


# -- tables of contents ----------------------------------------------------------------------

GUIDE = ("scene", "volumes", "models", "poses", "realtime", "LIVE", "elastography", "mpi",
         "tradeoff", "imaging", "cli")
GUIDE_TITLES = {
    "scene": "The scene format", "volumes": "Image volumes", "models": "Models",
    "poses": "Poses and contact", "realtime": "Real time", "LIVE": "The live simulator",
    "elastography": "Elastography", "mpi": "MPI and clusters", "tradeoff": "Speed and accuracy",
    "imaging": "Imaging", "cli": "The sonofem command"}
GUIDE_WHAT = {
    "scene": "the JSON scene, every key (generated from the reader), overlaps, units.",
    "volumes": "labelled NIfTI, DICOM, NumPy or HDF5 volumes as tissue, one material per label.",
    "models": "linear, neo-Hookean, and when `auto` picks which; the probe face.",
    "poses": "turning, rocking (tilting) and fanning the probe; contact; where the image goes.",
    "realtime": "depth and force sweeps from one solve; a sliding probe (`sweep --path`).",
    "LIVE": "`sonofem live`, the probe moved by hand in the browser.",
    "elastography": "compression sequences: true and tracked motion and strain.",
    "mpi": "`mpirun -n N` for runs, sweeps and sequences; clusters.",
    "tradeoff": "presets, `FEM.Resolution`, `sonofem bench`.",
    "imaging": "the PSF, real MUST probes, SIMUS.",
    "cli": "every subcommand and option, the output files, errors."}
OWN_TOP = {"index", "getting-started", "changelog", "layout"}


def _toctree(caption: str, entries, maxdepth: int = 1) -> list[str]:
    return ["```{toctree}", f":caption: {caption}", f":maxdepth: {maxdepth}", "", *entries,
            "```", ""]


def write_toc() -> None:
    """The tables of contents, and the live simulator's placeholder page while needed."""
    top = sorted(p.stem for p in DOCS.glob("*.md"))
    live = (DOCS / "live.md").is_file()
    stub = DOCS / "guide" / "live.md"
    if live:
        stub.unlink(missing_ok=True)
    else:
        _write(stub, "\n".join([
            "# The live simulator (`sonofem live`)", "",
            "```{warning}",
            "**Placeholder.** `sonofem live` (issue 27) is being built; its page, "
            "`docs/live.md`, replaces this one in the site as soon as it lands.",
            "```", "",
            "The command will open a scanning simulator in the browser: "
            "`.venv/bin/sonofem live SCENE.json`, the probe moved by hand over the scene. "
            "Until then the [real-time view](realtime.md) (`sweep --path`, notebook 04's "
            "sliders) is the way to move a probe interactively.", ""]))
    guide = [("../live" if live else "live") if g == "LIVE" else g for g in GUIDE]
    bench = ([p for p in top if p in ("benchmarks", "measured")]
             + [p for p in top if p.startswith("bench-")])
    arch = ["layout"] + [p for p in top if p.startswith("architecture")]
    used = set(bench) | set(arch) | OWN_TOP | ({"live"} if live else set())
    more = [p for p in top if p not in used]
    index = (_toctree("Start", ["getting-started"])
             + _toctree("User guide", ["guide/index"], 2)
             + _toctree("Tutorials", ["tutorials/index"], 2)
             + _toctree("Reference", ["api/index"], 2)
             + _toctree("Benchmarks", bench)
             + _toctree("Architecture", arch)
             + (_toctree("More", more) if more else [])
             + _toctree("History", ["changelog"]))
    INSERTS["index"] = ("<!-- generated: toc-index -->", "\n".join(index))
    items = [f"- [{GUIDE_TITLES[g]}]({('../live' if live else 'live') if g == 'LIVE' else g}.md): "
             f"{GUIDE_WHAT[g]}" for g in GUIDE]
    INSERTS["guide/index"] = ("<!-- generated: toc-guide -->", "\n".join(
        [*items, "", "```{toctree}", ":hidden:", ":maxdepth: 1", "", *guide, "```", ""]))


def generate(app, config) -> None:
    """Write every generated page (``config-inited``)."""
    PROBLEMS.clear()
    write_toc()
    write_scene_keys()
    write_tutorials()
    write_api()
    write_changelog()


def report(app) -> None:
    """Report the problems found while generating as warnings (``builder-inited``)."""
    for problem in PROBLEMS:
        logger.warning(problem, type="sonofem", subtype="generated")


def inject(app, docname, source) -> None:
    """Put the generated Markdown in place of its marker line as the page is read."""
    if docname in INSERTS:
        marker, text = INSERTS[docname]
        if marker not in source[0]:
            logger.warning(f"{docname}: the line {marker} is missing", type="sonofem")
        source[0] = source[0].replace(marker, text)


def outdated(app, env, added, changed, removed):
    """The pages with generated parts are read again on every build."""
    return [d for d in INSERTS if d in env.found_docs]


OURS = tuple(f"{p}." for p in PACKAGES)
UNRESOLVED: set[tuple[str, str]] = set()


def missing_reference(app, env, node, contnode):
    """A Python reference no page defines: keep its text, note it when it names our code."""
    if node.get("refdomain") != "py":
        return None
    target = node.get("reftarget", "")
    if target.startswith(OURS) and "._" not in target and node.get("reftype") != "data":
        UNRESOLVED.add((env.docname, f"{node.get('reftype')}: {target}"))
    return contnode


def finished(app, exception) -> None:
    """List the docstring references that resolved nowhere (``build-finished``)."""
    if UNRESOLVED:
        print(f"docs: docstring references that resolve nowhere ({len(UNRESOLVED)}, not "
              "errors): " + "; ".join(sorted(ref for _, ref in UNRESOLVED)), file=sys.stderr)


def setup(app):
    """Register the extension's event handlers."""
    app.connect("missing-reference", missing_reference)
    app.connect("build-finished", finished)
    app.connect("config-inited", generate)
    app.connect("source-read", inject)
    app.connect("env-get-outdated", outdated)
    app.connect("builder-inited", report)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
