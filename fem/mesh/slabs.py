"""Each MPI rank's share of the tensor mesh: a slab of boxes and of lattice points.

The tensor mesh is structured, so no rank needs the whole of it: rank ``r`` of ``p``
generates the Kuhn tetrahedra of the x layers ``[b_r, b_{r+1})`` of boxes and the
lattice points of the x planes ``[b_r, b_{r+1})`` (the last rank also the plane
``n_x``). The points are the C-ordered lattice cut into one contiguous block per rank,
which is what ``dolfinx.mesh.create_mesh`` takes (the global index of a point is its
rank's offset plus its row); the graph partitioner then runs in parallel on the
distributed cells. Memory and time per rank fall as ``1 / p``; nothing is built on
rank 0 alone. No dolfinx here.
"""

from __future__ import annotations

import numpy as np

from fem.evaluation.lattice import kuhn_tetrahedra


def layer_range(n_layers: int, size: int, rank: int) -> tuple[int, int]:
    """``[start, stop)`` of the ``n_layers`` x layers of boxes given to ``rank``.

    Balanced to one layer; ranks beyond ``n_layers`` get none.
    """
    base, extra = divmod(int(n_layers), int(size))
    start = rank * base + min(rank, extra)
    return start, start + base + (1 if rank < extra else 0)


def slab(axes_mm, reflect, size: int, rank: int, point_map=None):
    """Cells and points of ``rank``'s slab of the Kuhn-split tensor mesh.

    Parameters
    ----------
    axes_mm : tuple of 3 ndarray
        Node coordinates along x, y, z, mm.
    reflect : tuple of 3 (n_i,) bool arrays or None
        Mirrored box layers (:func:`fem.evaluation.lattice.kuhn_tetrahedra`).
    size, rank : int
        Number of ranks and this rank.
    point_map : object with ``to_world((N, 3)) -> (N, 3)``, optional
        Reference -> world map of the points (a turned probe's mesh).

    Returns
    -------
    cells : (6 * boxes, 4) ndarray of int64
        Global (C-ordered lattice) vertex indices of this rank's tetrahedra.
    points : (P, 3) ndarray of float
        This rank's contiguous block of lattice points, mm; the blocks of ranks
        ``0..size-1`` in order are the whole lattice.
    """
    n = tuple(len(a) - 1 for a in axes_mm)
    start, stop = layer_range(n[0], size, rank)
    cells = kuhn_tetrahedra(n, reflect, (start, stop))
    last = stop + 1 if stop == n[0] and stop > start else stop  # the far plane: last rank
    planes = np.asarray(axes_mm[0], float)[start:last]
    points = np.stack(np.meshgrid(planes, axes_mm[1], axes_mm[2], indexing="ij"),
                      -1).reshape(-1, 3)
    if point_map is not None and len(points):
        points = point_map.to_world(points)
    return cells, points
