"""Pulse-echo fields of a linear array, summed over its elements (under the beam tables).

* **Focused transmits** (one per scan line): the pulse-echo lateral response
  ``h(d, z)`` of a line is the sum over the array's elements
  (:func:`focused_lateral_field`): the transmit sub-aperture ``D_tx = min(z_f /
  F#_tx, D_array)`` with the delays focusing at ``z_f``, the dynamic receive
  aperture ``D_rx = min(z / F#_rx, D_array)`` delayed on the line at every depth,
  uniform apodisation, each element a line source with the soft-baffle directivity
  of a strip (Selfridge et al. 1980, Appl. Phys. Lett. 37:35) and its elevation
  Fresnel factor at its own distance, summed over MUST's pulse-echo spectrum.
* **Elevation**: the strip of height ``H`` behind the lens focused at ``F_el``,
  transmit and receive, in the Fresnel approximation (:func:`elevation_field`,
  closed form with Fresnel integrals; SIMUS computes the same integral with a
  multi-Gaussian expansion).
* **Spectrum**: MUST's model (Garcia 2022, *SIMUS*, Comput. Methods Programs Biomed.
  218:106726; pymust ``getpulse``): a one-cycle tone burst, ``T = 1 / f0``, times the
  probe's two-way response ``exp(-(|f - f0| / (B f0 / 2 / ln(2)^(1/p)))^p)``,
  ``p = ln 126 / ln(2 / B)`` (a flat-top window), times the I/Q demodulation filter of
  pymust's ``rf2iq`` (5th-order Butterworth low-pass at ``B f0 / 2``, applied forwards
  and backwards: ``1 / (1 + ((f - f0) / (B f0 / 2))^10)``): for L11-5v an envelope
  FWHM of 0.180 mm, 1.55 x the Gaussian-spectrum ``0.441 lambda / B``
  (:func:`must_axial_fwhm_mm`).
"""

from __future__ import annotations

import functools
import math

import numpy as np

#: Frequencies sampling the pulse-echo band (+-0.75 B f0) in the field computations.
FIELD_FREQUENCIES = 9

@functools.lru_cache(maxsize=32)
def must_axial_fwhm_mm(centre_frequency_mhz: float, bandwidth: float,
                       speed_of_sound_m_s: float) -> float:
    """Envelope FWHM (mm, two-way, along depth) of MUST's pulse-echo spectrum.

    Parameters
    ----------
    centre_frequency_mhz : float, MHz
    bandwidth : float
        Pulse-echo -6 dB fractional bandwidth.
    speed_of_sound_m_s : float, m/s

    Returns
    -------
    float
        FWHM of ``|IFFT(S)|`` of the one-sided spectrum (module docstring), times ``c / 2``.
    """
    fc = centre_frequency_mhz
    f = np.linspace(0.0, 4.0 * fc, 4097)[1:]  # MHz
    spectrum = must_spectrum(f, fc, bandwidth)
    n = 1 << 16
    df = f[1] - f[0]
    full = np.zeros(n, dtype=complex)
    full[1:f.size + 1] = spectrum  # analytic signal: positive frequencies only
    envelope = np.abs(np.fft.fftshift(np.fft.ifft(full)))
    dt_us = 1.0 / (n * df)
    above = np.flatnonzero(envelope >= envelope.max() / 2.0)
    # sub-sample crossings by linear interpolation on either side
    lo, hi = above[0], above[-1]
    half = envelope.max() / 2.0
    left = lo - (envelope[lo] - half) / (envelope[lo] - envelope[lo - 1])
    right = hi + (envelope[hi] - half) / (envelope[hi] - envelope[hi + 1])
    return float((right - left) * dt_us * speed_of_sound_m_s * 1e-3 / 2.0)


def must_spectrum(frequency_mhz, centre_frequency_mhz: float, bandwidth: float) -> np.ndarray:
    """MUST's pulse-echo amplitude spectrum times rf2iq's demodulation filter (module docstring).

    Parameters
    ----------
    frequency_mhz : array_like of float, MHz (> 0)
    centre_frequency_mhz : float, MHz
    bandwidth : float
        Pulse-echo -6 dB fractional bandwidth.

    Returns
    -------
    ndarray of float
        ``|sinc(T (f - f0)) - sinc(T (f + f0))| x probe(f) x 1 / (1 + ((f - f0) / (B f0 / 2))^10)``.
    """
    f = np.asarray(frequency_mhz, dtype=float)
    fc = centre_frequency_mhz
    wb = bandwidth * fc
    p = math.log(126.0) / math.log(2.0 * fc / wb)
    probe = np.exp(-(np.abs(f - fc) / (wb / 2.0 / math.log(2.0) ** (1.0 / p))) ** p)
    t = 1.0 / fc
    pulse = np.abs(np.sinc(t * (f - fc)) - np.sinc(t * (f + fc)))  # np.sinc(x) = sin(pi x)/(pi x)
    iq_filter = 1.0 / (1.0 + ((f - fc) / (wb / 2.0)) ** 10)  # rf2iq: butter(5), filtfilt
    return pulse * probe * iq_filter


def band_frequencies(centre_frequency_mhz: float, bandwidth: float):
    """FIELD_FREQUENCIES samples of the pulse-echo band and their spectral weights (sum 1)."""
    f = centre_frequency_mhz * (1.0 + bandwidth * np.linspace(-0.75, 0.75, FIELD_FREQUENCIES))
    w = must_spectrum(f, centre_frequency_mhz, bandwidth)
    return f, w / w.sum()


def element_directivity(sin_theta, cos_theta, wavenumber_rad_mm, element_width_mm):
    """Directivity of a strip element in a soft baffle, ``sinc(k a sin(theta) / 2) cos(theta)``.

    Selfridge, Kino & Khuri-Yakub 1980 (Appl. Phys. Lett. 37:35); SIMUS's element model
    (pymust ``pfield``: segment directivity times the soft-baffle obliquity factor).
    ``wavenumber_rad_mm`` and ``element_width_mm`` broadcast against the angles.
    """
    return np.sinc(wavenumber_rad_mm * element_width_mm / (2.0 * math.pi) * sin_theta) * cos_theta


def focused_lateral_field(depth_mm, offset_mm, *, centre_frequency_mhz, bandwidth,
                          speed_of_sound_m_s, pitch_mm, element_width_mm, elements,
                          transmit_aperture_mm, transmit_focus_mm, f_number_receive,
                          element_height_mm=None, elevation_focus_mm=math.inf,
                          per_frequency=False):
    """Pulse-echo lateral response of a focused linear-array line, by summing the elements.

    The line's transmit: the elements within ``transmit_aperture_mm`` centred on it,
    uniform apodisation, delays focusing at ``transmit_focus_mm``; receive: delay-and-sum
    on the line at each depth with the elements within ``z / F#_rx`` (uniform
    apodisation, at most ``elements``, an odd number centred on the line). Each
    element is a line source (``exp(j k r) / sqrt(r)`` in the scan plane) with
    :func:`element_directivity` and, with ``element_height_mm``, its strip's Fresnel
    factor in elevation at its own distance, ``E_e = strip_factor(0, r_e)`` (as SIMUS:
    each element's elevation focusing evaluated at its distance to the point; its phase
    changes across a wide aperture and widens the beam before the lens focus). A
    scatterer at lateral offset ``d`` and depth ``z`` on the elevation axis gives, at
    the line's delay-and-sum time for depth ``z``,

        h(d, z) = sum_f w_f T_f(d, z) R_f(d, z),
        T_f = sum_tx D_e E_e exp(j k (r_e - sqrt(x_e^2 + F^2) - (z - F))) / sqrt(r_e),
        R_f = sum_rx D_e E_e exp(j k (r_e - sqrt(x_e^2 + z^2))) / sqrt(r_e),

    ``r_e = sqrt((d - x_e)^2 + z^2)``, ``k = 2 pi f / c``, ``w_f`` MUST's pulse-echo
    spectrum (:func:`must_spectrum`) at FIELD_FREQUENCIES frequencies. This is the
    Huygens (Rayleigh-Sommerfeld) sum SIMUS evaluates per element (Garcia 2022), without
    the Fresnel/Gaussian-beam approximation of the aperture: it has the near-field
    (Fresnel-zone) structure of a uniform aperture before its focus.

    Parameters
    ----------
    depth_mm : (nz,) array_like of float, mm (> 0)
    offset_mm : (nd,) array_like of float, mm
    centre_frequency_mhz, bandwidth, speed_of_sound_m_s, pitch_mm, element_width_mm : float
        MHz, fraction, m/s, mm, mm (``element_width_mm`` 0: omnidirectional).
    elements : int
    transmit_aperture_mm, transmit_focus_mm, f_number_receive : float
        mm, mm, -.
    element_height_mm, elevation_focus_mm : float, optional
        mm (``None``: no elevation factor, a 2-D array), mm (``inf``: no lens).
    per_frequency : bool
        Return ``T_f R_f`` at each of the :func:`band_frequencies` instead of their
        weighted sum.

    Returns
    -------
    (nz, nd) ndarray of complex, or (nz, nd, FIELD_FREQUENCIES) with ``per_frequency``
        ``h`` (the relative phase of each offset kept; arbitrary overall scale,
        the same for every depth).
    """
    z_all = np.asarray(depth_mm, dtype=float)
    d = np.asarray(offset_mm, dtype=float)[:, None]
    f, w = band_frequencies(centre_frequency_mhz, bandwidth)
    k = 2.0 * math.pi * f / (speed_of_sound_m_s * 1e-3)  # rad/mm, uniform in f
    n = elements if elements % 2 else elements - 1
    xe = (np.arange(n) - (n - 1) / 2.0) * pitch_mm
    xt = xe[np.abs(xe) <= transmit_aperture_mm / 2.0 + 1e-9]
    focus = transmit_focus_mm
    a = element_width_mm or 0.0
    out = np.empty((z_all.size, d.shape[0]) + ((f.size,) if per_frequency else ()),
                   dtype=complex)
    lam = speed_of_sound_m_s * 1e-3 / f
    if element_height_mm:  # E(0, r) tabulated per frequency on r (smooth on 0.02 mm)
        r_max = math.hypot(float(z_all.max()), (n - 1) / 2.0 * pitch_mm + float(np.abs(d).max()))
        r_tab = np.arange(0.5 * float(z_all.min()), r_max + 0.04, 0.02)
        e_tab = strip_factor(0.0, r_tab[None, :], lam[:, None], element_height_mm,
                             elevation_focus_mm)

    def summed(x, z, reference):
        """(nd, nf): sum over the elements ``x``; exp(j k phi) by recurrence over f."""
        dx = d - x[None, :]
        r = np.sqrt(dx * dx + z * z)
        sin_t, cos_t = dx / r, z / r
        phi = r - reference[None, :]
        current = np.exp(1j * k[0] * phi) / np.sqrt(r)
        step = np.exp(1j * (k[1] - k[0]) * phi)
        if element_height_mm:  # linear interpolation in r, shared by the frequencies
            t = (r - r_tab[0]) / (r_tab[1] - r_tab[0])
            i = np.clip(t.astype(np.intp), 0, r_tab.size - 2)
            frac = t - i
        out_f = np.empty((d.shape[0], f.size), dtype=complex)
        for i_f in range(f.size):
            term = element_directivity(sin_t, cos_t, k[i_f], a) * current
            if element_height_mm:
                term *= e_tab[i_f, i] * (1.0 - frac) + e_tab[i_f, i + 1] * frac
            out_f[:, i_f] = term.sum(axis=1)
            current *= step
        return out_f

    for i, z in enumerate(z_all):
        xr = xe[np.abs(xe) <= max(z / (2.0 * f_number_receive), pitch_mm / 2.0) + 1e-9]
        tx = summed(xt, z, np.sqrt(xt**2 + focus**2) + (z - focus))
        rx = summed(xr, z, np.sqrt(xr**2 + z * z))
        out[i] = tx * rx if per_frequency else (tx * rx) @ w
    return out


def elevation_field(depth_mm, elevation_mm, *, centre_frequency_mhz, bandwidth,
                    speed_of_sound_m_s, element_height_mm, elevation_focus_mm):
    """Two-way elevation factor of a strip of height ``H`` behind a lens focused at ``F``.

    One way, the Fresnel (paraxial) diffraction integral of the uniform strip
    (Goodman, *Introduction to Fourier Optics*, 3rd ed., 2005, sec. 4.2 and 5.2),

        E_f(y, z) = (j lambda z)^(-1/2) int_{-H/2}^{H/2} exp(j pi ((y - s)^2 / (lambda z)
                    - s^2 / (lambda F))) ds,

    in closed form with the Fresnel integrals ``C``, ``S`` (Abramowitz & Stegun 7.3):
    with ``a = (1/z - 1/F) / lambda`` and ``s0 = y / (a lambda z)``,
    ``int = (C(t) + j sgn(a) S(t)) / sqrt(2|a|)`` between ``t = sqrt(2|a|) (+-H/2 - s0)``,
    times ``exp(j pi (y^2 / (lambda z) - a s0^2))`` (``|a|`` kept above the value
    whose phase over the strip is 0.01 rad: the focal plane's Fraunhofer limit).
    Transmit and receive share the lens: ``G = sum_f w_f E_f^2``, ``w_f`` as in
    :func:`focused_lateral_field`. SIMUS computes the same integral with a
    four-Gaussian expansion of the strip (pymust ``pfield``, multi-Gaussian beam model).

    Parameters
    ----------
    depth_mm : (nz,) array_like of float, mm (> 0)
    elevation_mm : (ny,) array_like of float, mm
    centre_frequency_mhz, bandwidth, speed_of_sound_m_s : float
        MHz, fraction, m/s.
    element_height_mm, elevation_focus_mm : float, mm
        ``H`` and ``F`` (``inf``: no lens).

    Returns
    -------
    (nz, ny) ndarray of complex
        ``G`` (dimensionless: 1 for an infinitely tall strip without lens).
    """
    z = np.asarray(depth_mm, dtype=float)[:, None]
    y = np.asarray(elevation_mm, dtype=float)[None, :]
    out = np.zeros((z.shape[0], y.shape[1]), dtype=complex)
    for f, wf in zip(*band_frequencies(centre_frequency_mhz, bandwidth), strict=True):
        e = strip_factor(y, z, speed_of_sound_m_s * 1e-3 / f, element_height_mm,
                         elevation_focus_mm)
        out += wf * e * e
    return out


def strip_factor(elevation_mm, distance_mm, wavelength_mm, height_mm, focus_mm):
    """One-way Fresnel factor ``E(y, z)`` of a strip of height ``H`` behind a lens.

    The closed form of :func:`elevation_field`'s integral; the arguments broadcast
    (``y``, ``z``, ``lambda`` in mm, ``H`` and ``F`` in mm, ``F = inf``: no lens).

    Returns
    -------
    ndarray of complex
        ``(j lambda z)^(-1/2) int_{-H/2}^{H/2} exp(j pi ((y - s)^2 / (lambda z)
        - s^2 / (lambda F))) ds``.
    """
    from scipy.special import fresnel

    y = np.asarray(elevation_mm, dtype=float)
    z = np.asarray(distance_mm, dtype=float)
    lam = wavelength_mm
    half = height_mm / 2.0
    a_min = 0.01 / (math.pi * half**2)
    a = (1.0 / z - 1.0 / focus_mm) / lam
    a = np.where(a >= 0, np.maximum(a, a_min), np.minimum(a, -a_min))
    s0 = y / (a * lam * z)
    root = np.sqrt(2.0 * np.abs(a))
    s_hi, c_hi = fresnel(root * (half - s0))
    s_lo, c_lo = fresnel(root * (-half - s0))
    integral = ((c_hi - c_lo) + 1j * np.sign(a) * (s_hi - s_lo)) / root
    phase = np.exp(1j * math.pi * (y * y / (lam * z) - a * s0 * s0))
    return integral * phase / np.sqrt(1j * lam * z)


def half_max_width(profile, step: float) -> float:
    """FWHM of a sampled profile ``|p|`` on offsets ``0, step, ...`` (symmetric about 0), mm.

    The outermost half-maximum crossing, linearly interpolated, doubled.
    """
    p = np.abs(profile)
    half = p.max() / 2.0
    j = int(np.flatnonzero(p >= half)[-1])
    if j == p.size - 1:
        return 2.0 * step * j
    return 2.0 * step * (j + (p[j] - half) / (p[j] - p[j + 1]))
