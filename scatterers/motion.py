"""True tissue motion between two frames of a compression sequence, in the probe frame.

Frame ``k`` images the block deformed by ``u_k`` with its probe face at ``P_k``
(:meth:`phantoms.AcquisitionZone.moved`). Its pixel at probe-frame position ``p``
(lateral, elevation, depth; mm) sees the world point ``x = P_k + R p``, i.e. the tissue
point ``X`` with ``X + u_k(X) = x`` (solved by fixed-point iteration
``X <- x - u_k(X)``, which converges while ``|grad u_k| < 1``). In frame ``k + 1`` that
tissue point is at ``X + u_{k+1}(X)``, expressed in frame ``k + 1``'s probe frame
(the probe moved with the step). The inter-frame displacement is the difference of
the two probe-frame positions, and the axial strain is its depth derivative on
frame ``k``'s grid, by the chain rule::

    d(p') / d(p) = R^T (I + grad u_{k+1}(X)) (I + grad u_k(X))^-1 R

whose (depth, depth) entry minus 1 is the axial strain. Gradients are central
differences of ``displacement_at`` with a step of :data:`GRADIENT_STEP_MM`: exact
(to rounding) for the FEM's piecewise-quadratic (P2) or linear (P1) fields inside an
element; a stencil that straddles an element face gives the mean of the two sides.

NumPy only (no dolfinx): the fields are callables ``(N, 3) world mm -> (N, 3) mm``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from phantoms.zone import AcquisitionZone
from scatterers.deform import DisplacementFn, evaluate_displacement

#: Central-difference step of the displacement gradient, mm (rounding error of the
#: gradient about 1e-16 |u| / 1e-5, i.e. < 1e-10 for |u| < 5 mm).
GRADIENT_STEP_MM = 1e-5

#: The inverse map ``X + u_k(X) = x`` is solved to this residual, mm.
INVERSE_TOLERANCE_MM = 1e-10


def no_displacement(points_mm) -> np.ndarray:
    """The undeformed field: (N, 3) zeros (frame at depth 0)."""
    return np.zeros_like(np.asarray(points_mm, dtype=float))


@dataclass(frozen=True)
class PairMotion:
    """True motion of frame ``k``'s pixels into frame ``k + 1``.

    Attributes
    ----------
    displacement_mm : (2, ...) ndarray of float
        Axial (positive away from the probe) then lateral displacement, mm, in the
        shape of the query points; NaN where no tissue is imaged (the point lies
        outside the block in either frame).
    axial_strain : (...) ndarray of float
        ``d(axial displacement) / d(depth)`` on frame ``k``'s grid (negative in
        compression).
    tissue_mm : (..., 3) ndarray of float
        The reference (undeformed) tissue point ``X`` seen by each pixel, world mm.
    iterations : int
        Fixed-point iterations of the inverse map.
    """

    displacement_mm: np.ndarray
    axial_strain: np.ndarray
    tissue_mm: np.ndarray
    iterations: int


def tissue_point(displacement_at: DisplacementFn, world_mm, *, max_iterations: int = 200,
                 tolerance_mm: float = INVERSE_TOLERANCE_MM,
                 singular=None) -> tuple[np.ndarray, int]:
    """Solve ``X + u(X) = x`` for the reference tissue point ``X`` of each world point.

    Parameters
    ----------
    displacement_at : callable
        (N, 3) world mm -> (N, 3) displacement, mm (NaN outside the block).
    world_mm : (N, 3) array_like
        Deformed-configuration points ``x``, world mm.
    max_iterations : int
    tolerance_mm : float
        Largest residual ``|X + u(X) - x|`` accepted, mm.
    singular : (N,) array_like of bool, optional
        Points where the field may be singular (a sharp face's rim): one of them that
        does not converge is NaN instead of an error.

    Returns
    -------
    X : (N, 3) ndarray
        World mm; NaN where the iteration leaves the block (no tissue there) or a
        ``singular`` point does not converge.
    iterations : int

    Raises
    ------
    ValueError
        When the iteration does not converge (``|grad u| >= 1``: a crushed field) at a
        point not marked ``singular``.
    """
    x = np.asarray(world_mm, dtype=float).reshape(-1, 3)
    X = x.copy()
    active = np.arange(len(x))  # points still iterating (converged ones stop)
    for it in range(1, max_iterations + 1):
        u = evaluate_displacement(displacement_at, X[active])
        new = x[active] - u
        step = np.abs(new - X[active]).max(axis=1)
        X[active] = new
        lost = ~np.isfinite(step)
        X[active[lost]] = np.nan  # left the block: no tissue there
        active = active[~lost & (step > tolerance_mm)]
        if active.size == 0:
            return X, it
    step = step[~lost & (step > tolerance_mm)]  # those of the points still active
    if singular is not None:
        allowed = np.asarray(singular, bool).reshape(-1)[active]
        X[active[allowed]] = np.nan  # the rim's singular gradient: no one-to-one truth
        step, active = step[~allowed], active[~allowed]
        if active.size == 0:
            return X, max_iterations
    worst = float(np.max(step))
    raise ValueError(f"the inverse map X + u(X) = x did not converge in {max_iterations} "
                     f"iterations (last step {worst:.3g} mm): the displacement gradient is "
                     "too large (>= 1) for a one-to-one motion; use a smaller depth")


def displacement_gradient(displacement_at: DisplacementFn, points_mm,
                          step_mm: float = GRADIENT_STEP_MM) -> np.ndarray:
    """(N, 3, 3) ``G[n, i, j] = d u_i / d X_j`` by central differences, per mm."""
    p = np.asarray(points_mm, dtype=float).reshape(-1, 3)
    grad = np.empty((len(p), 3, 3))
    for j in range(3):
        h = np.zeros(3)
        h[j] = step_mm
        up = evaluate_displacement(displacement_at, p + h)
        down = evaluate_displacement(displacement_at, p - h)
        grad[:, :, j] = (up - down) / (2.0 * step_mm)
    return grad


def pair_motion(probe_mm, zone_k: AcquisitionZone, zone_next: AcquisitionZone,
                displacement_k: DisplacementFn | None,
                displacement_next: DisplacementFn | None, singular=None) -> PairMotion:
    """True displacement and axial strain of frame ``k``'s pixels into frame ``k + 1``.

    Parameters
    ----------
    probe_mm : (..., 3) array_like
        Query points of frame ``k`` in its probe frame: (lateral, elevation, depth), mm.
    zone_k, zone_next : AcquisitionZone
        The two frames' (deformed) zones: their probe faces ``P_k`` and ``P_{k+1}``.
    displacement_k, displacement_next : callable or None
        The two frames' displacement fields (reference world mm -> mm); None: no
        deformation (depth 0).
    singular : (...) array_like of bool, optional
        Query points where frame ``k``'s field may be singular (next to a sharp face's
        rim): where its inverse map does not converge they are NaN, not an error
        (:func:`tissue_point`).

    Returns
    -------
    PairMotion
        ``displacement_mm`` of shape ``(2, ...)``: axial, lateral.
    """
    u_k = displacement_k or no_displacement
    u_n = displacement_next or no_displacement
    probe = np.asarray(probe_mm, dtype=float)
    shape = probe.shape[:-1]
    flat = probe.reshape(-1, 3)
    x = zone_k.probe_to_world(flat)
    X, iterations = tissue_point(u_k, x, singular=None if singular is None else
                                 np.broadcast_to(singular, shape).reshape(-1))
    ok = np.isfinite(X).all(axis=1)
    moved = np.full_like(X, np.nan)
    moved[ok] = X[ok] + evaluate_displacement(u_n, X[ok])
    p_next = zone_next.world_to_probe(moved)
    delta = p_next - flat  # (lateral, elevation, depth)
    strain = np.full(len(flat), np.nan)
    if ok.any():
        rot = zone_k.rotation  # columns: depth, elevation, lateral (world)
        f_k = np.eye(3) + displacement_gradient(u_k, X[ok])
        f_n = np.eye(3) + displacement_gradient(u_n, X[ok])
        # d x_{k+1} / d x_k along the depth direction d: F_{k+1} F_k^-1 d
        d = np.broadcast_to(rot[:, 0], (int(ok.sum()), 3))
        dx = np.einsum("nij,nj->ni", f_n, np.linalg.solve(f_k, d[..., None])[..., 0])
        strain[ok] = dx @ zone_next.rotation[:, 0] - 1.0
    displacement = np.stack([delta[:, 2], delta[:, 0]]).reshape(2, *shape)
    return PairMotion(displacement, strain.reshape(shape), X.reshape(*shape, 3), iterations)


def image_grid_points(depth_mm, lateral_mm, elevation_mm: float = 0.0) -> np.ndarray:
    """(Nz, Nx, 3) probe-frame points (lateral, elevation, depth) of an image grid, mm."""
    zz, xx = np.meshgrid(np.asarray(depth_mm, float), np.asarray(lateral_mm, float),
                         indexing="ij")
    return np.stack([xx, np.full_like(zz, float(elevation_mm)), zz], axis=-1)
