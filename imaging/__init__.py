"""What the probe sees: B-mode images from scatterers in the probe frame.

Two models (``Imaging.Model``): the convolution model (:func:`simulate_bmode`,
depth-dependent with ``Imaging.Probe``) and SIMUS (:mod:`imaging.simus`, pymust),
both through :func:`simulate_image`.

NumPy/SciPy (numba for the splatting when installed; matplotlib and h5py only in
:mod:`imaging.io`, pymust only in :mod:`imaging.simus`, all imported on use).
Never imports dolfinx, ``fem`` or ``scatterers``.
"""

from imaging import metrics
from imaging.bmode import (
    EmptyImageWarning,
    Image,
    attenuation_gain,
    remap_bmode,
    simulate_bmode,
)
from imaging.io import save_hdf5, save_png
from imaging.model import provenance, simulate_image
from imaging.psf import PSF, psf_from_settings, validate_settings

__all__ = [
    "PSF",
    "EmptyImageWarning",
    "Image",
    "attenuation_gain",
    "metrics",
    "provenance",
    "psf_from_settings",
    "remap_bmode",
    "save_hdf5",
    "save_png",
    "simulate_bmode",
    "simulate_image",
    "validate_settings",
]
