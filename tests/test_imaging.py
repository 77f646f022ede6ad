"""Tests of imaging/: the PSF, the convolution B-mode and its speckle statistics.

Expected values are analytic unless stated (Rayleigh statistics: SNR 1.913,
std of 20 log10(A) 5.57 dB; Gaussian PSF: FWHM = 2.355 sigma, axial FWHM
0.441 lambda / B; see shared/reference/imaging-notes.md).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import imaging
from imaging import metrics
from phantoms.errors import SceneError
from phantoms.scene import ImagingSettings

SETTINGS = ImagingSettings()
PSF = imaging.psf_from_settings(SETTINGS)
WIDTH_MM, DEPTH_MM = 12.0, 15.0  # the thesis acquisition zone


def uniform_scatterers(rng, per_cell, *, margin_mm=1.0, half_height_mm=3.0 * PSF.sigma_elevation_mm,
                       width_mm=WIDTH_MM, depth_mm=DEPTH_MM):
    """Uniform positions in the zone grown by ``margin_mm``, elevation +-``half_height_mm``.

    ``per_cell``: scatterers per resolution cell (FWHM_x FWHM_y FWHM_z).
    """
    half_y = half_height_mm
    volume = (width_mm + 2 * margin_mm) * (depth_mm + 2 * margin_mm) * 2 * half_y
    n = int(per_cell * volume / PSF.resolution_cell_volume_mm3)
    return np.column_stack([
        rng.uniform(-width_mm / 2 - margin_mm, width_mm / 2 + margin_mm, n),
        rng.uniform(-half_y, half_y, n),
        rng.uniform(-margin_mm, depth_mm + margin_mm, n),
    ])


def simulate(positions, amplitudes, settings=SETTINGS, **zone):
    zone = {"width_mm": WIDTH_MM, "depth_mm": DEPTH_MM, **zone}
    return imaging.simulate_bmode(positions, amplitudes, settings=settings, **zone)


# ---------------------------------------------------------------- PSF


def test_psf_from_default_settings():
    # lambda = c / f0 = 1540 m/s / 7.5 MHz; axial FWHM 0.441 lambda / B (Gaussian pulse,
    # 2 ln2 / pi = 0.4413); lateral and elevation FWHM = lambda * F# (F# 2 and 4)
    wavelength = 1540.0 / 7.5e6 * 1e3
    assert PSF.wavelength_mm == pytest.approx(wavelength, rel=1e-12)
    assert PSF.fwhm_axial_mm == pytest.approx(0.4413 * wavelength / 0.7, rel=1e-3)
    assert PSF.fwhm_lateral_mm == pytest.approx(2.0 * wavelength, rel=1e-12)
    assert PSF.fwhm_elevation_mm == pytest.approx(4.0 * wavelength, rel=1e-12)
    assert PSF.sigma_axial_mm == pytest.approx(PSF.fwhm_axial_mm / 2.35482, rel=1e-5)
    assert PSF.resolution_cell_volume_mm3 == pytest.approx(
        0.4413 * wavelength / 0.7 * 2 * wavelength * 4 * wavelength, rel=1e-3)


def test_psf_given_beam_widths():
    # given FWHM are used as is: sigma = FWHM / (2 sqrt(2 ln 2))
    psf = imaging.psf_from_settings(
        dataclasses.replace(SETTINGS, lateral_fwhm_mm=0.5, elevation_fwhm_mm=1.2))
    assert psf.sigma_lateral_mm == pytest.approx(0.5 / 2.354820, rel=1e-6)
    assert psf.sigma_elevation_mm == pytest.approx(1.2 / 2.354820, rel=1e-6)


def test_rf_grid_resolves_the_carrier():
    # the issue: dz <= lambda / 8 on the RF grid; the display grid is the thesis 150 x 120
    image = simulate(np.zeros((1, 3)) + [0, 0, 7], [1.0])
    dz, dx = image.rf_spacing_mm
    assert dz <= PSF.wavelength_mm / 8 + 1e-12
    assert dx <= PSF.sigma_lateral_mm / 2 + 1e-12
    assert image.bmode_db.shape == (150, 120)
    assert image.lateral_mm[0] == pytest.approx(-6.0 + 0.05, abs=1e-12)  # pixel centres
    assert image.depth_mm[-1] == pytest.approx(15.0 - 0.05, abs=1e-12)


# ---------------------------------------------------------------- one point scatterer


@pytest.mark.parametrize("fraction", [(0.0, 0.0), (0.5, 0.5), (0.37, 0.81)])
def test_point_scatterer_fwhm(fraction):
    # the issue: a point scatterer's image has the configured axial and lateral FWHM
    # within 5 %, wherever it sits between RF samples (fraction of a step: depth, lateral)
    image = simulate(np.zeros((1, 3)), [1.0])  # only to read the RF grid
    dz, dx = image.rf_spacing_mm
    point = [image.rf_lateral_mm[60] + fraction[1] * dx, 0.0,
             image.rf_depth_mm[300] + fraction[0] * dz]
    image = simulate([point], [2.5])
    iz, ix = np.unravel_index(np.argmax(image.envelope), image.envelope.shape)
    axial = metrics.fwhm(image.envelope[:, ix], dz)
    lateral = metrics.fwhm(image.envelope[iz, :], dx)
    assert axial == pytest.approx(PSF.fwhm_axial_mm, rel=0.05)
    assert lateral == pytest.approx(PSF.fwhm_lateral_mm, rel=0.05)
    # and the whole analytic signal matches the PSF h(x - x0, y0, z - z0) of
    # imaging-notes.md within 5 % of its peak (bound of linear interpolation with
    # steps <= sigma / 2: t (1 - t) (step / sigma)^2 / 2 per axis)
    x, z = np.meshgrid(image.rf_lateral_mm, image.rf_depth_mm)
    expected = 2.5 * PSF.analytic(x - point[0], point[1], z - point[2])
    assert np.abs(image.rf - expected.real).max() / 2.5 < 0.05
    # the display peak lies at the scatterer (within one 0.1 mm pixel)
    jz, jx = np.unravel_index(np.argmax(image.bmode_db), image.bmode_db.shape)
    assert abs(image.depth_mm[jz] - point[2]) <= 0.1
    assert abs(image.lateral_mm[jx] - point[0]) <= 0.1


def test_elevation_offset_weights_the_amplitude():
    # Gaussian elevation profile: a scatterer at y = sigma_y returns exp(-1/2) of the one at y = 0
    on_axis = simulate([[0.0, 0.0, 7.0]], [1.0]).envelope.max()
    off_axis = simulate([[0.0, PSF.sigma_elevation_mm, 7.0]], [1.0]).envelope.max()
    assert off_axis / on_axis == pytest.approx(math.exp(-0.5), rel=1e-9)


def test_envelope_is_the_hilbert_envelope_of_the_rf():
    # envelope through the analytic signal: |hilbert(rf)| along depth equals the
    # envelope (70 % Gaussian band: negative-frequency content < 1e-4 of the peak)
    from scipy.signal import hilbert

    rng = np.random.default_rng(5)
    positions = uniform_scatterers(rng, 2.0)
    image = simulate(positions, rng.standard_normal(len(positions)))
    hilbert_envelope = np.abs(hilbert(image.rf, axis=0))
    inner = slice(40, -40)  # away from the ends of each line (FFT wrap-around)
    error = np.abs(hilbert_envelope[inner] - image.envelope[inner])
    assert error.max() / image.envelope.max() < 0.01


# ---------------------------------------------------------------- speckle


@pytest.fixture(scope="module")
def speckle_images():
    # 50 scatterers per resolution cell (>= 10 as the issue asks), unit amplitudes,
    # four independent realisations of the thesis zone (about 14,000 speckle spots)
    images = []
    for seed in range(4):
        rng = np.random.default_rng(seed)
        positions = uniform_scatterers(rng, 50.0)
        images.append(simulate(positions, np.ones(len(positions))))
    return images


def test_fully_developed_speckle_statistics(speckle_images):
    # Rayleigh envelope: SNR sqrt(pi / (4 - pi)) = 1.913 and std(20 log10 A) =
    # (20 / ln 10) pi / sqrt(24) = 5.57 dB; the tolerances 0.05 and 0.3 dB
    snr = np.mean([metrics.envelope_snr(im.envelope) for im in speckle_images])
    log_std = np.mean([metrics.log_envelope_std_db(im.envelope) for im in speckle_images])
    assert snr == pytest.approx(1.913, abs=0.05)
    assert log_std == pytest.approx(5.57, abs=0.3)


def test_speckle_size_equals_psf_fwhm(speckle_images):
    # Gaussian PSF: the intensity autocovariance is |h|^2 * |h|^2 -> FWHM of |h|
    # along each axis (imaging-notes.md); the tolerance 10 %
    sizes = []
    for image in speckle_images:
        dz, dx = image.rf_spacing_mm
        sizes.append(metrics.speckle_size_mm(image.envelope, dx_mm=dx, dz_mm=dz))
    axial, lateral = np.mean(sizes, axis=0)
    assert axial == pytest.approx(PSF.fwhm_axial_mm, rel=0.10)
    assert lateral == pytest.approx(PSF.fwhm_lateral_mm, rel=0.10)


def test_thesis_density_is_not_fully_developed():
    # the thesis scatterer model: 27 per mm^3 (27 per 1 mm cell) in the 1 mm thick zone,
    # N(0, 1) amplitudes (scus.md): about 1.2 per resolution cell, so the SNR stays well
    # below 1.913. Regression value 1.18, the mean over seeds 0-4 of this setup (seed
    # spread +-0.006; imaging-notes.md: 0.8 per cell gave 1.1-1.3 with a physical PSF)
    rng = np.random.default_rng(0)
    per_cell = 27.0 * PSF.resolution_cell_volume_mm3
    positions = uniform_scatterers(rng, per_cell, half_height_mm=0.5)
    image = simulate(positions, rng.standard_normal(len(positions)))
    assert metrics.envelope_snr(image.envelope) == pytest.approx(1.18, abs=0.05)


def test_hyperechoic_inclusion_contrast():
    # thesis Table 4.1: a 4 mm cube of Value 10 at depth 12.5 mm, lateral 0, in a
    # background of Value 1; amplitudes N(0,1) x Value (scus.md) -> mean intensity
    # ratio 100 -> 20 dB (the issue: 20 +/- 1.5 dB)
    rng = np.random.default_rng(11)
    positions = uniform_scatterers(rng, 20.0)
    lateral, _, depth = positions.T
    inside = (np.abs(lateral) <= 2.0) & (np.abs(depth - 12.5) <= 2.0)
    amplitudes = rng.standard_normal(len(positions)) * np.where(inside, 10.0, 1.0)
    image = simulate(positions, amplitudes)
    x, z = np.meshgrid(image.rf_lateral_mm, image.rf_depth_mm)
    target = (np.abs(x) <= 1.5) & (np.abs(z - 12.5) <= 1.5)
    background = (np.abs(x) > 3.0) | (np.abs(z - 12.5) > 3.0)
    contrast = metrics.contrast_db(image.envelope[target], image.envelope[background])
    assert contrast == pytest.approx(20.0, abs=1.5)
    # the display image shows it too: mean dB difference, same order (speckle: about 20 dB)
    zd, xd = np.meshgrid(image.depth_mm, image.lateral_mm, indexing="ij")
    shown = (image.bmode_db[(np.abs(xd) <= 1.5) & (np.abs(zd - 12.5) <= 1.5)].mean()
             - image.bmode_db[(np.abs(xd) > 3.0) | (np.abs(zd - 12.5) > 3.0)].mean())
    assert shown == pytest.approx(20.0, abs=2.0)
    # log compression: values in [-DR, 0] = [-50, 0] dB, the brightest pixel near 0 dB
    # (display pixels sample the RF-grid envelope whose maximum is 0 dB: within 3 dB)
    assert image.bmode_db.min() >= -50.0
    assert image.bmode_db.max() == pytest.approx(0.0, abs=3.0)
    assert image.bmode_db.max() <= 0.0


# ---------------------------------------------------------------- sub-sample shifts


def _subsample_lag(a, b, axis, upsample=64):
    """Lag (in samples) of ``b`` relative to ``a`` along ``axis``, summed over the other axis.

    Cross-correlation by FFT, upsampled by zero padding, parabolic peak refinement.
    """
    n = a.shape[axis]
    spec = np.fft.rfft(b, 2 * n, axis=axis) * np.conj(np.fft.rfft(a, 2 * n, axis=axis))
    cross = np.fft.irfft(spec.sum(axis=1 - axis), 2 * n * upsample)
    cross = np.fft.fftshift(cross)
    k = int(np.argmax(cross))
    y0, y1, y2 = cross[k - 1], cross[k], cross[k + 1]
    peak = k + 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2)
    return (peak - cross.size // 2) / upsample


def test_subsample_shift_moves_the_rf():
    # shifting every scatterer by 0.3 of an RF sample in depth and 0.4 in lateral moves
    # the RF by exactly that much (cross-correlation), and the carrier phase by
    # -4 pi dz / lambda (analytic); nearest-pixel binning would give 0 and 0
    rng = np.random.default_rng(3)
    positions = uniform_scatterers(rng, 10.0, margin_mm=-1.0)  # all well inside
    amplitudes = rng.standard_normal(len(positions))
    before = simulate(positions, amplitudes)
    dz, dx = before.rf_spacing_mm
    after_z = simulate(positions + [0.0, 0.0, 0.3 * dz], amplitudes)
    after_x = simulate(positions + [0.4 * dx, 0.0, 0.0], amplitudes)
    assert _subsample_lag(before.rf, after_z.rf, axis=0) == pytest.approx(0.3, abs=0.02)
    assert _subsample_lag(before.rf, after_x.rf, axis=1) == pytest.approx(0.4, abs=0.02)
    # phase: s_after(z) = s_before(z - dz') -> arg sum s_after conj(s_before) = -k dz'
    # (envelope-weighted, so recovered from the RF through the Hilbert transform)
    from scipy.signal import hilbert

    s0, s1 = hilbert(before.rf, axis=0), hilbert(after_z.rf, axis=0)
    phase = np.angle(np.sum(s1[40:-40] * np.conj(s0[40:-40])))
    assert phase == pytest.approx(-PSF.wavenumber_rad_mm * 0.3 * dz, abs=0.02)


# ---------------------------------------------------------------- attenuation


def test_attenuation_and_tgc():
    # alpha = 0.5 dB/(cm MHz) at 7.5 MHz, two-way: 0.75 dB per mm of depth in intensity
    # dB (10 log10 I = 20 log10 A); between depth bands centred 3 and 13 mm: 7.5 dB.
    # TGC undoes it: the image equals the unattenuated one within 2 % RMS (the gain
    # varies by 0.08 dB across the +-2 sigma_z pulse)
    rng = np.random.default_rng(8)
    positions = uniform_scatterers(rng, 10.0)
    amplitudes = rng.standard_normal(len(positions))
    lossy = dataclasses.replace(SETTINGS, attenuation_db_cm_mhz=0.5)
    plain = simulate(positions, amplitudes)
    attenuated = simulate(positions, amplitudes, settings=lossy)
    compensated = simulate(positions, amplitudes, settings=dataclasses.replace(lossy, tgc=True))
    z = plain.rf_depth_mm

    def band_db(image, centre):
        return 10 * np.log10(np.mean(image.envelope[np.abs(z - centre) <= 1.0] ** 2))

    drop = (band_db(attenuated, 3.0) - band_db(attenuated, 13.0)) - (
        band_db(plain, 3.0) - band_db(plain, 13.0))
    assert drop == pytest.approx(7.5, abs=0.3)
    rms = np.sqrt(np.mean((compensated.envelope - plain.envelope) ** 2)
                  / np.mean(plain.envelope ** 2))
    assert rms < 0.02


# ---------------------------------------------------------------- empty and bad input


@pytest.mark.parametrize("case", ["none", "outside", "zero amplitudes"])
def test_empty_zone_gives_black_image_and_warning(case):
    # nothing to image: all-zero RF and envelope, B-mode at the floor -DR = -50 dB
    positions = {"none": np.empty((0, 3)),
                 "outside": np.array([[0.0, 0.0, 40.0], [30.0, 0.0, 5.0]]),
                 "zero amplitudes": np.array([[0.0, 0.0, 5.0], [1.0, 0.2, 7.0]])}[case]
    amplitudes = np.ones(len(positions)) * (0.0 if case == "zero amplitudes" else 1.0)
    with pytest.warns(imaging.EmptyImageWarning, match="all zero"):
        image = simulate(positions, amplitudes)
    assert np.abs(image.envelope).max() == 0.0
    assert np.abs(image.rf).max() == 0.0
    assert image.bmode_db.min() == image.bmode_db.max() == -50.0
    assert image.n_scatterers == 0


@pytest.mark.parametrize("change, field", [
    ({"centre_frequency_mhz": 0.0}, "Imaging.CentreFrequency"),
    ({"centre_frequency_mhz": -7.5}, "Imaging.CentreFrequency"),
    ({"centre_frequency_mhz": float("nan")}, "Imaging.CentreFrequency"),
    ({"bandwidth": 0.0}, "Imaging.Bandwidth"),
    ({"bandwidth": 2.0}, "Imaging.Bandwidth"),
    ({"bandwidth": 2.5}, "Imaging.Bandwidth"),
    ({"speed_of_sound_m_s": 0.0}, "Imaging.SpeedOfSound"),
    ({"lateral_fwhm_mm": -0.3}, "Imaging.LateralFWHM"),
    ({"f_number_elevation": 0.0}, "Imaging.FNumberElevation"),
    ({"dynamic_range_db": 0.0}, "Imaging.DynamicRange"),
    ({"dynamic_range_db": -3.0}, "Imaging.DynamicRange"),
    ({"pixels_lateral": 0}, "Imaging.Pixels.Lateral"),
    ({"pixels_axial": 0}, "Imaging.Pixels.Axial"),
    ({"pixels_axial": 2.5}, "Imaging.Pixels.Axial"),
    ({"attenuation_db_cm_mhz": -0.1}, "Imaging.Attenuation"),
    ({"tgc": "yes"}, "Imaging.TGC"),
])
def test_bad_settings_name_the_setting(change, field):
    settings = dataclasses.replace(SETTINGS, **change)
    with pytest.raises(SceneError, match=field.replace(".", r"\.")) as info:
        simulate([[0.0, 0.0, 5.0]], [1.0], settings=settings)
    assert isinstance(info.value, ValueError)
    assert info.value.field == field


@pytest.mark.parametrize("positions, amplitudes, zone, field", [
    ([[0.0, 0.0, 5.0]], [float("nan")], {}, "amplitudes"),
    ([[0.0, 0.0, 5.0], [1.0, 0.0, 6.0]], [1.0], {}, "amplitudes"),
    ([[0.0, float("nan"), 5.0]], [1.0], {}, "probe_positions_mm"),
    ([[0.0, 5.0]], [1.0], {}, "probe_positions_mm"),
    ([[0.0, 0.0, 5.0]], [1.0], {"width_mm": 0.0}, "width_mm"),
    ([[0.0, 0.0, 5.0]], [1.0], {"depth_mm": -1.0}, "depth_mm"),
    ([[0.0, 0.0, 5.0]], [1.0], {"width_mm": 1e4, "depth_mm": 1e4}, "RF grid"),
])
def test_bad_input_names_the_argument(positions, amplitudes, zone, field):
    with pytest.raises(SceneError, match=field):
        simulate(positions, amplitudes, **zone)


def test_image_arrays_are_read_only():
    image = simulate([[0.0, 0.0, 5.0]], [1.0])
    with pytest.raises(ValueError, match="read-only"):
        image.bmode_db[0, 0] = 1.0
