"""Issue 14: probe definitions, the depth-dependent beam and its convolution B-mode.

Expected values: MUST's probe table (pymust.getparam), the Gaussian-beam formula
``w^2 = W^2 (1 - z/F)^2 + (lambda z / pi W)^2`` (imaging/beam.py docstring; plane
waves), the Fraunhofer array factors and the Fresnel strip integral for the focused
and elevation fields, the speckle size of a chirped Gaussian, and a direct
(unsplatted) evaluation of the same PSF sum.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math

import numpy as np
import pytest

import imaging
from imaging import beam as beam_mod
from imaging import metrics, splat
from phantoms import SceneError, parse_scene
from phantoms.probes import PROBES, lookup_probe, settings_for_probe

from .conftest import EXAMPLES

L11 = settings_for_probe("L11-5v", transmit_focus_mm=15.0)
LAMBDA = 1540.0 / 7.6e6 * 1e3


def scene_with(imaging_section):
    data = json.loads((EXAMPLES / "thesis_homogeneous.json").read_text())
    data = copy.deepcopy(data)
    data["Imaging"] = imaging_section
    return parse_scene(data, source="s.json")


# ------------------------------------------------------------ probe names and keys


@pytest.mark.parametrize("name", list(PROBES))
def test_probe_table_matches_pymust_getparam(name):
    pytest.importorskip("pymust")
    # the copy in phantoms/probes.py must equal MUST's getparam (the source)
    assert lookup_probe(name, use_pymust=True) == PROBES[name]


def test_probe_fills_frequency_bandwidth_and_array():
    s = scene_with({"Probe": "l11-5V", "TransmitFocus": 12, "FNumberReceive": 1.75}).imaging
    # getparam('L11-5v'): 7.6 MHz, 77 %, 128 x 0.3 mm, height 5 mm, lens focus 18 mm
    assert (s.probe, s.centre_frequency_mhz, s.bandwidth) == ("L11-5v", 7.6, 0.77)
    assert (s.elements, s.pitch_mm, s.element_height_mm, s.elevation_focus_mm) == (
        128, 0.3, 5.0, 18.0)
    assert (s.transmit_focus_mm, s.f_number_receive, s.model) == (12.0, 1.75, "convolution")
    # an explicit frequency wins over the probe's
    assert scene_with({"Probe": "L11-5v", "CentreFrequency": 6}).imaging.centre_frequency_mhz == 6


@pytest.mark.parametrize("section, pattern", [
    ({"Probe": "L11-5x"}, r'Imaging\.Probe: unknown probe "L11-5x"; known probes: "L11-5v"'),
    ({"Probe": "C5-2v"}, r"Imaging\.Probe: .*convex"),
    ({"Probe": "L11-5v", "TransmitFocus": 0}, r"Imaging\.TransmitFocus: must lie in \(0, 200\]"),
    ({"Probe": "L11-5v", "TransmitFocus": 201}, r"Imaging\.TransmitFocus: must lie in"),
    ({"Probe": "L11-5v", "FNumberReceive": 0}, r"Imaging\.FNumberReceive: must be > 0"),
    ({"Probe": "L11-5v", "FNumberTransmit": -1}, r"Imaging\.FNumberTransmit: must be > 0"),
    ({"Probe": "L11-5v", "LateralFWHM": 0.4}, r"Imaging\.LateralFWHM: .*conflicts"),
    ({"Model": "simus"}, r"Imaging\.Model: \"simus\" needs an array"),
    ({"Probe": "L11-5v", "Model": "Simus"}, r"Imaging\.Model: 'Simus' is not allowed"),
    ({"Probe": "L11-5v", "Transmits": 0}, r"Imaging\.Transmits: must be \"focused\""),
])
def test_bad_beam_keys_one_line(section, pattern):
    with pytest.raises(SceneError, match=pattern) as info:
        scene_with(section)
    assert "\n" not in str(info.value)


def test_simus_zone_wider_than_aperture():
    data = json.loads((EXAMPLES / "thesis_homogeneous.json").read_text())
    data["Imaging"] = {"Probe": "P4-2v", "Model": "simus"}
    data["AcquisitionZone"]["Dimension"]["Width"] = 20.0  # 20 mm > 64 x 0.3 = 19.2 mm
    pytest.importorskip("pymust")
    with pytest.raises(SceneError, match=r"20 mm wide, wider than the P4-2v aperture .*19\.2 mm"):
        parse_scene(data, source="s.json")


# ------------------------------------------------------------ beam formulas


def test_gaussian_beam_width_limits():
    # at the focus only diffraction, lambda F / (pi W); at the face the aperture, W
    w = beam_mod.gaussian_beam_width([15.0, 0.0], 2.0, 15.0, LAMBDA)
    assert w[0] == pytest.approx(LAMBDA * 15.0 / (math.pi * 2.0), rel=1e-12)
    assert w[1] == pytest.approx(2.0, rel=1e-12)


def test_kappa_matches_uniform_aperture_focal_width():
    # focal amplitude FWHM of a uniform aperture: |sinc(u)| = 1/2 at u = 0.6034,
    # so 1.2067 lambda z / D
    d, z = 7.5, 15.0
    w = beam_mod.gaussian_beam_width(z, beam_mod.KAPPA * d, z, LAMBDA)
    assert 2 * math.sqrt(math.log(2)) * w == pytest.approx(1.2067 * LAMBDA * z / d, rel=1e-4)


def test_l11_beam_depth_profile():
    psf = imaging.psf_from_settings(L11, 30.0)
    sx, sy, amp = psf.beam.at([5.0, 10.0, 15.0, 25.0])
    fw = beam_mod.FWHM_PER_SIGMA
    # the focused beam comes from the element sum (focused_lateral_field): at the transmit
    # focus about the uniform apertures' width (test_focused_field_focal_width_...: a
    # 7.5 mm transmit and a 10 mm receive aperture), 0.33 mm; away from the focus the
    # receive beam (F# 1.5: about 1.2 lambda F#_rx, widened by the element directivity
    # and, before the lens focus, by each element's elevation phase) dominates: 0.42-0.47
    # mm. SIMUS (pymust 0.1.8, docs/bench-simus.md) images these points 0.447 / 0.508 /
    # 0.315 / 0.457 mm wide at 5 / 10 / 15 / 25 mm
    assert sx[2] * fw == pytest.approx(0.332, abs=0.01)
    for s in (sx[0], sx[1], sx[3]):
        assert 0.40 < s * fw < 0.48
    # elevation (the line's elements, imaging.pulse.elevation_energy): 5 mm height, lens
    # at 18 mm; near the face the strip's shadow (one strip at the line's depth,
    # elevation_field: a 2.7 mm FWHM at 5 mm; the elements at their own distances smooth
    # its Fresnel ripple and widen it, 2.94 mm), about the two-way sinc^2 0.886 lambda z / H
    # near the lens focus (0.54 mm at 15 mm at f0; Fresnel effects make it narrowest
    # before 18 mm; the echo energy summed over the band: 0.61 mm, and SIMUS's energy
    # 0.5 mm off the axis at 15 mm is 0.031 x the axis's, the element sum's 0.030)
    assert sy[0] * fw == pytest.approx(2.7, rel=0.12)
    assert sy[2] * fw == pytest.approx(0.886 * LAMBDA * 15.0 / 5.0, rel=0.15)
    # brightest near the transmit and lens foci; 5 mm is 15-20 dB down (SIMUS point
    # targets: docs/bench-simus.md)
    assert amp[2] > 0.9 and amp[2] > 5 * amp[0] and amp[2] > 2 * amp[3]
    assert psf.fwhm_lateral_mm == pytest.approx(float(psf.beam.sigma_lateral_mm.min()) * fw)


def array_factor(x, n, pitch, z):
    """|sum_e exp(-j k x sin(theta_e))| / n: n in-phase elements seen from their focus (far field).

    ``sin(theta_e) = x_e / sqrt(x_e^2 + z^2)`` (not paraxial: 5 % less than ``x_e / z``
    at the edge of an F# 1.5 aperture).
    """
    xe = (np.arange(n) - (n - 1) / 2) * pitch
    sin_t = xe / np.hypot(xe, z)
    k = 2 * math.pi / LAMBDA
    return np.abs(np.exp(-1j * k * np.outer(x, sin_t)).sum(axis=1)) / n


def test_focused_field_focal_width_matches_array_factors():
    # at the transmit focus, narrow band and omnidirectional elements, the transmit and
    # the delay-and-sum receive are the Fraunhofer array factors of 25 and 33 elements
    # (Szabo 2004, sec. 7.2): |h| = AF_25 AF_33 (0.317 mm FWHM at 15 mm, numerically)
    z, pitch = 15.0, 0.3
    d = np.linspace(0.0, 0.6, 601)
    h = beam_mod.focused_lateral_field(
        [z], d, centre_frequency_mhz=7.6, bandwidth=0.01, speed_of_sound_m_s=1540.0,
        pitch_mm=pitch, element_width_mm=0.0, elements=128, transmit_aperture_mm=7.5,
        transmit_focus_mm=z, f_number_receive=1.5)[0]
    expected = array_factor(d, 25, pitch, z) * array_factor(d, 33, pitch, z)
    measured = beam_mod.half_max_width(h, d[1])
    assert measured == pytest.approx(beam_mod.half_max_width(expected, d[1]), rel=0.01)
    np.testing.assert_allclose(np.abs(h) / abs(h[0]), expected, atol=0.01)


def test_element_elevation_phase_widens_the_receive_beam_before_the_lens_focus():
    # each element's elevation factor at its own distance (as SIMUS): before the 18 mm
    # lens focus its phase changes across the receive aperture and widens the beam.
    # SIMUS + DAS receive beam (one transmit, pymust 0.1.8; bench_simus.py's diagnostic
    # and a 2-D run): 3-D / 2-D FWHM 1.096 at 10 mm, 0.995 at 15 mm; the model 1.047 and 0.97
    px = 0.02 * np.arange(-40, 41)

    def receive_fwhm(z, height):
        h = beam_mod.focused_lateral_field(
            [z], px, centre_frequency_mhz=7.6, bandwidth=0.77, speed_of_sound_m_s=1540.0,
            pitch_mm=0.3, element_width_mm=0.27, elements=128, transmit_aperture_mm=0.3,
            transmit_focus_mm=15.0, f_number_receive=1.5, element_height_mm=height,
            elevation_focus_mm=18.0)[0]
        return metrics.fwhm(np.abs(h), 0.02)

    assert 1.03 < receive_fwhm(10.0, 5.0) / receive_fwhm(10.0, None) < 1.10
    assert receive_fwhm(15.0, 5.0) / receive_fwhm(15.0, None) == pytest.approx(1.0, abs=0.04)


def test_elevation_field_fraunhofer_at_focus_and_fresnel_integral():
    # at the lens focus, narrow band: the strip's two-way far field sinc^2(H y / lambda z),
    # FWHM 0.886 lambda z / H (|sinc(u)|^2 = 1/2 at u = 0.4430)
    y = np.linspace(-1.5, 1.5, 1501)
    g = beam_mod.elevation_field([18.0], y, centre_frequency_mhz=7.6, bandwidth=0.01,
                                 speed_of_sound_m_s=1540.0, element_height_mm=5.0,
                                 elevation_focus_mm=18.0)[0]
    assert beam_mod.half_max_width(g[750:], y[1] - y[0]) == pytest.approx(
        0.8859 * LAMBDA * 18.0 / 5.0, rel=0.005)
    # in the near field (5 mm, no lens): the closed form equals the Fresnel integral
    # summed directly (trapezoid, 200,001 points over the strip)
    from scipy.integrate import trapezoid

    s = np.linspace(-2.5, 2.5, 200_001)
    for yy in (0.0, 0.7, 2.4):
        e = trapezoid(np.exp(1j * math.pi * (yy - s) ** 2 / (LAMBDA * 5.0)), s)
        direct = e * e / (1j * LAMBDA * 5.0)
        closed = beam_mod.elevation_field([5.0], [yy], centre_frequency_mhz=7.6,
                                          bandwidth=1e-6, speed_of_sound_m_s=1540.0,
                                          element_height_mm=5.0,
                                          elevation_focus_mm=math.inf)[0, 0]
        assert closed == pytest.approx(direct, rel=1e-3), yy


def test_chirp_gives_the_speckle_size():
    # h = exp(-x^2 / 2 s^2 + j b x^2): the FWHM of |R_h|^2 sets b back (chirp_for_speckle_size)
    sigma, beta = 0.15, 12.0
    x = np.linspace(-2.0, 2.0, 4001)
    h = np.exp(-0.5 * (x / sigma) ** 2 + 1j * beta * x**2)
    r = np.correlate(h, h, mode="full")[x.size - 1:]  # lags 0, dx, ...
    speckle = beam_mod.half_max_width(np.abs(r) ** 2, x[1] - x[0])
    assert beam_mod.chirp_for_speckle_size(sigma, speckle) == pytest.approx(beta, rel=0.005)
    # no chirp when the speckle is as coarse as the envelope
    assert beam_mod.chirp_for_speckle_size(sigma, sigma * beam_mod.FWHM_PER_SIGMA) == 0.0


def test_must_axial_width():
    # MUST's flat-top pulse-echo spectrum times rf2iq's Butterworth filter: 0.179 mm for
    # L11-5v (numerical FWHM; SIMUS + rf2iq + DAS point targets measure 0.18-0.19 mm,
    # docs/bench-simus.md), against the Gaussian spectrum's 0.441 lambda / B = 0.116 mm
    fwhm = beam_mod.must_axial_fwhm_mm(7.6, 0.77, 1540.0)
    assert fwhm == pytest.approx(0.179, abs=0.002)
    # plane waves: that pulse at every depth (focused lines: test_imaging_pulse.py)
    plane = dataclasses.replace(L11, transmits=1)
    assert imaging.psf_from_settings(plane, 30.0).fwhm_axial_mm == pytest.approx(fwhm, rel=1e-9)


# ------------------------------------------------------------ B-mode with the beam


def test_point_targets_have_the_beam_widths():
    pos = np.array([[0.1, 0.0, z] for z in (5.0, 10.0, 15.0, 20.0, 25.0)])
    image = imaging.simulate_bmode(pos, np.ones(5), width_mm=6.0, depth_mm=28.0, settings=L11)
    dz, dx = image.rf_spacing_mm
    for z in (5.0, 10.0, 15.0, 20.0, 25.0):
        iz = int(np.argmin(abs(image.rf_depth_mm - z)))
        ix = int(np.argmin(abs(image.rf_lateral_mm - 0.1)))
        lateral = metrics.fwhm(image.envelope[iz], dx)
        axial = metrics.fwhm(image.envelope[iz - 40:iz + 40, ix], dz)
        sx, _, _ = image.psf.beam.at(z)
        # exact lateral sampling of each scatterer's Gaussian: within 1 %; axial (the
        # depth's own pulse, imaging.pulse) within 2 % (linear interpolation in depth,
        # bmode._gaussian_kernel)
        sz = np.interp(z, image.psf.beam.depth_mm, image.psf.beam.sigma_axial_table_mm)
        assert lateral == pytest.approx(sx * beam_mod.FWHM_PER_SIGMA, rel=0.01)
        assert axial == pytest.approx(sz * beam_mod.FWHM_PER_SIGMA, rel=0.02)


def test_splat_numba_equals_numpy_and_direct_sum():
    rng = np.random.default_rng(4)
    n = 300
    pos = np.column_stack([rng.uniform(-2, 2, n), rng.uniform(-1, 1, n), rng.uniform(1, 19, n)])
    amp = rng.standard_normal(n)
    beam = imaging.psf_from_settings(L11, 20.0).beam
    step, dzr = 0.05, 0.02
    u, v = pos[:, 2] / dzr, (pos[:, 0] + 3.0) / step
    k = 4 * math.pi / LAMBDA
    fast = splat.splat_beam((1002, 121), u, v, pos, amp, beam, step, k, -0.01)
    slow = splat.splat_beam((1002, 121), u, v, pos, amp, beam, step, k, -0.01, use_numba=False)
    assert np.abs(fast - slow).max() <= 1e-12 * np.abs(fast).max()
    # direct sum over scatterers at one grid sample (row 500, column 60), same formula:
    # c_k exp(-(x - x_k)^2 / 2 sx^2 + j beta (x - x_k)^2), elevation factor from the table
    sx, _, g = beam.at(pos[:, 2])
    chirp = np.interp(pos[:, 2], beam.depth_mm, beam.chirp_rad_mm2)
    from scipy.interpolate import RegularGridInterpolator

    el = RegularGridInterpolator((beam.depth_mm, beam.elevation_mm), beam.elevation_gain)(
        pos[:, [2, 1]])
    frac = u - np.floor(u)
    wrow = np.where(np.floor(u) == 500, 1 - frac, 0) + np.where(np.floor(u) == 499, frac, 0)
    x = 60 * step - 3.0
    near = np.abs(x - pos[:, 0]) <= 4 * sx
    direct = np.sum(near * wrow * amp * g * el * np.exp(
        -0.01 * pos[:, 2] - 1j * k * pos[:, 2] - 0.5 * ((x - pos[:, 0]) / sx) ** 2
        + 1j * chirp * (x - pos[:, 0]) ** 2))
    assert fast[500, 60] == pytest.approx(direct, rel=1e-9, abs=1e-12)


def test_splat_gaussian_elevation_without_a_table():
    # a beam without elevation table: exp(-y^2 / 2 sy^2), sampled at sy / 40 and
    # interpolated bilinearly (error ~ (1/40)^2 / 8 relative)
    import dataclasses

    beam = imaging.psf_from_settings(L11, 20.0).beam
    beam = dataclasses.replace(beam, elevation_mm=None, elevation_gain=None, chirp_rad_mm2=None)
    pos = np.array([[0.0, y, 10.0] for y in (0.0, 0.3, 0.6)])
    sx, sy, g = beam.at(10.0)
    out = splat.splat_beam((1002, 121), pos[:, 2] / 0.02 + 0.5, np.full(3, 60.0), pos, np.ones(3),
                           beam, 0.05, 0.0)
    peak = [out[500, 60], out[500, 60]]
    one = splat.splat_beam((1002, 121), np.array([500.5]), np.array([60.0]), pos[:1],
                           np.ones(1), beam, 0.05, 0.0)[500, 60]
    assert one.real == pytest.approx(0.5 * g, rel=1e-6)
    del peak
    for y in (0.3, 0.6):
        p = np.array([[0.0, y, 10.0]])
        val = splat.splat_beam((1002, 121), np.array([500.5]), np.array([60.0]), p, np.ones(1),
                               beam, 0.05, 0.0)[500, 60]
        assert val.real == pytest.approx(0.5 * g * math.exp(-0.5 * (y / sy) ** 2), rel=1e-3)


def test_speckle_statistics_with_the_beam():
    # fully developed speckle: SNR 1.913 (Rayleigh). 48 scatterers per resolution cell: at
    # 12 the N(0, 1) amplitudes leave it partly developed (SNR 1.86 on average over seeds
    # 7-10, with this beam and the Gaussian beam before it); at 48: 1.886-1.939, mean 1.909
    rng = np.random.default_rng(7)
    psf = imaging.psf_from_settings(L11, 20.0)
    width, depth, half_y = 8.0, 20.0, 1.0
    n = int(48 * (width + 2) * (depth + 1) * 2 * half_y / psf.resolution_cell_volume_mm3)
    pos = np.column_stack([rng.uniform(-width / 2 - 1, width / 2 + 1, n),
                           rng.uniform(-half_y, half_y, n), rng.uniform(0, depth + 1, n)])
    image = imaging.simulate_bmode(pos, rng.standard_normal(n), width_mm=width, depth_mm=depth,
                                   settings=L11)
    band = (image.rf_depth_mm > 12) & (image.rf_depth_mm < 18)
    env = image.envelope[band][:, 10:-10]
    # the beam's gain changes with depth: each row divided by its mean
    snr = metrics.envelope_snr(env / env.mean(axis=1, keepdims=True))
    assert snr == pytest.approx(metrics.RAYLEIGH_SNR, abs=0.06)


def test_simus_without_pymust_says_how_to_install(monkeypatch):
    import importlib.util
    import sys

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "pymust" else real(name, *a))
    with pytest.raises(SceneError, match=r"Imaging\.Model: \"simus\" needs pymust, which is "
                       r"not installed: pip install '\.\[simus\]'"):
        scene_with({"Probe": "L11-5v", "Model": "simus"})
    monkeypatch.setitem(sys.modules, "pymust", None)  # import pymust raises ImportError
    from imaging.simus import simulate_simus

    with pytest.raises(SceneError, match=r"needs pymust, which is not installed"):
        simulate_simus(np.zeros((1, 3)), np.ones(1), width_mm=2.0, depth_mm=5.0,
                       settings=settings_for_probe("L11-5v", model="simus"))
