"""numba kernel of the reduced response: a weighted sum of snapshot lattices, trilinear.

One pass over the points, no temporaries: per point the lattice cell, its eight
trilinear weights and the sum over the few snapshots the pose interpolation picked
(:mod:`fem.reduced.response`). Compiled with ``cache=True`` (numba's cache:
``__pycache__`` here, or ``NUMBA_CACHE_DIR``), like :mod:`phantoms.volume.kernels`.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def blend(values, origin, inv_step, points, snaps, weights, out):
    """``out[p] = sum_k weights[k] * trilinear(values[snaps[k]], points[p])``.

    Parameters
    ----------
    values : (n0, n1, n2, S, 3) float32
        Displacement snapshots (mm) on a uniform lattice (probe frame), the snapshot axis
        inside: a stencil's snapshots at one lattice node are neighbours in memory (16
        snapshots of a cubic x cubic stencil: about 5 cache lines, not 16; measured 17 ->
        11 ms CPU for 16 snapshots at 13,000 points, docs/bench-realtime.md).
    origin, inv_step : (3,) float64
        Lattice origin (mm) and 1 / spacing (1/mm) per axis.
    points : (N, 3) float64
        Probe-frame points, mm.
    snaps : (K,) int64
        Snapshots of the pose's interpolation stencil.
    weights : (K,) float64
        Their weights.
    out : (N, 3) float64
        NaN for a point outside the lattice.
    """
    n0, n1, n2 = values.shape[0], values.shape[1], values.shape[2]
    tol = 1e-9
    for p in range(points.shape[0]):
        u = (points[p, 0] - origin[0]) * inv_step[0]
        v = (points[p, 1] - origin[1]) * inv_step[1]
        w = (points[p, 2] - origin[2]) * inv_step[2]
        if (u < -tol or v < -tol or w < -tol or u > n0 - 1 + tol or v > n1 - 1 + tol
                or w > n2 - 1 + tol):
            out[p, 0] = np.nan
            out[p, 1] = np.nan
            out[p, 2] = np.nan
            continue
        i0 = min(max(int(np.floor(u)), 0), n0 - 2)
        j0 = min(max(int(np.floor(v)), 0), n1 - 2)
        k0 = min(max(int(np.floor(w)), 0), n2 - 2)
        fu, fv, fw = u - i0, v - j0, w - k0
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        for di in range(2):
            wi = fu if di else 1.0 - fu
            for dj in range(2):
                wij = wi * (fv if dj else 1.0 - fv)
                for dk in range(2):
                    c = wij * (fw if dk else 1.0 - fw)
                    i, j, k = i0 + di, j0 + dj, k0 + dk
                    for s in range(snaps.shape[0]):
                        cw = c * weights[s]
                        a0 += cw * values[i, j, k, snaps[s], 0]
                        a1 += cw * values[i, j, k, snaps[s], 1]
                        a2 += cw * values[i, j, k, snaps[s], 2]
        out[p, 0] = a0
        out[p, 1] = a1
        out[p, 2] = a2
