"""Exact extraction of the scatterers of an acquisition zone (reference configuration).

Nothing is stored per cell: a cell's scatterers are rebuilt on demand from the
cached tile, the cell's rotation and its amplitude stream (:mod:`scatterers.streams`),
so memory depends on the zone, not on the grid, and the same scatterer comes out
bit-identical whichever zone, chunk or process extracts it.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterator

import numpy as np

from phantoms.errors import SceneError
from phantoms.scene import Grid
from phantoms.zone import AcquisitionZone
from scatterers.cells import cell_index, cells_per_axis, decide_inside, intersecting_cells
from scatterers.model import Scatterers
from scatterers.streams import (
    cell_keys,
    normal_amplitudes,
    resolve_seed,
    rotation_indices,
    seed_key,
)
from scatterers.tiles import rotated_tiles

#: Scatterers generated per chunk (bounds the working memory to ~40 MB).
CHUNK_SCATTERERS = 1 << 18

WeightFn = Callable[[np.ndarray], np.ndarray]


def evaluate_weight(weight: WeightFn | None, positions_mm: np.ndarray) -> np.ndarray:
    """(N,) echogenicity weight at (N, 3) world positions (mm), checked; 1 when ``None``."""
    if weight is None:
        return np.ones(len(positions_mm))
    w = np.asarray(weight(positions_mm), dtype=np.float64)
    if w.shape != (len(positions_mm),):
        raise ValueError(
            f"weight must map (N, 3) positions in mm to an (N,) array; got shape {w.shape} "
            f"for N = {len(positions_mm)}"
        )
    if not np.all(np.isfinite(w)):
        bad = positions_mm[~np.isfinite(w)][0]
        raise ValueError(f"weight returned a non-finite value, e.g. at {bad.tolist()} mm")
    return w


def cell_scatterers(grid: Grid, ijk: np.ndarray, weight: WeightFn | None = None) -> Scatterers:
    """All scatterers of the given cells, in cell order then tile order.

    Parameters
    ----------
    grid : Grid
    ijk : (M, 3) array_like of int
        Cell coordinates (i, j, k), each in ``0..n-1``.
    weight : callable, optional
        (N, 3) world mm -> (N,) echogenicity weight; ``None`` means 1.

    Returns
    -------
    Scatterers
        ``M * S`` scatterers (S = tile size).
    """
    shape = cells_per_axis(grid)
    ijk = np.asarray(ijk, dtype=np.int64).reshape(-1, 3)
    pos, cells, keys, _ = _positions(grid, shape, ijk)
    n = pos.shape[1]
    samples = np.arange(n, dtype=np.int32)
    pos = pos.reshape(-1, 3)
    amp = normal_amplitudes(np.repeat(keys, n), np.tile(samples, len(cells)))
    if weight is not None:
        amp *= evaluate_weight(weight, pos)
    return Scatterers(pos, amp, np.repeat(cells, n), np.tile(samples, len(cells)))


def _cell_streams(grid: Grid, shape, ijk: np.ndarray):
    """Cell indices (M,), stream keys (M,), rotation indices (M,) and scaled tiles."""
    seed = resolve_seed(grid.fixed_seed)
    cell_mm = float(grid.cell_dim_mm)
    scaled = _scaled_tiles(
        grid.sampler, int(grid.samples_per_cell), seed, bool(grid.use_rot), cell_mm
    )
    cells = cell_index(ijk, shape)
    keys = cell_keys(seed_key(seed), cells)
    rot = rotation_indices(keys) if len(scaled) > 1 else np.zeros(len(cells), np.intp)
    return cells, keys, rot, scaled


def _world(scaled, rot, ijk, cell_mm: float, c_idx=None, s_idx=None) -> np.ndarray:
    """World positions in mm: all samples ((M, S, 3)), or the picked pairs ((K, 3)).

    ``c_idx, s_idx`` (K,) pick (cell, sample) pairs; without them every sample of
    every cell is returned.

    Position of sample ``s`` of cell ``(i, j, k)``: ``CellDim * rotated_tile[r, s] +
    (i, j, k) * CellDim`` (one rounding each), computed the same way on every path,
    hence bit-identical across zones, chunks and processes.
    """
    if c_idx is None:
        pos = np.take(scaled, rot, axis=0)
        pos += (ijk.astype(np.float64) * cell_mm)[:, None, :]
        return pos
    return scaled[rot[c_idx], s_idx] + ijk[c_idx].astype(np.float64) * cell_mm


def _positions(grid: Grid, shape, ijk: np.ndarray):
    """(M, S, 3) world positions of the cells' scatterers, their indices, keys, rotations."""
    cells, keys, rot, scaled = _cell_streams(grid, shape, ijk)
    return _world(scaled, rot, ijk, float(grid.cell_dim_mm)), cells, keys, rot


@functools.lru_cache(maxsize=32)
def _scaled_tiles(sampler: str, samples_per_cell: int, seed: int, use_rot: bool, cell_mm: float):
    """(R, S, 3) rotated tiles times CellDim, mm (cached, read-only)."""
    scaled = rotated_tiles(sampler, samples_per_cell, seed, use_rot) * cell_mm
    scaled.setflags(write=False)
    return scaled


def _interior_cells(zone: AcquisitionZone, ijk: np.ndarray, cell_mm: float) -> np.ndarray:
    """(M,) bool: cells whose closed box lies inside the zone by more than 1e-6 CellDim.

    Their scatterers are all inside (positions stay within 1e-12 mm of their cell),
    so they are kept without a per-point test.
    """
    centres = (ijk.astype(np.float64) + 0.5) * cell_mm
    local = (centres - np.asarray(zone.position_mm, float)) @ zone.rotation  # depth, elev, lat
    reach = np.abs(zone.rotation).T @ np.full(3, 0.5 * cell_mm) + 1e-6 * cell_mm
    return (
        (local[:, 0] - reach[0] >= 0.0)
        & (local[:, 0] + reach[0] <= zone.depth_mm)
        & (np.abs(local[:, 1]) + reach[1] <= zone.height_mm / 2)
        & (np.abs(local[:, 2]) + reach[2] <= zone.width_mm / 2)
    )


def _check_zone(zone: AcquisitionZone) -> None:
    for name, value in (
        ("Width", zone.width_mm),
        ("Height", zone.height_mm),
        ("Depth", zone.depth_mm),
    ):
        if not np.isfinite(value) or value <= 0:
            raise SceneError(
                f"must be a positive length in mm, got {value!r}",
                field=f"AcquisitionZone.Dimension.{name}",
            )
    if not np.all(np.isfinite(zone.position_mm)):
        raise SceneError(f"must be finite, got {zone.position_mm}", "AcquisitionZone.Position")


def extract(grid: Grid, zone: AcquisitionZone, weight: WeightFn | None = None) -> Scatterers:
    """The scatterers inside ``zone`` (reference configuration), exactly.

    Every cell intersecting the (arbitrarily rotated) zone box is generated (see
    :func:`scatterers.cells.intersecting_cells`), none is missed and no other cell
    is touched; its scatterers are kept when ``zone.contains`` them (boundary
    included). Work is chunked by :data:`CHUNK_SCATTERERS`, so the peak memory is
    about twice the output (~45 bytes per kept scatterer) plus ~50 MB, whatever the
    grid size.

    Parameters
    ----------
    grid : Grid
        Cell grid (``CellDim`` must divide every ``Dimension``).
    zone : AcquisitionZone
        Zone in world coordinates, mm.
    weight : callable, optional
        (N, 3) world mm -> (N,) echogenicity weight (e.g. ``Phantom.weight``),
        evaluated at the kept scatterers only; ``None`` means 1.

    Returns
    -------
    Scatterers
        In a deterministic order (per chunk of cells: the cells wholly inside
        first); compare frames through ``identity``, not through the order.

    Raises
    ------
    phantoms.SceneError
        Bad grid settings, or a zone that lies wholly outside the grid.
    """
    parts = list(iter_chunks(grid, zone))
    if not parts:
        return Scatterers.empty()
    pos, amp, cells, samples = concatenate_parts(parts)
    del parts
    if weight is not None:
        amp *= evaluate_weight(weight, pos)
    return Scatterers(pos, amp, cells, samples)


def iter_chunks(grid: Grid, zone: AcquisitionZone) -> Iterator[tuple[np.ndarray, ...]]:
    """The zone's scatterers chunk by chunk (at most ~:data:`CHUNK_SCATTERERS` each).

    Yields
    ------
    positions_mm : (K, 3) ndarray
        World positions, mm (reference configuration).
    normals : (K,) ndarray
        N(0, 1) draws (amplitudes before the echogenicity weight).
    cell_index : (K,) int64 ndarray
    sample_index : (K,) int32 ndarray

    Raises
    ------
    phantoms.SceneError
        Bad grid settings, or a zone that lies wholly outside the grid.
    """
    shape = cells_per_axis(grid)
    _check_zone(zone)
    per_chunk = max(1, CHUNK_SCATTERERS // int(grid.samples_per_cell))
    touched = False
    for block in intersecting_cells(zone, shape, float(grid.cell_dim_mm)):
        touched = True
        for start in range(0, len(block), per_chunk):
            yield from _chunk(grid, shape, zone, block[start : start + per_chunk])
    if not touched:
        raise SceneError(
            f"the acquisition zone (corners from {zone.corners_mm().min(0).round(3).tolist()} to "
            f"{zone.corners_mm().max(0).round(3).tolist()} mm) lies wholly outside the grid "
            f"[0, {list(grid.dimension_mm)}] mm; move AcquisitionZone.Position into the block",
            field="AcquisitionZone.Position",
        )


def concatenate_parts(parts: list[tuple[np.ndarray, ...]]) -> tuple[np.ndarray, ...]:
    """Join chunk tuples column by column (always copies: no views of temporaries)."""
    if len(parts) == 1:
        return tuple(p.copy() for p in parts[0])
    return tuple(np.concatenate(p) for p in zip(*parts, strict=True))


def _chunk(grid: Grid, shape, zone: AcquisitionZone, ijk: np.ndarray):
    """Kept scatterers of one chunk of cells: wholly-inside cells first, then the rest."""
    cells, keys, rot, scaled = _cell_streams(grid, shape, ijk)
    n = scaled.shape[1]
    samples = np.arange(n, dtype=np.int32)
    cell_mm = float(grid.cell_dim_mm)
    interior = _interior_cells(zone, ijk, cell_mm)
    out = []
    if interior.any():
        pos = _world(scaled, rot[interior], ijk[interior], cell_mm).reshape(-1, 3)
        s_in = np.tile(samples, len(pos) // n)
        amp = normal_amplitudes(np.repeat(keys[interior], n), s_in)
        out.append((pos, amp, np.repeat(cells[interior], n), s_in))
    if not interior.all():
        rest = ~interior
        ijk_r, rot_r = ijk[rest], rot[rest]
        inside = _inside_points(zone, scaled, rot_r, ijk_r, cell_mm)
        c_idx, s_idx = np.nonzero(inside)
        if len(c_idx):
            pos = _world(scaled, rot_r, ijk_r, cell_mm, c_idx, s_idx)
            amp = normal_amplitudes(keys[rest][c_idx], s_idx)
            out.append((pos, amp, cells[rest][c_idx], samples[s_idx]))
    return out


def _inside_points(zone: AcquisitionZone, scaled, rot, ijk, cell_mm: float) -> np.ndarray:
    """(M, S) bool ``zone.contains`` of the cells' scatterers, decided cheaply.

    Zone-frame coordinates are built as cell part + tile part (no per-point matrix
    product, no world positions), then decided by
    :func:`scatterers.cells.decide_inside`, which asks for the world positions of
    the few points near a face only.
    """
    rotation = zone.rotation
    cell_part = (ijk.astype(np.float64) * cell_mm - np.asarray(zone.position_mm, float)) @ rotation
    local = np.take(scaled @ rotation, rot, axis=0)
    local += cell_part[:, None, :]

    def world(mask):
        c_idx, s_idx = np.nonzero(mask)
        return _world(scaled, rot, ijk, cell_mm, c_idx, s_idx)

    return decide_inside(zone, local, world)
