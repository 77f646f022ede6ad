"""fem.evaluation.gradient: every deformation result's ``gradient_at`` (issue 24's protocol)."""

import dataclasses

import numpy as np
import pytest
from mpi4py import MPI

from fem import FEM, MeshSizes, Volume
from fem.evaluation.deformation import ContactDeformation, Deformation, DeformationResult
from fem.evaluation.gradient import central_gradient
from fem.evaluation.lattice import sample_centroids_mm
from fem.evaluation.nonlinear import NonlinearDeformation
from fem.realtime.response import PatchDeformation
from fem.reduced.response import ReducedDeformation
from tests.test_fem import block

pytestmark = pytest.mark.filterwarnings(
    "ignore:Exception ignored in.*libffcx:pytest.PytestUnraisableExceptionWarning"
)


def quadratic(points_mm):
    """u_i = A_ij X_j + B_ijk X_j X_k (analytic gradient: A_ij + (B_ijk + B_ikj) X_k)."""
    x = np.asarray(points_mm, float)
    return x @ A.T + np.einsum("ijk,nj,nk->ni", B, x, x)


RNG = np.random.default_rng(7)
A = RNG.normal(size=(3, 3)) * 0.1
B = RNG.normal(size=(3, 3, 3)) * 0.01


def test_central_difference_is_the_derivative_of_a_quadratic_field():
    # the central difference of a quadratic is exact: only round-off remains
    points = RNG.uniform(-5, 5, size=(40, 3))
    exact = A[None] + np.einsum("ijk,nk->nij", B + B.transpose(0, 2, 1), points)
    np.testing.assert_allclose(central_gradient(quadratic, points), exact, atol=1e-9)


def test_one_sided_difference_at_a_face_and_nan_outside():
    def inside_half_space(p):  # the field exists for x <= 0 only (a block's face at x = 0)
        u = quadratic(p)
        u[np.asarray(p)[:, 0] > 0] = np.nan
        return u

    points = np.array([[0.0, 1.0, 2.0], [-1.0, 0.5, 0.5], [1.0, 0.0, 0.0]])
    g = central_gradient(inside_half_space, points, step_mm=1e-6)
    exact = A[None] + np.einsum("ijk,nk->nij", B + B.transpose(0, 2, 1), points)
    np.testing.assert_allclose(g[:2], exact[:2], atol=1e-5)  # one-sided: O(step) error
    assert np.isnan(g[2]).all()  # outside the block


def test_gradient_of_a_p2_solve_equals_the_cell_gradients_at_the_centroids():
    # a P2 displacement is quadratic inside each tetrahedron, so its gradient at the
    # centroid is the cell mean that the linear-range guard uses (TensorField.gradient_samples)
    grid, phantom, probe = block(dim=(4.0, 2.0, 4.0), footprint=(2.0, 2.0))
    volume = Volume(grid, phantom, probe, MeshSizes(0.5, 1.0, 1.5), comm=MPI.COMM_SELF)
    d = FEM(volume, element="P2").solve(0.2)
    field = d.unit.field
    centroids = sample_centroids_mm(field)
    pick = np.random.default_rng(0).choice(len(centroids), 200, replace=False)
    expected = field.gradient_samples()[pick] * d.depth_mm
    got = d.gradient_at(centroids[pick])
    scale = np.abs(expected).max()
    assert scale > 1e-3  # the probe strains the block
    np.testing.assert_allclose(got, expected, atol=1e-6 * scale)


@pytest.mark.parametrize("cls", [Deformation, ContactDeformation, NonlinearDeformation,
                                 PatchDeformation, ReducedDeformation])
def test_every_result_type_offers_the_whole_protocol(cls):
    fields = {f.name for f in dataclasses.fields(cls)}
    for name in ("depth_mm", "min_jacobian", "fem_model", "reaction_force_n",
                 "max_abs_displacement_mm", "displacement_at", "gradient_at", "scaled"):
        assert name in fields or hasattr(cls, name), f"{cls.__name__} lacks {name}"
    assert DeformationResult.__doc__ and cls.__name__ in DeformationResult.__doc__
