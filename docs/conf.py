"""Sphinx configuration of sonofem's documentation site (``make docs``).

Built offline from Debian's packages (python3-sphinx, python3-myst-parser,
python3-numpydoc, python3-sphinx-rtd-theme; Debian 12 and 13). Pages are Markdown
(MyST). ``_ext/sonofem_docs.py`` writes the generated pages before the build reads
anything: the scene-key reference (from the scene reader itself), the tutorials
(from the notebooks, executed by the test suite when it ran), the changelog (git log)
and the table of contents (every docs/*.md page is listed, so pages added later
appear without an edit here).
"""

import os
import re
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(DOCS / "_ext"))
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("PYVISTA_OFF_SCREEN", "true")

project = "sonofem"
author = "the sonofem developers"
copyright = "2026, the sonofem developers"
release = version = "0.1.0"

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "sonofem_docs",
]

source_suffix = {".md": "markdown"}
root_doc = master_doc = "index"
exclude_patterns = ["_build", "_ext", "README.md", "**/.ipynb_checkpoints"]
templates_path = []

# MyST: `#anchor` links to headings up to level 4, $...$ maths, ::: fences.
myst_heading_anchors = 4
myst_enable_extensions = ["dollarmath", "colon_fence", "deflist", "substitution"]
# {{ live }}: docs/live.md (issue 27's page) once it exists, the labelled placeholder before
_LIVE = "/live" if (DOCS / "live.md").is_file() else "/guide/live"
myst_substitutions = {"live": f"{{doc}}`the live simulator <{_LIVE}>`"}

# Every page link, label and {doc}/{ref} must resolve (make docs runs with -W, nitpicky).
# Python cross-references inside docstrings (:func:`fem.solve`) are resolved where they
# can be and listed at the end of the build where they cannot (docs/_ext/sonofem_docs.py:
# "docstring references that resolve nowhere"), without failing it: seven people edit
# docstrings at once, and a private helper or an undocumented constant has no page.
nitpicky = True

autodoc_default_options = {"members": True, "undoc-members": True, "show-inheritance": False}
autodoc_member_order = "bysource"
autodoc_typehints = "none"  # numpydoc's Parameters sections carry the types and units
autodoc_mock_imports = []
autosummary_generate = False
numpydoc_show_class_members = False
numpydoc_xref_param_type = False
numpydoc_class_members_toctree = False



def _escape_bars(app, what, name, obj, options, lines):
    """Docstrings write ``|u_x|`` for a magnitude; reST would read a substitution."""
    for i, line in enumerate(lines):
        lines[i] = _BARS.sub(r"\\|\1\\|", line)


_BARS = re.compile(r"(?<![`\\])\|([^|`\s][^|`]*?)\|(?!`)")


def setup(app):
    """Docstring escaping and the ``mermaid`` fences of docs/architecture.md."""
    from pygments.lexers.special import TextLexer

    app.connect("autodoc-process-docstring", _escape_bars)
    app.add_lexer("mermaid", TextLexer)  # diagrams' source shown as text (no JS offline)


html_theme = "sphinx_rtd_theme"
html_title = "sonofem"
html_static_path = ["_static"]
html_css_files = ["sonofem.css"]
html_show_sourcelink = False
html_theme_options = {"navigation_depth": 3, "collapse_navigation": False}
