"""What scatters and where it moved: SCUS-style stratified scatterers.

NumPy, with optional numba kernels that give the same bits (never imports
dolfinx; :mod:`scatterers.backend`). A grid of cubic cells, one unit tile
of ``SamplesPerCell`` points per sampler reused in every cell, a per-cell
rotation and N(0, 1) amplitudes from a counter-based stream keyed by
(FixedSeed, cell index): nothing is stored per cell, so any zone of any grid is
extracted exactly, coherently across frames, in memory set by the zone alone.

Main entry points: :func:`extract` (reference configuration),
:func:`deformed_frame` (thesis section 3.3, steps 2-5), :func:`write` /
:func:`read` (SCUS's RAW, PROJECTED, SPACE; NPZ, HDF5), :func:`cell_counts`
(thesis Table 4.7); weight functions: :mod:`scatterers.weighting`.

:mod:`scatterers.analysis` and :mod:`scatterers.deform` are imported when one of their
names is first asked for (``sonofem scatterers``, SCUS's job, does not need them).
"""

import importlib

from scatterers.cells import cell_index, cells_per_axis, intersecting_cells, zone_contains
from scatterers.extraction import cell_scatterers, extract, iter_chunks
from scatterers.io import (
    MODES,
    TextHeader,
    element_box_corners,
    read,
    read_header,
    read_space_header,
    read_zone,
    write,
)
from scatterers.model import Scatterers
from scatterers.streams import resolve_seed
from scatterers.tiles import cube_rotations, rotated_tiles, tile

__all__ = [
    "MODES",
    "CellCounts",
    "Scatterers",
    "TextHeader",
    "augmented_zone",
    "cell_counts",
    "cell_index",
    "cell_scatterers",
    "cells_per_axis",
    "cube_rotations",
    "deformed_frame",
    "displace",
    "element_box_corners",
    "extract",
    "intersecting_cells",
    "iter_chunks",
    "probe_offset",
    "read",
    "read_header",
    "read_space_header",
    "read_zone",
    "resolve_seed",
    "rotated_tiles",
    "tile",
    "write",
    "zone_contains",
]

_LAZY = {
    "CellCounts": "scatterers.analysis",
    "cell_counts": "scatterers.analysis",
    "augmented_zone": "scatterers.deform",
    "deformed_frame": "scatterers.deform",
    "displace": "scatterers.deform",
    "probe_offset": "scatterers.deform",
}


def __getattr__(name: str):
    """The names of :data:`_LAZY`, imported on first use (PEP 562)."""
    if name not in _LAZY:
        raise AttributeError(f"module 'scatterers' has no attribute {name!r}")
    value = getattr(importlib.import_module(_LAZY[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
