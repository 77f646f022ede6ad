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
    """Homogeneous speckle in a 12 x 26 mm zone, L11-5v: 200k scatterers (about 10 per
    resolution cell), elevation +-2.5 mm (the 5 mm element height)."""
    rng = np.random.default_rng(1)
    n = 200_000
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
    # bright focus at 15 mm); auto-TGC (per-depth normalisation of the mean envelope)
    # flattens it to within 1 dB (the target), 1 mm bins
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
