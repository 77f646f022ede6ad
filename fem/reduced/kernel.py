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


@numba.njit(cache=True, nogil=True)
def block_extrema(values, block, high, low):
    """``high/low[I, J, K, s, a]``: max / min of ``values[..., s, a]`` over a block's nodes.

    Block ``(I, J, K)`` holds the lattice cells ``block*I .. block*I + block - 1`` (per
    axis); its extrema are over their corner nodes ``block*I .. block*I + block`` (clipped
    to the lattice), so they bound the trilinear value anywhere in those cells.

    Parameters
    ----------
    values : (n0, n1, n2, S, 3) float32
        Snapshots (mm), as :func:`blend` takes them; NaN nodes are skipped (a point
        whose cell has one gets NaN, never a value).
    block : int
        Cells per block along each axis.
    high, low : (b0, b1, b2, S, 3) float32
        Outputs, ``b = ceil((n - 1) / block)`` per axis (0 for a block of NaN only).
    """
    n0, n1, n2 = values.shape[0], values.shape[1], values.shape[2]
    high[:] = -np.inf
    low[:] = np.inf
    for i in range(n0):
        for j in range(n1):
            for k in range(n2):
                # a node is a corner of the cells on both sides: every block it touches
                for bi in range(max((i - 1) // block, 0), min(i // block, high.shape[0] - 1) + 1):
                    for bj in range(max((j - 1) // block, 0),
                                    min(j // block, high.shape[1] - 1) + 1):
                        for bk in range(max((k - 1) // block, 0),
                                        min(k // block, high.shape[2] - 1) + 1):
                            for s in range(values.shape[3]):
                                for a in range(3):
                                    v = values[i, j, k, s, a]
                                    if v > high[bi, bj, bk, s, a]:  # False for NaN
                                        high[bi, bj, bk, s, a] = v
                                    if v < low[bi, bj, bk, s, a]:
                                        low[bi, bj, bk, s, a] = v
    for bi in range(high.shape[0]):
        for bj in range(high.shape[1]):
            for bk in range(high.shape[2]):
                for s in range(high.shape[3]):
                    for a in range(3):
                        if high[bi, bj, bk, s, a] < low[bi, bj, bk, s, a]:  # NaN only
                            high[bi, bj, bk, s, a] = 0.0
                            low[bi, bj, bk, s, a] = 0.0


@numba.njit(cache=True, nogil=True)
def landing(values, origin, inv_step, block, upper, lower, points, shift, lo, hi, snaps,
            weights, node_value, stamp, frame, index, out):
    """The displacement at the points that can land in a box, skipping those that cannot.

    A point ``p`` (probe frame ``r = p - shift``) below the box along an axis
    (``r_a < lo_a``) needs ``u_a >= lo_a - r_a`` to reach it, one above it (``r_a > hi_a``)
    ``u_a <= hi_a - r_a``; where the bound of ``u_a`` in its lattice block (``upper``,
    ``lower``: the blocks' :func:`block_extrema` weighted by the stencil) rules that out,
    the point is skipped. The others get the trilinear value
    of the stencil's sum, as :func:`blend` (to round-off: here the sum over the snapshots
    is made once per lattice node the frame touches, ``node_value``, then the trilinear
    weights; 48 multiply-adds a node instead of 384 a point). Points off the lattice are
    skipped (their value would be NaN).

    Parameters
    ----------
    values, origin, inv_step, snaps, weights
        As for :func:`blend`.
    block : int
        Cells per block of ``upper`` and ``lower``.
    upper, lower : (b0, b1, b2, 3) float64
        Bounds of ``u_a`` in each block, mm (``lower <= u_a <= upper``).
    points : (N, 3) float64
        World points, mm.
    shift : (3,) float64
        Probe-frame origin in world mm (``r = p - shift``).
    lo, hi : (3,) float64
        The box, probe frame, mm.
    node_value : (n0, n1, n2, 3) float64
        Work array: the stencil's sum at the nodes stamped ``frame``.
    stamp : (n0, n1, n2) int64
        Work array: which frame last filled a node of ``node_value``.
    frame : int
        This call's stamp (a number no earlier call on these work arrays used).
    index : (N,) int64
        Output: the points kept, in order (first ``count``).
    out : (N, 3) float64
        Output: their displacements (first ``count`` rows), mm.

    Returns
    -------
    count : int
    """
    n0, n1, n2 = values.shape[0], values.shape[1], values.shape[2]
    b0, b1, b2 = upper.shape[0], upper.shape[1], upper.shape[2]
    tol = 1e-9
    slack = 1e-9
    count = 0
    for p in range(points.shape[0]):
        r0 = points[p, 0] - shift[0]
        r1 = points[p, 1] - shift[1]
        r2 = points[p, 2] - shift[2]
        u = (r0 - origin[0]) * inv_step[0]
        v = (r1 - origin[1]) * inv_step[1]
        w = (r2 - origin[2]) * inv_step[2]
        if (u < -tol or v < -tol or w < -tol or u > n0 - 1 + tol or v > n1 - 1 + tol
                or w > n2 - 1 + tol):
            continue
        i0 = min(max(int(np.floor(u)), 0), n0 - 2)
        j0 = min(max(int(np.floor(v)), 0), n1 - 2)
        k0 = min(max(int(np.floor(w)), 0), n2 - 2)
        bi, bj, bk = min(i0 // block, b0 - 1), min(j0 // block, b1 - 1), min(k0 // block, b2 - 1)
        # below the box: needs u >= lo - r; above it: u <= hi - r
        if (lo[0] - r0 > upper[bi, bj, bk, 0] + slack or r0 - hi[0] > slack - lower[bi, bj, bk, 0]
                or lo[1] - r1 > upper[bi, bj, bk, 1] + slack
                or r1 - hi[1] > slack - lower[bi, bj, bk, 1]
                or lo[2] - r2 > upper[bi, bj, bk, 2] + slack
                or r2 - hi[2] > slack - lower[bi, bj, bk, 2]):
            continue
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
                    if stamp[i, j, k] != frame:
                        s0 = 0.0
                        s1 = 0.0
                        s2 = 0.0
                        for s in range(snaps.shape[0]):
                            q = snaps[s]
                            s0 += weights[s] * values[i, j, k, q, 0]
                            s1 += weights[s] * values[i, j, k, q, 1]
                            s2 += weights[s] * values[i, j, k, q, 2]
                        node_value[i, j, k, 0] = s0
                        node_value[i, j, k, 1] = s1
                        node_value[i, j, k, 2] = s2
                        stamp[i, j, k] = frame
                    a0 += c * node_value[i, j, k, 0]
                    a1 += c * node_value[i, j, k, 1]
                    a2 += c * node_value[i, j, k, 2]
        index[count] = p
        out[count, 0] = a0
        out[count, 1] = a1
        out[count, 2] = a2
        count += 1
    return count


@numba.njit(cache=True, nogil=True)
def stencil_bounds(high, low, snaps, weights, upper, lower):
    """Bounds of the stencil's sum per block: ``lower <= sum_k w_k u_k <= upper``.

    Parameters
    ----------
    high, low : (S, b0, b1, b2, 3) float32
        Per-snapshot block extrema (:func:`block_extrema`, snapshot axis first).
    snaps : (K,) int64
    weights : (K,) float64
    upper, lower : (b0, b1, b2, 3) float64
        Outputs, mm: ``w_k high_k`` for the positive weights and ``w_k low_k`` for the
        negative ones (the reverse for ``lower``).
    """
    upper[:] = 0.0
    lower[:] = 0.0
    for q in range(snaps.shape[0]):
        s = snaps[q]
        w = weights[q]
        for i in range(upper.shape[0]):
            for j in range(upper.shape[1]):
                for k in range(upper.shape[2]):
                    for a in range(3):
                        h = high[s, i, j, k, a]
                        lo = low[s, i, j, k, a]
                        if w >= 0.0:
                            upper[i, j, k, a] += w * h
                            lower[i, j, k, a] += w * lo
                        else:
                            upper[i, j, k, a] += w * lo
                            lower[i, j, k, a] += w * h
