"""What the probe sees: convolution B-mode images from scatterers in the probe frame.

Pure NumPy/SciPy (matplotlib and h5py only in :mod:`imaging.io`, imported on use).
Never imports dolfinx, ``fem`` or ``scatterers``.
"""

from imaging import metrics
from imaging.bmode import EmptyImageWarning, Image, attenuation_gain, simulate_bmode
from imaging.io import save_hdf5, save_png
from imaging.psf import PSF, psf_from_settings, validate_settings

__all__ = [
    "PSF",
    "EmptyImageWarning",
    "Image",
    "attenuation_gain",
    "metrics",
    "psf_from_settings",
    "save_hdf5",
    "save_png",
    "simulate_bmode",
    "validate_settings",
]
