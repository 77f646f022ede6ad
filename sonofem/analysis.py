"""Measurements on frames used by the notebooks: inclusion edges on the image and in truth."""

from __future__ import annotations

import numpy as np
from scipy.ndimage import uniform_filter1d


def depth_profile_db(image, lateral_halfwidth_mm: float = 1.5, smooth_mm: float = 0.4):
    """Mean intensity (dB) along depth over the central columns of the image.

    Parameters
    ----------
    image : imaging.Image
        A B-mode frame.
    lateral_halfwidth_mm : float
        Columns with ``|lateral| <= lateral_halfwidth_mm`` are averaged.
    smooth_mm : float
        Moving-average length along depth, mm (speckle reduction).

    Returns
    -------
    depth_mm : (M,) ndarray
        Depth of each row of the envelope grid, mm.
    profile_db : (M,) ndarray
        ``10 log10`` of the mean envelope intensity, dB.
    """
    lat = np.asarray(image.rf_lateral_mm)
    depth = np.asarray(image.rf_depth_mm)
    cols = np.abs(lat) <= lateral_halfwidth_mm
    intensity = np.mean(np.asarray(image.envelope)[:, cols] ** 2, axis=1)
    step = float(depth[1] - depth[0])
    intensity = uniform_filter1d(intensity, max(1, int(round(smooth_mm / step))), mode="nearest")
    return depth, 10 * np.log10(np.maximum(intensity, 1e-300))


def bright_extent_mm(image, contrast_db: float = 10.0, **kwargs) -> tuple[float, float]:
    """Depth range (mm) of the bright inclusion on the image's central columns.

    The edges are where the depth profile crosses half way (in dB) between the
    background level (the median of the profile) and ``background + contrast_db``
    (a Value-10 inclusion over Value 1 is 20 dB brighter).

    Parameters
    ----------
    image : imaging.Image
    contrast_db : float
        Level above the median at which the edge is taken, dB.
    **kwargs
        Passed to :func:`depth_profile_db`.

    Returns
    -------
    (float, float)
        Top (closest to the probe) and bottom edges, mm; NaN when nothing is bright.
    """
    depth, profile = depth_profile_db(image, **kwargs)
    above = np.flatnonzero(profile > np.median(profile) + contrast_db)
    if above.size == 0:
        return float("nan"), float("nan")
    return float(depth[above[0]]), float(depth[above[-1]])


def scatterer_extent_mm(frame, component_mask) -> tuple[float, float]:
    """True depth range (mm, probe frame) of the scatterers selected by ``component_mask``.

    Parameters
    ----------
    frame : sonofem.pipeline.Frame
    component_mask : (N,) bool
        Which of the frame's scatterers belong to the object.
    """
    d = frame.probe_positions_mm[np.asarray(component_mask), 2]
    if d.size == 0:
        return float("nan"), float("nan")
    return float(d.min()), float(d.max())


def dark_extent_mm(
    image, contrast_db: float = 8.0, depth_range_mm=None, **kwargs
) -> tuple[float, float]:
    """Depth range (mm) of a dark (hypoechoic) object on the image's central columns.

    The mirror of :func:`bright_extent_mm`: rows whose depth profile lies more than
    ``contrast_db`` below the median of the profile (a Value-3 tumour in Value-20
    tissue is ``20 log10(20/3) = 16.5`` dB darker).

    Parameters
    ----------
    image : imaging.Image
    contrast_db : float
        Level below the median at which the edge is taken, dB.
    depth_range_mm : (float, float), optional
        Only rows in this depth range are searched (e.g. to skip a dark fat layer
        under the skin), mm; the median is still that of the whole profile.
    **kwargs
        Passed to :func:`depth_profile_db`.

    Returns
    -------
    (float, float)
        Top and bottom edges, mm; NaN when nothing is that dark.
    """
    depth, profile = depth_profile_db(image, **kwargs)
    dark = profile < np.median(profile) - contrast_db
    if depth_range_mm is not None:
        lo, hi = depth_range_mm
        dark &= (depth >= lo) & (depth <= hi)
    below = np.flatnonzero(dark)
    if below.size == 0:
        return float("nan"), float("nan")
    return float(depth[below[0]]), float(depth[below[-1]])


def band_mean_db(image, top_mm: float, bottom_mm: float, **kwargs) -> float:
    """Mean of the depth profile (dB) between two depths, mm.

    Parameters
    ----------
    image : imaging.Image
    top_mm, bottom_mm : float
        Depth range below the probe face, mm.
    **kwargs
        Passed to :func:`depth_profile_db`.

    Returns
    -------
    float
        ``10 log10`` of the mean envelope intensity in the band, dB.
    """
    depth, profile = depth_profile_db(image, **kwargs)
    rows = (depth >= top_mm) & (depth <= bottom_mm)
    if not rows.any():
        raise ValueError(f"no image rows between {top_mm} and {bottom_mm} mm depth")
    return float(10 * np.log10(np.mean(10 ** (profile[rows] / 10))))


def reference_positions_mm(grid, scat) -> np.ndarray:
    """Where each scatterer was born: its reference-configuration position, world mm.

    Rebuilt from the scatterers' identities ``(cell_index, sample_index)`` with
    :func:`scatterers.cell_scatterers` (bit-identical to the extraction).

    Parameters
    ----------
    grid : phantoms.Grid
        The grid the scatterers came from.
    scat : scatterers.Scatterers
        Reference or displaced scatterers with known identities.

    Returns
    -------
    (N, 3) ndarray of float
        Reference positions, mm.
    """
    import scatterers

    cells = np.asarray(scat.cell_index, np.int64)
    if np.any(cells < 0):
        raise ValueError("scatterers without identities (cell_index -1) have no known origin")
    if cells.size == 0:
        return np.empty((0, 3))
    _, ny, nz = scatterers.cells_per_axis(grid)
    unique, inverse = np.unique(cells, return_inverse=True)
    ijk = np.stack([unique // (ny * nz), (unique // nz) % ny, unique % nz], axis=1)
    born = scatterers.cell_scatterers(grid, ijk).positions_mm
    born = born.reshape(len(unique), -1, 3)
    return born[inverse, np.asarray(scat.sample_index, np.intp)]


def born_in(frame, name: str) -> np.ndarray:
    """(N,) bool: which of the frame's scatterers were born in the object ``name``.

    Parameters
    ----------
    frame : sonofem.pipeline.Frame
    name : str
        ``Name`` of a phantom object (``inclusion``, ``tumour``, ...).
    """
    objects = frame.scene.phantom.objects
    names = [o.name for o in objects]
    if name not in names:
        raise ValueError(f"no phantom object named {name!r}; the scene has {names}")
    born = reference_positions_mm(frame.scene.grid, frame.scatterers)
    return frame.scene.phantom.component(born) == names.index(name)


def volume_ratio(deformation, points_mm, step_mm: float = 0.02) -> np.ndarray:
    """Local volume ratio ``det(I + grad u)`` at reference points, by central differences.

    1 means no volume change, below 1 compression, <= 0 an inverted (crushed)
    element: the linear model is out of range there.

    Parameters
    ----------
    deformation : fem.Deformation
        Anything with ``displacement_at((N, 3) mm) -> (N, 3) mm``.
    points_mm : (N, 3) array_like
        Reference-configuration world points, mm.
    step_mm : float
        Finite-difference step, mm (smaller than the elements).

    Returns
    -------
    (N,) ndarray of float
        NaN where a stencil point leaves the block.
    """
    p = np.asarray(points_mm, float).reshape(-1, 3)
    grad = np.empty((len(p), 3, 3))
    for axis in range(3):
        offset = np.zeros(3)
        offset[axis] = step_mm
        forward = deformation.displacement_at(p + offset)
        backward = deformation.displacement_at(p - offset)
        grad[:, :, axis] = (forward - backward) / (2.0 * step_mm)
    out = np.full(len(p), np.nan)
    finite = np.isfinite(grad).all(axis=(1, 2))
    out[finite] = np.linalg.det(np.eye(3) + grad[finite])
    return out
