"""Time-gain compensation (``Imaging.TGC``): a gain against depth applied to the envelope.

A scanner's TGC multiplies each depth row of the detected signal by a gain; a real
gain per row commutes with envelope detection (``|g s| = g |s|``), so it is applied
to the I/Q image and the RF, envelope and B-mode all carry it. Forms
(:func:`phantoms.probes.check_tgc` reads them):

* ``false``: none. ``true``: undo the modelled two-way attenuation exactly
  (``1 /`` :func:`attenuation_gain`; nothing when the model has none, as SIMUS here).
* a number: a slope in dB/cm of depth, ``gain_db = slope * z / 10``.
* ``[[z_1, g_1], [z_2, g_2], ...]``: gain in dB at depths in mm, linear in between,
  constant beyond the ends (a scanner's TGC sliders).
* ``"auto"``: per-depth normalisation of the envelope, as scanners' auto-gain: the
  lateral *median* of the envelope at each depth (the typical tissue's level),
  smoothed along depth (Gaussian, sigma :data:`AUTO_SMOOTHING_MM`, on its logarithm),
  is raised to its maximum over depth; the gain is capped at :data:`AUTO_MAX_GAIN_DB`.
  It flattens the beam's depth profile (near field, focus) and the attenuation. The
  median, not the mean: on speckle both are a fixed fraction of the local brightness
  (Rayleigh: median = 0.83 mean), but a bright inclusion over a third of the width
  raises the row mean and the mean-based gain darkened the tissue beside it by
  11.8 dB (the echogenic 4 mm cube of examples/thesis_homogeneous.json, L11-5v,
  8.5-11.5 mm against 4-6 mm); the median 3.9 dB. Any structure spanning most of the
  width over more than about a millimetre is flattened, as auto-gain does.
"""

from __future__ import annotations

import json

import numpy as np
from scipy import ndimage

from phantoms.scene import ImagingSettings

#: Gaussian smoothing of the auto-TGC depth profile (sigma, mm).
AUTO_SMOOTHING_MM = 0.3

#: Largest gain auto-TGC applies, dB (rows with nearly no signal are not blown up).
AUTO_MAX_GAIN_DB = 60.0


def attenuation_gain(depth_mm, settings: ImagingSettings) -> np.ndarray:
    """Two-way amplitude attenuation ``10^(-alpha f0 2 z / 20)`` at ``depth_mm``.

    Parameters
    ----------
    depth_mm : array_like of float, mm
    settings : phantoms.ImagingSettings
        ``attenuation_db_cm_mhz`` (alpha) and ``centre_frequency_mhz`` (f0).

    Returns
    -------
    ndarray of float
        Amplitude factor in (0, 1]; 1 when the attenuation is 0. The downshift
        of the centre frequency with depth is neglected.
    """
    loss_db = (settings.attenuation_db_cm_mhz * settings.centre_frequency_mhz
               * 2.0 * np.asarray(depth_mm, dtype=float) / 10.0)
    return 10.0 ** (-loss_db / 20.0)


def describe(tgc) -> str:
    """``Imaging.TGC`` as a string for a file attribute.

    ``"false"``, ``"true"``, ``"auto"``, ``"2.5 dB/cm"`` or the JSON list of
    ``[depth mm, gain dB]`` points.
    """
    if isinstance(tgc, bool | np.bool_):
        return "true" if tgc else "false"
    if isinstance(tgc, str):
        return tgc
    if isinstance(tgc, tuple | list):
        return json.dumps([[float(z), float(g)] for z, g in tgc])
    return f"{float(tgc):g} dB/cm"


def gain_db(baseband, depth_mm, settings: ImagingSettings, *, attenuation_modelled: bool = True):
    """The TGC gain at each depth row of ``baseband``, dB.

    Parameters
    ----------
    baseband : (n_depth, n_lateral) ndarray of complex
        I/Q image before TGC (only read by ``"auto"``).
    depth_mm : (n_depth,) ndarray of float, mm
        Depth of each row (uniform).
    settings : phantoms.ImagingSettings
    attenuation_modelled : bool
        Whether the image carries ``settings.attenuation_db_cm_mhz`` (``True`` undoes it).

    Returns
    -------
    (n_depth,) ndarray of float or None
        Gain in dB; ``None`` when no gain is applied (``false``, or ``true`` without
        attenuation).
    """
    tgc = settings.tgc
    z = np.asarray(depth_mm, dtype=float)
    if isinstance(tgc, bool | np.bool_):
        if not tgc or not attenuation_modelled or settings.attenuation_db_cm_mhz <= 0:
            return None
        return -20.0 * np.log10(attenuation_gain(z, settings))
    if isinstance(tgc, str):  # "auto"
        typical = np.median(np.abs(baseband), axis=1)
        if not typical.any():
            return None
        floor = typical.max() * 10.0 ** (-AUTO_MAX_GAIN_DB / 20.0)
        step = float(z[1] - z[0]) if z.size > 1 else 1.0
        level = ndimage.gaussian_filter1d(20.0 * np.log10(np.maximum(typical, floor)),
                                          AUTO_SMOOTHING_MM / step, mode="nearest")
        return np.minimum(level.max() - level, AUTO_MAX_GAIN_DB)
    if isinstance(tgc, tuple | list):
        points = np.asarray(tgc, dtype=float)
        return np.interp(z, points[:, 0], points[:, 1])
    return float(tgc) * z / 10.0


def apply(baseband, depth_mm, settings: ImagingSettings, *, attenuation_modelled: bool = True):
    """``baseband`` with the TGC gain applied to each depth row, and the gain.

    Parameters
    ----------
    baseband : (n_depth, n_lateral) ndarray of complex
    depth_mm : (n_depth,) ndarray of float, mm
    settings : phantoms.ImagingSettings
    attenuation_modelled : bool
        See :func:`gain_db`.

    Returns
    -------
    baseband : (n_depth, n_lateral) ndarray of complex
        A new array (the input is not changed); the input itself when no gain applies.
    gain_db : (n_depth,) ndarray of float or None
    """
    gain = gain_db(baseband, depth_mm, settings, attenuation_modelled=attenuation_modelled)
    if gain is None:
        return baseband, None
    if isinstance(settings.tgc, bool | np.bool_):  # bit for bit the previous division
        return baseband / attenuation_gain(depth_mm, settings)[:, None], gain
    return baseband * (10.0 ** (gain / 20.0))[:, None], gain
