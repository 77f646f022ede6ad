"""The displacement gradient of any deformation result, from its ``displacement_at``.

One implementation for every model (linear, contact, neo-Hookean, the condensed and the
reduced responses): central differences of the displacement over a step much smaller
than any element, so that inside an element the difference is exact for the P1 and P2
fields (a P2 displacement is quadratic there, and the central difference of a quadratic
is its derivative). Across an element face the gradient of a C0 field jumps; a stencil
straddling it gives the mean of the two sides. Near the block's faces, where one side of
the stencil is outside (NaN), the one-sided difference is used. No dolfinx here.
"""

from __future__ import annotations

import numpy as np

STEP_MM = 1e-4
"""Default difference step, mm: 600x smaller than the finest preset's element (0.0625 mm);
the round-off of the difference is then about 1e-12 mm/mm on a 0.1 mm displacement."""


def central_gradient(displacement_at, points_mm, step_mm: float = STEP_MM) -> np.ndarray:
    """Displacement gradient ``G[n, i, j] = d u_i / d X_j`` at reference points.

    Parameters
    ----------
    displacement_at : callable
        ``(M, 3) points (mm) -> (M, 3) displacement (mm)``, NaN outside the block (the
        :class:`fem.evaluation.deformation.DeformationResult` method).
    points_mm : (N, 3) array_like
        Reference (undeformed) world coordinates, mm.
    step_mm : float
        Difference step, mm (> 0).

    Returns
    -------
    (N, 3, 3) ndarray of float
        ``d u_i / d X_j`` (dimensionless); NaN where the point is outside the block.
    """
    if not step_mm > 0:
        raise ValueError(f"step_mm must be > 0, got {step_mm}")
    p = np.asarray(points_mm, dtype=float).reshape(-1, 3)
    n = len(p)
    offsets = np.concatenate([np.eye(3), -np.eye(3)]) * step_mm  # (6, 3): +x +y +z -x -y -z
    stencil = (p[None, :, :] + offsets[:, None, :]).reshape(-1, 3)
    u = np.asarray(displacement_at(np.concatenate([p, stencil])), dtype=float)
    centre, plus, minus = u[:n], u[n:].reshape(6, n, 3)[:3], u[n:].reshape(6, n, 3)[3:]
    grad = np.full((n, 3, 3), np.nan)
    for j in range(3):
        fwd, back = plus[j], minus[j]
        both = np.isfinite(fwd).all(axis=1) & np.isfinite(back).all(axis=1)
        grad[both, :, j] = (fwd[both] - back[both]) / (2.0 * step_mm)
        only_fwd = ~both & np.isfinite(fwd).all(axis=1) & np.isfinite(centre).all(axis=1)
        grad[only_fwd, :, j] = (fwd[only_fwd] - centre[only_fwd]) / step_mm
        only_back = (~both & ~only_fwd & np.isfinite(back).all(axis=1)
                     & np.isfinite(centre).all(axis=1))
        grad[only_back, :, j] = (centre[only_back] - back[only_back]) / step_mm
    grad[~np.isfinite(centre).all(axis=1)] = np.nan
    return grad


class GradientFromDisplacement:
    """Mixin: ``gradient_at`` from the class's ``displacement_at`` (:func:`central_gradient`)."""

    def gradient_at(self, points_mm, step_mm: float = STEP_MM) -> np.ndarray:
        """``(N, 3, 3)`` displacement gradient ``d u_i / d X_j`` at reference points (mm).

        NaN outside the block. See :func:`fem.evaluation.gradient.central_gradient`.
        """
        return central_gradient(self.displacement_at, points_mm, step_mm)
