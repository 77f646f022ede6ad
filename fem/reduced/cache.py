"""The on-disk cache of trained reduced responses (HDF5, :mod:`fem.realtime.cache`).

Keyed by :func:`fem.reduced.train.description`: the scene (every field), the training
grid, the lattice spacing, whether it was validated, the sha256 of the fem and phantoms
sources and the dolfinx version, so a scene or code change trains a new entry. An entry
that cannot be read back (truncated, not HDF5, another key or format, arrays that do not
fit together) is trained again and overwritten, never used.
"""

from __future__ import annotations

import sys

from fem.realtime import cache
from fem.reduced import train as training
from fem.reduced.response import ReducedResponse

PREFIX = "reduced_response"


def load_entry(path, key: str) -> ReducedResponse | None:
    """The response stored at ``path`` for ``key``, or None (absent, foreign or damaged)."""
    entry = cache.load(path, key)
    if entry is None:
        return None
    try:
        return ReducedResponse.from_arrays(*entry, key=key)
    except (KeyError, ValueError, TypeError):
        return None


DEPTH_STEPS = 6
"""Training depths at least (the default depth step is ``min(0.5 mm, max depth / 6)``): on
the small test scene a 1 mm path trained every 0.5 mm was 45 um and 6.6 % (force) off its
validation paths, every 0.25 mm 9 um and 0.4 % (tests/test_reduced.py)."""


def reduced_response(scene, slides_mm, max_depth_mm: float, *, depth_step_mm=None,
                     spacing_mm=0.25, order=("cubic", "cubic"), validate=True, cache_dir=None,
                     use_cache=True, progress=None, budget=None) -> ReducedResponse:
    """A trained reduced response of ``scene``, read from the cache when it is there.

    Parameters are those of :func:`fem.reduced.train.train` (``depth_step_mm`` default
    :data:`DEPTH_STEPS`); ``cache_dir`` (default
    :func:`fem.realtime.cache.cache_dir`) and ``use_cache`` (False: train, do not write).

    Returns
    -------
    ReducedResponse
        ``key`` is its cache key; ``timings["cache_read_s"]`` when read.
    """
    import time

    if depth_step_mm is None:
        depth_step_mm = min(0.5, float(max_depth_mm) / DEPTH_STEPS)
    slides, depths = training.training_grid(slides_mm, float(max_depth_mm), float(depth_step_mm))
    key = cache.cache_key({**training.description(scene, slides, depths, spacing_mm, validate),
                           "order": list(order)})
    path = cache.entry_path(key, cache_dir, prefix=PREFIX)
    if use_cache:
        start = time.perf_counter()
        found = load_entry(path, key)
        if found is not None:
            found.timings["cache_read_s"] = time.perf_counter() - start
            return found
        if path.exists():
            say = progress or (lambda t: print(f"sonofem: {t}", file=sys.stderr, flush=True))
            say(f"reduced response: cache entry {path.name} is unreadable or foreign: training "
                "it again")
    response = training.train(scene, slides, float(max_depth_mm), depth_step_mm=depth_step_mm,
                              spacing_mm=spacing_mm, order=order, validate=validate,
                              progress=progress, budget=budget)
    response.key = key
    if use_cache:
        arrays, attrs = response.to_arrays()
        path.parent.mkdir(parents=True, exist_ok=True)
        cache.save(path, key, arrays, attrs)
        response.timings["cache_bytes"] = path.stat().st_size
    return response
