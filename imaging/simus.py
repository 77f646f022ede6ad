"""SIMUS backend (``Imaging.Model: "simus"``): pymust RF, I/Q and delay-and-sum.

The zone's scatterers in the probe frame (lateral ``x``, elevation ``y`` kept,
depth ``z``) go through MUST's SIMUS (Garcia 2022; pymust ``simus``: per-element
RF, elevation focusing from the element height and lens focus) for each
transmit, ``rf2iq`` demodulates, and ``dasmtx`` beamforms (receive F-number
``f_number_receive``, uniform receive apodisation) on the RF grid the
convolution model uses along depth. The envelope ``|IQ|`` is resampled and
log-compressed by the same code as the convolution model
(:func:`imaging.bmode.image_from_baseband`).

Transmits (``Imaging.Transmits``):

* ``"focused"``: a linear scan, one focused transmit per scan line and focal zone
  (``Imaging.TransmitFocus``: one depth or a list, zones stitched at the midpoints
  between foci, each zone's rows beamformed from its own transmit). Lines are
  ``Imaging.LinePitch`` apart (default: the image's lateral pixel step, the lines on
  the pixel centres), centred on the zone; each beamforms ``Imaging.ColumnsPerLine``
  RF columns (default 1) evenly within +-pitch/2 of it. A line uses the sub-aperture
  ``D_tx = focus / F#_tx`` centred on it, apodisation 0 elsewhere. The array is
  uniform and every line is simulated in its own frame (scatterers shifted by
  ``-x_line``, an odd sub-array centred on the line): the scan is shift-invariant
  (a line between two elements is a virtual sub-array there), and one DAS matrix per
  zone serves all lines. A line pitch above half the narrowest lateral FWHM
  undersamples the beam (point widths then depend on where the targets fall):
  :class:`UndersampledScanWarning`, one line. The scatterers outside the transmit
  beam's reach (geometric cone plus six diffraction widths plus 0.5 mm) or farther
  than :data:`LINE_REACH_FWHM` two-way lateral widths from the line are left out of
  that line's SIMUS call (their echoes reach the line's columns only through far
  side lobes).
* ``n`` plane waves steered evenly in ``+-PlaneWaveAngle`` and compounded
  coherently; the whole zone is beamformed for each.

Gain: pymust's RF scales with its frequency step, which it derives from the call's
largest scatterer-element distance; every call here uses one frequency step fixed
by the zone and the scan (:class:`_FixedGain`), so a scatterer's echo has the same
amplitude whichever other scatterers share its call, line or frame, and across the
frames of a scene (same zone and settings). 3-D always: pymust runs 2-D (no element
height, no lens) when every ``|y| < 1 nm``; a zero-amplitude scatterer 2 nm off the
plane keeps each call 3-D. Scatterers deeper than the zone by more than
:data:`DEPTH_MARGIN_MM` are left out (they echo after the last sample). The model
has no attenuation (``TGC: true`` does nothing here; the other TGC forms apply).

Cost: SIMUS is linear in scatterers x elements x frequencies, about 0.35 ms per
scatterer per transmit here (issue 14): minutes for a speckle frame.
"""

from __future__ import annotations

import math
import sys
import time
import warnings

import numpy as np

from imaging.beam import zone_index
from imaging.bmode import Axis, Image, check_inputs, image_from_baseband
from imaging.psf import psf_from_settings
from phantoms.errors import SceneError, SceneWarning
from phantoms.scene import ImagingSettings

#: Plane waves: the lateral RF step is at most ``pitch / LINE_COLUMNS`` (and sigma_x / 2).
LINE_COLUMNS = 3

#: Scatterers deeper than the zone by more than this (mm) are left out.
DEPTH_MARGIN_MM = 1.0

#: SIMUS's spectral threshold (pymust ``options.dBThresh``; its default is -100 dB):
#: frequencies where the pulse-echo spectrum is below it are skipped. -60 dB is
#: below the 50 dB display range and saves about a third of the frequencies.
DB_THRESHOLD = -60.0

#: A line's SIMUS call leaves out scatterers farther from the line than this many
#: two-way lateral FWHM (the convolution model's, at the scatterer's depth), or
#: than the transmit beam's reach.
LINE_REACH_FWHM = 6.0


class UndersampledScanWarning(SceneWarning):
    """The SIMUS scan lines are farther apart than half the lateral FWHM."""


def _pymust():
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import pymust
    except ImportError:
        raise SceneError('"simus" needs pymust, which is not installed: '
                         "pip install '.[simus]' (or make setup), or use \"convolution\"",
                         field="Imaging.Model") from None
    return pymust


def _param(pymust, settings: ImagingSettings, n_elements: int):
    """A pymust parameter structure for an ``n_elements`` sub-array of the probe."""
    param = pymust.getparam(settings.probe)
    param.Nelements = int(n_elements)
    param.fc = settings.centre_frequency_mhz * 1e6
    param.bandwidth = settings.bandwidth * 100.0
    param.c = float(settings.speed_of_sound_m_s)
    param.fs = 4.0 * param.fc
    param.fnumber = float(settings.f_number_receive)
    return param


def _odd(n: float) -> int:
    n = int(math.ceil(n))
    return n if n % 2 else n + 1


class _Progress:
    """One line per transmit on stderr: ``simus: transmit 3/41, 12 s, ~2.5 min left``."""

    def __init__(self, total: int, n_scatterers: int, stream=None):
        self.total, self.start = total, time.perf_counter()
        self.stream = sys.stderr if stream is None else stream
        print(f"simus: {n_scatterers:,} scatterers, {total} transmit(s) "
              "(Ctrl-C stops; nothing is written)", file=self.stream, flush=True)

    def step(self, done: int) -> None:
        elapsed = time.perf_counter() - self.start
        left = elapsed / done * (self.total - done)
        print(f"simus: transmit {done}/{self.total}, {elapsed:.0f} s, ~{left:.0f} s left",
              file=self.stream, flush=True)


class _FixedGain:
    """One SIMUS frequency grid for every call of a frame, hence one RF gain.

    pymust's ``simus`` picks its frequency step from the largest scatterer-element
    distance of the call, ``df = 1 / (2 (2 maxD / c + max delay))`` (``maxD`` plus the
    pulse length), and its RF scales with ``df`` (``pfield`` multiplies the spectra by
    ``df``; ``irfft`` divides by ``nf ~ fs / df``: net ``~ df``): scatterer sets reaching
    farther come out darker (up to 50 % between calls, issue 30). Here every call is
    given ``options.FrequencyStep = df_ref / df_call``, so that its step is the
    reference ``df_ref`` of a distance ``max_distance_mm`` that no kept scatterer
    exceeds (set from the zone, the sub-array and the scan's reach only, so the same
    for every frame of a scene): the same frequencies, the same gain. The step is
    finer than pymust's own (``FrequencyStep <= 1``), so no time aliasing. The RF is
    then divided by that step (in MHz: :attr:`scale`), which makes the gain nearly
    independent of the reference distance too: a point at 10 mm in a 12 mm and in a
    26 mm deep zone 3.5 % apart (0.51x without the division).
    """

    def __init__(self, pymust, param, max_distance_mm: float, max_delay_s: float):
        self.xe, _, _, _ = param.getElementPositions()
        self.xe = np.asarray(self.xe, dtype=float).ravel()
        _, tp = pymust.getpulse(param, 2)
        self.pulse_m = float(np.asarray(tp).ravel()[-1]) * param.c
        self.c = float(param.c)
        self.df_ref = self._df(max_distance_mm * 1e-3, max_delay_s)
        fc = float(param.fc)
        # the step pymust then uses: Nf = 2 ceil(fc / df) + 1 samples over [0, 2 fc]
        self.scale = 1.0 / (fc / math.ceil(fc / self.df_ref) * 1e-6)

    def _df(self, max_distance_m: float, max_delay_s: float) -> float:
        return 1.0 / 2.0 / (2.0 * (max_distance_m + self.pulse_m) / self.c + max_delay_s)

    def frequency_step(self, x_m, z_m, delays_s) -> float:
        """``options.FrequencyStep`` that gives this call the reference step (<= 1)."""
        d2 = (x_m[:, None] - self.xe[None, :]) ** 2 + z_m[:, None] ** 2
        df_call = self._df(float(np.sqrt(d2.max())), float(np.max(delays_s)))
        return min(1.0, self.df_ref / df_call)


def _simus_rf(pymust, x, y, z, rc, delays, apodisation, param, n_samples, gain: _FixedGain):
    """SIMUS RF of one transmit (3-D, fixed gain), cut or zero-padded to ``n_samples``.

    pymust runs a 2-D simulation (no element height, no lens, another gain) when every
    ``|y| < 1 nm``; a zero-amplitude scatterer 2 nm off the plane keeps it 3-D without
    moving any scatterer or changing the frequency grid.
    """
    if x.size == 0:
        return np.zeros((n_samples, param.Nelements))
    p = param.copy() if hasattr(param, "copy") else param
    p.TXapodization = apodisation.reshape(1, -1).astype(float)
    options = pymust.utils.Options()
    options.dBThresh = DB_THRESHOLD
    options.ParPool = False
    options.FrequencyStep = gain.frequency_step(x, z, delays)
    if np.all(np.abs(y) < 1e-9):
        x, y, z, rc = (np.append(x, x[0]), np.append(y, 2e-9), np.append(z, z[0]),
                       np.append(rc, 0.0))
    rf, _ = pymust.simus(x, y, z, rc, delays.reshape(1, -1), p, options)
    rf = np.asarray(rf, dtype=float) * gain.scale
    out = np.zeros((n_samples, rf.shape[1]))
    m = min(n_samples, rf.shape[0])
    out[:m] = rf[:m]
    return out


def _das_matrix(pymust, shape, x_m, z_m, delays, param):
    p = _param_copy(param)
    p.pop("TXdelay", None)
    p.pop("TXapodization", None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return pymust.dasmtx(np.zeros(shape, dtype=complex), x_m, z_m, delays.reshape(1, -1), p)


def _param_copy(param):
    import copy

    return copy.deepcopy(param)


def _beamform(pymust, rf, matrix, param, shape):
    iq = pymust.rf2iq(rf, param)
    return (matrix @ iq.flatten(order="F")).reshape(shape, order="F")


def _depth_axis(depth_mm: float, psf) -> Axis:
    dz = min(psf.wavelength_mm / 8.0, psf.sigma_axial_mm / 2.0)
    n = max(2, math.ceil(depth_mm / dz) + 1)
    return Axis(0.0, depth_mm / (n - 1), n, 0)


def simulate_simus(probe_positions_mm, amplitudes, *, width_mm: float, depth_mm: float,
                   settings: ImagingSettings, stream=None) -> Image:
    """Simulate one B-mode frame with SIMUS (pymust) and delay-and-sum.

    Parameters
    ----------
    probe_positions_mm : (N, 3) array_like of float, mm, probe frame
        Scatterer positions ``(lateral, elevation, depth)``.
    amplitudes : (N,) array_like of float
        Reflection coefficients (SCUS amplitudes).
    width_mm, depth_mm : float, mm
        The zone; lateral ``[-width/2, width/2]``, depth ``[0, depth]``.
    settings : phantoms.ImagingSettings
        With ``probe`` (and ``model`` ``"simus"``, not checked here).
    stream : file, optional
        Progress lines (default ``sys.stderr``).

    Returns
    -------
    Image
        As :func:`imaging.simulate_bmode`; ``psf`` is the convolution model's
        (for reference), ``envelope`` the beamformed ``|IQ|``.

    Raises
    ------
    phantoms.SceneError
        No probe, pymust missing, or a zone wider than the array.
    """
    if settings.probe is None:
        raise SceneError('"simus" needs Imaging.Probe', field="Imaging.Model")
    pymust = _pymust()
    positions, amplitudes = check_inputs(probe_positions_mm, amplitudes, width_mm, depth_mm)
    psf = psf_from_settings(settings, depth_mm)
    array = settings.elements * settings.pitch_mm
    if width_mm > array + 1e-9:
        raise SceneError(f"the zone is {width_mm:g} mm wide, wider than the {settings.probe} "
                         f"aperture ({array:g} mm)", field="AcquisitionZone")
    depth_axis = _depth_axis(depth_mm, psf)
    z_rows = depth_axis.samples_mm
    d_rx = min(depth_mm / settings.f_number_receive, array)
    # deeper scatterers echo after the last RF sample: left out (and they would reach
    # beyond the fixed frequency grid's reference distance, _FixedGain)
    z_keep = depth_mm + DEPTH_MARGIN_MM
    keep = np.flatnonzero((amplitudes != 0) & (positions[:, 2] <= z_keep))
    positions, amplitudes = positions[keep], amplitudes[keep]
    if settings.transmits == "focused":
        baseband, lateral_axis, n_used = _focused_scan(
            pymust, positions, amplitudes, settings, psf, width_mm, depth_mm, z_rows, d_rx,
            z_keep, stream)
    else:
        baseband, lateral_axis, n_used = _plane_waves(
            pymust, positions, amplitudes, settings, psf, width_mm, depth_mm, z_rows, d_rx,
            z_keep, stream)
    return image_from_baseband(baseband, depth_axis, lateral_axis, width_mm, depth_mm, settings,
                               psf, n_used, attenuation_modelled=False)


def line_positions_mm(width_mm: float, settings: ImagingSettings):
    """Scan-line positions and the RF columns' offsets from their line, mm.

    Line pitch ``settings.line_pitch_mm`` (default: the image's lateral pixel step
    ``width / pixels_lateral``, the lines then on the pixel centres), lines centred on
    the zone; ``columns_per_line`` columns per line, evenly within +-pitch/2.

    Returns
    -------
    lines : (n_lines,) ndarray of float, mm
    offsets : (columns_per_line,) ndarray of float, mm
    """
    pitch = settings.line_pitch_mm or width_mm / settings.pixels_lateral
    n_lines = max(1, int(round(width_mm / pitch)))
    lines = (np.arange(n_lines) - (n_lines - 1) / 2.0) * pitch
    cols = int(settings.columns_per_line)
    offsets = pitch * (np.arange(cols) - (cols - 1) / 2.0) / cols
    return lines, offsets


def _warn_undersampled(pitch_mm: float, psf) -> None:
    fwhm = psf.fwhm_lateral_mm  # the narrowest over depth
    if pitch_mm > fwhm / 2.0 + 1e-12:
        warnings.warn(f"simus: line pitch {pitch_mm:.3g} mm is more than half the narrowest "
                      f"lateral FWHM ({fwhm:.3g} mm): the scan undersamples the beam (point "
                      "widths depend on where targets fall); set Imaging.LinePitch <= "
                      f"{fwhm / 2.0:.3g} mm", UndersampledScanWarning, stacklevel=3)


def _focused_scan(pymust, positions, amplitudes, settings, psf, width_mm, depth_mm, z_rows,
                  d_rx, z_keep, stream):
    """The focused linear scan (module docstring): one transmit per line and focal zone."""
    pitch, array = settings.pitch_mm, settings.elements * settings.pitch_mm
    lam = psf.wavelength_mm
    c = settings.speed_of_sound_m_s * 1e3  # mm/s
    focus = psf.beam.transmit_focus_mm
    foci = list(focus) if isinstance(focus, tuple) else [focus]
    lines, offsets = line_positions_mm(width_mm, settings)
    line_pitch = float(lines[1] - lines[0]) if lines.size > 1 else width_mm
    _warn_undersampled(line_pitch, psf)
    cols = offsets.size
    d_tx = [min(max(f / settings.f_number_transmit, pitch), array) for f in foci]
    # odd sub-array centred on each line, within the array for the outer lines
    n_sub = _odd((max(max(d_tx), d_rx) + line_pitch) / pitch + 1)
    n_fit = int((array - width_mm) / pitch)
    n_sub = max(1, min(n_sub, n_fit if n_fit % 2 else n_fit - 1))
    param = _param(pymust, settings, n_sub)
    xe = (np.arange(n_sub) - (n_sub - 1) / 2) * pitch
    t_max = (2.0 * math.hypot(depth_mm, n_sub * pitch / 2) / c
             + 4.0 / (settings.centre_frequency_mhz * 1e6))
    n_t = int(math.ceil(t_max * param.fs)) + 8
    zone = zone_index(z_rows, foci)
    z_s = np.maximum(positions[:, 2], 1e-3)
    zones = []
    for i, (f, dt) in enumerate(zip(foci, d_tx, strict=True)):
        delays = np.asarray(pymust.txdelay(0.0, f * 1e-3, param), dtype=float).ravel()
        apod = (np.abs(xe) <= dt / 2 + 1e-9).astype(float)
        rows = np.flatnonzero(zone == i)
        X, Z = np.meshgrid(offsets, z_rows[rows])
        matrix = _das_matrix(pymust, (n_t, n_sub), X * 1e-3, Z * 1e-3,
                             np.where(apod > 0, delays, np.nan), param)

        def reach(z, f=f, dt=dt):
            # the transmit beam (geometric cone + 6 diffraction widths + 0.5 mm), at most
            # LINE_REACH_FWHM two-way widths (the beamformed columns' receive beam)
            return np.minimum(dt / 2 * np.abs(1 - z / f) + 6 * lam * z / dt + 0.5,
                              LINE_REACH_FWHM * 2.3548 * psf.beam.at(z)[0] + 0.3)

        zones.append((delays, apod, rows, X.shape, matrix, reach))
    # the largest scatterer-element distance any call can have: the reference of the
    # fixed frequency grid (from the zone and the scan only: the same for every frame)
    z_table = np.linspace(1e-3, z_keep, 400)
    far = max(float(np.max(r(z_table))) for *_, r in zones) + 0.1 + n_sub * pitch / 2.0
    gain = _FixedGain(pymust, param, math.hypot(z_keep, far),
                      max(float(np.max(zd[0])) for zd in zones))
    baseband = np.zeros((z_rows.size, lines.size * cols), dtype=complex)
    progress = _Progress(lines.size * len(foci), positions.shape[0], stream)
    done = 0
    for delays, apod, rows, shape, matrix, reach in zones:
        near = reach(z_s)
        for j, x_line in enumerate(lines):
            sel = np.abs(positions[:, 0] - x_line) <= near
            p = positions[sel]
            rf = _simus_rf(pymust, (p[:, 0] - x_line) * 1e-3, p[:, 1] * 1e-3, p[:, 2] * 1e-3,
                           amplitudes[sel], delays, apod, param, n_t, gain)
            baseband[rows, j * cols:(j + 1) * cols] = _beamform(pymust, rf, matrix, param,
                                                                shape)
            done += 1
            progress.step(done)
    lateral_axis = Axis(float(lines[0] + offsets[0]), line_pitch / cols, lines.size * cols, 0)
    return baseband, lateral_axis, int(positions.shape[0])


def _plane_waves(pymust, positions, amplitudes, settings, psf, width_mm, depth_mm, z_rows, d_rx,
                 z_keep, stream):
    """``n`` steered plane waves compounded coherently; the whole zone beamformed for each."""
    pitch = settings.pitch_mm
    c = settings.speed_of_sound_m_s * 1e3  # mm/s
    n = settings.transmits
    angles = (np.linspace(-1.0, 1.0, n) * settings.plane_wave_angle_deg if n > 1
              else np.zeros(1))
    tan = math.tan(math.radians(settings.plane_wave_angle_deg)) if n > 1 else 0.0
    n_sub = min(_odd((width_mm + d_rx + 2 * depth_mm * tan) / pitch + 2), settings.elements)
    param = _param(pymust, settings, n_sub)
    # scatterers farther out than the sub-array reach no receive aperture: left out
    half = n_sub * pitch / 2.0
    inside = np.abs(positions[:, 0]) <= half
    positions, amplitudes = positions[inside], amplitudes[inside]
    step = min(pitch / LINE_COLUMNS, psf.sigma_lateral_mm / 2.0)
    n_x = max(2, math.ceil(width_mm / step) + 1)
    lateral_axis = Axis(-width_mm / 2.0, width_mm / (n_x - 1), n_x, 0)
    X, Z = np.meshgrid(lateral_axis.samples_mm, z_rows)
    t_max = (2.0 * math.hypot(depth_mm, width_mm / 2 + n_sub * pitch / 2) / c
             + n_sub * pitch * tan / c + 4.0 / (settings.centre_frequency_mhz * 1e6))
    n_t = int(math.ceil(t_max * param.fs)) + 8
    baseband = np.zeros(X.shape, dtype=complex)
    apod = np.ones(n_sub)
    all_delays = [np.asarray(pymust.txdelay(param, math.radians(a)), dtype=float).ravel()
                  for a in angles]
    gain = _FixedGain(pymust, param, math.hypot(z_keep, 2.0 * half),
                      max(float(np.max(d)) for d in all_delays))
    progress = _Progress(n, positions.shape[0], stream)
    for i, delays in enumerate(all_delays):
        rf = _simus_rf(pymust, positions[:, 0] * 1e-3, positions[:, 1] * 1e-3,
                       positions[:, 2] * 1e-3, amplitudes, delays, apod, param, n_t, gain)
        matrix = _das_matrix(pymust, (n_t, n_sub), X * 1e-3, Z * 1e-3, delays, param)
        baseband += _beamform(pymust, rf, matrix, param, X.shape)
        progress.step(i + 1)
    return baseband, lateral_axis, int(positions.shape[0])
