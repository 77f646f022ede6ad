"""numba kernels of the volume look-ups (nearest label, trilinear intensity).

One pass over the points, no temporaries: the affine, the rounding and the eight
corner weights are computed point by point. Same rules as the SciPy path in
:mod:`phantoms.volume.voxels` (``scipy.ndimage.map_coordinates``), which is used when
numba is not installed or for small queries. Compiled with ``cache=True`` (numba's
cache: ``__pycache__`` here, or ``NUMBA_CACHE_DIR``).
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True, inline="always")
def _index(rot, shift, pts, p):
    """Continuous voxel index (u, v, w) of point ``p``: ``rot @ pts[p] + shift``."""
    x, y, z = pts[p, 0], pts[p, 1], pts[p, 2]
    return (rot[0, 0] * x + rot[0, 1] * y + rot[0, 2] * z + shift[0],
            rot[1, 0] * x + rot[1, 1] * y + rot[1, 2] * z + shift[1],
            rot[2, 0] * x + rot[2, 1] * y + rot[2, 2] * z + shift[2])


@numba.njit(cache=True, nogil=True)
def nearest(data, rot, shift, pts, out):
    """``out[p]`` = value of the voxel whose centre is nearest point ``p``, 0 outside.

    Parameters
    ----------
    data : (n0, n1, n2) array
    rot, shift : (3, 3), (3,) float64
        mm -> continuous voxel index (centres on integers).
    pts : (N, 3) float64
        Points, mm.
    out : (N,) array of ``data``'s dtype
    """
    n0, n1, n2 = data.shape
    for p in range(pts.shape[0]):
        u, v, w = _index(rot, shift, pts, p)
        i = int(np.floor(u + 0.5))
        j = int(np.floor(v + 0.5))
        k = int(np.floor(w + 0.5))
        if 0 <= i < n0 and 0 <= j < n1 and 0 <= k < n2:
            out[p] = data[i, j, k]
        else:
            out[p] = 0


@numba.njit(cache=True, nogil=True)
def trilinear(data, rot, shift, pts, clamp, out):
    """``out[p]`` = trilinear value at point ``p`` between samples on integer indices.

    Parameters
    ----------
    data : (n0, n1, n2) array
    rot, shift : (3, 3), (3,) float64
        mm -> continuous index.
    pts : (N, 3) float64
    clamp : bool
        True: indices are clamped to the array (edge values extend outward).
        False: corners outside the array read 0 (SCUS: past the last slice reads 0).
    out : (N,) float64
    """
    n0, n1, n2 = data.shape
    for p in range(pts.shape[0]):
        u, v, w = _index(rot, shift, pts, p)
        if clamp:
            u = min(max(u, 0.0), n0 - 1.0)
            v = min(max(v, 0.0), n1 - 1.0)
            w = min(max(w, 0.0), n2 - 1.0)
        fu, fv, fw = np.floor(u), np.floor(v), np.floor(w)
        i0, j0, k0 = int(fu), int(fv), int(fw)
        fu, fv, fw = u - fu, v - fv, w - fw
        acc = 0.0
        for di in range(2):
            i = i0 + di
            if i < 0 or i >= n0:
                continue
            wi = fu if di else 1.0 - fu
            for dj in range(2):
                j = j0 + dj
                if j < 0 or j >= n1:
                    continue
                wij = wi * (fv if dj else 1.0 - fv)
                for dk in range(2):
                    k = k0 + dk
                    if k < 0 or k >= n2:
                        continue
                    acc += wij * (fw if dk else 1.0 - fw) * data[i, j, k]
        out[p] = acc
