"""The pulse along depth: how the array's diffraction reshapes it with depth.

**Diffraction (focused transmits).** A point on the scan line at depth ``z`` echoes the
sum of the elements' pulses, each delayed by its own path; off the transmit focus and
before the elevation lens focus those paths differ by a good fraction of a wavelength
and the echo is longer than the emitted pulse (SIMUS: 0.204 mm at 10 mm for L11-5v
focused at 15 mm against 0.180 mm at the focus; 0.167-0.229 mm over 8-11 mm). The
on-axis pulse-echo spectrum of the line (:func:`on_axis_spectrum`) is

    S(f, z) = W(f) T_f(z) R_f(z),
    T_f = sum_tx D_e M_f(r_e) exp(j k (r_e - sqrt(x_e^2 + F^2) - (z - F))) / r_e,
    R_f = sum_rx D_e M_f(r_e) / r_e,

``r_e = sqrt(x_e^2 + z^2)``, ``W`` MUST's pulse-echo spectrum times the I/Q filter
(:func:`imaging.field.must_spectrum`), ``D_e`` the strip directivity at ``f``
(:func:`imaging.field.element_directivity`), ``M_f(r) = int_{-H/2}^{H/2}
exp(j k s^2 (1/r - 1/F_el) / 2) ds`` the elevation lens integral at the element's
distance: SIMUS's element model (pymust ``pfield``: ``exp(j k r) / r`` times the
multi-Gaussian strip integral, Garcia 2022, Comput. Methods Programs Biomed.
218:106726), summed on a fine frequency grid. Its envelope ``|s(u)|``, ``s`` the
inverse transform along ``u = c t / 2``, gives the axial envelope FWHM at each depth.
The axial speckle size is the FWHM of ``|R(u)|^2``, ``R`` the transform of the power
spectrum summed over the PSF's lateral and elevation extent (Wagner et al. 1983, IEEE
Trans. Sonics Ultrason. 30:156; :func:`speckle_fwhm`): the dispersion is mostly a
phase, so the envelope widens more than the speckle, and the kernel keeps both with a
quadratic phase (:func:`imaging.beam.chirp_for_speckle_size`). The same element sum at
points off the elevation axis gives the echo energy against elevation
(:func:`elevation_energy`).

**Attenuation** is not in this pulse: the model attenuates each echo at ``f0``
(:func:`imaging.tgc.attenuation_gain`), without the downshift of the centre frequency
that a frequency-linear attenuation gives a Gaussian spectrum, ``f_c(z) = f0 - 2 a
s_f^2 z`` (Kuc, Schwartz & von Micsky 1976; Narayana & Ophir 1983, Ultrason. Imaging
5:17): the SIMUS reference the pulse was checked against has no attenuation.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from imaging.field import band_frequencies, element_directivity, must_spectrum, strip_factor

#: Frequency step of the on-axis spectrum, in units of ``B f0`` (a time window of
#: ``1 / (0.02 B f0)``: 8.5 us for L11-5v, far longer than any dispersed echo).
SPECTRUM_STEP_BANDWIDTHS = 0.02

#: Band of the on-axis spectrum, ``f0 (1 +- this B)`` (MUST's spectrum is below -60 dB
#: beyond it).
SPECTRUM_HALF_BAND_BANDWIDTHS = 1.3

#: Samples of the envelope per (two-way) wavelength along depth.
SAMPLES_PER_WAVELENGTH = 64


def spectrum_frequencies(centre_frequency_mhz: float, bandwidth: float) -> np.ndarray:
    """The uniform frequency grid of :func:`on_axis_spectrum`, MHz."""
    wb = bandwidth * centre_frequency_mhz
    n = int(round(SPECTRUM_HALF_BAND_BANDWIDTHS / SPECTRUM_STEP_BANDWIDTHS))
    return centre_frequency_mhz + wb * SPECTRUM_STEP_BANDWIDTHS * np.arange(-n, n + 1)


def on_axis_spectrum(depth_mm, frequency_mhz, *, centre_frequency_mhz, bandwidth,
                     speed_of_sound_m_s, pitch_mm, element_width_mm, elements,
                     transmit_aperture_mm, transmit_focus_mm, f_number_receive,
                     element_height_mm, elevation_focus_mm, elevation_mm=(0.0,)):
    """Pulse-echo spectrum ``S(f, z)`` of a focused line at points under it (module docstring).

    Parameters
    ----------
    depth_mm : (nz,) array_like of float, mm (> 0)
    frequency_mhz : (nf,) array_like of float, MHz (> 0)
    centre_frequency_mhz, bandwidth, speed_of_sound_m_s, pitch_mm, element_width_mm : float
        MHz, fraction, m/s, mm, mm.
    elements : int
    transmit_aperture_mm, transmit_focus_mm, f_number_receive : float
        mm, mm, -.
    element_height_mm, elevation_focus_mm : float, mm
        The strip and its lens (``inf``: no lens).
    elevation_mm : (ny,) array_like of float, mm
        Elevations of the points (``M_f`` then the strip's Fresnel integral at ``(y, r_e)``,
        :func:`imaging.field.strip_factor`).

    Returns
    -------
    (nz, ny, nf) ndarray of complex
        ``S`` (arbitrary overall scale, the same for every depth), phase referenced to
        the line's delay-and-sum time for each depth.
    """
    z_all = np.asarray(depth_mm, dtype=float)
    f = np.asarray(frequency_mhz, dtype=float)
    c = speed_of_sound_m_s * 1e-3  # mm/us
    k = 2.0 * math.pi * f / c
    lam = c / f
    n = elements if elements % 2 else elements - 1
    xe = (np.arange(n) - (n - 1) / 2.0) * pitch_mm
    xt = xe[np.abs(xe) <= transmit_aperture_mm / 2.0 + 1e-9]
    w = must_spectrum(f, centre_frequency_mhz, bandwidth)

    y = np.asarray(elevation_mm, dtype=float)[:, None, None]

    def elements_sum(x, z, reference):
        """(ny, nf): the elements ``x`` summed (a point under the line: ``+-x`` alike)."""
        x, count = np.unique(np.round(np.abs(x), 9), return_counts=True)
        reference = np.sqrt(x * x + transmit_focus_mm**2) + (z - transmit_focus_mm) if (
            reference == "transmit") else np.sqrt(x * x + z * z)
        r = np.sqrt(x * x + z * z)
        directivity = element_directivity(x / r, z / r, k[:, None], element_width_mm or 0.0)
        # the bare lens integral: strip_factor without its (j lambda r)^(-1/2) spreading
        lens = strip_factor(y, r[None, None, :], lam[None, :, None], element_height_mm,
                            elevation_focus_mm) * np.sqrt(1j * lam[:, None] * r[None, :])
        phase = np.exp(1j * k[:, None] * (r - reference)[None, :])
        return (directivity * phase * (count / r)[None, :] * lens).sum(axis=2)

    out = np.empty((z_all.size, y.shape[0], f.size), dtype=complex)
    for i, z in enumerate(z_all):
        xr = xe[np.abs(xe) <= max(z / (2.0 * f_number_receive), pitch_mm / 2.0) + 1e-9]
        tx = elements_sum(xt, z, "transmit")
        rx = elements_sum(xr, z, "receive")
        out[i] = w * tx * rx
    return out


@functools.lru_cache(maxsize=16)
def elevation_energy(depths_key, elevations_key, centre_frequency_mhz, bandwidth,
                     speed_of_sound_m_s, pitch_mm, element_width_mm, elements,
                     transmit_aperture_mm, transmit_focus_mm, f_number_receive,
                     element_height_mm, elevation_focus_mm):
    """Echo energy spectrum of a point under a focused line against its elevation, ``|S|^2``.

    :func:`on_axis_spectrum` at the :func:`imaging.field.band_frequencies` (summed
    over them, Parseval: the energy integrated over time; 17 frequencies over ``+-B``
    change the energy 0.5 mm off the axis at 10-25 mm by at most 0.017 x the axis's),
    each element's lens integral at its own distance, so the aperture averages the
    strip's Fresnel structure, which one strip at the line's depth keeps (at 5-10 mm
    for L11-5v it put 1.3-1.7 x the axis's energy at 0.5 mm off it, SIMUS 0.6-0.8 x).

    Parameters
    ----------
    depths_key, elevations_key : tuple of float, mm
    Others : as :func:`on_axis_spectrum`.

    Returns
    -------
    frequency_mhz : (nf,) ndarray of float, MHz
    energy : (nz, ny, nf) ndarray of float
        ``|S|^2`` (the scale of :func:`on_axis_spectrum`, the same at every depth).
    """
    f, _ = band_frequencies(centre_frequency_mhz, bandwidth)
    s = on_axis_spectrum(np.asarray(depths_key), f, centre_frequency_mhz=centre_frequency_mhz,
                         bandwidth=bandwidth, speed_of_sound_m_s=speed_of_sound_m_s,
                         pitch_mm=pitch_mm, element_width_mm=element_width_mm,
                         elements=elements, transmit_aperture_mm=transmit_aperture_mm,
                         transmit_focus_mm=transmit_focus_mm, f_number_receive=f_number_receive,
                         element_height_mm=element_height_mm,
                         elevation_focus_mm=elevation_focus_mm,
                         elevation_mm=np.asarray(elevations_key))
    energy = np.abs(s) ** 2
    energy.setflags(write=False)
    return f, energy


def pulse_profiles(spectrum, frequency_mhz, centre_frequency_mhz, speed_of_sound_m_s):
    """Baseband pulse and intensity autocovariance along depth of spectra ``S(f)``.

    Parameters
    ----------
    spectrum : (nz, nf) ndarray of complex
        On a uniform grid ``frequency_mhz`` (step ``df``).
    frequency_mhz : (nf,) ndarray of float, MHz
    centre_frequency_mhz, speed_of_sound_m_s : float

    Returns
    -------
    step_mm : float
        Sample step along depth, mm (``u = c t / 2``).
    pulse : (nz, m) ndarray of complex
        ``s(u) = sum_f S(f) exp(j 2 pi (f - f0) 2 u / c) df``, ``u`` centred (index
        ``m // 2`` is ``u = 0``).
    autocovariance : (nz, m) ndarray of float
        ``|R(u)|^2``, ``R`` the same transform of ``|S|^2``, centred.
    """
    f = np.asarray(frequency_mhz, dtype=float)
    df = float(f[1] - f[0])
    c = speed_of_sound_m_s * 1e-3
    lam = c / centre_frequency_mhz
    window_mm = c / (2.0 * df)
    m = 1 << int(math.ceil(math.log2(window_mm / (lam / 2.0) * SAMPLES_PER_WAVELENGTH)))
    step = window_mm / m
    full = np.zeros((spectrum.shape[0], m), dtype=complex)
    index = np.round((f - centre_frequency_mhz) / df).astype(int) % m
    full[:, index] = spectrum * df
    pulse = np.fft.fftshift(np.fft.ifft(full, axis=1) * m, axes=1)
    full[:, index] = np.abs(spectrum) ** 2 * df
    r = np.fft.fftshift(np.fft.ifft(full, axis=1) * m, axes=1)
    return step, pulse, np.abs(r) ** 2


def _crossing_width(profile, step: float) -> float:
    """FWHM of ``|profile|`` about its maximum: the nearest half-maximum crossings, mm."""
    p = np.abs(profile)
    top = int(np.argmax(p))
    half = p[top] / 2.0
    right = p[top:]
    left = p[top::-1]
    widths = []
    for side in (right, left):
        j = int(np.argmax(side < half))
        widths.append(step * (j - 1 + (side[j - 1] - half) / (side[j - 1] - side[j])))
    return widths[0] + widths[1]


@functools.lru_cache(maxsize=16)
def axial_tables(depths_key, centre_frequency_mhz, bandwidth, speed_of_sound_m_s, pitch_mm,
                 element_width_mm, elements, transmit_aperture_mm, transmit_focus_mm,
                 f_number_receive, element_height_mm, elevation_focus_mm):
    """Axial envelope FWHM and echo energy of the on-axis pulse at each depth.

    Parameters
    ----------
    depths_key : tuple of float, mm
        Depths (a tuple: cached).
    Others : as :func:`on_axis_spectrum`.

    Returns
    -------
    fwhm_mm, energy : (nz,) ndarray of float
        Envelope FWHM of ``|s|`` (the nearest half-maximum crossings), mm, and the
        echo's energy ``int |s|^2 du`` (Parseval: ``sum |S|^2 df``; the scale of
        :func:`on_axis_spectrum`, the same at every depth).
    power : (nz, nf) ndarray of float
        ``|S|^2`` on :func:`spectrum_frequencies`.
    """
    z = np.asarray(depths_key, dtype=float)
    f = spectrum_frequencies(centre_frequency_mhz, bandwidth)
    s = on_axis_spectrum(z, f, centre_frequency_mhz=centre_frequency_mhz, bandwidth=bandwidth,
                         speed_of_sound_m_s=speed_of_sound_m_s, pitch_mm=pitch_mm,
                         element_width_mm=element_width_mm, elements=elements,
                         transmit_aperture_mm=transmit_aperture_mm,
                         transmit_focus_mm=transmit_focus_mm,
                         f_number_receive=f_number_receive, element_height_mm=element_height_mm,
                         elevation_focus_mm=elevation_focus_mm)[:, 0]
    step, pulse, _ = pulse_profiles(s, f, centre_frequency_mhz, speed_of_sound_m_s)
    fwhm = np.array([_crossing_width(p, step) for p in pulse])
    energy = (np.abs(pulse) ** 2).sum(axis=1) * step
    power = np.abs(s) ** 2
    for t in (fwhm, energy, power):
        t.setflags(write=False)
    return fwhm, energy, power


def speckle_fwhm(power, frequency_mhz, centre_frequency_mhz, speed_of_sound_m_s):
    """Axial speckle size: the FWHM of ``|R(u)|^2``, ``R`` the transform of a power spectrum.

    For fully developed speckle the intensity autocovariance along depth is ``|R|^2``
    with ``R(u) = int P(f) exp(j 2 pi (f - f0) 2 u / c) df`` and ``P`` the power
    spectrum of the echoes summed over the PSF's lateral and elevation extent (Wagner
    et al. 1983; the axial lag of the 2-D autocorrelation of ``h``).

    Parameters
    ----------
    power : (nz, nf) ndarray of float
        ``P`` on the uniform grid ``frequency_mhz``.
    frequency_mhz : (nf,) ndarray of float, MHz
    centre_frequency_mhz, speed_of_sound_m_s : float

    Returns
    -------
    (nz,) ndarray of float, mm
    """
    step, _, autocovariance = pulse_profiles(np.sqrt(power).astype(complex), frequency_mhz,
                                             centre_frequency_mhz, speed_of_sound_m_s)
    return np.array([_crossing_width(a, step) for a in autocovariance])
