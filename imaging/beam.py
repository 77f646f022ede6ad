"""Depth-dependent beam of a linear array: PSF widths, phase and amplitude against depth.

The convolution model spreads each scatterer with a Gaussian lateral kernel
(envelope sigma, a quadratic phase, an amplitude: per depth) times an elevation
factor (per depth and elevation) and one axial profile. Those tables come from the
array itself:

* **Focused transmits** (one per scan line): the pulse-echo lateral response
  ``h(d, z)`` of a line is the sum over the array's elements
  (:func:`focused_lateral_field`): the transmit sub-aperture ``D_tx = min(z_f /
  F#_tx, D_array)`` with the delays focusing at ``z_f``, the dynamic receive
  aperture ``D_rx = min(z / F#_rx, D_array)`` delayed on the line at every depth,
  uniform apodisation, each element a line source with the soft-baffle directivity
  of a strip (Selfridge et al. 1980, Appl. Phys. Lett. 37:35) and its elevation
  Fresnel factor at its own distance, summed over MUST's pulse-echo spectrum. It
  keeps what a Gaussian beam misses: the near-field (Fresnel-zone) structure of a
  uniform aperture before its focus (at 10 mm for a 7.5 mm aperture focused at
  15 mm its off-axis maximum widens the pulse-echo PSF) and each element's
  elevation phase (which widens the receive beam before the lens focus).
  From ``h``: the kernel's envelope FWHM is ``|h|``'s; its amplitude matches the
  energy ``int |h|^2 dd`` (the mean speckle brightness); its quadratic phase
  (:func:`chirp_for_speckle_size`) gives it ``h``'s speckle size, the FWHM of
  ``|R_h|^2`` (finer than the envelope's: the side lobes change sign and the
  wavefront is curved off the focus).
* **Plane waves**: Gaussian beams. An aperture of width ``D`` is replaced by the
  Gaussian aperture of 1/e amplitude half-width ``W = KAPPA * D`` focused at ``F``;
  its amplitude profile at depth ``z`` is ``exp(-x^2 / w^2)`` with (Fresnel/paraxial
  optics, exact for Gaussian apertures: Kogelnik & Li 1966, Appl. Opt. 5:1550;
  Siegman, *Lasers*, 1986, ch. 17)

      w(z)^2 = W^2 (1 - z / F)^2 + (lambda z / (pi W))^2;

  ``KAPPA = 0.439`` matches the focal amplitude FWHM of the Gaussian,
  ``2 sqrt(ln 2) lambda z / (pi W)``, to that of a uniform aperture, ``1.207 lambda z
  / D`` (the -6 dB width of ``sinc(x D / lambda z)``; Szabo, *Diagnostic Ultrasound
  Imaging*, 2004, sec. 6.3). One plane wave: no lateral transmit focusing; ``n > 1``
  compounded over ``+-theta``: the synthetic transmit aperture ``2 z tan(theta)``
  focused at every depth (Montaldo et al. 2009, IEEE TUFFC 56:489). Receive: dynamic,
  ``D_rx(z) = min(z / F#_rx, D_array)``, ``w_rx = lambda z / (pi W_rx)``; the element
  directivity ``sinc(a sin(theta) / lambda) ~ exp(-pi^2 a^2 x^2 / (6 lambda^2 F^2))``
  as a Gaussian apodisation, ``1 / W^2 = 1 / (KAPPA D)^2 + (pi a / (sqrt(6) lambda
  F))^2``; amplitudes multiply, ``1 / w^2 = 1 / w_tx^2 + 1 / w_rx^2``, envelope
  sigma ``w / sqrt(2)``; peak amplitude ``sqrt(W / w)`` per beam (power conservation).
* **Elevation** (every transmit): the strip of height ``H`` behind the lens focused
  at ``F_el``, transmit and receive, in the Fresnel approximation
  (:func:`elevation_field`, closed form with Fresnel integrals; SIMUS computes the
  same integral with a multi-Gaussian expansion). Its two-way factor at
  ``(y, z)`` relative to ``y = 0`` weighs each scatterer; its value on the axis is
  in the amplitude (plane waves) or already in ``h`` (focused).
* Amplitudes are normalised to 1 at their maximum over the table's depths.
* **Axial**: the envelope FWHM of the pulse-echo spectrum. For a probe from
  MUST (``Imaging.Probe``) that is MUST's model (Garcia 2022, *SIMUS*, Comput.
  Methods Programs Biomed. 218:106726; pymust ``getpulse``): a one-cycle tone
  burst, ``T = 1 / f0``, times the probe's two-way response
  ``exp(-(|f - f0| / (B f0 / 2 / ln(2)^(1/p)))^p)``, ``p = ln 126 / ln(2 / B)``
  (a flat-top window), times the I/Q demodulation filter of pymust's ``rf2iq``
  (5th-order Butterworth low-pass at ``B f0 / 2``, applied forwards and backwards:
  ``1 / (1 + ((f - f0) / (B f0 / 2))^10)``): for L11-5v 0.180 mm, 1.55 x the
  Gaussian-spectrum ``0.441 lambda / B``.
  Without a probe, the Gaussian spectrum's ``0.441 lambda / B``. Independent of
  depth (no frequency downshift with attenuation).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from imaging.field import (  # noqa: F401  (re-exported: the tables' physics)
    FIELD_FREQUENCIES,
    band_frequencies,
    element_directivity,
    elevation_field,
    focused_lateral_field,
    half_max_width,
    must_axial_fwhm_mm,
    must_spectrum,
    strip_factor,
)
from imaging.focal_zones import stitch_focal_zones, zone_boundaries_mm, zone_index  # noqa: F401

#: Gaussian-equivalent half-width of a uniform aperture, in units of its width.
KAPPA = 2.0 * math.sqrt(math.log(2.0)) / (math.pi * 1.2067)

#: FWHM of a Gaussian in units of its standard deviation.
FWHM_PER_SIGMA = 2.0 * math.sqrt(2.0 * math.log(2.0))

#: Depth step of the beam tables, mm.
TABLE_STEP_MM = 0.02

#: Depth step of the array-field computations (interpolated onto the tables), mm.
FIELD_STEP_MM = 0.25

#: Lateral offsets per wavelength, and their reach in ``lambda max(F#_rx, 1)``, of the
#: computed lateral response.
FIELD_OFFSETS_PER_WAVELENGTH = 8
FIELD_REACH_WAVELENGTHS = 8.0

#: Nearest depth of the lateral field computation, in depths where the dynamic receive
#: aperture ``z / F#_rx`` spans this many elements (the tables are constant above it).
FIELD_MIN_RECEIVE_ELEMENTS = 3

#: Elevation step of the elevation-factor table, mm.
ELEVATION_STEP_MM = 0.05


@dataclass(frozen=True, eq=False)
class Beam:
    """PSF widths and relative amplitude tabulated against depth.

    Attributes
    ----------
    depth_mm : (n,) ndarray of float
        Uniform depths from 0, step :data:`TABLE_STEP_MM`, mm.
    sigma_lateral_mm, sigma_elevation_mm : (n,) ndarray of float
        Envelope standard deviations of the pulse-echo PSF, mm.
    amplitude : (n,) ndarray of float
        Relative two-way amplitude on the elevation axis (``y = 0``), max 1.
    sigma_axial_mm : float
        Envelope standard deviation along depth, mm (depth independent).
    transmit_focus_mm : float, tuple of float, or None
        Transmit focal depth, mm (``None`` for plane waves; a tuple for focal zones,
        :func:`stitch_focal_zones`).
    elevation_mm : (m,) ndarray of float or None
        Uniform elevations, symmetric about 0, mm.
    elevation_gain : (n, m) ndarray of float or None
        Two-way elevation factor relative to ``y = 0`` at each depth (1 on the axis,
        0 beyond the table); ``None``: the Gaussian ``exp(-y^2 / 2 sigma_elevation^2)``.
    chirp_rad_mm2 : (n,) ndarray of float or None
        Quadratic phase ``beta`` of the lateral kernel ``exp(-x^2 / 2 sigma^2 + j beta x^2)``,
        rad/mm^2 (:func:`chirp_for_speckle_size`); ``None``: 0.
    """

    depth_mm: np.ndarray
    sigma_lateral_mm: np.ndarray
    sigma_elevation_mm: np.ndarray
    amplitude: np.ndarray
    sigma_axial_mm: float
    transmit_focus_mm: float | tuple[float, ...] | None
    elevation_mm: np.ndarray | None = None
    elevation_gain: np.ndarray | None = None
    chirp_rad_mm2: np.ndarray | None = None

    def at(self, depth_mm):
        """Linear interpolation of the tables at ``depth_mm``.

        Parameters
        ----------
        depth_mm : array_like of float, mm

        Returns
        -------
        sigma_lateral_mm, sigma_elevation_mm, amplitude : ndarray of float
            Same shape as ``depth_mm`` (clamped to the table's range).
        """
        z = np.asarray(depth_mm, dtype=float)
        return tuple(np.interp(z, self.depth_mm, t) for t in
                     (self.sigma_lateral_mm, self.sigma_elevation_mm, self.amplitude))


def gaussian_beam_width(depth_mm, half_width_mm, focus_mm, wavelength_mm):
    """One-way 1/e amplitude radius ``w(z)`` of a focused Gaussian aperture, mm.

    Parameters
    ----------
    depth_mm : array_like of float, mm
    half_width_mm : float or array_like, mm
        ``W``, the aperture's 1/e amplitude half-width (``KAPPA * D``).
    focus_mm : float or array_like, mm
        Focal depth ``F`` (``inf``: unfocused).
    wavelength_mm : float, mm

    Returns
    -------
    ndarray of float
        ``sqrt(W^2 (1 - z/F)^2 + (lambda z / (pi W))^2)``.
    """
    z = np.asarray(depth_mm, dtype=float)
    W = np.asarray(half_width_mm, dtype=float)
    geometric = W * (1.0 - z / np.asarray(focus_mm, dtype=float))
    return np.hypot(geometric, wavelength_mm * z / (math.pi * W))



def _field_top(max_depth_mm: float) -> float:
    """Deepest depth of the field computations, mm: ``max_depth_mm`` rounded up to 5 mm.

    The cached tables then serve every zone of that depth class.
    """
    return 5.0 * math.ceil(max_depth_mm / 5.0 - 1e-9)


def _field_depths(top_mm: float) -> np.ndarray:
    """Depths of the field computations: FIELD_STEP_MM to ``top_mm``, mm."""
    return FIELD_STEP_MM * np.arange(1, int(round(top_mm / FIELD_STEP_MM)) + 1)


@functools.lru_cache(maxsize=16)
def _focused_lateral_tables(top_mm, centre_frequency_mhz, bandwidth, speed_of_sound_m_s,
                            pitch_mm, element_width_mm, elements, transmit_aperture_mm,
                            transmit_focus_mm, f_number_receive, element_height_mm,
                            elevation_focus_mm):
    """Depths, envelope sigma, energy-matched amplitude and chirp of :func:`focused_lateral_field`.

    The chirp (:func:`chirp_for_speckle_size`) gives the Gaussian kernel the speckle size
    of ``h`` itself (``|R_h|^2``), which the sign changes of its side lobes and its
    wavefront curvature make finer than its envelope's.
    """
    lam = speed_of_sound_m_s * 1e-3 / centre_frequency_mhz
    # nearer than where the receive aperture spans FIELD_MIN_RECEIVE_ELEMENTS elements the
    # response is the elements' own near field: the tables hold their value from there
    z_min = FIELD_MIN_RECEIVE_ELEMENTS * pitch_mm * f_number_receive
    z = np.maximum(_field_depths(top_mm), z_min)
    step = lam / FIELD_OFFSETS_PER_WAVELENGTH
    reach = FIELD_REACH_WAVELENGTHS * lam * max(f_number_receive, 1.0)
    d = step * np.arange(int(math.ceil(reach / step)) + 1)  # symmetric: d >= 0 only
    h = focused_lateral_field(
        z, d, centre_frequency_mhz=centre_frequency_mhz, bandwidth=bandwidth,
        speed_of_sound_m_s=speed_of_sound_m_s, pitch_mm=pitch_mm,
        element_width_mm=element_width_mm, elements=elements,
        transmit_aperture_mm=transmit_aperture_mm, transmit_focus_mm=transmit_focus_mm,
        f_number_receive=f_number_receive, element_height_mm=element_height_mm,
        elevation_focus_mm=elevation_focus_mm)
    sigma = np.array([half_max_width(row, step) for row in h]) / FWHM_PER_SIGMA
    energy = step * (2.0 * np.sum(np.abs(h) ** 2, axis=1) - np.abs(h[:, 0]) ** 2)
    amplitude = np.sqrt(energy / (sigma * math.sqrt(math.pi)))
    full = np.concatenate([h[:, :0:-1], h], axis=1)
    n_fft = 2 * full.shape[1]
    spectrum = np.fft.fft(full, n_fft, axis=1)
    autocorrelation = np.fft.ifft(np.abs(spectrum) ** 2, axis=1)[:, :full.shape[1]]
    speckle = np.array([half_max_width(np.abs(row) ** 2, step) for row in autocorrelation])
    return z, sigma, amplitude, chirp_for_speckle_size(sigma, speckle)


def chirp_for_speckle_size(sigma_mm, speckle_fwhm_mm):
    """Quadratic phase ``beta`` (rad/mm^2) giving a Gaussian envelope a speckle size.

    Fully developed speckle of a PSF ``h`` has the intensity autocovariance
    ``|R_h(dx)|^2``, ``R_h`` the autocorrelation of ``h`` (Wagner et al. 1983, IEEE
    Trans. Sonics Ultrason. 30:156). For ``h = exp(-x^2 / 2 sigma^2 + j beta x^2)``,
    ``|R_h|^2 = exp(-dx^2 (1 / (2 sigma^2) + 2 beta^2 sigma^2))``, so the speckle FWHM
    ``s`` fixes ``beta = sqrt(4 ln 2 / s^2 - 1 / (2 sigma^2)) / (sqrt(2) sigma)``
    (0 when ``s`` is at least the envelope FWHM, ``2 sqrt(2 ln 2) sigma``).

    Parameters
    ----------
    sigma_mm, speckle_fwhm_mm : array_like of float, mm

    Returns
    -------
    ndarray of float
        ``beta >= 0``, rad/mm^2.
    """
    sigma = np.asarray(sigma_mm, dtype=float)
    s = np.asarray(speckle_fwhm_mm, dtype=float)
    excess = np.maximum(4.0 * math.log(2.0) / s**2 - 0.5 / sigma**2, 0.0)
    return np.sqrt(excess) / (math.sqrt(2.0) * sigma)


@functools.lru_cache(maxsize=16)
def _elevation_tables(top_mm, centre_frequency_mhz, bandwidth, speed_of_sound_m_s,
                      element_height_mm, elevation_focus_mm):
    """Depths, elevations and ``|G|`` of :func:`elevation_field` (the table's y reach)."""
    lam = speed_of_sound_m_s * 1e-3 / centre_frequency_mhz
    z = _field_depths(top_mm)
    focus = elevation_focus_mm if elevation_focus_mm else math.inf
    # geometric shadow at the deepest depth (or the face), plus diffraction
    reach = (max(element_height_mm / 2.0 * max(1.0, abs(1.0 - z[-1] / focus)),
                 element_height_mm / 2.0) + 3.0 * lam * z[-1] / element_height_mm)
    n = int(math.ceil(reach / ELEVATION_STEP_MM))
    y = ELEVATION_STEP_MM * np.arange(-n, n + 1)
    g = np.abs(elevation_field(z, y, centre_frequency_mhz=centre_frequency_mhz,
                               bandwidth=bandwidth, speed_of_sound_m_s=speed_of_sound_m_s,
                               element_height_mm=element_height_mm,
                               elevation_focus_mm=focus))
    return z, y, g


def aperture_half_width(width_mm, focus_mm, wavelength_mm, element_width_mm):
    """Gaussian-equivalent half-width ``W`` of a uniform aperture of directive elements, mm.

    Parameters
    ----------
    width_mm : array_like of float, mm
        Aperture width ``D``.
    focus_mm : array_like of float, mm
        Depth the elements' directivity is seen from (the focus).
    wavelength_mm : float, mm
    element_width_mm : float or None, mm
        Element width ``a``; ``None`` or 0: omnidirectional elements.

    Returns
    -------
    ndarray of float
        ``(1 / (KAPPA D)^2 + (pi a / (sqrt(6) lambda F))^2)^(-1/2)``.
    """
    w = KAPPA * np.asarray(width_mm, dtype=float)
    if not element_width_mm:
        return w
    inv_dir = math.pi * element_width_mm / (math.sqrt(6.0) * wavelength_mm
                                             * np.asarray(focus_mm, dtype=float))
    return 1.0 / np.sqrt(1.0 / w**2 + inv_dir**2)


def beam_from_settings(settings, max_depth_mm: float, *, sigma_axial_mm: float) -> Beam:
    """Tabulate the beam of the array in ``settings`` on ``[0, max_depth_mm]``.

    Focused transmits: lateral width and amplitude from :func:`focused_lateral_field`
    (the envelope FWHM of ``|h|`` as a Gaussian's; the amplitude matching its energy
    ``int |h|^2 dd``, which sets the mean speckle brightness). Plane waves: the Gaussian
    beams of the module docstring. Elevation (all transmits): :func:`elevation_field`.

    Parameters
    ----------
    settings : phantoms.ImagingSettings
        With ``probe`` set (array geometry, F-numbers, transmit focus).
    max_depth_mm : float, mm
        Deepest depth needed (the zone depth plus the PSF reach).
    sigma_axial_mm : float, mm
        Axial envelope sigma (from :func:`must_axial_fwhm_mm` or the Gaussian model).

    Returns
    -------
    Beam
        ``transmit_focus_mm`` defaults to half of ``max_depth_mm`` when unset.
    """
    foci = [None]
    if settings.transmits == "focused":
        f = settings.transmit_focus_mm
        foci = [float(v) for v in f] if isinstance(f, tuple | list) else [
            float(f or max_depth_mm / 2.0)]
    beams = [_beam(float(max_depth_mm), float(sigma_axial_mm), focus, settings.transmits,
                   float(settings.plane_wave_angle_deg), float(settings.centre_frequency_mhz),
                   float(settings.bandwidth), float(settings.speed_of_sound_m_s),
                   int(settings.elements), float(settings.pitch_mm),
                   float(settings.element_width_mm or 0.0), float(settings.element_height_mm),
                   float(settings.elevation_focus_mm or math.inf),
                   float(settings.f_number_transmit), float(settings.f_number_receive))
             for focus in foci]
    return beams[0] if len(beams) == 1 else stitch_focal_zones(beams)



@functools.lru_cache(maxsize=32)
def _beam(max_depth_mm, sigma_axial_mm, focus, transmits, plane_wave_angle_deg,
          centre_frequency_mhz, bandwidth, speed_of_sound_m_s, elements, pitch_mm,
          element_width_mm, element_height_mm, elevation_focus_mm, f_number_transmit,
          f_number_receive) -> Beam:
    """:func:`beam_from_settings` on scalars (cached; the tables are read-only)."""
    lam = speed_of_sound_m_s / centre_frequency_mhz * 1e-3
    n = max(2, math.ceil(max_depth_mm / TABLE_STEP_MM) + 1)
    z = TABLE_STEP_MM * np.arange(n)
    zs = np.maximum(z, TABLE_STEP_MM)  # z = 0: the limit of the formulas
    array = elements * pitch_mm
    a = element_width_mm
    spectrum = (centre_frequency_mhz, bandwidth, speed_of_sound_m_s)
    if transmits == "focused":
        d_tx = min(max(focus / f_number_transmit, pitch_mm), array)
        zf, sigma, amp, chirp = _focused_lateral_tables(
            _field_top(max_depth_mm), *spectrum, pitch_mm, a, elements, d_tx, focus,
            f_number_receive, element_height_mm, elevation_focus_mm)
        sigma_lat = np.interp(z, zf, sigma)
        amp_lat = np.interp(z, zf, amp)
        chirp_lat = np.interp(z, zf, chirp)
    else:
        d_rx = np.minimum(zs / f_number_receive, array)
        half_rx = aperture_half_width(np.maximum(d_rx, pitch_mm), zs, lam, a)
        w_rx = gaussian_beam_width(zs, aperture_half_width(d_rx, zs, lam, a), zs, lam)
        amp_lat = np.sqrt(half_rx / w_rx)
        inv_tx = np.zeros_like(zs)
        if transmits != 1:
            tan = math.tan(math.radians(plane_wave_angle_deg))
            d_tx = np.minimum(2.0 * zs * tan, array)
            w_tx = gaussian_beam_width(zs, aperture_half_width(d_tx, zs, lam, a), zs, lam)
            inv_tx = 1.0 / w_tx**2  # n plane waves summed coherently: n at every depth
        sigma_lat = 1.0 / np.sqrt(inv_tx + 1.0 / w_rx**2) / math.sqrt(2.0)
        chirp_lat = None
    ze, y, g = _elevation_tables(_field_top(max_depth_mm), *spectrum, element_height_mm,
                                 elevation_focus_mm)
    g_table = np.empty((n, y.size))
    for j in range(y.size):
        g_table[:, j] = np.interp(z, ze, g[:, j])
    on_axis = np.maximum(g_table[:, y.size // 2], 1e-12 * g_table.max())
    sigma_el = np.array([half_max_width(row[y.size // 2:], ELEVATION_STEP_MM)
                         for row in g_table]) / FWHM_PER_SIGMA
    # focused: h holds the elevation factor on its axis (each element's E_e); plane waves:
    # the Gaussian beams times the elevation factor on the axis
    amplitude = amp_lat if transmits == "focused" else amp_lat * on_axis
    tables = [z, sigma_lat, sigma_el, amplitude / amplitude.max(), y, g_table / on_axis[:, None],
              chirp_lat]
    for t in tables:
        if t is not None:
            t.setflags(write=False)
    z, sigma_lat, sigma_el, amplitude, y, gain, chirp_lat = tables
    return Beam(depth_mm=z, sigma_lateral_mm=sigma_lat, sigma_elevation_mm=sigma_el,
                amplitude=amplitude, sigma_axial_mm=sigma_axial_mm, transmit_focus_mm=focus,
                elevation_mm=y, elevation_gain=gain, chirp_rad_mm2=chirp_lat)
