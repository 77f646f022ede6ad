"""Scatterer counts per 1 mm^3 cell in the acquisition zone (thesis Table 4.7, Fig. 4.8)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from phantoms.zone import AcquisitionZone

ALIGNS = ("grid", "zone")
BIN_GROUPS = ("all", "full", "partial")


class CellCounts(NamedTuple):
    """Counts per lateral x depth cell and their statistics.

    Attributes
    ----------
    counts : (n_lateral, n_depth) ndarray of int
        Scatterers per cell (cells through the zone's whole elevation).
    mean, std : float
        Mean and population standard deviation of the counts of the selected
        cells (``bins``).
    total : int
        Scatterers counted (all cells).
    """

    counts: np.ndarray
    mean: float
    std: float
    total: int


def _edges(low: float, high: float, world_origin: float, cell_mm: float, align: str):
    """Bin edges covering [low, high] in probe coordinates.

    With ``grid`` the edges sit where the world coordinate ``world_origin + t`` is a
    multiple of ``cell_mm``.
    """
    if align == "zone":
        n = int(np.ceil((high - low) / cell_mm - 1e-9))
        return low + cell_mm * np.arange(n + 1)
    first = np.floor((low + world_origin) / cell_mm + 1e-9) * cell_mm - world_origin
    n = int(np.ceil((high - first) / cell_mm - 1e-9))
    return first + cell_mm * np.arange(n + 1)


def _coverage(edges: np.ndarray, low: float, high: float) -> np.ndarray:
    """(n,) fraction of each bin inside [low, high]."""
    inside = np.clip(edges[1:], low, high) - np.clip(edges[:-1], low, high)
    return inside / np.diff(edges)


def cell_counts(
    points_probe_mm,
    zone: AcquisitionZone,
    cell_mm: float = 1.0,
    *,
    align: str = "grid",
    bins: str = "all",
) -> CellCounts:
    """Count scatterers per ``cell_mm`` square of the (lateral, depth) plane.

    The thesis zone is 1 mm high, so its 1 mm^3 grid cells tile lateral x depth.

    Parameters
    ----------
    points_probe_mm : (N, 3) array_like
        Scatterers in the probe frame (lateral, elevation, depth), mm, e.g.
        ``Scatterers.in_probe_frame(zone)``.
    zone : AcquisitionZone
        The zone (lateral ``-W/2..W/2``, depth ``0..D``).
    cell_mm : float
        Cell edge, mm.
    align : {"grid", "zone"}
        ``grid``: cell edges where the world coordinate along the lateral (depth)
        direction is a multiple of ``cell_mm``: the grid's own cells for a zone
        aligned with the world axes, as in thesis Fig. 4.8 (its lateral border
        cells are half cells). ``zone``: edges from the zone's lateral edge and
        from the probe face.
    bins : {"all", "full", "partial"}
        Cells the mean and std describe: all cells, cells wholly inside the zone,
        or the border cells that the zone only partly covers (thesis Table 4.7
        reports the ``full`` and ``partial`` groups).

    Returns
    -------
    CellCounts
    """
    if align not in ALIGNS:
        raise ValueError(f"align must be one of {ALIGNS}, got {align!r}")
    if bins not in BIN_GROUPS:
        raise ValueError(f"bins must be one of {BIN_GROUPS}, got {bins!r}")
    if not cell_mm > 0:
        raise ValueError(f"cell_mm must be > 0, got {cell_mm!r}")
    p = np.asarray(points_probe_mm, float).reshape(-1, 3)
    origin = np.asarray(zone.position_mm, float)
    half_w = zone.width_mm / 2
    lat_edges = _edges(-half_w, half_w, origin @ zone.lateral_direction, cell_mm, align)
    dep_edges = _edges(0.0, zone.depth_mm, origin @ zone.depth_direction, cell_mm, align)
    counts = np.histogram2d(p[:, 0], p[:, 2], bins=[lat_edges, dep_edges])[0].astype(np.int64)
    cover = np.outer(_coverage(lat_edges, -half_w, half_w), _coverage(dep_edges, 0, zone.depth_mm))
    full = cover >= 1 - 1e-9
    select = {"all": cover > 0, "full": full, "partial": (cover > 0) & ~full}[bins]
    if not select.any():
        raise ValueError(f"no {bins} cells in this zone at cell_mm = {cell_mm}")
    chosen = counts[select]
    return CellCounts(counts, float(chosen.mean()), float(chosen.std()), int(counts.sum()))
