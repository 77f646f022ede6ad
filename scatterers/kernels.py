"""numba kernels of the extraction's per-point work (see :mod:`scatterers.backend`).

Each kernel repeats, point by point, the NumPy expression of
:mod:`scatterers.extraction` it replaces, with the same IEEE operations in the
same order (``njit`` without fast-math: no reassociation, no fused multiply-add),
so the results are bit-identical. Compiled with ``cache=True``: numba stores the
machine code in ``__pycache__`` next to this file, or in its user-wide cache
(``NUMBA_CACHE_DIR``, else ``~/.cache``) when that is not writable.
"""

from __future__ import annotations

import numba
import numpy as np

from scatterers.streams import GOLDEN, MIX1, MIX2

#: u2 of Box-Muller: the low 32 bits times 2 pi 2^-32, as in streams.uniform_pairs.
U2_SCALE = 2.0 * np.pi * 2.0**-32
_MUL1, _MUL2, _GOLD = np.uint64(MIX1), np.uint64(MIX2), np.uint64(GOLDEN)
_S27, _S30, _S31, _S32 = np.uint64(27), np.uint64(30), np.uint64(31), np.uint64(32)
_LOW32 = np.uint64(0xFFFFFFFF)
_INV32 = 2.0**-32


@numba.njit(cache=True, inline="always")
def _mix(z):
    z = (z ^ (z >> _S30)) * _MUL1
    z = (z ^ (z >> _S27)) * _MUL2
    return z ^ (z >> _S31)


@numba.njit(cache=True, inline="always")
def _uniforms(key, sample, u1, u2, i):
    # stream value sample + 1 of the cell (streams.stream_values): counter sample + 2
    h = _mix(key + np.uint64(sample + 2) * _GOLD)
    u1[i] = (np.float64(h >> _S32) + 0.5) * _INV32
    u2[i] = np.float64(h & _LOW32) * U2_SCALE


@numba.njit(cache=True, inline="always")
def _interior_cell(c, scaled, rot, ijk, cell_mm, keys, cells, pos, u1, u2, cell_out, sample_out):
    n = scaled.shape[1]
    r = rot[c]
    ox = np.float64(ijk[c, 0]) * cell_mm
    oy = np.float64(ijk[c, 1]) * cell_mm
    oz = np.float64(ijk[c, 2]) * cell_mm
    key = keys[c]
    for s in range(n):
        i = c * n + s
        pos[i, 0] = scaled[r, s, 0] + ox
        pos[i, 1] = scaled[r, s, 1] + oy
        pos[i, 2] = scaled[r, s, 2] + oz
        _uniforms(key, s, u1, u2, i)
        cell_out[i] = cells[c]
        sample_out[i] = s


@numba.njit(cache=True, inline="always")
def _picked(i, c_idx, s_idx, scaled, rot, ijk, cell_mm, keys, cells, pos, u1, u2, cell_out,
            sample_out):
    c, s = c_idx[i], s_idx[i]
    r = rot[c]
    pos[i, 0] = scaled[r, s, 0] + np.float64(ijk[c, 0]) * cell_mm
    pos[i, 1] = scaled[r, s, 1] + np.float64(ijk[c, 1]) * cell_mm
    pos[i, 2] = scaled[r, s, 2] + np.float64(ijk[c, 2]) * cell_mm
    _uniforms(keys[c], s, u1, u2, i)
    cell_out[i] = cells[c]
    sample_out[i] = s


@numba.njit(cache=True)
def fill_interior(scaled, rot, ijk, cell_mm, keys, cells, pos, u1, u2, cell_out, sample_out):
    """Positions (M S, 3), uniforms, cell and sample indices of every sample of M cells."""
    for c in range(len(rot)):
        _interior_cell(c, scaled, rot, ijk, cell_mm, keys, cells, pos, u1, u2, cell_out, sample_out)


@numba.njit(cache=True)
def fill_picked(
    c_idx, s_idx, scaled, rot, ijk, cell_mm, keys, cells, pos, u1, u2, cell_out, sample_out
):
    """Positions, uniforms, cell and sample indices of the (cell, sample) pairs (K,)."""
    for i in range(len(c_idx)):
        _picked(
            i, c_idx, s_idx, scaled, rot, ijk, cell_mm, keys, cells, pos, u1, u2, cell_out,
            sample_out,
        )


@numba.njit(cache=True, parallel=True)
def fill_interior_parallel(
    scaled, rot, ijk, cell_mm, keys, cells, pos, u1, u2, cell_out, sample_out
):
    """:func:`fill_interior` over numba's threads (same output)."""
    for c in numba.prange(len(rot)):
        _interior_cell(c, scaled, rot, ijk, cell_mm, keys, cells, pos, u1, u2, cell_out, sample_out)


@numba.njit(cache=True, parallel=True)
def fill_picked_parallel(
    c_idx, s_idx, scaled, rot, ijk, cell_mm, keys, cells, pos, u1, u2, cell_out, sample_out
):
    """:func:`fill_picked` over numba's threads (same output)."""
    for i in numba.prange(len(c_idx)):
        _picked(
            i, c_idx, s_idx, scaled, rot, ijk, cell_mm, keys, cells, pos, u1, u2, cell_out,
            sample_out,
        )


@numba.njit(cache=True)
def select_inside(local_tiles, rot, cell_part, limits, c_out, s_out, near):
    """Candidates of the cells' samples in C order: surely inside or near a face.

    Writes the (cell, sample) pairs into ``c_out, s_out`` and ``near[i] = True`` for
    those within the face band (left to ``zone.contains``); returns their number.
    Same decisions as ``cells.decide_inside``.
    """
    tol, depth, half_h, half_w = limits[0], limits[1], limits[2], limits[3]
    k = 0
    for c in range(len(rot)):
        r = rot[c]
        for s in range(local_tiles.shape[1]):
            d = local_tiles[r, s, 0] + cell_part[c, 0]
            e = abs(local_tiles[r, s, 1] + cell_part[c, 1])
            w = abs(local_tiles[r, s, 2] + cell_part[c, 2])
            if d >= tol and d <= depth - tol and e <= half_h - tol and w <= half_w - tol:
                c_out[k], s_out[k], near[k] = c, s, False
                k += 1
            elif d >= -tol and d <= depth + tol and e <= half_h + tol and w <= half_w + tol:
                c_out[k], s_out[k], near[k] = c, s, True
                k += 1
    return k


@numba.njit(cache=True, inline="always")
def _box_value(points, i, kinds, centres, sizes, values, background):
    """Value of the first object containing point i (see :func:`box_weight`)."""
    for j in range(len(kinds)):
        if kinds[j] == 0:
            h = sizes[j]
            dx = abs(points[i, 0] - centres[j, 0])
            dy = abs(points[i, 1] - centres[j, 1])
            dz = abs(points[i, 2] - centres[j, 2])
            if dx <= h and dy <= h and dz <= h:
                return values[j]
        else:
            y = points[i, 1] - centres[j, 1]
            if y <= 0 and y >= -sizes[j]:
                return values[j]
    return background


@numba.njit(cache=True)
def box_weight(points, kinds, centres, sizes, values, background, out):
    """Weights of a phantom of cubes (kind 0) and slabs (kind 1), highest priority first.

    ``out[i]`` is the value of the first object containing point i (the order
    given is from the highest priority down), else ``background``; the tests are
    those of ``phantoms.GeomObject.contains`` (cube: ``|p - c| <= side / 2`` on
    every axis, ``sizes`` holding ``side / 2``; slab: ``-size <= y - c_y <= 0``).
    """
    for i in range(points.shape[0]):
        out[i] = _box_value(points, i, kinds, centres, sizes, values, background)


@numba.njit(cache=True, parallel=True)
def box_weight_parallel(points, kinds, centres, sizes, values, background, out):
    """:func:`box_weight` over numba's threads (same output)."""
    for i in numba.prange(points.shape[0]):
        out[i] = _box_value(points, i, kinds, centres, sizes, values, background)
