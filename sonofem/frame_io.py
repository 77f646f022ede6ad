"""Deprecated: the old name of :mod:`sonofem.io.frame` (the frame writers moved there).

``from sonofem import frame_io`` still works and gives the same functions, with one
:class:`DeprecationWarning` per process; import :mod:`sonofem.io.frame` instead. This alias
is removed in sonofem 0.2.0.
"""

import warnings

from sonofem.io.frame import (
    GRID_DPI,
    PANEL_INCHES,
    colour_bar_pixels,
    dolfinx_version,
    fem_attrs,
    frame_grid_pixels,
    montage_rows,
    scene_json,
    write_force_depth,
    write_frame_grid,
    write_frame_h5,
    write_frame_png,
    write_gif,
    write_montage,
)

__all__ = ["GRID_DPI", "PANEL_INCHES", "colour_bar_pixels", "dolfinx_version", "fem_attrs",
           "frame_grid_pixels", "montage_rows", "scene_json", "write_force_depth",
           "write_frame_grid", "write_frame_h5", "write_frame_png", "write_gif",
           "write_montage"]

warnings.warn("sonofem.frame_io is deprecated and removed in sonofem 0.2.0: import "
              "sonofem.io.frame (the same names)", DeprecationWarning, stacklevel=2)
