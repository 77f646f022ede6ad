"""Image-quality metrics for envelopes: speckle statistics, resolution, contrast.

Reference values for fully developed speckle (Rayleigh envelope): SNR
``mean / std = sqrt(pi / (4 - pi)) = 1.913``, standard deviation of
``20 log10(A)`` ``(20 / ln 10) * pi / sqrt(24) = 5.57 dB``.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import fft, interpolate

#: Envelope SNR of fully developed speckle, ``sqrt(pi / (4 - pi))``.
RAYLEIGH_SNR = math.sqrt(math.pi / (4.0 - math.pi))

#: Standard deviation of ``20 log10(A)`` for a Rayleigh envelope, dB.
RAYLEIGH_LOG_STD_DB = 20.0 / math.log(10.0) * math.pi / math.sqrt(24.0)


def _values(a, name: str) -> np.ndarray:
    a = np.asarray(a, dtype=float).ravel()
    if a.size < 2:
        raise ValueError(f"{name} needs at least 2 values, got {a.size}")
    return a


def envelope_snr(envelope) -> float:
    """Point SNR ``mean(A) / std(A)`` of an envelope region (1.913 for Rayleigh).

    Parameters
    ----------
    envelope : array_like of float
        Envelope samples (any shape), linear units.
    """
    a = _values(envelope, "envelope")
    return float(a.mean() / a.std())


def log_envelope_std_db(envelope) -> float:
    """Standard deviation of ``20 log10(A)`` in dB (5.57 dB for Rayleigh).

    Parameters
    ----------
    envelope : array_like of float
        Envelope samples, linear units, all > 0.
    """
    a = _values(envelope, "envelope")
    if not (a > 0).all():
        raise ValueError("log_envelope_std_db needs a strictly positive envelope")
    return float(np.std(20.0 * np.log10(a)))


def fwhm(profile, spacing_mm: float) -> float:
    """Full width at half maximum of a single-peaked profile, mm.

    The profile is interpolated by a cubic spline, and the half-maximum
    crossings nearest to the peak on either side are its roots.

    Parameters
    ----------
    profile : (n,) array_like of float
        Profile whose maximum lies inside and that falls below half of it on both sides.
    spacing_mm : float
        Sample spacing, mm.
    """
    p = np.asarray(profile, dtype=float)
    spline = interpolate.CubicSpline(np.arange(p.size), p)
    top = int(np.argmax(p))
    fine = np.linspace(max(top - 1, 0), min(top + 1, p.size - 1), 65)
    peak = fine[np.argmax(spline(fine))]
    half = float(spline(peak)) / 2.0
    roots = spline.solve(half, extrapolate=False)
    left, right = roots[roots < peak], roots[roots > peak]
    if left.size == 0 or right.size == 0:
        raise ValueError("the profile does not fall below half its maximum on both sides")
    return float((right.min() - left.max()) * spacing_mm)


def intensity_autocovariance(envelope) -> np.ndarray:
    """Normalised 2-D autocovariance of the intensity ``A^2``, centred (zero lag at the middle).

    Unbiased: each lag is divided by its number of overlapping samples.

    Parameters
    ----------
    envelope : (nz, nx) array_like of float

    Returns
    -------
    (2 nz - 1, 2 nx - 1) ndarray of float
        1 at zero lag ``[nz - 1, nx - 1]``.
    """
    intensity = np.asarray(envelope, dtype=float) ** 2
    if intensity.ndim != 2:
        raise ValueError(f"envelope must be 2-D (depth, lateral), got shape {intensity.shape}")
    nz, nx = intensity.shape
    shape = (2 * nz - 1, 2 * nx - 1)
    fshape = [fft.next_fast_len(n, real=True) for n in shape]

    def corr(a):
        spec = fft.rfft2(a, fshape)
        full = fft.irfft2(spec * np.conj(spec), fshape)  # lag l at index l mod fshape
        return np.roll(full, (nz - 1, nx - 1), axis=(0, 1))[: shape[0], : shape[1]]

    counts = corr(np.ones_like(intensity))
    cov = corr(intensity - intensity.mean()) / np.maximum(np.rint(counts), 1.0)
    return cov / cov[nz - 1, nx - 1]


def speckle_size_mm(envelope, dx_mm: float, dz_mm: float) -> tuple[float, float]:
    """Speckle size: FWHM of the intensity autocovariance along depth and lateral.

    For a Gaussian PSF in fully developed speckle this equals the FWHM of the
    PSF envelope along each axis.

    Parameters
    ----------
    envelope : (nz, nx) array_like of float
        Envelope on a uniform grid, depth along axis 0.
    dx_mm, dz_mm : float
        Lateral and depth sample spacings, mm.

    Returns
    -------
    (axial_mm, lateral_mm) : tuple of float
    """
    cov = intensity_autocovariance(envelope)
    nz, nx = np.asarray(envelope).shape
    # lags up to half the region: estimates from at least half of the samples
    hz, hx = nz // 2, nx // 2
    axial = cov[nz - 1 - hz:nz + hz, nx - 1]
    lateral = cov[nz - 1, nx - 1 - hx:nx + hx]
    return fwhm(axial, dz_mm), fwhm(lateral, dx_mm)


def contrast_db(a_in, a_out) -> float:
    """Mean intensity contrast ``10 log10(mean(A_in^2) / mean(A_out^2))`` in dB.

    Parameters
    ----------
    a_in, a_out : array_like of float
        Envelope samples inside the target and in the background.
    """
    i_in = np.mean(_values(a_in, "a_in") ** 2)
    i_out = np.mean(_values(a_out, "a_out") ** 2)
    return float(10.0 * np.log10(i_in / i_out))


def cnr(a_in, a_out) -> float:
    """Contrast-to-noise ratio ``|mu_in - mu_out| / sqrt(s_in^2 + s_out^2)`` of envelopes."""
    a_in, a_out = _values(a_in, "a_in"), _values(a_out, "a_out")
    return float(abs(a_in.mean() - a_out.mean()) / math.sqrt(a_in.var() + a_out.var()))


def gcnr(a_in, a_out, bins: int = 256) -> float:
    """Generalised CNR ``1 - sum min(p_in, p_out)`` over common histogram bins.

    Parameters
    ----------
    a_in, a_out : array_like of float
        Envelope (or any scalar) samples inside and outside the target.
    bins : int
        Number of histogram bins spanning the pooled range.

    Returns
    -------
    float
        0 for identical distributions, 1 for fully separable ones.
    """
    a_in, a_out = _values(a_in, "a_in"), _values(a_out, "a_out")
    edges = np.histogram_bin_edges(np.concatenate((a_in, a_out)), bins=bins)
    p_in = np.histogram(a_in, edges)[0] / a_in.size
    p_out = np.histogram(a_out, edges)[0] / a_out.size
    return float(1.0 - np.minimum(p_in, p_out).sum())


def ncc(a, b) -> float:
    """Zero-mean normalised cross-correlation (zero lag) of two images of the same grid.

    ``sum((a - mean a)(b - mean b)) / sqrt(sum (a - mean a)^2 sum (b - mean b)^2)``:
    1 for identical images (up to gain and offset), about 0 for independent speckle.

    Parameters
    ----------
    a, b : array_like of the same shape
        Envelopes or B-mode images (dB), e.g. (pixels_axial, pixels_lateral).

    Returns
    -------
    float
        NaN when either image is constant.
    """
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.shape != b.shape:
        raise ValueError(f"images of different shapes {a.shape} and {b.shape}")
    a, b = a - a.mean(), b - b.mean()
    den = np.sqrt(np.sum(a * a) * np.sum(b * b))
    return float(np.sum(a * b) / den) if den > 0 else float("nan")
