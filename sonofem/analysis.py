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
