"""Fast evaluation of P1/P2 fields on a Kuhn-split tensor-product mesh (pure NumPy).

The mesh is a graded tensor grid of boxes (hexahedra), each split into the six
Kuhn tetrahedra that share the box's main diagonal: the tetrahedron containing a
point with local box coordinates ``t`` in ``[0, 1]^3`` is the one whose vertex path
``0 -> e_s0 -> e_s0 + e_s1 -> (1, 1, 1)`` follows the axes ``s`` sorted by
decreasing ``t``. Its barycentric coordinates are
``(1 - t_s0, t_s0 - t_s1, t_s1 - t_s2, t_s2)``. Because every edge of that
triangulation joins lattice points, the P2 nodes are exactly the tensor grid
refined once (midpoints added on every axis), and a P1 or P2 field is an array of
nodal values on a lattice. Locating a point costs one ``searchsorted`` per axis.
"""

from __future__ import annotations

import itertools

import numpy as np

PERMUTATIONS = np.array(list(itertools.permutations(range(3))), dtype=np.int64)
"""(6, 3): axis orders of the six Kuhn tetrahedra of a box."""

EDGES = ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))
"""Vertex pairs of the six edges of a tetrahedron (P2 edge nodes)."""

_PERM_ID = np.full((3, 3), -1, dtype=np.int64)
for _i, _perm in enumerate(PERMUTATIONS):
    _PERM_ID[_perm[0], _perm[2]] = _i  # first and last axis identify the permutation


def _path_offsets(first, last, reflected):
    """Corner offsets (0/1 per axis) of the 4 vertices of Kuhn tetrahedra.

    ``first``/``last`` (M,) are the axes of the first and last step of the vertex
    path ``0 -> e_first -> 1 - e_last -> 1`` in the box's (possibly reflected)
    local frame; ``reflected`` (M, 3) bool flips an axis (the split mirrored).

    Returns
    -------
    list of 4 (M, 3) ndarray of int64
    """
    axes = np.arange(3)
    o1 = (first[:, None] == axes).astype(np.int64)
    o2 = (last[:, None] != axes).astype(np.int64)
    zero, one = np.zeros_like(o1), np.ones_like(o1)
    r = np.asarray(reflected, dtype=np.int64)
    return [o ^ r for o in (zero, o1, o2, one)]


def box_reflections(cells_per_axis, reflect=None) -> np.ndarray:
    """(B, 3) bool: which axes each box (C order) mirrors its Kuhn split along."""
    n = [int(k) for k in cells_per_axis]
    out = np.zeros((int(np.prod(n)), 3), dtype=bool)
    if reflect is None:
        return out
    grids = np.meshgrid(*[np.asarray(reflect[i], bool).reshape(n[i]) for i in range(3)],
                        indexing="ij")
    for i in range(3):
        out[:, i] = grids[i].ravel()
    return out


def kuhn_tetrahedra(cells_per_axis, reflect=None, x_layers=None) -> np.ndarray:
    """Vertex indices of the Kuhn split of a tensor grid of boxes.

    Parameters
    ----------
    cells_per_axis : tuple of 3 int
        Boxes along x, y, z.
    reflect : tuple of 3 (n_i,) bool arrays, optional
        Per axis, the box layers whose split is mirrored along that axis (a mesh
        mirror-symmetric about a plane between layers). Default: none.
    x_layers : (2,) int, optional
        Only the boxes of the x layers ``[start, stop)`` (a slab of the grid, one MPI
        rank's share of the cells), indexed in the whole lattice. Default: all.

    Returns
    -------
    (6 * n_boxes, 4) ndarray of int64
        Indices into the C-ordered vertex lattice of shape ``cells_per_axis + 1``,
        the 6 tetrahedra of each box in :data:`PERMUTATIONS` order.
    """
    n = np.asarray(cells_per_axis, dtype=np.int64)
    start, stop = (0, int(n[0])) if x_layers is None else (int(x_layers[0]), int(x_layers[1]))
    strides = np.array([(n[1] + 1) * (n[2] + 1), n[2] + 1, 1], dtype=np.int64)
    box = np.stack(np.meshgrid(np.arange(start, stop, dtype=np.int64), np.arange(n[1]),
                               np.arange(n[2]), indexing="ij"), -1).reshape(-1, 3)
    base = box @ strides
    refl = np.zeros(box.shape, dtype=bool)
    if reflect is not None:  # as box_reflections, for this slab's boxes only
        for i in range(3):
            refl[:, i] = np.asarray(reflect[i], bool).reshape(int(n[i]))[box[:, i]]
    tets = []
    for perm in PERMUTATIONS:
        first = np.full(len(box), perm[0])
        last = np.full(len(box), perm[2])
        offsets = _path_offsets(first, last, refl)
        tets.append(np.stack([base + o @ strides for o in offsets], 1))
    return np.stack(tets, 1).reshape(-1, 4)


def lattice_positions(lattice_axes, coords_mm) -> np.ndarray:
    """(N,) flat index into the value lattice of each dof coordinate.

    Parameters
    ----------
    lattice_axes : tuple of 3 ndarray
        Coordinates of the value lattice along x, y, z (:meth:`TensorField.lattice_axes`).
    coords_mm : (N, 3) ndarray
        Dof coordinates, mm.

    Raises
    ------
    RuntimeError
        When a coordinate is not a lattice point (the mesh is not the tensor mesh).
    """
    shape = tuple(len(a) for a in lattice_axes)
    flat = np.zeros(len(coords_mm), dtype=np.int64)
    for i, a in enumerate(lattice_axes):
        k = np.clip(np.searchsorted(a, coords_mm[:, i] - 1e-7), 0, len(a) - 1)
        if not np.allclose(a[k], coords_mm[:, i], atol=1e-6):
            raise RuntimeError("dof coordinates do not match the tensor lattice")
        flat = flat * shape[i] + k
    return flat


class TensorField:
    """A P1 or P2 vector field given by nodal values on a Kuhn-split tensor mesh.

    Parameters
    ----------
    axes_mm : tuple of 3 ndarray
        Vertex coordinates of the box grid along x, y, z in mm, each increasing.
    degree : int
        1 (values on the vertex lattice) or 2 (values on the once-refined lattice).
    values : (L0, L1, L2, 3) ndarray of float
        Nodal values; ``L_i = n_i + 1`` for P1 and ``2 n_i + 1`` for P2, where
        ``n_i = len(axes_mm[i]) - 1``.
    reflect : tuple of 3 (n_i,) bool arrays, optional
        Box layers whose split is mirrored (as given to :func:`kuhn_tetrahedra`).
    """

    def __init__(self, axes_mm, degree: int, values, reflect=None):
        self.axes_mm = tuple(np.asarray(a, float) for a in axes_mm)
        self.degree = int(degree)
        self.cells_per_axis = np.array([len(a) - 1 for a in self.axes_mm], dtype=np.int64)
        shape = tuple(self.degree * self.cells_per_axis + 1)
        values = np.asarray(values, float)
        if values.shape != (*shape, 3):
            raise ValueError(f"values must have shape {(*shape, 3)}, got {values.shape}")
        self.values = values
        self._flat = np.ascontiguousarray(values.reshape(-1, 3))
        self._strides = np.array([shape[1] * shape[2], shape[2], 1], dtype=np.int64)
        self._table = None
        self._reflect = None if reflect is None else tuple(
            np.asarray(reflect[i], bool).reshape(int(self.cells_per_axis[i])) for i in range(3))
        self._inv_widths = [1.0 / np.diff(a) for a in self.axes_mm]
        self._buckets = []
        for a in self.axes_mm:
            bucket_mm = 0.999 * np.diff(a).min()
            starts = a[0] + bucket_mm * np.arange(int(np.ceil((a[-1] - a[0]) / bucket_mm)) + 1)
            table = np.clip(np.searchsorted(a, starts, side="right") - 1, 0, len(a) - 2)
            self._buckets.append((bucket_mm, table))

    @staticmethod
    def lattice_axes(axes_mm, degree: int):
        """Node coordinates per axis of the value lattice (midpoints added for P2)."""
        out = []
        for a in axes_mm:
            a = np.asarray(a, float)
            if degree == 2:
                fine = np.empty(2 * len(a) - 1)
                fine[0::2] = a
                fine[1::2] = 0.5 * (a[1:] + a[:-1])
                a = fine
            out.append(a)
        return tuple(out)

    def locate(self, points_mm, tol_mm: float = 1e-9):
        """Box index and local coordinates of each point.

        Parameters
        ----------
        points_mm : (N, 3) array_like
            World coordinates, mm.
        tol_mm : float
            Points this far outside the block still count as on its faces.

        Returns
        -------
        boxes : (N, 3) ndarray of int64
            Box index per axis (clipped into range for outside points).
        local : (N, 3) ndarray of float
            Coordinates in ``[0, 1]^3`` inside the box.
        inside : (N,) ndarray of bool
            Whether the point lies in the block.
        """
        p = np.asarray(points_mm, float).reshape(-1, 3)
        boxes = np.empty(p.shape, dtype=np.int64)
        local = np.empty(p.shape)
        inside = np.ones(len(p), dtype=bool)
        for i, (a, (bucket_mm, table)) in enumerate(zip(self.axes_mm, self._buckets, strict=True)):
            x = p[:, i]
            inside &= (x >= a[0] - tol_mm) & (x <= a[-1] + tol_mm)
            # a bucket is narrower than any box: at most one node inside it, so
            # the box of its start is off by at most one (searchsorted is slower)
            b = ((x - a[0]) * (1.0 / bucket_mm)).astype(np.int64)
            np.clip(b, 0, len(table) - 1, out=b)
            k = table[b]
            k += x >= a[k + 1]
            np.clip(k, 0, len(a) - 2, out=k)
            boxes[:, i] = k
            t = (x - a[k]) * self._inv_widths[i][k]
            local[:, i] = np.clip(t, 0.0, 1.0, out=t)
        return boxes, local, inside

    def _reflections(self, boxes) -> np.ndarray:
        """(M, 3) bool: mirrored axes of the split of each box (``boxes`` (M, 3) indices)."""
        out = np.zeros(boxes.shape, dtype=bool)
        if self._reflect is not None:
            for i in range(3):
                out[:, i] = self._reflect[i][boxes[:, i]]
        return out

    def _tet_nodes(self, boxes, first, last):
        """Flat lattice indices of the 4 vertices (and 6 edge nodes for P2).

        ``boxes`` (M, 3) box indices; ``first`` and ``last`` (M,) the axes of the
        first and last step of the Kuhn vertex path in the box's local frame.
        Returns a list of (M,) index arrays: 4 vertices, then the edges of
        :data:`EDGES` for P2.
        """
        s = self._strides
        base = self.degree * (boxes[:, 0] * s[0] + boxes[:, 1] * s[1] + boxes[:, 2] * s[2])
        offsets = [o @ s for o in _path_offsets(first, last, self._reflections(boxes))]
        if self.degree == 1:
            return [base + o for o in offsets]
        nodes = [base + 2 * o for o in offsets]
        nodes += [base + offsets[k] + offsets[m] for k, m in EDGES]
        return nodes

    @staticmethod
    def _kuhn_path(t0, t1, t2):
        """First and last axis of the Kuhn path through local coordinates ``t0, t1, t2``.

        The first step goes along the largest coordinate (the first one on ties),
        the last along the smallest (the last one on ties), so the two always differ.
        """
        first = np.where((t0 >= t1) & (t0 >= t2), 0, np.where(t1 >= t2, 1, 2))
        last = np.where((t2 <= t1) & (t2 <= t0), 2, np.where(t1 <= t0, 1, 0))
        return first, last

    def evaluate(self, points_mm, chunk: int = 65536) -> np.ndarray:
        """Field values at points.

        Parameters
        ----------
        points_mm : (N, 3) array_like
            World coordinates, mm.
        chunk : int
            Points processed at once (keeps temporaries in cache).

        Returns
        -------
        (N, 3) ndarray of float
            Values (same unit as ``values``); NaN for points outside the block.
        """
        p = np.asarray(points_mm, float).reshape(-1, 3)
        out = np.empty(p.shape)
        for start in range(0, len(p), chunk):
            out[start : start + chunk] = self._evaluate_chunk(p[start : start + chunk])
        return out

    def _tet_table(self) -> np.ndarray:
        """(6 B, 3, k) nodal values of every tetrahedron, row ``6 box + perm`` (built once)."""
        if self._table is None:
            n = self.cells_per_axis
            boxes = np.stack(np.meshgrid(*[np.arange(k) for k in n], indexing="ij"), -1)
            boxes = boxes.reshape(-1, 3)
            per_perm = []
            for perm in PERMUTATIONS:
                first = np.full(len(boxes), perm[0])
                last = np.full(len(boxes), perm[2])
                nodes = self._tet_nodes(boxes, first, last)
                per_perm.append(np.stack([self._flat[k] for k in nodes], 1))
            table = np.stack(per_perm, 1).reshape(6 * len(boxes), -1, 3)
            self._table = np.ascontiguousarray(table.transpose(0, 2, 1))  # (6 B, 3, k)
        return self._table

    def shape_weights(self, points_mm):
        """Which tetrahedron holds each point, and its shape-function values there.

        Parameters
        ----------
        points_mm : (N, 3) ndarray
            World mm.

        Returns
        -------
        boxes : (N, 3) ndarray of int
            Tensor box of each point.
        first, last : (N,) ndarray of int
            The Kuhn path (which of the box's 6 tetrahedra).
        weights : (N, k) ndarray of float
            P1 (k = 4) or P2 (k = 10) shape functions at the point.
        inside : (N,) ndarray of bool
            Whether the point lies in the mesh.
        """
        boxes, t, inside = self.locate(points_mm)
        if self._reflect is not None:  # local frame of a mirrored split
            t = np.where(self._reflections(boxes), 1.0 - t, t)
        t0, t1, t2 = (np.ascontiguousarray(t[:, i]) for i in range(3))
        first, last = self._kuhn_path(t0, t1, t2)
        t_max = np.maximum(np.maximum(t0, t1), t2)
        t_min = np.minimum(np.minimum(t0, t1), t2)
        t_mid = t0 + t1 + t2 - t_max - t_min
        lam = (1.0 - t_max, t_max - t_mid, t_mid - t_min, t_min)
        if self.degree == 1:
            weights = np.stack(lam, 1)
        else:
            weights = np.empty((len(points_mm), 10))
            for k in range(4):
                weights[:, k] = lam[k] * (2.0 * lam[k] - 1.0)
            for e, (k, m) in enumerate(EDGES):
                weights[:, 4 + e] = 4.0 * lam[k] * lam[m]
        return boxes, first, last, weights, inside

    def _evaluate_chunk(self, p):
        boxes, first, last, weights, inside = self.shape_weights(p)
        n = self.cells_per_axis
        box = (boxes[:, 0] * n[1] + boxes[:, 1]) * n[2] + boxes[:, 2]
        rows = 6 * box + _PERM_ID[first, last]
        values = np.take(self._tet_table(), rows, axis=0)  # (M, 3, k), contiguous rows
        acc = np.einsum("mk,mck->mc", weights, values)
        acc[~inside] = np.nan
        return acc

    def gradient_samples(self) -> np.ndarray:
        """Gradient of the field at the centroid of every tetrahedron.

        The centroid value is the cell mean of the gradient (exact for P1; for P2,
        whose gradient is linear in a cell, the mean of its vertex values), which
        stays finite where the field is singular (footprint edges).

        Returns
        -------
        (S, 3, 3) ndarray of float
            ``G[s, i, j] = d u_i / d x_j`` (value unit per mm), one per tetrahedron.
        """
        n = self.cells_per_axis
        boxes = np.stack(np.meshgrid(*[np.arange(k) for k in n], indexing="ij"), -1).reshape(-1, 3)
        widths = np.stack(
            [np.diff(self.axes_mm[i])[boxes[:, i]] for i in range(3)], 1
        )  # (B, 3) box sizes, mm
        signs = np.where(self._reflections(boxes), -1.0, 1.0)
        samples = []
        for perm in PERMUTATIONS:
            first = np.full(len(boxes), perm[0])
            last = np.full(len(boxes), perm[2])
            nodes = [np.take(self._flat, k, axis=0) for k in self._tet_nodes(boxes, first, last)]
            if self.degree == 1:
                per_sample = [nodes]  # d u / d lambda_k = U_k: one constant gradient
            else:  # at the centroid: d u / d lambda_k = sum of the 3 edge nodes at vertex k
                edge = dict(zip(EDGES, nodes[4:], strict=True))
                per_sample = [
                    [sum(edge[(min(j, k), max(j, k))] for j in range(4) if j != k)
                     for k in range(4)]
                ]
            for d in per_sample:
                grad = np.empty((len(boxes), 3, 3))
                # t_{perm[m]} enters lambda_m with -1 and lambda_{m+1} with +1
                for m in range(3):
                    axis = perm[m]
                    grad[:, :, axis] = (d[m + 1] - d[m]) / widths[:, axis : axis + 1]
                grad *= signs[:, None, :]  # a mirrored local axis runs backwards
                samples.append(grad)
        return np.concatenate(samples, 0)


def sample_centroids_mm(field: TensorField) -> np.ndarray:
    """(S, 3) centroids (mm) of the tetrahedra, in the order of :meth:`gradient_samples`."""
    n = field.cells_per_axis
    boxes = np.stack(np.meshgrid(*[np.arange(k) for k in n], indexing="ij"), -1).reshape(-1, 3)
    lo = np.stack([field.axes_mm[i][boxes[:, i]] for i in range(3)], 1)
    widths = np.stack([np.diff(field.axes_mm[i])[boxes[:, i]] for i in range(3)], 1)
    reflected = field._reflections(boxes)
    out = []
    for perm in PERMUTATIONS:
        first = np.full(len(boxes), perm[0])
        last = np.full(len(boxes), perm[2])
        local = np.mean(_path_offsets(first, last, np.zeros_like(reflected)), axis=0)
        local = np.where(reflected, 1.0 - local, local)
        out.append(lo + local * widths)
    return np.concatenate(out, 0)


def jacobian_coefficients(gradients) -> np.ndarray:
    """Coefficients of ``det(I + f G) = 1 + c1 f + c2 f^2 + c3 f^3`` per sample.

    Parameters
    ----------
    gradients : (S, 3, 3) ndarray
        Displacement gradients at unit scale.

    Returns
    -------
    (S, 3) ndarray
        ``(trace G, sum of principal 2x2 minors, det G)``.
    """
    g = np.asarray(gradients, float)
    a, b, c = g[:, 0, 0], g[:, 0, 1], g[:, 0, 2]
    d, e, f = g[:, 1, 0], g[:, 1, 1], g[:, 1, 2]
    p, q, r = g[:, 2, 0], g[:, 2, 1], g[:, 2, 2]
    minor_ei = e * r - f * q
    c2 = (a * e - b * d) + (a * r - c * p) + minor_ei
    c3 = a * minor_ei - b * (d * r - f * p) + c * (d * q - e * p)
    return np.stack([a + e + r, c2, c3], 1)


def min_jacobian(coefficients, factor: float) -> float:
    """Smallest ``det(I + factor * G)`` over the samples of :func:`jacobian_coefficients`."""
    c = np.asarray(coefficients, float)
    if len(c) == 0:
        return 1.0
    f = float(factor)
    return float(np.min(1.0 + f * (c[:, 0] + f * (c[:, 1] + f * c[:, 2]))))
