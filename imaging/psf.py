"""The point-spread function (PSF) of a linear probe, derived from ``ImagingSettings``.

Model (Meunier & Bertrand 1995; see ``shared/reference/imaging-notes.md``), with
lateral ``x``, elevation ``y`` and depth ``z`` in the probe frame:

    h(x, y, z) = exp(-x^2/2 sx^2 - y^2/2 sy^2 - z^2/2 sz^2) * exp(j 4 pi z / lambda)

whose real part is the RF pulse-echo response and whose modulus is the envelope.

* ``lambda = c / f0``; the two-way carrier has period ``lambda / 2``.
* Axial: a Gaussian spectrum with -6 dB fractional bandwidth ``B`` has an
  envelope FWHM of ``0.441 lambda / B`` (``FWHM = 2 sqrt(2 ln 2) sigma``).
* Lateral and elevation: the given beam widths (FWHM), else ``lambda * F#``.

With ``Imaging.Probe`` (an array), the widths and the amplitude depend on depth
(transmit focus, receive F-number, aperture, element height, lens focus) and the
axial width comes from MUST's pulse-echo spectrum (focused lines: the line's own
pulse at each depth, :mod:`imaging.pulse`): formulas and sources in
:mod:`imaging.beam`. The scalar widths of :class:`PSF` are then the narrowest
over depth (they set the RF grid), and ``PSF.beam`` holds the tables.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass, field, fields

import numpy as np

from imaging.beam import Beam, beam_from_settings, must_axial_fwhm_mm
from phantoms.errors import SceneError
from phantoms.scene import ImagingSettings

#: FWHM of a Gaussian in units of its standard deviation, ``2 sqrt(2 ln 2)``.
FWHM_PER_SIGMA = 2.0 * math.sqrt(2.0 * math.log(2.0))

#: Time-bandwidth constant of a Gaussian pulse: ``FWHM_z = 0.441 lambda / B``
#: (two-way, envelope FWHM; ``2 ln 2 / pi = 0.441``).
AXIAL_FWHM_CONSTANT = 2.0 * math.log(2.0) / math.pi

# scene (JSON) key of every ImagingSettings field, for error messages
_SCENE_KEYS = {
    "centre_frequency_mhz": "Imaging.CentreFrequency",
    "bandwidth": "Imaging.Bandwidth",
    "speed_of_sound_m_s": "Imaging.SpeedOfSound",
    "lateral_fwhm_mm": "Imaging.LateralFWHM",
    "elevation_fwhm_mm": "Imaging.ElevationFWHM",
    "f_number_lateral": "Imaging.FNumberLateral",
    "f_number_elevation": "Imaging.FNumberElevation",
    "dynamic_range_db": "Imaging.DynamicRange",
    "pixels_lateral": "Imaging.Pixels.Lateral",
    "pixels_axial": "Imaging.Pixels.Axial",
    "attenuation_db_cm_mhz": "Imaging.Attenuation",
    "tgc": "Imaging.TGC",
    "transmit_focus_mm": "Imaging.TransmitFocus",
    "f_number_transmit": "Imaging.FNumberTransmit",
    "f_number_receive": "Imaging.FNumberReceive",
    "model": "Imaging.Model",
    "transmits": "Imaging.Transmits",
    "plane_wave_angle_deg": "Imaging.PlaneWaveAngle",
    "probe": "Imaging.Probe",
    "line_pitch_mm": "Imaging.LinePitch",
    "columns_per_line": "Imaging.ColumnsPerLine",
}


@dataclass(frozen=True)
class PSF:
    """A separable Gaussian pulse-echo PSF.

    Attributes
    ----------
    wavelength_mm : float
        ``lambda = c / f0`` in mm.
    sigma_axial_mm, sigma_lateral_mm, sigma_elevation_mm : float
        Standard deviations of the envelope along depth, lateral and elevation, in mm
        (with a ``beam``: the narrowest over depth).
    beam : imaging.beam.Beam or None
        Depth-dependent widths and amplitude of an array (``Imaging.Probe``);
        ``None``: the same PSF at every depth.
    """

    wavelength_mm: float
    sigma_axial_mm: float
    sigma_lateral_mm: float
    sigma_elevation_mm: float
    beam: Beam | None = field(default=None, compare=False)

    @property
    def wavenumber_rad_mm(self) -> float:
        """Two-way carrier wavenumber ``4 pi / lambda`` in rad/mm."""
        return 4.0 * math.pi / self.wavelength_mm

    @property
    def fwhm_axial_mm(self) -> float:
        """Envelope FWHM along depth, mm."""
        return FWHM_PER_SIGMA * self.sigma_axial_mm

    @property
    def fwhm_lateral_mm(self) -> float:
        """Envelope FWHM along the lateral axis, mm."""
        return FWHM_PER_SIGMA * self.sigma_lateral_mm

    @property
    def fwhm_elevation_mm(self) -> float:
        """Envelope FWHM along elevation, mm."""
        return FWHM_PER_SIGMA * self.sigma_elevation_mm

    @property
    def resolution_cell_volume_mm3(self) -> float:
        """Resolution-cell volume ``FWHM_x * FWHM_y * FWHM_z`` in mm^3.

        Divide a scatterer density (per mm^3) by it to get scatterers per
        resolution cell; fully developed speckle needs about 10 or more.
        """
        return self.fwhm_axial_mm * self.fwhm_lateral_mm * self.fwhm_elevation_mm

    def analytic(self, lateral_mm, elevation_mm, depth_mm) -> np.ndarray:
        """Evaluate the complex (analytic) PSF ``h(x, y, z)``.

        Parameters
        ----------
        lateral_mm, elevation_mm, depth_mm : array_like of float, mm
            Offsets from the scatterer; broadcast against each other.

        Returns
        -------
        ndarray of complex
            ``h``; its real part is the RF response, its modulus the envelope.
        """
        x = np.asarray(lateral_mm, dtype=float)
        y = np.asarray(elevation_mm, dtype=float)
        z = np.asarray(depth_mm, dtype=float)
        envelope = np.exp(
            -0.5 * (x / self.sigma_lateral_mm) ** 2
            - 0.5 * (y / self.sigma_elevation_mm) ** 2
            - 0.5 * (z / self.sigma_axial_mm) ** 2
        )
        return envelope * np.exp(1j * self.wavenumber_rad_mm * z)


def _check_positive(settings: ImagingSettings, name: str, unit: str = "") -> None:
    value = getattr(settings, name)
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (
        math.isfinite(value) and value > 0
    ):
        raise SceneError(
            f"{name} must be a finite number > 0{unit}, got {value!r}", field=_SCENE_KEYS[name]
        )


def validate_settings(settings: ImagingSettings) -> None:
    """Check ``settings`` and raise :class:`phantoms.SceneError` naming the bad setting.

    Parameters
    ----------
    settings : phantoms.ImagingSettings

    Raises
    ------
    phantoms.SceneError
        (a ``ValueError``) for a non-positive frequency, speed of sound, beam width,
        F-number or dynamic range, a bandwidth outside (0, 2), a pixel count < 1,
        a negative attenuation, a TGC not of a form :func:`phantoms.probes.check_tgc`
        reads, or foci not in (0, 200] mm and increasing.
    """
    if not isinstance(settings, ImagingSettings):
        raise TypeError(f"settings must be a phantoms.ImagingSettings, got {type(settings)}")
    _check_positive(settings, "centre_frequency_mhz", " MHz")
    _check_positive(settings, "speed_of_sound_m_s", " m/s")
    bw = settings.bandwidth
    if isinstance(bw, bool) or not isinstance(bw, numbers.Real) or not 0.0 < bw < 2.0:
        raise SceneError(
            f"bandwidth (fractional, -6 dB) must lie in (0, 2), got {bw!r}; "
            "typical linear probes have 0.5-0.8",
            field=_SCENE_KEYS["bandwidth"],
        )
    for name in ("lateral_fwhm_mm", "elevation_fwhm_mm"):
        if getattr(settings, name) is not None:
            _check_positive(settings, name, " mm (or None to derive it from the F-number)")
    _check_positive(settings, "f_number_lateral")
    _check_positive(settings, "f_number_elevation")
    _check_positive(settings, "dynamic_range_db", " dB (typically 40-60)")
    for name in ("pixels_lateral", "pixels_axial"):
        value = getattr(settings, name)
        if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
            raise SceneError(
                f"{name} must be an integer >= 1, got {value!r}", field=_SCENE_KEYS[name]
            )
    att = settings.attenuation_db_cm_mhz
    if isinstance(att, bool) or not isinstance(att, numbers.Real) or not (
        math.isfinite(att) and att >= 0
    ):
        raise SceneError(
            f"attenuation_db_cm_mhz must be a finite number >= 0 dB/(cm MHz), got {att!r} "
            "(soft tissue: about 0.5)",
            field=_SCENE_KEYS["attenuation_db_cm_mhz"],
        )
    from phantoms.probes import check_tgc

    try:
        check_tgc(settings.tgc)
    except ValueError as exc:
        raise SceneError(f"tgc {exc}", field=_SCENE_KEYS["tgc"]) from None
    _validate_array(settings)


def _validate_array(settings: ImagingSettings) -> None:
    """The probe, focus, F-number, model and transmit settings."""
    from phantoms.probes import MODELS, check_focal_zones

    _check_positive(settings, "f_number_transmit")
    _check_positive(settings, "f_number_receive")
    try:
        check_focal_zones(settings.transmit_focus_mm)
    except ValueError as exc:
        raise SceneError(f"transmit_focus_mm: {exc}",
                         field=_SCENE_KEYS["transmit_focus_mm"]) from None
    if settings.line_pitch_mm is not None:
        _check_positive(settings, "line_pitch_mm", " mm (or None: the image's pixel step)")
    n = settings.columns_per_line
    if isinstance(n, bool) or not isinstance(n, numbers.Integral) or n < 1:
        raise SceneError(f"columns_per_line must be an integer >= 1, got {n!r}",
                         field=_SCENE_KEYS["columns_per_line"])
    if settings.model not in MODELS:
        raise SceneError(f"model must be one of {MODELS}, got {settings.model!r}",
                         field=_SCENE_KEYS["model"])
    t = settings.transmits
    if t != "focused" and (isinstance(t, bool) or not isinstance(t, numbers.Integral)
                           or not 1 <= t <= 64):
        raise SceneError(f'transmits must be "focused" or 1-64 plane waves, got {t!r}',
                         field=_SCENE_KEYS["transmits"])
    if settings.probe is None:
        if settings.model == "simus":
            raise SceneError('model "simus" needs a probe (Imaging.Probe)',
                             field=_SCENE_KEYS["model"])
        return
    for name in ("elements", "pitch_mm", "element_height_mm", "elevation_focus_mm"):
        value = getattr(settings, name)
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or not value > 0:
            raise SceneError(f"{name} must be > 0 for the probe {settings.probe!r}, "
                             f"got {value!r}", field=_SCENE_KEYS["probe"])


def psf_from_settings(settings: ImagingSettings, depth_mm: float | None = None) -> PSF:
    """Build the PSF of the probe described by ``settings``.

    Parameters
    ----------
    settings : phantoms.ImagingSettings
        Centre frequency (MHz), fractional bandwidth, speed of sound (m/s), and
        either beam widths (FWHM, mm) or F-numbers, or an array (``probe``).
    depth_mm : float, optional
        Image depth, mm: with a probe, the beam is tabulated to ``depth + 2 mm``
        and the transmit focus defaults to ``depth / 2`` (default depth: 40 mm).

    Returns
    -------
    PSF
        ``lambda = c / f0``; axial FWHM ``0.441 lambda / B``; lateral and
        elevation FWHM as given, else ``lambda * F#``.

    Raises
    ------
    phantoms.SceneError
        If a setting is out of range (see :func:`validate_settings`).
    """
    validate_settings(settings)
    wavelength_mm = settings.speed_of_sound_m_s / settings.centre_frequency_mhz * 1e-3
    if settings.probe is not None:
        depth = 40.0 if depth_mm is None else float(depth_mm)
        if settings.transmit_focus_mm is None and settings.transmits == "focused":
            settings = dataclasses.replace(settings, transmit_focus_mm=depth / 2.0)
        sigma_axial = must_axial_fwhm_mm(settings.centre_frequency_mhz, settings.bandwidth,
                                         settings.speed_of_sound_m_s) / FWHM_PER_SIGMA
        beam = beam_from_settings(settings, depth + 2.0, sigma_axial_mm=sigma_axial)
        return PSF(
            wavelength_mm=wavelength_mm,
            sigma_axial_mm=beam.sigma_axial_mm,
            sigma_lateral_mm=float(beam.sigma_lateral_mm.min()),
            sigma_elevation_mm=float(beam.sigma_elevation_mm.min()),
            beam=beam,
        )
    fwhm_axial = AXIAL_FWHM_CONSTANT * wavelength_mm / settings.bandwidth
    fwhm_lateral = settings.lateral_fwhm_mm or wavelength_mm * settings.f_number_lateral
    fwhm_elevation = settings.elevation_fwhm_mm or wavelength_mm * settings.f_number_elevation
    return PSF(
        wavelength_mm=wavelength_mm,
        sigma_axial_mm=fwhm_axial / FWHM_PER_SIGMA,
        sigma_lateral_mm=fwhm_lateral / FWHM_PER_SIGMA,
        sigma_elevation_mm=fwhm_elevation / FWHM_PER_SIGMA,
    )


def settings_attributes(settings: ImagingSettings) -> dict[str, float | int | bool | str]:
    """Return ``settings`` as a flat dict of scalars or 1-D arrays.

    ``None`` becomes ``"auto"``; a ``tgc`` other than true/false a string
    (:func:`imaging.tgc.describe`);
    several focal zones a 1-D array of depths, mm.
    """
    from imaging.tgc import describe

    out = {}
    for f in fields(settings):
        value = getattr(settings, f.name)
        if f.name == "tgc" and not isinstance(value, bool):
            value = describe(value)
        elif isinstance(value, tuple):
            value = np.asarray(value, dtype=float)
        out[f.name] = "auto" if value is None else value
    return out
