"""Several transmit focal zones stitched into one beam, as a scanner's multi-zone focusing."""

from __future__ import annotations

import dataclasses

import numpy as np


def zone_boundaries_mm(foci_mm) -> np.ndarray:
    """Depths where one focal zone hands over to the next: the midpoints between foci, mm."""
    f = np.asarray(foci_mm, dtype=float)
    return 0.5 * (f[1:] + f[:-1])


def zone_index(depth_mm, foci_mm) -> np.ndarray:
    """The focal zone (index into ``foci_mm``) that images each depth."""
    return np.searchsorted(zone_boundaries_mm(foci_mm), np.asarray(depth_mm, dtype=float),
                           side="right")


def stitch_focal_zones(beams):
    """One beam from several focal zones, stitched at the midpoints between their foci.

    As a scanner's multi-zone focusing: each scan line is transmitted once per zone
    (focus ``F_i``, aperture ``F_i / F#_tx``) and the echoes of the depths between the
    midpoints ``(F_{i-1} + F_i) / 2`` and ``(F_i + F_{i+1}) / 2`` are taken from zone
    ``i``. The lateral and axial widths and chirps at a depth are that zone's; the amplitude is
    that zone's scaled to be continuous at every boundary (scanners equalise the zones'
    gains; without it a deeper zone's wider aperture would step the brightness), then
    normalised to 1 at its maximum. Elevation does not depend on the transmit focus.

    Parameters
    ----------
    beams : list of imaging.beam.Beam
        Single-focus beams on the same depth table, foci increasing.

    Returns
    -------
    imaging.beam.Beam
        ``transmit_focus_mm`` the tuple of foci.
    """
    foci = [b.transmit_focus_mm for b in beams]
    z = beams[0].depth_mm
    zone = zone_index(z, foci)
    amplitude = np.empty_like(z)
    sigma = np.empty_like(z)
    chirp = np.empty_like(z)
    axial = None if beams[0].sigma_axial_table_mm is None else np.empty_like(z)
    axial_chirp = None if axial is None else np.empty_like(z)
    scale = 1.0
    for i, b in enumerate(beams):
        if i:  # continuous at the boundary with the zone above
            boundary = zone_boundaries_mm(foci)[i - 1]
            scale *= (np.interp(boundary, z, beams[i - 1].amplitude)
                      / np.interp(boundary, z, b.amplitude))
        rows = zone == i
        amplitude[rows] = scale * b.amplitude[rows]
        sigma[rows] = b.sigma_lateral_mm[rows]
        chirp[rows] = 0.0 if b.chirp_rad_mm2 is None else b.chirp_rad_mm2[rows]
        if axial is not None:
            axial[rows] = b.sigma_axial_table_mm[rows]
            axial_chirp[rows] = b.axial_chirp_rad_mm2[rows]
    amplitude /= amplitude.max()
    for t in (amplitude, sigma, chirp, axial, axial_chirp):
        if t is not None:
            t.setflags(write=False)
    return dataclasses.replace(
        beams[0], sigma_lateral_mm=sigma, amplitude=amplitude, chirp_rad_mm2=chirp,
        transmit_focus_mm=tuple(foci), sigma_axial_table_mm=axial,
        axial_chirp_rad_mm2=axial_chirp,
        sigma_axial_mm=beams[0].sigma_axial_mm if axial is None else float(axial.min()))
