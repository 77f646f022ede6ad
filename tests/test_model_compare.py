"""sonofem.model_compare's measures (issue 13's linear vs neo-Hookean table)."""

from types import SimpleNamespace

import numpy as np
import pytest

from imaging.metrics import ncc as bmode_ncc
from sonofem.model_compare import scatterer_difference_um


def test_bmode_ncc_definition():
    # zero-mean normalised cross-correlation: 1 for a gain/offset copy, -1 for a negated
    # one, ~0 (|r| < 4 / sqrt(N)) for independent Gaussian speckle of N = 150 x 120 pixels
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(2, 150, 120))
    assert bmode_ncc(a, 2.0 * a - 30.0) == pytest.approx(1.0, abs=1e-12)
    assert bmode_ncc(a, -a) == pytest.approx(-1.0, abs=1e-12)
    assert abs(bmode_ncc(a, b)) < 4.0 / np.sqrt(a.size)
    # half the image shared: r = 0.5 (equal variances, analytic)
    mixed = np.where(np.arange(120) < 60, a, b)
    assert bmode_ncc(a, mixed) == pytest.approx(0.5, abs=0.03)
    with pytest.raises(ValueError, match="shapes"):
        bmode_ncc(a, a[:, :-1])


def test_scatterer_difference_in_um():
    # two rigid shifts 3 and 4 um apart along x and y: |d| = 5 um at every point
    first = SimpleNamespace(displacement_at=lambda p: np.tile([0.001, 0.0, 0.0], (len(p), 1)))
    second = SimpleNamespace(displacement_at=lambda p: np.tile([0.004, 0.004, 0.0], (len(p), 1)))
    np.testing.assert_allclose(scatterer_difference_um(first, second, np.zeros((4, 3))),
                               5.0, rtol=1e-12)
