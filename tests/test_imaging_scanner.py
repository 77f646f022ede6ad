"""Issue 30: what a scanner shows -- time-gain compensation, focal zones, display gain.

Expected values: the TGC forms' definitions (imaging/tgc.py docstring: a gain in dB
against depth, exact by construction), the flatness a scanner's auto-gain aims at
(the issue: within 1 dB in 1 mm bins), and single-focus beams of imaging/beam.py
(focal zones: each zone's lateral width within 10 % of a single focus placed there).
"""

from __future__ import annotations

import copy
import dataclasses
import json

import h5py
import numpy as np
import pytest

import imaging
from imaging import tgc as tgc_mod
from phantoms import SceneError, parse_scene
from phantoms.probes import settings_for_probe
from phantoms.scene import ImagingSettings

from .conftest import EXAMPLES

WIDTH_MM, DEPTH_MM = 12.0, 26.0


def scene_with(imaging_section):
    data = copy.deepcopy(json.loads((EXAMPLES / "thesis_homogeneous.json").read_text()))
    data["Imaging"] = imaging_section
    return parse_scene(data, source="s.json")


@pytest.fixture(scope="module")
def speckle():
    """Homogeneous speckle in a 12 x 26 mm zone, L11-5v: 500k scatterers (about 16 per
    resolution cell at the focus: fully developed), elevation +-2.5 mm (the 5 mm element
    height)."""
    rng = np.random.default_rng(1)
    n = 500_000
    positions = np.column_stack([rng.uniform(-WIDTH_MM / 2 - 1, WIDTH_MM / 2 + 1, n),
                                 rng.uniform(-2.5, 2.5, n), rng.uniform(0.0, DEPTH_MM + 0.5, n)])
    return positions, rng.standard_normal(n)


def band_profile_db(image, lo=1, hi=25):
    """Mean envelope in 1 mm depth bins ``[lo, hi)`` mm, dB."""
    z = image.rf_depth_mm
    return np.array([20 * np.log10(image.envelope[(z >= a) & (z < a + 1)].mean())
                     for a in range(lo, hi)])


# ---------------------------------------------------------------- TGC


def test_auto_tgc_flat_within_1_db(speckle):
    # without TGC the L11-5v depth profile spans > 20 dB over 1-25 mm (dark near field,
    # bright focus at 15 mm); auto-TGC (per-depth normalisation of the envelope's lateral
    # median) flattens it to within 1 dB (the target), 1 mm bins (seeds 1-3
    # measured 0.71-0.95 dB: the bins' own speckle noise, about 0.2 dB each)
    positions, amplitudes = speckle
    base = settings_for_probe("L11-5v", transmit_focus_mm=15.0)
    plain = imaging.simulate_bmode(positions, amplitudes, width_mm=WIDTH_MM, depth_mm=DEPTH_MM,
                                   settings=base)
    auto = imaging.simulate_bmode(positions, amplitudes, width_mm=WIDTH_MM, depth_mm=DEPTH_MM,
                                  settings=dataclasses.replace(base, tgc="auto"))
    assert np.ptp(band_profile_db(plain)) > 20.0
    assert np.ptp(band_profile_db(auto)) < 1.0
    assert plain.tgc_gain_db is None
    assert auto.tgc_gain_db.shape == auto.rf_depth_mm.shape
    assert auto.tgc_gain_db.min() >= 0.0  # raised to the brightest depth


def test_auto_tgc_keeps_the_tissue_beside_an_inclusion(speckle):
    # a 10 dB brighter inclusion over a third of the width (|x| < 2 mm, 8-12 mm deep):
    # the gain follows the typical (median) tissue level, so the tissue beside the
    # inclusion stays within 3 dB of the tissue above it; the lateral mean would pull it
    # down by about the inclusion's share of the row mean (here 4.8 dB; beside the
    # echogenic cube of examples/thesis_homogeneous.json 11.8 dB, the median 3.9 dB)
    positions, amplitudes = speckle
    inside = (np.abs(positions[:, 0]) < 2.0) & (positions[:, 2] > 8.0) & (positions[:, 2] < 12.0)
    image = imaging.simulate_bmode(
        positions, np.where(inside, 10 ** 0.5, 1.0) * amplitudes, width_mm=WIDTH_MM,
        depth_mm=DEPTH_MM, settings=settings_for_probe("L11-5v", transmit_focus_mm=15.0,
                                                       tgc="auto"))
    z, x = image.rf_depth_mm, image.rf_lateral_mm
    side = np.abs(x) > 3.0

    def level_db(lo, hi):
        return 20 * np.log10(image.envelope[(z > lo) & (z < hi)][:, side].mean())

    assert abs(level_db(8.5, 11.5) - level_db(4.0, 6.0)) < 3.0


@pytest.mark.parametrize("form", [2.5, ((0.0, 20.0), (10.0, 0.0), (20.0, 6.0))])
def test_slope_and_points_gain_is_the_definition(speckle, form):
    # the envelope with TGC is the envelope without it times 10^(gain/20) at each depth,
    # gain = slope z / 10 (dB/cm) or the points interpolated linearly, constant beyond
    positions, amplitudes = speckle
    base = ImagingSettings()
    kw = dict(width_mm=WIDTH_MM, depth_mm=DEPTH_MM)
    plain = imaging.simulate_bmode(positions[:20000], amplitudes[:20000], settings=base, **kw)
    gained = imaging.simulate_bmode(positions[:20000], amplitudes[:20000],
                                    settings=dataclasses.replace(base, tgc=form), **kw)
    z = plain.rf_depth_mm
    if isinstance(form, float):
        expected = form * z / 10.0
    else:
        expected = np.interp(z, [0, 10, 20], [20, 0, 6])
        assert expected[-1] == 6.0 and z[-1] == DEPTH_MM  # constant beyond the last point
    np.testing.assert_allclose(gained.tgc_gain_db, expected, atol=1e-12)
    np.testing.assert_allclose(gained.envelope, plain.envelope * 10 ** (expected / 20)[:, None],
                               rtol=1e-10, atol=1e-12 * plain.envelope.max())


def test_tgc_recorded_in_frame_attributes(tmp_path, speckle):
    positions, amplitudes = speckle
    image = imaging.simulate_bmode(positions[:5000], amplitudes[:5000], width_mm=WIDTH_MM,
                                   depth_mm=DEPTH_MM,
                                   settings=ImagingSettings(tgc=((0, 10), (20, 0))))
    attrs, datasets = imaging.provenance(image)
    assert attrs["tgc"] == "[[0.0, 10.0], [20.0, 0.0]]"
    np.testing.assert_array_equal(datasets["tgc/gain_db"], image.tgc_gain_db)
    path = imaging.save_hdf5(image, tmp_path / "f.h5")
    with h5py.File(path) as f:
        assert f.attrs["tgc"] == "[[0.0, 10.0], [20.0, 0.0]]"
        assert f["tgc/gain_db"].shape == image.rf_depth_mm.shape
    plain = imaging.simulate_bmode(positions[:5000], amplitudes[:5000], width_mm=WIDTH_MM,
                                   depth_mm=DEPTH_MM)
    assert imaging.provenance(plain)[0]["tgc"] == "false"
    assert "tgc/gain_db" not in imaging.provenance(plain)[1]


@pytest.mark.parametrize("value, expected", [
    (True, True), (False, False), ("auto", "auto"), (3, 3.0), (-1.5, -1.5),
    ([[0, 20], [10, 0]], ((0.0, 20.0), (10.0, 0.0))), ([[5, 3]], ((5.0, 3.0),)),
])
def test_scene_reads_every_tgc_form(value, expected):
    tgc = scene_with({"TGC": value}).imaging.tgc
    assert tgc == expected and type(tgc) is type(expected)


@pytest.mark.parametrize("value, pattern", [
    ("yes", r'must be true, false, "auto", a slope in dB/cm'),
    ("Auto", r'must be true, false, "auto"'),
    ([], r'must be true, false, "auto"'),
    (50, r"a slope of 50 dB/cm is outside \+-40"),
    ([[0, 1, 2]], r"point 0 must be \[depth mm, gain dB\]"),
    ([[0, "a"]], r"point 0 must be \[depth mm, gain dB\]"),
    ([[-1, 0]], r"point 0: depth must be >= 0 mm"),
    ([[5, 0], [5, 3]], r"point 1: depths must increase"),
    ([[0, 200]], r"point 0: gain 200 dB is outside"),
])
def test_bad_tgc_one_line_naming_the_field(value, pattern):
    with pytest.raises(SceneError, match=r"Imaging\.TGC: " + pattern) as info:
        scene_with({"TGC": value})
    assert "\n" not in str(info.value)
    # the same check for settings given in Python
    with pytest.raises(SceneError, match=pattern) as info:
        imaging.psf_from_settings(ImagingSettings(tgc=value))
    assert info.value.field == "Imaging.TGC"


def test_describe_forms():
    assert [tgc_mod.describe(v) for v in (False, True, "auto", 2.0)] == [
        "false", "true", "auto", "2 dB/cm"]


# ---------------------------------------------------------------- display gain and range


def test_remap_gain_and_dynamic_range(speckle):
    positions, amplitudes = speckle
    image = imaging.simulate_bmode(positions[:20000], amplitudes[:20000], width_mm=WIDTH_MM,
                                   depth_mm=DEPTH_MM)
    # gain 0 and the scene's range: exactly the frame's B-mode
    np.testing.assert_array_equal(image.bmode(), image.bmode_db)
    # +6 dB: every pixel brighter by 6 dB, clipped to [-DR, 0]; DR 30 dB: floor at -30
    db = 20 * np.log10(np.maximum(image.display_envelope, 1e-300) / image.envelope.max())
    np.testing.assert_allclose(image.bmode(6.0), np.clip(db + 6.0, -50, 0), atol=1e-9)
    np.testing.assert_allclose(image.bmode(-3.0, 30.0), np.clip(db - 3.0, -30, 0), atol=1e-9)
    with pytest.raises(ValueError, match="dynamic_range_db must be > 0"):
        image.bmode(0.0, 0.0)


# ---------------------------------------------------------------- focal zones


def point_fwhm_mm(settings, depth_mm):
    """Lateral FWHM of a point target at ``depth_mm`` (convolution model, L11-5v), mm."""
    image = imaging.simulate_bmode([[0.0, 0.0, depth_mm]], [1.0], width_mm=6.0,
                                   depth_mm=DEPTH_MM, settings=settings)
    iz, _ = np.unravel_index(np.argmax(image.envelope), image.envelope.shape)
    return imaging.metrics.fwhm(image.envelope[iz], image.rf_spacing_mm[1])


def test_focal_zones_match_a_single_focus_at_each_zone():
    # two zones, foci 8 and 18 mm (stitched at 13 mm): at each focus the lateral width
    # within 10 % of a single focus placed there (the target); a single focus at
    # 18 mm is > 15 % wider at 8 mm (what the zones buy)
    zones = settings_for_probe("L11-5v", transmit_focus_mm=(8.0, 18.0))
    for focus in (8.0, 18.0):
        single = point_fwhm_mm(settings_for_probe("L11-5v", transmit_focus_mm=focus), focus)
        assert point_fwhm_mm(zones, focus) == pytest.approx(single, rel=0.10)
    far_focus = point_fwhm_mm(settings_for_probe("L11-5v", transmit_focus_mm=18.0), 8.0)
    assert far_focus > 1.15 * point_fwhm_mm(zones, 8.0)


def test_focal_zone_beam_is_stitched_at_the_midpoints():
    zones = imaging.psf_from_settings(settings_for_probe("L11-5v", transmit_focus_mm=(8.0, 18.0)),
                                      DEPTH_MM).beam
    near = imaging.psf_from_settings(settings_for_probe("L11-5v", transmit_focus_mm=8.0),
                                     DEPTH_MM).beam
    far = imaging.psf_from_settings(settings_for_probe("L11-5v", transmit_focus_mm=18.0),
                                    DEPTH_MM).beam
    z = zones.depth_mm
    assert zones.transmit_focus_mm == (8.0, 18.0)
    above, below = z < 12.99, z > 13.01
    np.testing.assert_array_equal(zones.sigma_lateral_mm[above], near.sigma_lateral_mm[above])
    np.testing.assert_array_equal(zones.sigma_lateral_mm[below], far.sigma_lateral_mm[below])
    # amplitude continuous at 13 mm (the zones' gains equalised), max 1
    i = int(np.argmin(np.abs(z - 13.0)))
    assert zones.amplitude[i + 1] == pytest.approx(zones.amplitude[i], rel=0.01)
    assert zones.amplitude.max() == 1.0


@pytest.mark.parametrize("value, pattern", [
    ([15, 10], r"focal zones must be in increasing depth, got 10 mm after 15 mm"),
    ([10, 250], r"focus 1 must lie in \(0, 200\] mm"),
    ([], r"must be a depth in mm or a list of increasing depths"),
    ("deep", r"must be a depth in mm or a list"),
])
def test_bad_focal_zones_one_line(value, pattern):
    with pytest.raises(SceneError, match=r"Imaging\.TransmitFocus: " + pattern) as info:
        scene_with({"Probe": "L11-5v", "TransmitFocus": value})
    assert "\n" not in str(info.value)


def test_scene_reads_focal_zones_and_scan_keys():
    s = scene_with({"Probe": "L11-5v", "TransmitFocus": [8, 18], "LinePitch": 0.1,
                    "ColumnsPerLine": 2}).imaging
    assert (s.transmit_focus_mm, s.line_pitch_mm, s.columns_per_line) == ((8.0, 18.0), 0.1, 2)
    assert scene_with({"Probe": "L11-5v", "TransmitFocus": [12]}).imaging.transmit_focus_mm == 12.0
    with pytest.raises(SceneError, match=r"Imaging\.LinePitch: must be > 0"):
        scene_with({"Probe": "L11-5v", "LinePitch": 0})
    with pytest.raises(SceneError, match=r"Imaging\.ColumnsPerLine: must be >= 1"):
        scene_with({"Probe": "L11-5v", "ColumnsPerLine": 0})
