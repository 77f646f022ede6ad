"""Linear-array probe definitions by name (scene key ``Imaging.Probe``).

The definitions are MUST's (Garcia, ``getparam``; Python port ``pymust``,
LGPL-3.0), which takes them from Verasonics' transducer data. :data:`PROBES`
is a copy of ``pymust.getparam``'s numbers, so that reading a scene neither needs
pymust nor pays its 0.8 s import; ``tests/test_probes.py`` checks the copy
against ``pymust.getparam`` (``lookup_probe(..., use_pymust=True)`` reads pymust).
Only linear (flat) arrays with a known element height and elevation focus are
accepted: the imaging model has no convex geometry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from phantoms.errors import SceneError


@dataclass(frozen=True)
class Probe:
    """A linear array, in the scene's units.

    Attributes
    ----------
    name : str
        Canonical name, e.g. ``"L11-5v"``.
    centre_frequency_mhz : float
        Centre frequency f0, MHz.
    bandwidth : float
        Pulse-echo -6 dB fractional bandwidth (0.77 for 77 %).
    elements : int
        Number of elements.
    pitch_mm, element_width_mm : float
        Element pitch and width, mm (kerf = pitch - width).
    element_height_mm : float
        Element height (elevation aperture), mm.
    elevation_focus_mm : float
        Focal depth of the elevation lens, mm.
    """

    name: str
    centre_frequency_mhz: float
    bandwidth: float
    elements: int
    pitch_mm: float
    element_width_mm: float
    element_height_mm: float
    elevation_focus_mm: float


#: MUST ``getparam`` values (pymust 0.1.8/0.1.9, getparam.py) of the linear arrays
#: with an element height and an elevation focus.
PROBES: dict[str, Probe] = {
    "L11-5v": Probe("L11-5v", 7.6, 0.77, 128, 0.300, 0.270, 5.0, 18.0),
    "L12-3v": Probe("L12-3v", 7.54, 0.93, 192, 0.200, 0.170, 5.0, 20.0),
    "P4-2v": Probe("P4-2v", 2.72, 0.74, 64, 0.300, 0.250, 14.0, 60.0),
}

_NOT_LINEAR = {"C5-2v": "a convex array"}


def known_probes() -> str:
    """The accepted names, comma separated, for messages."""
    return ", ".join(f'"{n}"' for n in PROBES)


def _from_pymust(name: str) -> Probe | None:
    try:
        import pymust
    except ImportError:
        return None
    p = pymust.getparam(name)
    if not math.isinf(float(p.get("radius", math.inf))):
        return None
    return Probe(
        name=name,
        centre_frequency_mhz=float(p.fc) / 1e6,
        bandwidth=float(p.bandwidth) / 100.0,
        elements=int(p.Nelements),
        pitch_mm=float(p.pitch) * 1e3,
        element_width_mm=float(p.width) * 1e3,
        element_height_mm=float(p.height) * 1e3,
        elevation_focus_mm=float(p.focus) * 1e3,
    )


def lookup_probe(name, field: str = "Imaging.Probe", *, use_pymust: bool = False) -> Probe:
    """The probe called ``name`` (case-insensitive).

    Parameters
    ----------
    name : str
        A MUST probe name, e.g. ``"L11-5v"``.
    field : str
        Scene key named in the error message.
    use_pymust : bool
        Read the numbers from ``pymust.getparam`` (when it is installed)
        instead of :data:`PROBES`.

    Returns
    -------
    Probe

    Raises
    ------
    phantoms.SceneError
        An unknown name or a convex array, listing the known probes.
    """
    if not isinstance(name, str):
        raise SceneError(f"must be a probe name ({known_probes()}), got {name!r}", field=field)
    canonical = {n.lower(): n for n in (*PROBES, *_NOT_LINEAR)}.get(name.strip().lower())
    if canonical in _NOT_LINEAR:
        raise SceneError(
            f'"{name}" is {_NOT_LINEAR[canonical]}; only linear arrays are modelled: '
            f"use one of {known_probes()}", field=field)
    if canonical is None:
        raise SceneError(f'unknown probe "{name}"; known probes: {known_probes()}', field=field)
    probe = _from_pymust(canonical) if use_pymust else None
    return probe or PROBES[canonical]


#: Imaging models (``Imaging.Model``).
MODELS = ("convolution", "simus")

#: Largest transmit focal depth accepted, mm.
MAX_TRANSMIT_FOCUS_MM = 200.0


#: Largest |TGC slope| accepted, dB/cm; largest |gain| of a TGC point, dB.
MAX_TGC_SLOPE_DB_CM = 40.0
MAX_TGC_GAIN_DB = 120.0

#: Most transmit focal zones accepted.
MAX_FOCAL_ZONES = 8

_TGC_FORMS = ('true, false, "auto", a slope in dB/cm (a number) or a list of '
              "[depth mm, gain dB] points")


def _real(value) -> bool:
    import numbers

    return (isinstance(value, numbers.Real) and not isinstance(value, bool)
            and math.isfinite(value))


def check_tgc(value):
    """The canonical form of an ``Imaging.TGC`` value, or ``ValueError`` saying what is wrong.

    Parameters
    ----------
    value : bool, number, str or sequence of (depth_mm, gain_db) pairs
        As read from JSON (or given in :class:`phantoms.ImagingSettings`).

    Returns
    -------
    bool, float, str or tuple of (float, float)
        ``True``/``False``; a float slope (dB/cm); ``"auto"``; a tuple of
        ``(depth_mm, gain_db)`` pairs with strictly increasing depths >= 0.

    Raises
    ------
    ValueError
        A one-line message (without the field name).
    """
    import numpy as np

    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, str):
        if value == "auto":
            return value
        raise ValueError(f"must be {_TGC_FORMS}, got {value!r}")
    if _real(value):
        if abs(value) > MAX_TGC_SLOPE_DB_CM:
            raise ValueError(f"a slope of {value:g} dB/cm is outside +-{MAX_TGC_SLOPE_DB_CM:g} "
                             "dB/cm (soft tissue at 7.5 MHz loses about 7.5 dB/cm two-way)")
        return float(value)
    if isinstance(value, list | tuple) and value:
        points = []
        for i, point in enumerate(value):
            if not (isinstance(point, list | tuple) and len(point) == 2
                    and all(_real(v) for v in point)):
                raise ValueError(f"point {i} must be [depth mm, gain dB] (two numbers), "
                                 f"got {point!r}")
            depth, gain = float(point[0]), float(point[1])
            if depth < 0:
                raise ValueError(f"point {i}: depth must be >= 0 mm, got {depth:g}")
            if abs(gain) > MAX_TGC_GAIN_DB:
                raise ValueError(f"point {i}: gain {gain:g} dB is outside "
                                 f"+-{MAX_TGC_GAIN_DB:g} dB")
            if points and depth <= points[-1][0]:
                raise ValueError(f"point {i}: depths must increase, got {depth:g} mm after "
                                 f"{points[-1][0]:g} mm")
            points.append((depth, gain))
        return tuple(points)
    raise ValueError(f"must be {_TGC_FORMS}, got {value!r}")


def check_focal_zones(value):
    """The canonical form of an ``Imaging.TransmitFocus`` value, or ``ValueError``.

    Parameters
    ----------
    value : None, number, or sequence of numbers (mm)

    Returns
    -------
    None, float, or tuple of float
        One focus as a float (a one-element list too); several as a tuple of
        strictly increasing depths, each in (0, :data:`MAX_TRANSMIT_FOCUS_MM`] mm.

    Raises
    ------
    ValueError
        A one-line message (without the field name).
    """
    if value is None:
        return None
    single = _real(value)
    foci = [value] if single else value
    if not isinstance(foci, list | tuple) or not foci:
        raise ValueError("must be a depth in mm or a list of increasing depths (focal zones), "
                         f"got {value!r}; leave it out for a focus at mid-zone")
    if len(foci) > MAX_FOCAL_ZONES:
        raise ValueError(f"at most {MAX_FOCAL_ZONES} focal zones, got {len(foci)}")
    out = []
    for i, f in enumerate(foci):
        if not _real(f) or not 0.0 < f <= MAX_TRANSMIT_FOCUS_MM:
            which = "must" if single else f"focus {i} must"
            raise ValueError(f"{which} lie in (0, {MAX_TRANSMIT_FOCUS_MM:g}] mm, got {f!r}; "
                             "leave it out for a focus at mid-zone")
        if out and f <= out[-1]:
            raise ValueError(f"focal zones must be in increasing depth, got {f:g} mm after "
                             f"{out[-1]:g} mm")
        out.append(float(f))
    return out[0] if len(out) == 1 else tuple(out)


def focal_zones(settings) -> tuple[float, ...] | None:
    """The transmit foci of ``settings`` as a tuple (``None``: mid-zone default)."""
    f = settings.transmit_focus_mm
    if f is None:
        return None
    return tuple(f) if isinstance(f, tuple | list) else (float(f),)


def read_beam_keys(sec, settings):
    """Read the probe and beam keys of the scene's ``Imaging`` section.

    ``Probe`` fills the centre frequency and bandwidth (unless the section gives
    them) and the array geometry; ``TransmitFocus`` (mm, or a list: focal zones),
    ``FNumberTransmit``, ``FNumberReceive``, ``Model``, ``Transmits``,
    ``PlaneWaveAngle`` (degrees), and SIMUS's scan ``LinePitch`` (mm) and
    ``ColumnsPerLine``.

    Parameters
    ----------
    sec : phantoms.reader.Section
        The ``Imaging`` section (its keys are marked as read).
    settings : phantoms.ImagingSettings
        The settings read so far from the same section.

    Returns
    -------
    phantoms.ImagingSettings

    Raises
    ------
    phantoms.SceneError
        Unknown probe, a focus outside (0, 200] mm or foci not increasing, F-number <= 0,
        a bad model or transmit count, a line pitch <= 0 or columns per line < 1,
        ``"simus"`` without pymust installed.
    """
    import dataclasses
    import importlib.util

    d = settings
    name = sec.raw("Probe", required=False)
    changes = {}
    if name is not None:
        try:
            probe = lookup_probe(name, sec.field("Probe"))
        except SceneError as exc:
            raise sec.error("Probe", str(exc).split(": ", 1)[1]) from None
        if not (sec.has("CentreFrequency") or sec.has("CenterFrequency")):
            changes["centre_frequency_mhz"] = probe.centre_frequency_mhz
        if not sec.has("Bandwidth"):
            changes["bandwidth"] = probe.bandwidth
        fixed = [k for k in ("LateralFWHM", "ElevationFWHM", "FNumberLateral",
                             "FNumberElevation") if sec.has(k)]
        if fixed:
            raise sec.error(fixed[0], "a fixed beam width conflicts with Imaging.Probe (the "
                            "array sets the widths at every depth); remove one of the two")
        changes.update(
            probe=probe.name, elements=probe.elements, pitch_mm=probe.pitch_mm,
            element_width_mm=probe.element_width_mm,
            element_height_mm=probe.element_height_mm,
            elevation_focus_mm=probe.elevation_focus_mm,
        )
    try:
        focus = check_focal_zones(sec.raw("TransmitFocus", required=False))
    except ValueError as exc:
        raise sec.error("TransmitFocus", str(exc)) from None
    pitch = sec.number("LinePitch", d.line_pitch_mm, unit="mm", positive=True)
    columns = sec.number("ColumnsPerLine", d.columns_per_line, integer=True, minimum=1)
    fnt = sec.number("FNumberTransmit", d.f_number_transmit, positive=True)
    fnr = sec.number("FNumberReceive", d.f_number_receive, positive=True)
    model = sec.choice("Model", MODELS, d.model)
    transmits = sec.raw("Transmits", required=False)
    if transmits is None:
        transmits = d.transmits
    elif transmits != "focused" and (
        isinstance(transmits, bool) or not isinstance(transmits, int | float)
        or transmits != int(transmits) or not 1 <= transmits <= 64
    ):
        raise sec.error("Transmits", f'must be "focused" or a number of plane waves 1-64, '
                        f"got {transmits!r}")
    elif transmits != "focused":
        transmits = int(transmits)
    angle = sec.number("PlaneWaveAngle", d.plane_wave_angle_deg, unit="degrees", minimum=0.0)
    if angle >= 45:
        raise sec.error("PlaneWaveAngle", f"must be < 45 degrees, got {angle:g}")
    if model == "simus":
        if (changes.get("probe") or d.probe) is None:
            raise sec.error("Model", '"simus" needs an array: set Imaging.Probe '
                            f"(one of {known_probes()})")
        if importlib.util.find_spec("pymust") is None:
            raise sec.error("Model", '"simus" needs pymust, which is not installed: '
                            "pip install '.[simus]' (or make setup), or use \"convolution\"")
    changes.update(transmit_focus_mm=focus, f_number_transmit=fnt, f_number_receive=fnr,
                   model=model, transmits=transmits, plane_wave_angle_deg=angle,
                   line_pitch_mm=pitch, columns_per_line=columns)
    return dataclasses.replace(d, **changes)


def check_zone_fits(settings, zone_width_mm: float, source: str | None = None) -> None:
    """For the SIMUS model: the zone must not be wider than the probe's aperture.

    Parameters
    ----------
    settings : phantoms.ImagingSettings
    zone_width_mm : float
        Lateral width of the acquisition zone, mm.
    source : str, optional
        Scene file, for the message.

    Raises
    ------
    phantoms.SceneError
        A zone wider than ``elements x pitch`` with ``Model`` ``"simus"``.
    """
    if settings.model != "simus" or settings.elements is None:
        return
    aperture = settings.elements * settings.pitch_mm
    if zone_width_mm > aperture + 1e-9:
        raise SceneError(
            f"the zone is {zone_width_mm:g} mm wide, wider than the {settings.probe} aperture "
            f"({settings.elements} x {settings.pitch_mm:g} mm = {aperture:g} mm) that "
            '"simus" images; narrow AcquisitionZone.Dimension or use "convolution"',
            field="AcquisitionZone", source=source)


def settings_for_probe(name: str, settings=None, **changes):
    """``ImagingSettings`` for the probe ``name`` (what ``"Imaging": {"Probe": name}`` reads).

    Parameters
    ----------
    name : str
        A probe name (:data:`PROBES`).
    settings : phantoms.ImagingSettings, optional
        Base settings (default: ``ImagingSettings()``).
    **changes
        Further fields to replace, e.g. ``transmit_focus_mm=15.0``.

    Returns
    -------
    phantoms.ImagingSettings
    """
    import dataclasses

    from phantoms.scene import ImagingSettings

    probe = lookup_probe(name)
    base = ImagingSettings() if settings is None else settings
    return dataclasses.replace(
        base, centre_frequency_mhz=probe.centre_frequency_mhz, bandwidth=probe.bandwidth,
        probe=probe.name, elements=probe.elements, pitch_mm=probe.pitch_mm,
        element_width_mm=probe.element_width_mm, element_height_mm=probe.element_height_mm,
        elevation_focus_mm=probe.elevation_focus_mm, **changes)
