"""Exact extraction of the scatterers of an acquisition zone (reference configuration).

Nothing is stored per cell: a cell's scatterers are rebuilt on demand from the
cached tile, the cell's rotation and its amplitude stream (:mod:`scatterers.streams`),
so memory depends on the zone, not on the grid, and the same scatterer comes out
bit-identical whichever zone, chunk, process or backend extracts it.

Per-cell work (indices, keys, rotations, the cells wholly inside the zone) is
NumPy; the per-point work (positions, the point-in-zone test, the uniforms of
Box-Muller) is NumPy or numba kernels (:mod:`scatterers.backend`), with
bit-identical results.
"""

from __future__ import annotations

import functools
from collections.abc import Iterator
from typing import NamedTuple

import numpy as np

from phantoms.errors import SceneError
from phantoms.scene import Grid
from phantoms.zone import AcquisitionZone
from scatterers import backend as _backend
from scatterers.cells import (
    cell_index,
    cells_per_axis,
    decide_inside,
    face_tolerance,
    intersecting_cells,
)
from scatterers.model import Scatterers
from scatterers.streams import (
    box_muller,
    cell_keys,
    normal_amplitudes,
    resolve_seed,
    rotation_indices,
    seed_key,
    uniform_pairs,
)
from scatterers.tiles import rotated_tiles
from scatterers.weighting import WeightFn, evaluate_weight

#: Scatterers generated per chunk (bounds the working memory to ~40 MB).
CHUNK_SCATTERERS = 1 << 18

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


def extract(
    grid: Grid,
    zone: AcquisitionZone,
    weight: WeightFn | None = None,
    *,
    backend: str | None = None,
) -> Scatterers:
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
        (N, 3) world mm -> (N,) echogenicity weight (e.g. ``Phantom.weight``; see
        :mod:`scatterers.weighting`), evaluated once at the kept scatterers; ``None``
        means 1.
    backend : {"auto", "numba", "numpy"}, optional
        Who does the per-point work (:mod:`scatterers.backend`; default
        ``SONOFEM_SCATTERERS_BACKEND`` or ``auto``). Every backend gives the same bits.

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
    kernels = _kernels(grid, zone, backend)
    plans = list(_plans(grid, zone, kernels))
    total = sum(plan.count for plan in plans)
    if total == 0:
        return Scatterers.empty()
    out = _Output.allocate(total)
    offset = 0
    for plan in plans:
        _fill(plan, out, offset, kernels)
        offset += plan.count
    del plans
    threads = 1 if kernels is None else kernels["threads"]
    pos, amp, cells = out.positions, out.normals(threads), out.cells
    samples = out.samples
    if weight is not None:
        amp *= evaluate_weight(weight, pos, kernels)
    return Scatterers(pos, amp, cells, samples)


def expected_count(grid: Grid, zone: AcquisitionZone) -> float:
    """Scatterers expected in the zone: its volume in cells times SamplesPerCell."""
    volume = float(zone.width_mm) * float(zone.height_mm) * float(zone.depth_mm)
    return volume / float(grid.cell_dim_mm) ** 3 * int(grid.samples_per_cell)


def iter_chunks(
    grid: Grid, zone: AcquisitionZone, *, backend: str | None = None,
    chunk_scatterers: int | None = None,
) -> Iterator[tuple[np.ndarray, ...]]:
    """The zone's scatterers chunk by chunk (at most ~:data:`CHUNK_SCATTERERS` each).

    Parameters
    ----------
    grid, zone
        As in :func:`extract`.
    backend : str, optional
        As in :func:`extract`.
    chunk_scatterers : int, optional
        Scatterers generated per chunk (default :data:`CHUNK_SCATTERERS`). The
        scatterers do not depend on it; their order does (each chunk's cells wholly
        inside the zone come first).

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
    kernels = _kernels(grid, zone, backend)
    threads = 1 if kernels is None else kernels["threads"]
    for plan in _plans(grid, zone, kernels, chunk_scatterers):
        if plan.count:
            out = _Output.allocate(plan.count)
            _fill(plan, out, 0, kernels)
            yield out.positions, out.normals(threads), out.cells, out.samples


def _kernels(grid: Grid, zone: AcquisitionZone, backend: str | None):
    """The numba kernels if they do this extraction's per-point work, else ``None``."""
    if _backend.use_numba(backend, expected_count(grid, zone)):
        return _backend.kernels()
    return None


class _Plan(NamedTuple):
    """One chunk of cells: what to generate (decided), before generating it.

    ``ijk, rot, keys, cells`` are per cell; the ``interior`` cells give all their
    samples, the others the ``(c_idx, s_idx)`` pairs (into the non-interior cells).
    ``scaled``: the (R, S, 3) rotated tiles times CellDim (mm).
    """

    scaled: np.ndarray
    cell_mm: float
    ijk: np.ndarray
    rot: np.ndarray
    keys: np.ndarray
    cells: np.ndarray
    interior: np.ndarray
    c_idx: np.ndarray
    s_idx: np.ndarray
    count: int


class _Output(NamedTuple):
    """Generated scatterers: positions (K, 3) mm, Box-Muller uniforms, identities."""

    positions: np.ndarray
    u1: np.ndarray
    u2: np.ndarray
    cells: np.ndarray
    samples: np.ndarray

    @classmethod
    def allocate(cls, n: int) -> _Output:
        """Uninitialised arrays for ``n`` scatterers, views of one block of 52 n bytes.

        One block rather than five arrays: NumPy backs blocks of 4 MB and more with
        transparent huge pages, so first touching the output costs a few page faults
        instead of one per 4 kB (measured: 0.3 ms instead of 6 ms for 150k scatterers).
        """
        block = np.empty(52 * n, np.uint8)
        return cls(
            block[: 24 * n].view(np.float64).reshape(n, 3),
            block[24 * n : 32 * n].view(np.float64),
            block[32 * n : 40 * n].view(np.float64),
            block[40 * n : 48 * n].view(np.int64),
            block[48 * n :].view(np.int32),
        )

    def normals(self, threads: int = 1) -> np.ndarray:
        """N(0, 1) draws from the uniforms, computed in place of ``u1`` (and ``u2``).

        With ``threads > 1`` the arrays are cut in as many slices, done by NumPy in
        Python threads (its ufuncs release the GIL): element-wise, the same bits.
        """
        n = len(self.u1)
        if threads <= 1 or n < PARALLEL_MIN_SCATTERERS:
            return box_muller(self.u1, self.u2, out=True)
        edges = np.linspace(0, n, threads + 1).astype(int)
        cuts = [slice(a, b) for a, b in zip(edges[:-1], edges[1:], strict=True)]
        list(_pool(threads).map(lambda c: box_muller(self.u1[c], self.u2[c], out=True), cuts))
        return self.u1


#: Below this many scatterers Box-Muller stays in one thread.
PARALLEL_MIN_SCATTERERS = 100_000


@functools.lru_cache(maxsize=4)
def _pool(threads: int):
    from concurrent.futures import ThreadPoolExecutor

    return ThreadPoolExecutor(max_workers=threads, thread_name_prefix="sonofem-box-muller")


def _plans(grid: Grid, zone: AcquisitionZone, kernels=None,
           chunk_scatterers: int | None = None) -> Iterator[_Plan]:
    """The plan of every chunk of cells touching the zone, in a fixed order.

    Raises
    ------
    phantoms.SceneError
        Bad grid settings, or a zone that lies wholly outside the grid.
    """
    shape = cells_per_axis(grid)
    _check_zone(zone)
    per_chunk = max(1, (chunk_scatterers or CHUNK_SCATTERERS) // int(grid.samples_per_cell))
    touched = False
    for block in intersecting_cells(zone, shape, float(grid.cell_dim_mm)):
        touched = True
        for start in range(0, len(block), per_chunk):
            yield _plan(grid, shape, zone, block[start : start + per_chunk], kernels)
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


def _plan(grid: Grid, shape, zone: AcquisitionZone, ijk: np.ndarray, kernels=None) -> _Plan:
    """Decide which scatterers of a chunk of cells are kept (the point test included)."""
    cells, keys, rot, scaled = _cell_streams(grid, shape, ijk)
    interior = _interior_cells(zone, ijk, float(grid.cell_dim_mm))
    n_interior = int(interior.sum())
    if n_interior < len(ijk):
        rest = ~interior
        cell_mm = float(grid.cell_dim_mm)
        inside = _inside_points(zone, scaled, rot[rest], ijk[rest], cell_mm, kernels)
        c_idx, s_idx = np.nonzero(inside) if kernels is None else inside
    else:
        c_idx = s_idx = np.empty(0, np.intp)
    count = n_interior * scaled.shape[1] + len(c_idx)
    return _Plan(scaled, float(grid.cell_dim_mm), ijk, rot, keys, cells, interior, c_idx, s_idx,
                 count)


def _fill(plan: _Plan, out: _Output, offset: int, kernels=None) -> None:
    """Generate a plan's scatterers into ``out[offset : offset + plan.count]``.

    Cells wholly inside first (cell order, then tile order), then the kept samples of
    the other cells (C order of ``(c_idx, s_idx)``). ``kernels``: the numba kernels
    (:func:`scatterers.backend.kernels`) or ``None`` for NumPy: the same expressions
    (see :mod:`scatterers.kernels`), the same bits.
    """
    n = plan.scaled.shape[1]
    interior = plan.interior
    parts = []
    if interior.any():
        parts.append((plan.ijk[interior], plan.rot[interior], plan.keys[interior],
                      plan.cells[interior], None, None))
    if len(plan.c_idx):
        rest = ~interior
        parts.append((plan.ijk[rest], plan.rot[rest], plan.keys[rest], plan.cells[rest],
                      plan.c_idx, plan.s_idx))
    for ijk, rot, keys, cells, c_idx, s_idx in parts:
        k = len(rot) * n if c_idx is None else len(c_idx)
        view = _Output(*(a[offset : offset + k] for a in out))
        _generate(plan.scaled, plan.cell_mm, ijk, rot, keys, cells, c_idx, s_idx, view, kernels)
        offset += k


def _generate(scaled, cell_mm, ijk, rot, keys, cells, c_idx, s_idx, out: _Output, kernels):
    """All samples of the cells (``c_idx is None``) or the picked pairs, into ``out``."""
    n = scaled.shape[1]
    if kernels is not None:
        if c_idx is None:
            kernels["interior"](scaled, rot, ijk, cell_mm, keys, cells, *out)
        else:
            kernels["picked"](c_idx, s_idx, scaled, rot, ijk, cell_mm, keys, cells, *out)
        return
    if c_idx is None:
        out.positions[:] = _world(scaled, rot, ijk, cell_mm).reshape(-1, 3)
        samples = np.tile(np.arange(n, dtype=np.int32), len(rot))
        out.u1[:], out.u2[:] = uniform_pairs(np.repeat(keys, n), samples)
        out.cells[:] = np.repeat(cells, n)
    else:
        out.positions[:] = _world(scaled, rot, ijk, cell_mm, c_idx, s_idx)
        samples = s_idx
        out.u1[:], out.u2[:] = uniform_pairs(keys[c_idx], s_idx)
        out.cells[:] = cells[c_idx]
    out.samples[:] = samples


def _inside_points(zone: AcquisitionZone, scaled, rot, ijk, cell_mm: float, kernels=None):
    """(M, S) bool ``zone.contains`` of the cells' scatterers, decided cheaply.

    With ``kernels``, the kept ``(c_idx, s_idx)`` pairs in C order instead (what
    ``np.nonzero`` of the mask gives).

    Zone-frame coordinates are built as cell part + tile part (no per-point matrix
    product, no world positions), then decided by
    :func:`scatterers.cells.decide_inside` (or the same test in the numba kernel),
    which asks for the world positions of the few points near a face only.
    """
    rotation = zone.rotation
    cell_part = (ijk.astype(np.float64) * cell_mm - np.asarray(zone.position_mm, float)) @ rotation
    local_tiles = scaled @ rotation

    def world(mask):
        c_idx, s_idx = np.nonzero(mask)
        return _world(scaled, rot, ijk, cell_mm, c_idx, s_idx)

    if kernels is None:
        local = np.take(local_tiles, rot, axis=0)
        local += cell_part[:, None, :]
        return decide_inside(zone, local, world)
    limits = np.array([face_tolerance(zone), zone.depth_mm, zone.height_mm / 2, zone.width_mm / 2])
    size = len(rot) * scaled.shape[1]
    c_idx, s_idx, near = np.empty(size, np.intp), np.empty(size, np.intp), np.empty(size, bool)
    local_tiles = np.ascontiguousarray(local_tiles)
    k = kernels["select"](local_tiles, rot, cell_part, limits, c_idx, s_idx, near)
    c_idx, s_idx, near = c_idx[:k], s_idx[:k], near[:k]
    if near.any():  # the few points within the face band: zone.contains decides
        keep = ~near
        keep[near] = zone.contains(_world(scaled, rot, ijk, cell_mm, c_idx[near], s_idx[near]))
        c_idx, s_idx = c_idx[keep], s_idx[keep]
    return c_idx, s_idx
