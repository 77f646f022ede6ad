"""True inter-frame motion (scatterers.motion) on fields with closed-form answers."""

import numpy as np
import pytest

from phantoms.zone import AcquisitionZone
from scatterers.motion import image_grid_points, pair_motion, tissue_point

H = 25.0  # block height, mm (top face y = H)


def _compression(s):
    """Uniform axial compression by a fraction ``s`` of a block clamped at y = 0."""
    return lambda p: np.stack([0 * p[:, 0], -s * p[:, 1], 0 * p[:, 0]], axis=1)


def _zone(s):
    zone = AcquisitionZone(12, 1, 15, (12.5, H, 12.5))
    return zone.moved((0.0, -s * H, 0.0))  # the probe follows the top face


@pytest.mark.parametrize(("s_k", "s_next"), [(0.0, 0.005), (0.08, 0.085), (0.1, 0.2)])
def test_uniform_compression_closed_form(s_k, s_next):
    # closed form: a pixel at depth z of frame k is at depth z (1 - s') / (1 - s) in frame k + 1,
    # so the axial displacement is z ((1 - s') / (1 - s) - 1), lateral 0, strain the bracket
    depth, lateral = np.linspace(0.5, 15, 30), np.linspace(-6, 6, 7)
    m = pair_motion(image_grid_points(depth, lateral), _zone(s_k), _zone(s_next),
                    _compression(s_k) if s_k else None, _compression(s_next))
    ratio = (1 - s_next) / (1 - s_k) - 1
    assert m.displacement_mm.shape == (2, 30, 7)
    np.testing.assert_allclose(m.displacement_mm[0], np.outer(depth, np.ones(7)) * ratio, atol=1e-9)
    np.testing.assert_allclose(m.displacement_mm[1], 0.0, atol=1e-12)
    np.testing.assert_allclose(m.axial_strain, ratio, atol=1e-9)


def test_tissue_point_solves_the_inverse_map():
    # X + u(X) = x to the module's 1e-10 mm tolerance, for a smooth field with |grad u| ~ 0.3
    def u(p):
        return 0.3 * np.stack([np.sin(p[:, 1]), np.cos(p[:, 2]), np.sin(p[:, 0])], 1)
    x = np.random.default_rng(1).uniform(2, 20, (500, 3))
    X, iterations = tissue_point(u, x)
    assert np.abs(X + u(X) - x).max() < 1e-9
    assert iterations < 60


def test_points_outside_the_block_have_no_tissue():
    # a field that is NaN above y = 20 (no tissue): those pixels' truth is NaN, the rest finite
    def u(p):
        out = np.zeros_like(p)
        out[p[:, 1] > 20] = np.nan
        return out
    zone = AcquisitionZone(12, 1, 15, (12.5, H, 12.5))
    m = pair_motion(image_grid_points([1.0, 8.0], [0.0]), zone, zone, u, u)
    assert np.isnan(m.axial_strain[0, 0]) and np.isnan(m.displacement_mm[:, 0, 0]).all()
    assert m.axial_strain[1, 0] == 0.0 and np.all(m.displacement_mm[:, 1, 0] == 0.0)


def test_diverging_inverse_map_is_an_error():
    # |grad u| = 1.5 > 1: the fixed point cannot converge; the message says why
    with pytest.raises(ValueError, match="too large"):
        tissue_point(lambda p: -1.5 * p, np.ones((3, 3)), max_iterations=50)


def test_a_singular_point_that_does_not_converge_has_no_tissue():
    # u = -1.5 x (|grad u| > 1) around the first point only: marked singular it is NaN and
    # the others are solved exactly (u = 0 there, so X = x); unmarked it stays the error
    def u(p):
        near = np.linalg.norm(p - 1.0, axis=1) < 0.5
        return np.where(near[:, None], -1.5 * p, 0.0)
    x = np.array([[1.0, 1.0, 1.0], [5.0, 5.0, 5.0], [9.0, 2.0, 3.0]])
    X, _ = tissue_point(u, x, max_iterations=50, singular=[True, False, False])
    assert np.isnan(X[0]).all()
    np.testing.assert_array_equal(X[1:], x[1:])
    with pytest.raises(ValueError, match="too large"):
        tissue_point(u, x, max_iterations=50, singular=[False, True, True])
