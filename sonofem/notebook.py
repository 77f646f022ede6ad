"""Where the notebooks find the repository's examples and put their figures."""

from __future__ import annotations

import os
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]


def example(name: str) -> Path:
    """Path of a bundled scene, e.g. ``example("breast_tumour.json")``."""
    return REPO_ROOT / "examples" / name


def output_dir() -> Path:
    """Figure folder: ``$SONOFEM_NOTEBOOK_OUT`` or ``notebooks/_out`` (created)."""
    out = Path(os.environ.get("SONOFEM_NOTEBOOK_OUT", REPO_ROOT / "notebooks" / "_out"))
    out.mkdir(parents=True, exist_ok=True)
    return out
