"""Convolution B-mode: scatterers in the probe frame -> RF, envelope and log image.

The image is ``s(x, z) = sum_k a_k h(x - x_k, y_k, z - z_k)`` with the Gaussian
PSF ``h`` of :mod:`imaging.psf`. Because ``h`` is a real Gaussian envelope
times the carrier ``exp(j k z)`` (``k = 4 pi / lambda``),

    s(x, z) = exp(j k z) * sum_k c_k g(x - x_k, z - z_k),   c_k = a_k w(y_k) exp(-j k z_k),

where ``g`` is the real envelope and ``w(y) = exp(-y^2 / 2 sy^2)``. The phase of
every scatterer is therefore exact, whatever the grid: its complex weight
``c_k`` is spread onto the RF grid by linear (cloud-in-cell) interpolation,
which keeps its sub-sample centroid, and the map is convolved with ``g``, one
FFT convolution per axis (``g`` is separable). The RF is ``Re(s)`` and the
envelope ``|s|`` (``s`` is the analytic signal of the PSF model).

The RF grid has ``dz <= lambda / 8`` and ``dz <= sigma_z / 2``, ``dx <= sigma_x / 2``;
the envelope is then sampled at the display pixel centres and log-compressed.

With an array (``Imaging.Probe``, :mod:`imaging.beam`) the lateral width, the
elevation width and the amplitude depend on the scatterer's depth: ``w(y_k)``
and the amplitude use the scatterer's own depth, and each scatterer is splatted
with its own lateral Gaussian (:mod:`imaging.splat`) before the axial convolution
(focused transmits: each depth's own pulse, :mod:`imaging.axial`); ``dx`` is then half
the narrowest lateral sigma and ``dz`` half the narrowest axial sigma.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy import ndimage, signal

from imaging import tgc
from imaging.axial import depth_dependent_convolve
from imaging.psf import PSF, psf_from_settings
from imaging.splat import SPLAT_HALF_WIDTH_SIGMA, splat_beam
from imaging.tgc import attenuation_gain
from phantoms.errors import SceneError, SceneWarning
from phantoms.scene import ImagingSettings

#: Kernels and the padding of the RF grid reach this many sigmas.
KERNEL_HALF_WIDTH_SIGMA = 4.0

#: Largest RF grid (samples, padding included) simulated: 2.5e7 complex = 400 MB.
MAX_RF_SAMPLES = 25_000_000


class EmptyImageWarning(SceneWarning):
    """No scatterer contributes to the image: the result is all zero (black)."""


@dataclass(frozen=True, eq=False)
class Image:
    """One simulated B-mode frame (arrays are read-only).

    Attributes
    ----------
    rf : (n_depth_rf, n_lateral_rf) ndarray of float
        RF signal (real part of the analytic signal), arbitrary units, on the RF grid.
    envelope : (n_depth_rf, n_lateral_rf) ndarray of float
        Envelope ``|analytic signal|`` on the RF grid (same units as ``rf``).
    bmode_db : (pixels_axial, pixels_lateral) ndarray of float
        Log-compressed envelope ``20 log10(A / A_max)`` in dB, in ``[-DR, 0]``,
        on the display grid (``A_max``: the maximum of ``envelope``).
    lateral_mm : (pixels_lateral,) ndarray of float
        Display pixel centres along the lateral axis, mm, in ``[-width/2, width/2]``.
    depth_mm : (pixels_axial,) ndarray of float
        Display pixel centres along depth, mm, in ``[0, depth]``.
    rf_lateral_mm : (n_lateral_rf,) ndarray of float
        RF grid along the lateral axis, mm (from ``-width/2`` to ``width/2``).
    rf_depth_mm : (n_depth_rf,) ndarray of float
        RF grid along depth, mm (from 0 to ``depth``).
    settings : phantoms.ImagingSettings
    psf : imaging.PSF
    n_scatterers : int
        Scatterers that contributed (those within the PSF reach of the zone).
    iq : (n_depth_rf, n_lateral_rf) ndarray of complex, or None
        I/Q signal (the analytic signal without the carrier) on the RF grid:
        ``rf = Re(iq exp(i k z))`` (``k = psf.wavenumber_rad_mm``, ``z = rf_depth_mm``)
        and ``envelope = |iq|``.
    display_envelope : (pixels_axial, pixels_lateral) ndarray of float, or None
        ``envelope`` resampled at the display pixels (what ``bmode_db`` compresses).
    tgc_gain_db : (n_depth_rf,) ndarray of float, or None
        The time-gain compensation applied at each RF depth, dB (:mod:`imaging.tgc`;
        ``None``: none). ``rf``, ``envelope``, ``iq`` and ``bmode_db`` include it.
    """

    rf: np.ndarray
    envelope: np.ndarray
    bmode_db: np.ndarray
    lateral_mm: np.ndarray
    depth_mm: np.ndarray
    rf_lateral_mm: np.ndarray
    rf_depth_mm: np.ndarray
    settings: ImagingSettings
    psf: PSF
    n_scatterers: int
    iq: np.ndarray | None = None
    display_envelope: np.ndarray | None = None
    tgc_gain_db: np.ndarray | None = None

    def bmode(self, gain_db: float = 0.0, dynamic_range_db: float | None = None) -> np.ndarray:
        """The display image re-mapped with a gain and a dynamic range (the live view's knobs).

        Parameters
        ----------
        gain_db : float, dB
            Added to every pixel before clipping (positive: brighter).
        dynamic_range_db : float, dB, optional
            Displayed range (default ``settings.dynamic_range_db``).

        Returns
        -------
        (pixels_axial, pixels_lateral) ndarray of float
            :func:`remap_bmode` of ``display_envelope`` against the envelope maximum;
            ``gain_db = 0`` and the default range give ``bmode_db``.
        """
        dr = self.settings.dynamic_range_db if dynamic_range_db is None else dynamic_range_db
        return remap_bmode(self.display_envelope, float(self.envelope.max()), gain_db=gain_db,
                           dynamic_range_db=dr)

    @property
    def rf_spacing_mm(self) -> tuple[float, float]:
        """RF grid spacing ``(dz, dx)`` in mm (depth, lateral)."""
        return (
            float(self.rf_depth_mm[1] - self.rf_depth_mm[0]),
            float(self.rf_lateral_mm[1] - self.rf_lateral_mm[0]),
        )


@dataclass(frozen=True)
class Axis:
    """A uniform sample axis ``start + i * step``, ``i = -pad .. n - 1 + pad``."""

    start_mm: float
    step_mm: float
    n: int
    pad: int

    @property
    def samples_mm(self) -> np.ndarray:
        """The ``n`` unpadded sample positions, mm."""
        return self.start_mm + self.step_mm * np.arange(self.n)

    @property
    def n_padded(self) -> int:
        """Samples including the padding on both sides."""
        return self.n + 2 * self.pad


def _axis(start_mm: float, length_mm: float, max_step_mm: float, sigma_mm: float) -> Axis:
    """Uniform axis covering ``[start, start + length]`` with step <= ``max_step_mm``."""
    n = max(2, math.ceil(length_mm / max_step_mm) + 1)
    step = length_mm / (n - 1)
    pad = math.ceil(KERNEL_HALF_WIDTH_SIGMA * sigma_mm / step) + 1
    return Axis(start_mm, step, n, pad)


def _rf_axes(width_mm: float, depth_mm: float, psf: PSF) -> tuple[Axis, Axis]:
    """The RF grid: ``(depth_axis, lateral_axis)``.

    Depth step ``<= min(lambda / 8, sigma_z / 2)``, lateral step ``<= sigma_x / 2``.
    """
    dz = min(psf.wavelength_mm / 8.0, psf.sigma_axial_mm / 2.0)
    dx = psf.sigma_lateral_mm / 2.0
    reach_z = psf.sigma_axial_mm
    if psf.beam is not None and psf.beam.sigma_axial_table_mm is not None:
        reach_z = float(psf.beam.sigma_axial_table_mm.max())
    depth = _axis(0.0, depth_mm, dz, reach_z)
    reach = psf.sigma_lateral_mm if psf.beam is None else float(psf.beam.sigma_lateral_mm.max())
    lateral = _axis(-width_mm / 2.0, width_mm, dx, reach)
    if depth.n_padded * lateral.n_padded > MAX_RF_SAMPLES:
        raise SceneError(
            f"a {width_mm} x {depth_mm} mm image needs an RF grid of {depth.n_padded} x "
            f"{lateral.n_padded} samples (steps {depth.step_mm:.4f} x {lateral.step_mm:.4f} mm "
            f"for this PSF), more than {MAX_RF_SAMPLES:,}; image a smaller zone",
            field="AcquisitionZone",
        )
    return depth, lateral


def check_inputs(positions, amplitudes, width_mm, depth_mm):
    """Check the image size and the scatterers (also SIMUS's, :mod:`imaging.simus`).

    Returns ``(positions (N, 3) float, amplitudes (N,) float)``; a width or depth that is
    not a finite number > 0 mm, or arrays of the wrong shape, raise a :class:`SceneError`
    naming the argument.
    """
    for name, key, value in (("width_mm", "Width", width_mm), ("depth_mm", "Depth", depth_mm)):
        if not (np.isscalar(value) and np.isfinite(value) and value > 0):
            raise SceneError(f"{name} must be a finite number > 0 mm, got {value!r}",
                             field=f"AcquisitionZone.{key}")
    positions = np.asarray(positions, dtype=float)
    amplitudes = np.asarray(amplitudes, dtype=float)
    if positions.ndim != 2 or positions.shape[1] != 3:
        raise SceneError(f"probe_positions_mm must have shape (N, 3) (lateral, elevation, "
                         f"depth), got {positions.shape}", field="probe_positions_mm")
    if amplitudes.shape != (positions.shape[0],):
        raise SceneError(f"amplitudes must have shape ({positions.shape[0]},) to match the "
                         f"positions, got {amplitudes.shape}", field="amplitudes")
    if not np.isfinite(amplitudes).all():
        bad = int(np.count_nonzero(~np.isfinite(amplitudes)))
        raise SceneError(f"{bad} amplitudes are NaN or infinite; every scatterer needs a "
                         "finite amplitude", field="amplitudes")
    if not np.isfinite(positions).all():
        raise SceneError("probe_positions_mm contains NaN or infinite coordinates",
                         field="probe_positions_mm")
    return positions, amplitudes


def _scatterer_map(positions, amplitudes, psf, settings, depth_axis, lateral_axis):
    """Complex weights spread onto the padded RF grid (linear interpolation).

    Returns the map, shape ``(depth_axis.n_padded, lateral_axis.n_padded)``,
    and the number of scatterers with a non-zero amplitude that fall on it.
    """
    lateral, elevation, depth = np.ascontiguousarray(positions.T)
    nz, nx = depth_axis.n_padded, lateral_axis.n_padded
    u = (depth - depth_axis.start_mm) * (1.0 / depth_axis.step_mm) + depth_axis.pad
    v = (lateral - lateral_axis.start_mm) * (1.0 / lateral_axis.step_mm) + lateral_axis.pad
    inside = (u >= 0) & (u < nz - 1) & (v >= 0) & (v < nx - 1)
    if not inside.all():
        u, v, elevation, depth, amplitudes = (
            a[inside] for a in (u, v, elevation, depth, amplitudes))
    # amplitude x elevation profile x two-way attenuation, in one exponential
    exponent = (-0.5 / psf.sigma_elevation_mm**2) * elevation**2
    if settings.attenuation_db_cm_mhz > 0:
        exponent += np.log(attenuation_gain(1.0, settings)) * depth
    weight = amplitudes * np.exp(exponent)
    phase = -psf.wavenumber_rad_mm * depth
    real_weight, imag_weight = weight * np.cos(phase), weight * np.sin(phase)
    iu = u.astype(np.intp)  # u, v >= 0: truncation is floor
    iv = v.astype(np.intp)
    tu, tv = u - iu, v - iv
    flat = iu * nx + iv
    corners = ((0, (1 - tu) * (1 - tv)), (1, (1 - tu) * tv), (nx, tu * (1 - tv)), (nx + 1, tu * tv))
    real = np.zeros(nz * nx)
    imag = np.zeros(nz * nx)
    for offset, fraction in corners:
        index = flat + offset
        real += np.bincount(index, real_weight * fraction, minlength=nz * nx)
        imag += np.bincount(index, imag_weight * fraction, minlength=nz * nx)
    return (real + 1j * imag).reshape(nz, nx), int(np.count_nonzero(amplitudes))


def _scatterer_map_beam(positions, amplitudes, psf, settings, depth_axis, lateral_axis):
    """As :func:`_scatterer_map`, each scatterer with its depth's lateral Gaussian.

    The map is already convolved laterally (per-scatterer width, :mod:`imaging.splat`);
    returns it and the number of scatterers with a non-zero amplitude on it.
    """
    nz, nx = depth_axis.n_padded, lateral_axis.n_padded
    u = (positions[:, 2] - depth_axis.start_mm) * (1.0 / depth_axis.step_mm) + depth_axis.pad
    v = (positions[:, 0] - lateral_axis.start_mm) * (1.0 / lateral_axis.step_mm) + lateral_axis.pad
    reach = SPLAT_HALF_WIDTH_SIGMA * float(psf.beam.sigma_lateral_mm.max()) / lateral_axis.step_mm
    inside = (u >= 0) & (u < nz - 1) & (v > -reach) & (v < nx - 1 + reach)
    if not inside.all():
        u, v, positions, amplitudes = u[inside], v[inside], positions[inside], amplitudes[inside]
    alpha = 0.0
    if settings.attenuation_db_cm_mhz > 0:
        alpha = float(np.log(attenuation_gain(1.0, settings)))
    out = splat_beam((nz, nx), u, v, positions, amplitudes, psf.beam, lateral_axis.step_mm,
                     psf.wavenumber_rad_mm, alpha)
    return out, int(np.count_nonzero(amplitudes))


def _gaussian_kernel(sigma_mm: float, step_mm: float) -> np.ndarray:
    """Sampled Gaussian ``exp(-u^2 / 2 s^2)``, corrected for linear interpolation.

    Linear interpolation at fraction ``t`` adds a variance ``t (1 - t) step^2``,
    between 0 and ``step^2 / 4``; the kernel variance is reduced by the middle
    of that range, ``step^2 / 8``: with ``step <= sigma / 2`` the FWHM of any one
    scatterer's image is within 2 % of the PSF's (-1.5 % to +1.8 % measured).
    """
    sigma = math.sqrt(sigma_mm**2 - step_mm**2 / 8.0)
    half = math.ceil(KERNEL_HALF_WIDTH_SIGMA * sigma_mm / step_mm)
    u = step_mm * np.arange(-half, half + 1)
    return np.exp(-0.5 * (u / sigma) ** 2)


def _convolve(scatterer_map, psf, depth_axis, lateral_axis):
    """Separable FFT convolution with the PSF envelope, cropped to the unpadded grid."""
    kz = _gaussian_kernel(psf.sigma_axial_mm, depth_axis.step_mm)
    kx = _gaussian_kernel(psf.sigma_lateral_mm, lateral_axis.step_mm)
    out = signal.fftconvolve(scatterer_map, kz[:, None], mode="same", axes=0)
    out = signal.fftconvolve(out, kx[None, :], mode="same", axes=1)
    pz, px = depth_axis.pad, lateral_axis.pad
    return out[pz:pz + depth_axis.n, px:px + lateral_axis.n]


def _baseband(positions, amplitudes, psf, settings, depth_axis, lateral_axis):
    """Baseband (IQ) image ``sum_k c_k g(x - x_k, z - z_k)`` on the RF grid (before TGC).

    Returns it, shape ``(depth_axis.n, lateral_axis.n)`` complex, and the number of
    contributing scatterers (0: an all-zero image).
    """
    build = _scatterer_map if psf.beam is None else _scatterer_map_beam
    scatterer_map, n_used = build(positions, amplitudes, psf, settings, depth_axis, lateral_axis)
    if n_used == 0 or not scatterer_map.any():
        return np.zeros((depth_axis.n, lateral_axis.n), dtype=complex), 0
    if psf.beam is None:
        baseband = _convolve(scatterer_map, psf, depth_axis, lateral_axis)
    else:  # lateral already in the splat: the axial convolution only
        pz, px = depth_axis.pad, lateral_axis.pad
        source = scatterer_map[:, px:px + lateral_axis.n]  # axial: the columns do not mix
        if psf.beam.sigma_axial_table_mm is not None:  # the pulse changes with depth
            rows = depth_axis.start_mm + depth_axis.step_mm * (
                np.arange(depth_axis.n_padded) - pz)
            baseband = depth_dependent_convolve(source, rows, depth_axis.step_mm, pz,
                                                depth_axis.n, psf.beam)
        else:
            kz = _gaussian_kernel(psf.sigma_axial_mm, depth_axis.step_mm)
            out = signal.fftconvolve(source, kz[:, None], mode="same", axes=0)
            baseband = out[pz:pz + depth_axis.n]
    return baseband, n_used


def display_axes(width_mm: float, depth_mm: float, settings: ImagingSettings):
    """Display pixel centres ``(depth_mm, lateral_mm)``, each a 1-D array in mm."""
    depth = (np.arange(settings.pixels_axial) + 0.5) * depth_mm / settings.pixels_axial
    lateral = (-width_mm / 2.0
               + (np.arange(settings.pixels_lateral) + 0.5) * width_mm / settings.pixels_lateral)
    return depth, lateral


def log_compress(envelope, envelope_max: float, dynamic_range_db: float) -> np.ndarray:
    """``20 log10(A / A_max)`` clipped to ``[-DR, 0]`` dB; all ``-DR`` if ``A_max`` is 0."""
    envelope = np.asarray(envelope, dtype=float)
    if envelope_max <= 0:
        return np.full(envelope.shape, -float(dynamic_range_db))
    floor = envelope_max * 10.0 ** (-dynamic_range_db / 20.0)
    db = 20.0 * np.log10(np.maximum(envelope, floor) / envelope_max)
    return np.clip(db, -dynamic_range_db, 0.0)


def remap_bmode(envelope, envelope_max: float, *, gain_db: float = 0.0,
                dynamic_range_db: float = 50.0) -> np.ndarray:
    """Envelope to B-mode with a display gain and dynamic range (the live view's knobs).

    Parameters
    ----------
    envelope : (...) array_like of float
        Envelope (e.g. ``Image.display_envelope``).
    envelope_max : float
        Reference amplitude (0 dB before the gain), e.g. ``Image.envelope.max()``.
    gain_db : float, dB
        Display gain added before clipping (positive: brighter; a finite number).
    dynamic_range_db : float, dB
        Displayed range, > 0.

    Returns
    -------
    (...) ndarray of float
        ``20 log10(A / A_max) + gain`` clipped to ``[-DR, 0]`` dB (all ``-DR`` when
        ``A_max`` is 0); ``gain_db = 0`` is :func:`log_compress`.

    Raises
    ------
    ValueError
        A non-finite gain or a dynamic range <= 0.
    """
    if not np.isfinite(gain_db):
        raise ValueError(f"gain_db must be a finite number of dB, got {gain_db!r}")
    if not (np.isfinite(dynamic_range_db) and dynamic_range_db > 0):
        raise ValueError(f"dynamic_range_db must be > 0 dB, got {dynamic_range_db!r}")
    if gain_db == 0.0:
        return log_compress(envelope, envelope_max, dynamic_range_db)
    return log_compress(envelope, envelope_max * 10.0 ** (-gain_db / 20.0), dynamic_range_db)


def _resample(envelope, depth_axis, lateral_axis, depth_mm, lateral_mm):
    """Linear interpolation of the RF-grid envelope at the display pixel centres."""
    iz = (depth_mm - depth_axis.start_mm) / depth_axis.step_mm
    ix = (lateral_mm - lateral_axis.start_mm) / lateral_axis.step_mm
    zz, xx = np.meshgrid(iz, ix, indexing="ij")
    return ndimage.map_coordinates(envelope, [zz, xx], order=1, mode="nearest")


def _frozen(array: np.ndarray) -> np.ndarray:
    array = np.ascontiguousarray(array)
    array.flags.writeable = False
    return array


def simulate_bmode(
    probe_positions_mm,
    amplitudes,
    *,
    width_mm: float,
    depth_mm: float,
    settings: ImagingSettings | None = None,
) -> Image:
    """Simulate one B-mode frame by convolution with the Gaussian PSF.

    Parameters
    ----------
    probe_positions_mm : (N, 3) array_like of float, mm, probe frame
        Scatterer positions ``(lateral, elevation, depth)``; depth 0 is the probe face.
    amplitudes : (N,) array_like of float
        Scatterer amplitudes (SCUS: N(0, 1) times the echogenicity Value).
    width_mm, depth_mm : float, mm
        The image spans lateral ``[-width/2, width/2]`` and depth ``[0, depth]``.
        Scatterers outside it but within 4 PSF sigmas still contribute to its edges.
    settings : phantoms.ImagingSettings, optional
        Probe and display settings (default: ``ImagingSettings()``).

    Returns
    -------
    Image
        RF and envelope on the RF grid, the log image on the display grid.

    Raises
    ------
    phantoms.SceneError
        For bad settings, sizes, shapes, or NaN amplitudes or positions.

    Warns
    -----
    EmptyImageWarning
        If no scatterer with a non-zero amplitude lies within reach of the image;
        the result is then all zero (``bmode_db`` all ``-DR``).
    """
    settings = ImagingSettings() if settings is None else settings
    if settings.probe is None:
        psf = psf_from_settings(settings)
        positions, amplitudes = check_inputs(probe_positions_mm, amplitudes, width_mm, depth_mm)
    else:  # the beam is tabulated to the image depth
        positions, amplitudes = check_inputs(probe_positions_mm, amplitudes, width_mm, depth_mm)
        psf = psf_from_settings(settings, depth_mm)
    depth_axis, lateral_axis = _rf_axes(width_mm, depth_mm, psf)
    baseband, n_used = _baseband(positions, amplitudes, psf, settings, depth_axis, lateral_axis)
    if n_used == 0:
        warnings.warn(
            f"no scatterer with a non-zero weighted amplitude lies in the {width_mm} x "
            f"{depth_mm} mm image (of {positions.shape[0]} given): the image is all zero",
            EmptyImageWarning, stacklevel=2,
        )
    return image_from_baseband(baseband, depth_axis, lateral_axis, width_mm, depth_mm, settings,
                               psf, n_used)


def image_from_baseband(baseband, depth_axis, lateral_axis, width_mm, depth_mm, settings, psf,
                        n_used, *, attenuation_modelled: bool = True) -> Image:
    """TGC, envelope, RF, display resampling and log compression of a baseband image.

    The one path from an I/Q image on the RF grid to an :class:`Image`, shared by
    the convolution model and the SIMUS backend (:mod:`imaging.simus`).

    Parameters
    ----------
    baseband : (depth_axis.n, lateral_axis.n) ndarray of complex
        I/Q (analytic signal without the carrier) on the RF grid.
    depth_axis, lateral_axis : Axis
        The RF grid (unpadded samples).
    width_mm, depth_mm : float, mm
        The zone.
    settings : phantoms.ImagingSettings
    psf : imaging.PSF
    n_used : int
        Scatterers that contributed.
    attenuation_modelled : bool
        Whether ``baseband`` carries ``settings.attenuation_db_cm_mhz`` (``TGC: true``
        undoes it; the SIMUS backend models none).

    Returns
    -------
    Image
    """
    rf_depth = depth_axis.samples_mm
    baseband, gain = tgc.apply(baseband, rf_depth, settings,
                               attenuation_modelled=attenuation_modelled)
    envelope = np.abs(baseband)
    carrier = np.exp(1j * psf.wavenumber_rad_mm * rf_depth)
    rf = (baseband * carrier[:, None]).real
    depth_px, lateral_px = display_axes(width_mm, depth_mm, settings)
    display = _resample(envelope, depth_axis, lateral_axis, depth_px, lateral_px)
    bmode_db = log_compress(display, float(envelope.max()), settings.dynamic_range_db)
    return Image(
        rf=_frozen(rf),
        envelope=_frozen(envelope),
        bmode_db=_frozen(bmode_db),
        lateral_mm=_frozen(lateral_px),
        depth_mm=_frozen(depth_px),
        rf_lateral_mm=_frozen(lateral_axis.samples_mm),
        rf_depth_mm=_frozen(rf_depth),
        settings=settings,
        psf=psf,
        n_scatterers=n_used,
        iq=_frozen(np.array(baseband)),  # a copy: the caller keeps its own array
        display_envelope=_frozen(display),
        tgc_gain_db=None if gain is None else _frozen(gain),
    )
