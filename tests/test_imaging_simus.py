"""Issue 14: the SIMUS backend (pymust) against the convolution model, small cases.

SIMUS costs about 0.35 ms per scatterer per transmit: these cases use a few point
targets (well under a second each). Expected values: the targets' true positions,
and the widths measured by benchmarks/bench_simus.py (docs/bench-simus.md).
"""

from __future__ import annotations

import dataclasses
import io

import h5py
import numpy as np
import pytest

import imaging
from imaging import metrics
from phantoms.probes import settings_for_probe

pytest.importorskip("pymust")

from imaging.simus import simulate_simus  # noqa: E402

# lines 0.1 mm apart (<= half the 0.32 mm narrowest lateral FWHM: no undersampling
# warning), 3 RF columns per line (0.033 mm lateral RF step for the width measurements)
L11 = settings_for_probe("L11-5v", transmit_focus_mm=15.0, model="simus", line_pitch_mm=0.1,
                         columns_per_line=3)
DEPTHS = (5.0, 15.0, 25.0)


@pytest.fixture(scope="module")
def points():
    pos = np.array([[0.0, 0.0, z] for z in DEPTHS])
    stream = io.StringIO()
    image = simulate_simus(pos, np.ones(len(DEPTHS)), width_mm=2.0, depth_mm=27.0,
                           settings=L11, stream=stream)
    return image, stream.getvalue()


def peak(image, z):
    rows = np.flatnonzero(abs(image.rf_depth_mm - z) < 1.0)
    sub = image.envelope[rows]
    i, j = np.unravel_index(np.argmax(sub), sub.shape)
    return rows[0] + i, j


def test_simus_points_where_they_are(points):
    image, log = points
    dz, dx = image.rf_spacing_mm
    for z in DEPTHS:
        i, j = peak(image, z)
        # the beamformed peak at the target: within one RF sample laterally; in depth within
        # 0.5 % (pymust's RF comes out up to 0.4 % late at depth, measured: 25.09 mm for 25)
        assert abs(image.rf_lateral_mm[j]) <= dx + 1e-9
        assert image.rf_depth_mm[i] == pytest.approx(z, rel=0.005, abs=dz)
    # one progress line per focused scan line (2 mm zone, 0.1 mm pitch: 20 lines) + header
    assert log.count("simus: transmit") == 20
    assert image.bmode_db.shape == (L11.pixels_axial, L11.pixels_lateral)
    # display pixels sample the RF-grid envelope whose maximum is 0 dB
    assert -3.0 < image.bmode_db.max() <= 0.0


def test_simus_frame_records_model_and_probe(points, tmp_path):
    image, _ = points
    path = imaging.save_hdf5(image, tmp_path / "frame.h5")
    with h5py.File(path) as f:
        assert f.attrs["imaging_model"] == "simus"
        assert f.attrs["probe"] == "L11-5v"
        assert f.attrs["transmit_focus_mm"] == pytest.approx(15.0)
        assert f["psf/fwhm_lateral_mm"].shape == f["psf/depth_mm"].shape


def test_simus_point_widths_near_the_convolution_model(points):
    image, _ = points
    conv = imaging.simulate_bmode(np.array([[0.0, 0.0, z] for z in DEPTHS]), np.ones(3),
                                  width_mm=2.0, depth_mm=27.0, settings=L11)
    dz, dx = image.rf_spacing_mm
    for z in DEPTHS:
        i, j = peak(image, z)
        lateral = metrics.fwhm(image.envelope[i], dx)
        axial = metrics.fwhm(image.envelope[i - 40:i + 40, j], dz)
        ci, cj = peak(conv, z)
        c_dz, c_dx = conv.rf_spacing_mm
        c_lateral = metrics.fwhm(conv.envelope[ci], c_dx)
        c_axial = metrics.fwhm(conv.envelope[ci - 40:ci + 40, cj], c_dz)
        # issue 14's target: within 15 % (docs/bench-simus.md has the full table)
        assert lateral == pytest.approx(c_lateral, rel=0.15), z
        assert axial == pytest.approx(c_axial, rel=0.15), z


def test_compounded_plane_waves_match_the_beam_model():
    # 3 plane waves at -10, 0, 10 degrees: the model's synthetic transmit aperture
    # 2 z tan(10 deg) gives 0.356 mm (imaging/beam.py); SIMUS (3-D, lens on) measured
    # 0.35-0.40 mm. Point amplitude vs depth (relative to 25 mm): SIMUS -14.4 / +3.1 dB
    # at 5 / 15 mm; the model -16.2 / +3.1 dB with the Fresnel elevation factor
    # (beam.elevation_field; -10.2 / +3.6 dB with the Gaussian elevation beam before it):
    # held within 2.5 dB
    settings = settings_for_probe("L11-5v", model="simus", transmits=3)
    pos = np.array([[0.0, 0.0, z] for z in DEPTHS])
    image = simulate_simus(pos, np.ones(3), width_mm=2.0, depth_mm=27.0, settings=settings,
                           stream=io.StringIO())
    conv = imaging.simulate_bmode(pos, np.ones(3), width_mm=2.0, depth_mm=27.0,
                                  settings=settings)
    dz, dx = image.rf_spacing_mm
    amps = []
    for z in DEPTHS:
        i, j = peak(image, z)
        ci, cj = peak(conv, z)
        lateral = metrics.fwhm(image.envelope[i], dx)
        c_lateral = metrics.fwhm(conv.envelope[ci], conv.rf_spacing_mm[1])
        assert lateral == pytest.approx(c_lateral, rel=0.15), z
        amps.append((image.envelope[i, j], conv.envelope[ci, cj]))
    amps = np.array(amps)
    db = 20 * np.log10(amps / amps[-1])  # relative to 25 mm, each model
    np.testing.assert_allclose(db[:, 1], db[:, 0], atol=2.5)


# ------------------------------------------------------------ issue 30: gain, 3-D, scan


def point_peak(positions, settings=L11, depth=26.0, width=1.0):
    """Envelope maximum within 1 mm of the first point's depth (SIMUS)."""
    image = simulate_simus(np.asarray(positions, dtype=float), np.ones(len(positions)),
                           width_mm=width, depth_mm=depth, settings=settings,
                           stream=io.StringIO())
    rows = np.abs(image.rf_depth_mm - positions[0][2]) < 1.0
    return float(image.envelope[rows].max())


def test_simus_gain_is_the_same_for_any_scatterer_set():
    # the point at 10 mm alone, and with a second point 14 mm deeper and 1 mm aside
    # (pymust's own frequency step would change with the farther point: its echo at
    # 10 mm then comes out 0.56 x, measured): with the fixed frequency grid the same
    # within 0.1 % (the second point's side lobes at 10 mm are below -80 dB)
    alone = point_peak([[0.0, 0.0, 10.0]])
    with_far = point_peak([[0.0, 0.0, 10.0], [1.0, 0.0, 24.0]])
    assert with_far == pytest.approx(alone, rel=1e-3)


def test_simus_runs_3d_whatever_the_elevation():
    # every |y| < 1 nm would make pymust drop the element height and the lens (2-D, another
    # gain); forced 3-D, a point at y = 0 gives the echo of a point 10 um off the plane
    # within 0.1 % (the elevation factor at 10 um is 1 - 3e-4: beam.elevation_field)
    on_plane = point_peak([[0.0, 0.0, 10.0]])
    off_plane = point_peak([[0.0, 0.01, 10.0]])
    assert on_plane == pytest.approx(off_plane, rel=1e-3)


def test_simus_warns_when_lines_undersample_the_beam():
    from imaging.simus import UndersampledScanWarning

    coarse = dataclasses.replace(L11, line_pitch_mm=0.3, columns_per_line=1)
    with pytest.warns(UndersampledScanWarning, match=r"line pitch 0\.3 mm is more than half"):
        point_peak([[0.0, 0.0, 10.0]], coarse, depth=12.0)


def test_simus_focal_zones_match_a_single_focus_at_each_zone():
    # foci 8 and 18 mm (zones stitched at 13 mm, each zone's rows from its own transmits):
    # a point at each focus has the lateral width of a single-focus scan focused there,
    # within 10 % (the target; the rows come from the same transmit, so equal
    # up to the frequency grid)
    def lateral(settings):
        image = simulate_simus(np.array([[0.0, 0.0, 8.0], [0.0, 0.0, 18.0]]), np.ones(2),
                               width_mm=1.2, depth_mm=20.0, settings=settings,
                               stream=io.StringIO())
        out = []
        for z in (8.0, 18.0):
            i, _ = peak(image, z)
            out.append(metrics.fwhm(image.envelope[i], image.rf_spacing_mm[1]))
        return out

    scan = dict(model="simus", line_pitch_mm=0.1, columns_per_line=2)
    zones = lateral(settings_for_probe("L11-5v", transmit_focus_mm=(8.0, 18.0), **scan))
    near = lateral(settings_for_probe("L11-5v", transmit_focus_mm=8.0, **scan))
    far = lateral(settings_for_probe("L11-5v", transmit_focus_mm=18.0, **scan))
    assert zones[0] == pytest.approx(near[0], rel=0.10)
    assert zones[1] == pytest.approx(far[1], rel=0.10)
    assert far[0] > 1.1 * zones[0]  # the far focus alone is wider at 8 mm
