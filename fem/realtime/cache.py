"""On-disk cache of precomputed probe responses (HDF5), keyed by what they depend on.

The key is the sha256 of a canonical JSON description of everything the arrays
depend on (mesh axes, material of every cell, element, contact, bottom condition,
footprints, region, dolfinx version, format version): any change gives a new key,
hence a new file, so a stale file is never read for a changed scene. Files are
written atomically (:func:`phantoms.atomic.atomic_path`): a crash never leaves a
half-written entry under a valid name.

The folder is bounded in size (:func:`max_bytes`): after each write the least recently
used entries (a read marks an entry used) are removed until the entries fit
(:func:`evict`); ``sonofem cache list`` and ``sonofem cache clear``
(:mod:`sonofem.cache_command`) show and empty it.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

from phantoms.atomic import atomic_path

FORMAT_VERSION = 2
"""Bumped whenever the stored layout or the meaning of an array changes."""

ENV_VAR = "SONOFEM_CACHE_DIR"
"""Environment variable overriding the cache folder."""

MAX_GB_VAR = "SONOFEM_CACHE_MAX_GB"
"""Environment variable: the cache folder's size bound, GB (default :data:`DEFAULT_MAX_BYTES`)."""

DEFAULT_MAX_BYTES = 10 * 10**9
"""Default bound of the cache folder, bytes (10 GB: the thesis scene's linear probe response
at ``balanced`` is 765 MB, the 30 x 20 x 30 mm block's 2.68 GB, issue 26)."""

PREFIXES = ("probe_response", "reduced_response")
"""File name prefixes of the entries (:func:`entry_path`): the linear and the reduced response."""


def cache_dir(folder=None) -> Path:
    """The cache folder of the precomputed probe responses.

    ``folder``, else ``$SONOFEM_CACHE_DIR``, else ``$XDG_CACHE_HOME/sonofem`` (the XDG base
    directory specification; a relative value is ignored), else ``~/.cache/sonofem``.
    """
    if folder is not None:
        return Path(folder)
    env = os.environ.get(ENV_VAR)
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    if xdg and os.path.isabs(xdg):  # the specification ignores a relative path
        return Path(xdg) / "sonofem"
    return Path.home() / ".cache" / "sonofem"


def _canonical(value):
    """JSON-able form of ``value``; arrays become their dtype, shape and sha256."""
    if isinstance(value, np.ndarray):
        a = np.ascontiguousarray(value)
        return {"dtype": a.dtype.str, "shape": list(a.shape),
                "sha256": hashlib.sha256(a.tobytes()).hexdigest()}
    if isinstance(value, dict):
        return {str(k): _canonical(v) for k, v in sorted(value.items())}
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    if isinstance(value, (np.floating, float)):
        return float(value).hex()  # exact, no decimal rounding
    if isinstance(value, (np.integer, int, bool, str)) or value is None:
        return value.item() if isinstance(value, np.generic) else value
    raise TypeError(f"cannot hash a {type(value).__name__} into a cache key")


def cache_key(description: dict) -> str:
    """sha256 hex digest of a description (dict of str to scalars, lists or arrays)."""
    payload = {"format": FORMAT_VERSION, **description}
    text = json.dumps(_canonical(payload), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def entry_path(key: str, folder=None, prefix: str = "probe_response") -> Path:
    """File of the cache entry ``key``."""
    return cache_dir(folder) / f"{prefix}_{key}.h5"


def save(path, key: str, arrays: dict, attrs: dict) -> Path:
    """Write ``arrays`` (name -> ndarray) and scalar ``attrs`` to HDF5, atomically.

    Returns
    -------
    Path
        The written file.
    """
    import h5py

    path = Path(path)
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as h5:
        h5.attrs["key"] = key
        h5.attrs["format"] = FORMAT_VERSION
        for name, value in attrs.items():
            h5.attrs[name] = value
        for name, value in arrays.items():
            h5.create_dataset(name, data=np.asarray(value))
    evict(path.parent, keep=(path,))
    return path


def load(path, key: str):
    """Read an entry written by :func:`save`, or None when absent or not for ``key``.

    A file whose stored key differs from ``key`` (renamed, corrupted, or an older
    format) is ignored, never used.

    Returns
    -------
    (arrays, attrs) : tuple of dict, or None
    """
    import h5py

    path = Path(path)
    if not path.is_file():
        return None
    try:
        with h5py.File(path, "r") as h5:
            if h5.attrs.get("key") != key or int(h5.attrs.get("format", -1)) != FORMAT_VERSION:
                return None
            arrays = {name: h5[name][()] for name in h5.keys()}
            attrs = {name: h5.attrs[name] for name in h5.attrs.keys()}
    except OSError:  # truncated or not HDF5: treat as a miss, it will be rewritten
        return None
    touch(path)
    return arrays, attrs


def max_bytes() -> int:
    """The cache folder's size bound, bytes: ``$SONOFEM_CACHE_MAX_GB`` or the default.

    Raises
    ------
    phantoms.SceneError
        When the variable is not a number >= 0.
    """
    text = os.environ.get(MAX_GB_VAR, "").strip()
    if not text:
        return DEFAULT_MAX_BYTES
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not (value >= 0 and np.isfinite(value)):
        from phantoms.errors import SceneError

        raise SceneError(f"{MAX_GB_VAR}={text!r} is not a size in GB (a number >= 0)", MAX_GB_VAR)
    return int(value * 1e9)


def entries(folder=None) -> list[Path]:
    """The cache entries in the folder, most recently used first (by modification time)."""
    root = cache_dir(folder)
    if not root.is_dir():
        return []
    found = [p for p in root.iterdir() if p.is_file() and p.suffix == ".h5"
             and any(p.name.startswith(prefix + "_") for prefix in PREFIXES)]
    return sorted(found, key=lambda p: p.stat().st_mtime, reverse=True)


def touch(path) -> None:
    """Mark an entry used now (its modification time: the least-recently-used order)."""
    try:
        os.utime(path, None)
    except OSError:  # read-only cache: the order just stays
        pass


def evict(folder=None, keep=(), limit: int | None = None) -> list[Path]:
    """Remove the least recently used entries until the rest fit in ``limit`` bytes.

    Parameters
    ----------
    folder : path, optional
        Default :func:`cache_dir`.
    keep : sequence of path
        Never removed (the entry just written).
    limit : int, optional
        Default :func:`max_bytes`.

    Returns
    -------
    list of Path
        The removed files.
    """
    limit = max_bytes() if limit is None else int(limit)
    keep = {Path(p).resolve() for p in keep}
    found = entries(folder)
    total = sum(p.stat().st_size for p in found)
    removed = []
    for path in reversed(found):  # least recently used first
        if total <= limit:
            break
        if path.resolve() in keep:
            continue
        size = path.stat().st_size
        try:
            path.unlink()
        except FileNotFoundError:  # another process removed it
            pass
        total -= size
        removed.append(path)
    return removed
