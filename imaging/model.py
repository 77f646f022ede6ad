"""One entry point for both imaging models, and what a frame file records about them.

``Imaging.Model``: ``"convolution"`` (:func:`imaging.simulate_bmode`, milliseconds)
or ``"simus"`` (:func:`imaging.simus.simulate_simus`, pymust, minutes).
"""

from __future__ import annotations

import numpy as np

from imaging.beam import FWHM_PER_SIGMA
from imaging.bmode import Image, simulate_bmode
from imaging.tgc import describe as describe_tgc
from phantoms.scene import ImagingSettings


def simulate_image(probe_positions_mm, amplitudes, *, width_mm: float, depth_mm: float,
                   settings: ImagingSettings | None = None, stream=None) -> Image:
    """Simulate one B-mode frame with the model ``settings.model`` names.

    Parameters
    ----------
    probe_positions_mm : (N, 3) array_like of float, mm
        Scatterers ``(lateral, elevation, depth)`` in the probe frame.
    amplitudes : (N,) array_like of float
    width_mm, depth_mm : float, mm
        The zone.
    settings : phantoms.ImagingSettings, optional
    stream : file, optional
        SIMUS progress lines (default ``sys.stderr``).

    Returns
    -------
    Image
    """
    settings = ImagingSettings() if settings is None else settings
    if settings.model == "simus":
        from imaging.simus import simulate_simus

        return simulate_simus(probe_positions_mm, amplitudes, width_mm=width_mm,
                              depth_mm=depth_mm, settings=settings, stream=stream)
    return simulate_bmode(probe_positions_mm, amplitudes, width_mm=width_mm, depth_mm=depth_mm,
                          settings=settings)


def provenance(image: Image) -> tuple[dict, dict]:
    """Root attributes and datasets a frame file records about the imaging model.

    Parameters
    ----------
    image : Image

    Returns
    -------
    attrs : dict of str to scalar or str
        ``imaging_model``, ``probe`` (``"none"`` without one), ``transmit_focus_mm``
        (NaN for plane waves or no probe; an array of depths for focal zones),
        ``f_number_receive``, ``transmits``, ``tgc`` (:func:`imaging.tgc.describe`:
        ``"false"``, ``"true"``, ``"auto"``, ``"2 dB/cm"`` or the JSON points).
    datasets : dict of str to ndarray
        ``psf/depth_mm`` (the display depths) and ``psf/fwhm_lateral_mm``,
        ``psf/fwhm_elevation_mm``, ``psf/fwhm_axial_mm`` at those depths: the
        convolution model's PSF widths (for ``"simus"``: the convolution model's
        prediction for the same probe, for comparison); with a TGC gain,
        ``tgc/gain_db`` at the RF depths (``rf_depth_mm``).
    """
    s = image.settings
    beam = image.psf.beam
    depth = np.asarray(image.depth_mm, dtype=float)
    axial = np.full(depth.shape, image.psf.fwhm_axial_mm)
    if beam is None:
        lateral = np.full(depth.shape, image.psf.fwhm_lateral_mm)
        elevation = np.full(depth.shape, image.psf.fwhm_elevation_mm)
        focus = float("nan")
    else:
        sx, sy, _ = beam.at(depth)
        lateral, elevation = FWHM_PER_SIGMA * sx, FWHM_PER_SIGMA * sy
        if beam.sigma_axial_table_mm is not None:  # focused lines: the pulse of each depth
            axial = FWHM_PER_SIGMA * np.interp(depth, beam.depth_mm, beam.sigma_axial_table_mm)
        focus = beam.transmit_focus_mm
        focus = (float("nan") if focus is None else
                 np.asarray(focus, dtype=float) if isinstance(focus, tuple) else focus)
    attrs = {
        "imaging_model": s.model,
        "probe": s.probe or "none",
        "transmit_focus_mm": focus,
        "f_number_receive": s.f_number_receive,
        "transmits": str(s.transmits),
        "tgc": describe_tgc(s.tgc),
    }
    datasets = {
        "psf/depth_mm": depth,
        "psf/fwhm_lateral_mm": lateral,
        "psf/fwhm_elevation_mm": elevation,
        "psf/fwhm_axial_mm": axial,
    }
    if image.tgc_gain_db is not None:
        datasets["tgc/gain_db"] = np.asarray(image.tgc_gain_db, dtype=float)
    return attrs, datasets
