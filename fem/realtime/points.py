"""The condensed response at fixed points: frames without a lattice superposition.

A probe path's frames displace the same scatterers again and again: those of the
region the zone can reach, fixed points of the reference configuration. For them
the P2 (or P1) interpolation of ``Z`` can be done once: ``H = E Z`` with ``E`` the
sparse evaluation matrix of the points (10 lattice values per point and
component), so a frame's displacement at its scatterers is ``u = H[rows, S] f``,
which reads about half the numbers of the lattice superposition on the zone's
slab and needs no field evaluation. It is the same linear map as evaluating
``Z[:, S] f`` on the lattice, so the result is that one to round-off.

:class:`PointTable` holds ``H`` (in memory: it depends on the scatterer grid,
which the disk cache does not); :class:`PointValues` one patch's displacement at
the table's points of its lateral range, and :class:`BoxField` the lattice
superposition restricted to the boxes of a few queried points (for points not in
the table, e.g. the probe position).
"""

from __future__ import annotations

import time

import numpy as np
from scipy import sparse

from fem.evaluation.lattice import TensorField

_ROWS = 6144
"""Rows of ``E`` per block when building ``H`` (keeps the transposes in cache)."""

_KEY_MIX = np.array([0x9E3779B97F4A7C15, 0xC2B2AE3D27D4EB4F, 0x165667B19E3779F9], np.uint64)


def _keys(points_mm: np.ndarray) -> np.ndarray:
    """(N,) uint64 hash of the exact bits of each (3,) point (collisions are checked)."""
    bits = np.ascontiguousarray(points_mm, dtype=np.float64).view(np.uint64).reshape(-1, 3)
    return (bits * _KEY_MIX).sum(axis=1, dtype=np.uint64) ^ (bits[:, 0] >> np.uint64(29))


def _transpose_into(out: np.ndarray, a: np.ndarray, block: int = 64) -> None:
    """``out[:] = a.T`` in blocks of rows of ``a`` (a plain strided transpose misses the cache)."""
    for i0 in range(0, a.shape[0], block):
        out[:, i0 : i0 + block] = a[i0 : i0 + block].T


def interpolation(field: TensorField, points_mm):
    """Lattice values and weights that :meth:`TensorField.evaluate` combines per point.

    Parameters
    ----------
    field : TensorField
        Only its mesh (axes, degree, reflections) is used.
    points_mm : (N, 3) array_like
        World mm.

    Returns
    -------
    nodes : (N, k) ndarray of int64
        Flat indices into the value lattice (k = 4 for P1, 10 for P2).
    weights : (N, k) ndarray of float
        Shape-function values; ``u(p) = sum_k weights[p, k] * values[nodes[p, k]]``.
    inside : (N,) ndarray of bool
        Whether the point lies in the mesh (the others' rows are meaningless).
    """
    p = np.asarray(points_mm, float).reshape(-1, 3)
    boxes, first, last, weights, inside = field.shape_weights(p)
    nodes = np.stack(field._tet_nodes(boxes, first, last), 1)
    return nodes, weights, inside


class PointTable:
    """``H``: displacement per unit top force at fixed reference points.

    Parameters
    ----------
    response : fem.realtime.response.ProbeResponse
    points_mm : (N, 3) array_like
        World points (mm), e.g. every scatterer of the region the zone can reach.
        Points outside the precomputed region are left out.

    Attributes
    ----------
    points_mm : (n, 3) ndarray
        The kept points (world), sorted by their lateral coordinate.
    lateral_mm : (n,) ndarray
        Their lateral coordinate (increasing; on the aligned lattice of a turned
        probe's response, :meth:`fem.realtime.response.ProbeResponse.to_reference`).
    response : (m, 3 n) ndarray
        ``H`` transposed (a frame reads contiguous runs): column ``3 i + c`` is the
        component ``c`` at point ``i``, row ``j`` the top dof, mm/N.
    build_s : float
        Seconds to build it.
    """

    def __init__(self, response, points_mm):
        start = time.perf_counter()
        p = np.asarray(points_mm, float).reshape(-1, 3)
        lat = response.lateral_axis
        folded, signs = response.to_reference(p).copy(), np.ones_like(p)
        for axis, plane in response.symmetry_planes.items():
            below = folded[:, axis] < plane
            folded[below, axis] = 2.0 * plane - folded[below, axis]
            signs[below, axis] = -1.0
        locator = response.region_locator
        nodes, weights, inside = interpolation(locator, folded)
        sort_by = folded if response.turn_map is not None else p  # the lattice's lateral axis
        order = np.argsort(sort_by[inside, lat], kind="stable")
        keep = np.flatnonzero(inside)[order]
        p, nodes, weights, signs = p[keep], nodes[keep], weights[keep], signs[keep]
        lateral = folded[keep, lat] if response.turn_map is not None else p[:, lat]
        # flat lattice index -> row of Z viewed as (n_lat * n_rest, m)
        shape = tuple(locator.degree * locator.cells_per_axis + 1)
        idx = np.unravel_index(nodes, shape)
        others = [a for a in range(3) if a != lat]
        plane_node = idx[others[0]] * shape[others[1]] + idx[others[1]]
        base = 3 * (idx[lat] * (shape[others[0]] * shape[others[1]]) + plane_node)
        n, k = nodes.shape
        rows = np.repeat(np.arange(3 * n), k)
        cols = (base[:, None, :] + np.arange(3)[None, :, None]).reshape(-1)
        vals = (weights[:, None, :] * signs[:, :, None]).reshape(-1)
        z = response._z  # (n_lat, m, n_rest)
        n_lat, m, n_rest = z.shape
        evaluation = sparse.csr_matrix((vals, (rows, cols)), shape=(3 * n, n_lat * n_rest))
        line_of_row = np.zeros(3 * n, dtype=np.int64)  # first and last lateral line per row
        last_of_row = np.zeros(3 * n, dtype=np.int64)
        if k and n:
            per_row = cols.reshape(3 * n, k) // n_rest
            line_of_row, last_of_row = per_row.min(axis=1), per_row.max(axis=1)
        self.response = np.empty((m, 3 * n))
        self.response.fill(0.0)  # fault the pages in order (the blocked writes fault slowly)
        lines = np.empty((n_lat, n_rest, m))  # reused: a block's lines of Z, transposed
        for r0 in range(0, 3 * n, _ROWS):  # rows sorted laterally: few lines per block
            r1 = min(r0 + _ROWS, 3 * n)
            l0, l1 = int(line_of_row[r0:r1].min()), int(last_of_row[r0:r1].max()) + 1
            for i in range(l0, l1):
                _transpose_into(lines[i - l0], z[i])
            block = evaluation[r0:r1, l0 * n_rest : l1 * n_rest]
            _transpose_into(self.response[:, r0:r1],
                            block @ lines[: l1 - l0].reshape(-1, m))
        self.points_mm = p
        self.lateral_mm = np.ascontiguousarray(lateral)
        keys = _keys(p)
        self._key_order = np.argsort(keys, kind="stable")
        self._sorted_keys = keys[self._key_order]
        self.build_s = time.perf_counter() - start

    def __len__(self) -> int:
        return len(self.points_mm)

    def rows(self, lo_mm: float, hi_mm: float) -> tuple[int, int]:
        """First and one past the last point with lateral coordinate in ``[lo_mm, hi_mm]``."""
        return (int(np.searchsorted(self.lateral_mm, lo_mm, "left")),
                int(np.searchsorted(self.lateral_mm, hi_mm, "right")))

    def values(self, forces, cols, p0: int, p1: int) -> np.ndarray:
        """(p1 - p0, 3) displacement ``H[points p0:p1, cols] forces`` (mm)."""
        if isinstance(cols, slice):
            h = self.response[cols, 3 * p0 : 3 * p1]
        else:
            h = self.response[np.asarray(cols), 3 * p0 : 3 * p1]
        return np.matmul(forces, h).reshape(-1, 3)

    def match(self, points_mm) -> np.ndarray:
        """(N,) index of each point in the table (bit-identical coordinates), -1 if absent."""
        p = np.ascontiguousarray(points_mm, dtype=np.float64).reshape(-1, 3)
        out = np.full(len(p), -1, dtype=np.int64)
        if not len(self.points_mm) or not len(p):
            return out
        keys = _keys(p)
        at = np.minimum(np.searchsorted(self._sorted_keys, keys), len(self._sorted_keys) - 1)
        cand = self._key_order[at]
        ok = (self._sorted_keys[at] == keys) & (self.points_mm[cand] == p).all(axis=1)
        out[ok] = cand[ok]
        return out


class PointValues:
    """One unit patch's displacement at the table points ``p0:p1`` (mm per mm of depth).

    Attributes
    ----------
    table : PointTable
    p0, p1 : int
    values : (p1 - p0, 3) ndarray
    """

    def __init__(self, table: PointTable, p0: int, p1: int, values: np.ndarray):
        self.table, self.p0, self.p1, self.values = table, int(p0), int(p1), values

    def lookup(self, points_mm):
        """(N,) bool found and (N, 3) values (NaN where not found) at ``points_mm``."""
        idx = self.table.match(points_mm)
        found = (idx >= self.p0) & (idx < self.p1)
        out = np.full((len(idx), 3), np.nan)
        out[found] = self.values[idx[found] - self.p0]
        return found, out


class BoxField:
    """A patch's field superposed on demand, only on the boxes of the queried points.

    Quacks like the :class:`TensorField` that :class:`fem.realtime.patch.PatchDeformation`
    evaluates (``evaluate``, ``axes_mm``, ``block_mm``, ``values``).
    """

    def __init__(self, response, forces, cols):
        self._response, self._forces, self._cols = response, forces, cols
        self.axes_mm = tuple(response.region_locator.axes_mm)
        self.block_mm = np.asarray(response.block_mm, float)
        self.degree = response.degree

    def _superpose(self, lo, hi):
        """Lattice values on region boxes ``lo[i]:hi[i]`` (C order, last axis 3)."""
        r, d = self._response, self.degree
        lat = r.lateral_axis
        loc = r.region_locator
        shape = tuple(d * loc.cells_per_axis + 1)
        others = [a for a in range(3) if a != lat]
        z = r._z.reshape(r._z.shape[0], r._z.shape[1], shape[others[0]], shape[others[1]], 3)
        sl = [slice(d * lo[a], d * hi[a] + 1) for a in range(3)]
        z = z[sl[lat]]
        z = z[:, self._cols] if isinstance(self._cols, slice) else z[:, np.asarray(self._cols)]
        block = np.tensordot(self._forces, z[:, :, sl[others[0]], sl[others[1]], :], axes=(0, 1))
        return np.moveaxis(block, 0, lat)  # (..., 3) in x, y, z order

    @property
    def values(self) -> np.ndarray:
        """Lattice values on the whole region (the full superposition)."""
        n = self._response.region_locator.cells_per_axis
        return self._superpose([0, 0, 0], list(n))

    def evaluate(self, points_mm) -> np.ndarray:
        """(N, 3) field at points (model frame, mm), NaN outside the region."""
        p = np.asarray(points_mm, float).reshape(-1, 3)
        out = np.full(p.shape, np.nan)
        loc = self._response.region_locator
        boxes, _, inside = loc.locate(p)
        if not inside.any():
            return out
        lo, hi = boxes[inside].min(0), boxes[inside].max(0) + 1
        axes = [a[b0 : b1 + 1] for a, b0, b1 in zip(loc.axes_mm, lo, hi, strict=True)]
        reflect = None
        if loc._reflect is not None:
            reflect = [r[b0:b1] for r, b0, b1 in zip(loc._reflect, lo, hi, strict=True)]
        sub = TensorField(axes, self.degree, self._superpose(lo, hi), reflect=reflect)
        out[inside] = sub.evaluate(p[inside])
        return out
