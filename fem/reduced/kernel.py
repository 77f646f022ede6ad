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
def block_maxima(values, block, out):
    """``out[I, J, K, s, a]``: max ``|values[..., s, a]|`` over the nodes of a block of cells.

    Block ``(I, J, K)`` holds the lattice cells ``block*I .. block*I + block - 1`` (per
    axis); its maximum is over their corner nodes ``block*I .. block*I + block`` (clipped
    to the lattice), so it bounds the trilinear value anywhere in those cells.

    Parameters
    ----------
    values : (n0, n1, n2, S, 3) float32
        Snapshots (mm), as :func:`blend` takes them; NaN nodes are skipped.
    block : int
        Cells per block along each axis.
    out : (b0, b1, b2, S, 3) float32
        ``b = ceil((n - 1) / block)`` per axis.
    """
    n0, n1, n2 = values.shape[0], values.shape[1], values.shape[2]
    out[:] = 0.0
    for i in range(n0):
        for j in range(n1):
            for k in range(n2):
                # a node is a corner of the cells on both sides: every block it touches
                for bi in range(max((i - 1) // block, 0), min(i // block, out.shape[0] - 1) + 1):
                    for bj in range(max((j - 1) // block, 0),
                                    min(j // block, out.shape[1] - 1) + 1):
                        for bk in range(max((k - 1) // block, 0),
                                        min(k // block, out.shape[2] - 1) + 1):
                            for s in range(values.shape[3]):
                                for a in range(3):
                                    v = abs(values[i, j, k, s, a])
                                    if v > out[bi, bj, bk, s, a]:  # False for NaN
                                        out[bi, bj, bk, s, a] = v


@numba.njit(cache=True, nogil=True)
def landing(values, origin, inv_step, block, bounds, points, shift, lo, hi, snaps, weights,
            node_value, stamp, frame, index, out):
    """The displacement at the points that can land in a box, skipping those that cannot.

    A point ``p`` (probe frame ``r = p - shift``) whose distance to the box ``[lo, hi]``
    along some axis exceeds the bound of ``|u|`` on that axis in its lattice block
    (``bounds``, the blocks' :func:`block_maxima` weighted by ``|weights|``) cannot reach
    the box: ``|u_a(p)| <= bound_a < dist_a(r, box)``. The others get the trilinear value
    of the stencil's sum, as :func:`blend` (to round-off: here the sum over the snapshots
    is made once per lattice node the frame touches, ``node_value``, then the trilinear
    weights; 48 multiply-adds a node instead of 384 a point). Points off the lattice are
    skipped (their value would be NaN).

    Parameters
    ----------
    values, origin, inv_step, snaps, weights
        As for :func:`blend`.
    block : int
        Cells per block of ``bounds``.
    bounds : (b0, b1, b2, 3) float64
        Bound of ``|u_a|`` in each block, mm.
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
    b0, b1, b2 = bounds.shape[0], bounds.shape[1], bounds.shape[2]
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
        d0 = max(lo[0] - r0, r0 - hi[0], 0.0)
        d1 = max(lo[1] - r1, r1 - hi[1], 0.0)
        d2 = max(lo[2] - r2, r2 - hi[2], 0.0)
        if (d0 > bounds[bi, bj, bk, 0] + slack or d1 > bounds[bi, bj, bk, 1] + slack
                or d2 > bounds[bi, bj, bk, 2] + slack):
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
