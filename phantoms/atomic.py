"""All-or-nothing file writes, shared by every package that writes results.

It lives in ``phantoms`` only because that is the package every other one may
import (the import chain runs phantoms -> fem -> scatterers -> imaging -> sonofem).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path


def current_umask() -> int:
    """The process's file-creation mask (read without changing it), e.g. ``0o022``."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary file beside ``path``; rename it onto ``path`` on success.

    Parameters
    ----------
    path : str or Path
        Final file name; its folder is created if missing.
    suffix : str, optional
        Suffix of the temporary name (default: that of ``path``), for writers
        that pick a format from it.

    Yields
    ------
    Path
        Where to write. On any exception (Ctrl-C included) it is deleted and
        ``path`` keeps its previous content.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(
        prefix=f".{target.name}.", suffix=target.suffix if suffix is None else suffix,
        dir=target.parent,
    )
    os.close(fd)
    os.chmod(tmp, 0o666 & ~current_umask())  # mkstemp makes 0600 files; results are ordinary files
    try:
        yield Path(tmp)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
