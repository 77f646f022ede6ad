"""Tests of imaging.metrics on samples with known (analytic) statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from imaging import metrics

RNG_SEED = 20260101


@pytest.fixture(scope="module")
def rayleigh():
    """Rayleigh envelopes with scales 1 (background) and 10 (target), 200,000 samples each."""
    rng = np.random.default_rng(RNG_SEED)
    return rng.rayleigh(1.0, 200_000), rng.rayleigh(10.0, 200_000)


def test_rayleigh_constants():
    # SNR sqrt(pi / (4 - pi)) and std(20 log10 A) = (20 / ln 10) pi / sqrt(24) (Goodman)
    assert metrics.RAYLEIGH_SNR == pytest.approx(1.9131, abs=1e-4)
    assert metrics.RAYLEIGH_LOG_STD_DB == pytest.approx(5.5701, abs=1e-4)


def test_snr_and_log_std_of_rayleigh_samples(rayleigh):
    # 200,000 independent samples: standard errors about 0.003 and 0.01 dB
    background, _ = rayleigh
    assert metrics.envelope_snr(background) == pytest.approx(1.913, abs=0.015)
    assert metrics.log_envelope_std_db(background) == pytest.approx(5.570, abs=0.05)


def test_contrast_cnr_gcnr_of_rayleigh_samples(rayleigh):
    background, target = rayleigh
    # mean intensity 2 sigma^2: ratio 100 -> 20 dB
    assert metrics.contrast_db(target, background) == pytest.approx(20.0, abs=0.05)
    # Rayleigh mean sigma sqrt(pi/2), variance sigma^2 (4 - pi) / 2:
    # CNR = 9 sqrt(pi/2) / sqrt((4 - pi)/2 * 101) = 1.7131
    expected_cnr = 9 * math.sqrt(math.pi / 2) / math.sqrt((4 - math.pi) / 2 * 101)
    assert metrics.cnr(target, background) == pytest.approx(expected_cnr, rel=0.01)
    # gCNR = 1 - overlap; the pdfs cross at x^2 = ln(100) / (1/2 - 1/200), overlap
    # = exp(-x^2 / 2) + 1 - exp(-x^2 / 200) = 0.0550 -> 0.9450
    x2 = math.log(100.0) / (0.5 - 0.005)
    expected_gcnr = 1 - (math.exp(-x2 / 2) + 1 - math.exp(-x2 / 200))
    assert metrics.gcnr(target, background, bins=512) == pytest.approx(expected_gcnr, abs=0.01)
    # identical distributions: gCNR 0 up to histogram noise
    assert metrics.gcnr(background[:100_000], background[100_000:], bins=64) < 0.02


def test_fwhm_of_a_sampled_gaussian():
    # FWHM = 2 sqrt(2 ln 2) sigma = 2.3548 sigma, even when sampled at sigma / 2
    sigma, step = 0.2, 0.1
    u = step * np.arange(-20, 21) + 0.037
    assert metrics.fwhm(np.exp(-0.5 * (u / sigma) ** 2), step) == pytest.approx(
        2.35482 * sigma, rel=0.01)
    with pytest.raises(ValueError, match="half its maximum"):
        metrics.fwhm(np.linspace(0, 1, 10), 1.0)


def test_speckle_size_of_filtered_noise():
    # complex white noise filtered by a Gaussian of sigma s (samples): the intensity
    # autocovariance is exp(-lag^2 / 2 s^2) -> FWHM 2.3548 s along each axis
    from scipy import ndimage

    rng = np.random.default_rng(RNG_SEED)
    noise = rng.standard_normal((2, 600, 400))
    field = [ndimage.gaussian_filter(part, sigma=(4.0, 2.5), mode="wrap") for part in noise]
    envelope = np.hypot(*field)
    axial, lateral = metrics.speckle_size_mm(envelope, dx_mm=0.05, dz_mm=0.02)
    assert axial == pytest.approx(2.35482 * 4.0 * 0.02, rel=0.05)
    assert lateral == pytest.approx(2.35482 * 2.5 * 0.05, rel=0.05)


def test_metrics_reject_bad_input():
    with pytest.raises(ValueError, match="at least 2"):
        metrics.envelope_snr([1.0])
    with pytest.raises(ValueError, match="strictly positive"):
        metrics.log_envelope_std_db([1.0, 0.0])
    with pytest.raises(ValueError, match="2-D"):
        metrics.speckle_size_mm(np.ones(10), 0.1, 0.1)
