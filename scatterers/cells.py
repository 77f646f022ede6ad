"""The cell grid: validated sizes, cell indices, and the cells an oriented box touches.

Cells are cubes of edge ``CellDim`` filling ``[0, Dimension]``; cell ``(i, j, k)``
spans ``[i, i+1] x [j, j+1] x [k, k+1]`` times ``CellDim`` and has index
``k + j*nz + i*nz*ny`` (int64, as in SCUS), enough for 10^18 cells.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from phantoms import celldim
from phantoms.errors import SceneError
from phantoms.scene import Grid
from phantoms.zone import AcquisitionZone, separating_axes
from scatterers.tiles import check_sampling

#: Relative tolerance on ``Dimension / CellDim`` being a whole number.
DIVIDE_TOL = 1e-9
#: Cells tested at once by the separating-axis test (bounds memory to ~50 MB).
SAT_BLOCK_CELLS = 1 << 20


def cells_per_axis(grid: Grid) -> tuple[int, int, int]:
    """(nx, ny, nz) cells per axis, after checking the grid settings.

    Raises
    ------
    phantoms.SceneError
        When ``CellDim <= 0``, a ``Dimension`` is not positive, ``CellDim`` does not
        divide every ``Dimension`` (refused rather than rounded: the block and the
        cells would disagree), ``SamplesPerCell < 1`` or the sampler is unknown.
    """
    check_sampling(grid.sampler, grid.samples_per_cell)
    c = float(grid.cell_dim_mm)
    if not np.isfinite(c) or c <= 0:
        raise SceneError(
            f"CellDim must be a positive length in mm, got {c!r}", field="Grid.CellDim"
        )
    out = []
    for axis, d in zip("xyz", grid.dimension_mm, strict=True):
        if not np.isfinite(d) or d <= 0:
            raise SceneError(
                f"Dimension.{axis} must be a positive length in mm, got {d!r}",
                field=f"Grid.Dimension.{axis}",
            )
        n = round(d / c)
        if n < 1 or abs(n * c - d) > DIVIDE_TOL * d:
            raise SceneError(
                f"CellDim = {c:g} mm does not divide Dimension.{axis} = {d:g} mm "
                f"({d / c:.4g} cells); cells are never rounded: choose a CellDim that "
                f"divides every Dimension: "
                f"{celldim.describe(celldim.suggestions(grid.dimension_mm, c))} mm",
                field="Grid.CellDim",
            )
        out.append(int(n))
    if np.prod(np.array(out, dtype=float)) >= 2.0**62:
        raise SceneError(
            "too many cells for int64 cell indices; use a larger CellDim", "Grid.CellDim"
        )
    return tuple(out)


def cell_index(ijk: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:
    """(M,) int64 indices ``k + j*nz + i*nz*ny`` of (M, 3) integer cell coordinates."""
    ijk = np.asarray(ijk, dtype=np.int64)
    _, ny, nz = shape
    return ijk[:, 2] + ijk[:, 1] * np.int64(nz) + ijk[:, 0] * np.int64(nz * ny)


def intersecting_cells(
    zone: AcquisitionZone, shape: tuple[int, int, int], cell_mm: float
) -> Iterator[np.ndarray]:
    """Every cell whose closed box intersects the closed zone box, in blocks.

    Candidates are the cells of the zone's world bounding box; each is kept unless
    one of the 15 separating axes (3 world axes, 3 zone axes, 9 cross products)
    separates it from the zone. The test is exact up to a tolerance of
    ``1e-6 * cell_mm``, on the inclusive side (cells touching within it are kept;
    their scatterers are then filtered point by point).

    Parameters
    ----------
    zone : AcquisitionZone
    shape : (nx, ny, nz)
        Cells per axis.
    cell_mm : float
        Cell edge in mm.

    Yields
    ------
    (M, 3) ndarray of int64
        Cell coordinates (i, j, k), at most :data:`SAT_BLOCK_CELLS` per block.
    """
    rot = zone.rotation
    half = zone.half_extents_mm
    centre = zone.centre_mm
    reach = np.abs(rot) @ half
    lo = np.maximum(np.floor((centre - reach) / cell_mm).astype(np.int64) - 1, 0)
    hi = np.minimum(np.floor((centre + reach) / cell_mm).astype(np.int64) + 1, np.array(shape) - 1)
    if np.any(hi < lo):
        return
    axes = separating_axes(rot)
    radius = 0.5 * cell_mm * np.abs(axes).sum(1) + np.abs(axes @ rot) @ half + 1e-6 * cell_mm
    offset = axes @ centre
    nk = int(hi[2] - lo[2] + 1)
    bk = min(nk, SAT_BLOCK_CELLS)
    nj = int(hi[1] - lo[1] + 1)
    bj = min(nj, max(1, SAT_BLOCK_CELLS // bk))
    bi = max(1, SAT_BLOCK_CELLS // (bk * bj))
    for i0 in range(int(lo[0]), int(hi[0]) + 1, bi):
        ii = np.arange(i0, min(i0 + bi, int(hi[0]) + 1))
        for j0 in range(int(lo[1]), int(hi[1]) + 1, bj):
            jj = np.arange(j0, min(j0 + bj, int(hi[1]) + 1))
            for k0 in range(int(lo[2]), int(hi[2]) + 1, bk):
                kk = np.arange(k0, min(k0 + bk, int(hi[2]) + 1))
                keep = np.ones((len(ii), len(jj), len(kk)), bool)
                xs, ys, zs = ((v + 0.5) * cell_mm for v in (ii, jj, kk))
                for axis, r, o in zip(axes, radius, offset, strict=True):
                    proj = (
                        (axis[0] * xs - o)[:, None, None]
                        + (axis[1] * ys)[None, :, None]
                        + (axis[2] * zs)[None, None, :]
                    )
                    keep &= np.abs(proj) <= r
                a, b, c = np.nonzero(keep)
                if len(a):
                    yield np.stack([ii[a], jj[b], kk[c]], axis=1)


def zone_contains(zone: AcquisitionZone, points_mm: np.ndarray) -> np.ndarray:
    """(N,) bool ``zone.contains(points_mm)``, computed about 3x faster.

    See :func:`decide_inside`; the zone-frame coordinates come from one product.
    """
    p = np.asarray(points_mm, dtype=np.float64).reshape(-1, 3)
    local = np.dot(p - np.asarray(zone.position_mm, float), zone.rotation)
    return decide_inside(zone, local, p)


def face_tolerance(zone: AcquisitionZone) -> float:
    """Half width of the band around the zone's faces left to ``zone.contains``, mm.

    Twice ``zone.face_epsilon_mm``, the slack ``zone.contains`` gives a face: the band
    holds the shifted face with 5e-10 mm to spare on each side.
    """
    scale = max(float(np.max(np.abs(zone.position_mm))), zone.depth_mm, zone.width_mm)
    return 1e-9 * (1.0 + scale)


def decide_inside(zone: AcquisitionZone, local: np.ndarray, points_mm: np.ndarray) -> np.ndarray:
    """Which points lie in the zone, with exactly the answer of ``zone.contains``.

    Parameters
    ----------
    zone : AcquisitionZone
    local : (..., 3) ndarray
        Zone-frame (depth, elevation, lateral) coordinates of the points in mm,
        computed in any way accurate to ~1e-12 mm.
    points_mm : (..., 3) ndarray or callable
        The same points in world mm, or a function of a boolean mask over
        ``local[..., 0]`` returning the world positions (K, 3) of the masked points
        (in C order), called only for the points near a face.

    Returns
    -------
    (...) ndarray of bool
        Points farther than ``1e-9 * (1 + size)`` mm from every face are decided
        from ``local``; the few within that band by ``zone.contains`` itself.
    """
    tol = face_tolerance(zone)
    depth, elev, lat = local[..., 0], np.abs(local[..., 1]), np.abs(local[..., 2])
    half_h, half_w = zone.height_mm / 2, zone.width_mm / 2
    sure = (depth >= tol) & (depth <= zone.depth_mm - tol) & (elev <= half_h - tol)
    sure &= lat <= half_w - tol
    maybe = (depth >= -tol) & (depth <= zone.depth_mm + tol) & (elev <= half_h + tol)
    maybe &= lat <= half_w + tol
    maybe &= ~sure
    if maybe.any():
        near = points_mm(maybe) if callable(points_mm) else points_mm[maybe]
        sure[maybe] = zone.contains(near)
    return sure
