"""Depth-dependent beam of a linear array: PSF widths, phase and amplitude against depth.

The convolution model spreads each scatterer with a Gaussian lateral kernel
(envelope sigma, a quadratic phase, an amplitude: per depth) times an elevation
factor (per depth and elevation) and an axial kernel (per depth). Those tables come from the
array itself:

* **Focused transmits** (one per scan line): the pulse-echo lateral response
  ``h(d, z)`` of a line is the sum over the array's elements
  (:func:`imaging.field.focused_lateral_field`). It keeps what a Gaussian beam misses:
  the near-field (Fresnel-zone) structure of a uniform aperture before its focus (at
  10 mm for a 7.5 mm aperture focused at 15 mm its off-axis maximum widens the
  pulse-echo PSF) and each element's elevation phase (which widens the receive beam
  before the lens focus). From ``h``: the kernel's envelope FWHM is ``|h|``'s; its
  quadratic phase (:func:`chirp_for_speckle_size`) gives it ``h``'s speckle size, the
  FWHM of ``|R_h|^2`` (finer than the envelope's: the side lobes change sign and the
  wavefront is curved off the focus). Along depth the line's own pulse at each depth
  (:mod:`imaging.pulse`: the elements' arrival times spread off the foci and lengthen
  it), with a chirp for its speckle size; against elevation the echo energy of the
  same element sum off the elevation axis; the amplitude gives the kernel the echo's
  energy, integrated over time, lateral offset and frequency (the mean speckle
  brightness; :func:`_focused_tables`).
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
* **Elevation** (plane waves): the strip of height ``H`` behind the lens focused at
  ``F_el``, transmit and receive, in the Fresnel approximation
  (:func:`imaging.field.elevation_field`). Its two-way factor at ``(y, z)`` relative to
  ``y = 0`` weighs each scatterer; its value on the axis is in the amplitude.
* Amplitudes are normalised to 1 at their maximum over the table's depths.
* **Axial** (plane waves, and the speckle size the focused chirp keeps): the envelope
  FWHM of MUST's pulse-echo spectrum (:func:`imaging.field.must_axial_fwhm_mm`; 0.180 mm
  for L11-5v); without a probe, the Gaussian spectrum's ``0.441 lambda / B``. No
  frequency downshift with attenuation.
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
from imaging.pulse import axial_tables, elevation_energy, speckle_fwhm, spectrum_frequencies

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

#: Elevation step of the focused transmits' element-sum elevation energy, in wavelengths
#: (0.1 mm for L11-5v; the strip's Fresnel ripple is no finer than ``sqrt(lambda z)``).
ELEVATION_ENERGY_STEP_WAVELENGTHS = 0.5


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
        Envelope standard deviation along depth, mm: the narrowest over depth (it sets
        the RF grid's depth step).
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
    sigma_axial_table_mm, axial_chirp_rad_mm2 : (n,) ndarray of float or None
        The axial kernel ``exp(-u^2 / 2 sigma_z^2 + j beta_z u^2)`` of a scatterer at each
        depth (focused transmits: the dispersed on-axis pulse, :mod:`imaging.pulse`);
        ``None``: ``sigma_axial_mm`` and no chirp at every depth.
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
    sigma_axial_table_mm: np.ndarray | None = None
    axial_chirp_rad_mm2: np.ndarray | None = None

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
    """Depths, sigma, echo energy, chirp, energy width per frequency of a focused line.

    From :func:`focused_lateral_field`; the last table is ``(nz, FIELD_FREQUENCIES)``.

    The echo energy is ``sum_f p_f int |H_f(d)|^2 dd``, ``H_f = T_f R_f`` at each
    frequency, ``p_f = w_f^2`` (Parseval: the echo of a point at offset ``d``, integrated
    over time, is ``sum_f |w_f H_f(d)|^2``): the mean speckle intensity, with the
    dispersion of the pulses in it (the peak-time ``|h|^2`` misses it); the energy
    width at each frequency is ``int |H_f(d)|^2 dd / |H_f(0)|^2``, mm. The chirp
    (:func:`chirp_for_speckle_size`) gives the Gaussian kernel the speckle size of ``h``
    itself (``|R_h|^2``), which the sign changes of its side lobes and its wavefront
    curvature make finer than its envelope's.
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
        elevation_focus_mm=elevation_focus_mm, per_frequency=True)
    p = band_frequencies(centre_frequency_mhz, bandwidth)[1] ** 2
    h_f = h
    intensity = np.abs(h_f) ** 2 @ p  # (nz, nd): time-integrated echo energy
    h = h_f @ band_frequencies(centre_frequency_mhz, bandwidth)[1]
    sigma = np.array([half_max_width(row, step) for row in h]) / FWHM_PER_SIGMA
    energy = step * (2.0 * intensity.sum(axis=1) - intensity[:, 0])
    power = np.abs(h_f) ** 2  # (nz, nd, nf)
    width_f = step * (2.0 * power.sum(axis=1) - power[:, 0]) / power[:, 0]
    full = np.concatenate([h[:, :0:-1], h], axis=1)
    n_fft = 2 * full.shape[1]
    spectrum = np.fft.fft(full, n_fft, axis=1)
    autocorrelation = np.fft.ifft(np.abs(spectrum) ** 2, axis=1)[:, :full.shape[1]]
    speckle = np.array([half_max_width(np.abs(row) ** 2, step) for row in autocorrelation])
    for t in (energy, width_f):
        t.setflags(write=False)
    return z, sigma, energy, chirp_for_speckle_size(sigma, speckle), width_f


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


def _focused_tables(z, top_mm, centre_frequency_mhz, bandwidth, speed_of_sound_m_s, pitch_mm,
                    element_width_mm, elements, transmit_aperture_mm, transmit_focus_mm,
                    f_number_receive, element_height_mm, elevation_focus_mm):
    """A focused line's tables on the depths ``z``, from the element sums.

    * lateral sigma and chirp: :func:`_focused_lateral_tables`;
    * axial sigma: the dispersed on-axis pulse's envelope FWHM
      (:func:`imaging.pulse.axial_tables`);
    * elevation factor: ``sqrt`` of the echo energy against elevation
      (:func:`imaging.pulse.elevation_energy`), relative to the axis;
    * amplitude: the kernel's energy ``A^2 pi sigma_x sigma_z`` equal to the echo's,
      integrated over time and lateral offset;
    * axial chirp: the speckle size along depth of the power spectrum summed over the
      PSF, ``|S(f)|^2`` times the lateral and elevation energy widths at each frequency
      (:func:`imaging.pulse.speckle_fwhm`; the dispersion is mostly a phase, so the
      envelope widens more than the speckle).

    Returns
    -------
    sigma_lat, chirp_lat, amplitude, sigma_z, axial_chirp : (nz,) ndarray of float
    (y_half, g) : (m,) and (nz, m) ndarray of float
        Elevations ``>= 0`` (mm) and the elevation factor relative to ``y = 0``.
    """
    spectrum = (centre_frequency_mhz, bandwidth, speed_of_sound_m_s)
    array = (pitch_mm, element_width_mm, elements, transmit_aperture_mm, transmit_focus_mm,
             f_number_receive, element_height_mm, elevation_focus_mm)
    zf, sigma, energy, chirp, width_f = _focused_lateral_tables(top_mm, *spectrum, *array)
    fwhm_z, _, power = axial_tables(tuple(zf), *spectrum, *array)
    lam = speed_of_sound_m_s * 1e-3 / centre_frequency_mhz
    reach = element_height_mm / 2.0 * max(1.0, abs(1.0 - zf[-1] / elevation_focus_mm)) + (
        3.0 * lam * zf[-1] / element_height_mm)
    step_y = ELEVATION_ENERGY_STEP_WAVELENGTHS * lam
    y_half = step_y * np.arange(int(math.ceil(reach / step_y)) + 1)
    f_el, e_el = elevation_energy(tuple(zf), tuple(y_half), *spectrum, *array)  # (nz, ny, nf)
    dy = step_y * np.where(y_half == 0, 1.0, 2.0)
    width_y = np.einsum("zyf,y->zf", e_el, dy) / e_el[:, 0, :]
    f_fine = spectrum_frequencies(centre_frequency_mhz, bandwidth)
    f_lat = band_frequencies(centre_frequency_mhz, bandwidth)[0]
    summed = power * np.array([np.interp(f_fine, f_lat, a) * np.interp(f_fine, f_el, b)
                               for a, b in zip(width_f, width_y, strict=True)])
    speckle_z = speckle_fwhm(summed, f_fine, centre_frequency_mhz, speed_of_sound_m_s)
    sigma_z = np.interp(z, zf, fwhm_z) / FWHM_PER_SIGMA
    amplitude = np.interp(z, zf, np.sqrt(energy / (math.pi * sigma * fwhm_z / FWHM_PER_SIGMA)))
    g = np.sqrt(e_el.sum(axis=2))
    g = np.array([np.interp(z, zf, g[:, j] / g[:, 0]) for j in range(y_half.size)]).T
    return (np.interp(z, zf, sigma), np.interp(z, zf, chirp), amplitude, sigma_z,
            chirp_for_speckle_size(sigma_z, np.interp(z, zf, speckle_z)), (y_half, g))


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
        sigma_lat, chirp_lat, amp_lat, sigma_z, axial_chirp, g_focused = _focused_tables(
            z, _field_top(max_depth_mm), *spectrum, pitch_mm, a, elements, d_tx, focus,
            f_number_receive, element_height_mm, elevation_focus_mm)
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
        chirp_lat = sigma_z = axial_chirp = None
    ze, y, g = _elevation_tables(_field_top(max_depth_mm), *spectrum, element_height_mm,
                                 elevation_focus_mm)
    if transmits == "focused":  # the line's own elements, energy: as the lateral tables
        y_half, g_half = g_focused
        g_table = np.array([np.interp(np.abs(y), y_half, row) for row in g_half])
    else:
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
              chirp_lat, sigma_z, axial_chirp]
    for t in tables:
        if t is not None:
            t.setflags(write=False)
    z, sigma_lat, sigma_el, amplitude, y, gain, chirp_lat, sigma_z, axial_chirp = tables
    return Beam(depth_mm=z, sigma_lateral_mm=sigma_lat, sigma_elevation_mm=sigma_el,
                amplitude=amplitude, transmit_focus_mm=focus, elevation_mm=y,
                elevation_gain=gain, chirp_rad_mm2=chirp_lat,
                sigma_axial_mm=sigma_axial_mm if sigma_z is None else float(sigma_z.min()),
                sigma_axial_table_mm=sigma_z, axial_chirp_rad_mm2=axial_chirp)
