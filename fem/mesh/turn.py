"""Meshes for a footprint turned about the surface normal: the aligned mesh, twisted.

The mesh of a probe turned by ``alpha`` (``fem.mesh.probe.Probe.turn_deg``, within +-45
degrees of a world axis) is the tensor mesh of the same probe aligned with that
axis (:func:`fem.mesh.axes.build_axes`: footprint edges are node planes, ``h_min``
there), whose vertices are then turned about the vertical axis through the
footprint centre by ``alpha w(r)``:

``x = C + R_y(alpha w(r)) (X - C)``,   ``r = |X - C|`` horizontally,

with ``w = 1`` inside ``r_in`` (just outside the footprint's corners: the footprint,
the column under it and the imaging zone are turned rigidly, so they are meshed
exactly as the aligned probe's) and ``w`` falling smoothly (C1) to 0 at ``r_out``
(the nearest side face of the block, which therefore stays put). ``r`` is the same
before and after the turn, so the inverse is explicit, and the map keeps areas in
every horizontal plane (a shear in polar coordinates: no element inverts).

The displacement is stored on the reference (aligned) lattice
(:class:`fem.evaluation.lattice.TensorField`); queries go through :meth:`TurnMap.to_reference`.
Pure NumPy; no dolfinx.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fem.mesh.probe import Probe
from phantoms.pose import turn_radii_mm


@dataclass(frozen=True)
class TurnMap:
    """The twist of the aligned mesh into the turned probe's mesh.

    Attributes
    ----------
    centre_xz_mm : (2,) tuple of float
        The vertical axis (x, z) of the turn, mm.
    angle_deg : float
        Turn about world +y, degrees.
    r_in_mm, r_out_mm : float
        Radii of the rigid core and of the end of the blend, mm.
    """

    centre_xz_mm: tuple[float, float]
    angle_deg: float
    r_in_mm: float
    r_out_mm: float

    @classmethod
    def for_probe(cls, probe: Probe, dimension_mm) -> TurnMap:
        """The map for a turned probe on the block ``[0, dimension_mm]``.

        Raises
        ------
        phantoms.SceneError
            When the footprint's corners come closer than
            :data:`phantoms.pose.TURN_MIN_BLEND_MM` to a side face (the twist needs room).
        """
        r_in, r_out = turn_radii_mm(probe.centre_mm, (probe.width_mm, probe.elevation_mm),
                                    dimension_mm, probe.turn_deg)
        return cls((float(probe.centre_mm[0]), float(probe.centre_mm[2])),
                   float(probe.turn_deg), r_in, r_out)

    def _weight(self, r):
        s = np.clip((r - self.r_in_mm) / (self.r_out_mm - self.r_in_mm), 0.0, 1.0)
        return 1.0 - s * s * (3.0 - 2.0 * s)

    def _weight_slope(self, r):
        width = self.r_out_mm - self.r_in_mm
        s = (r - self.r_in_mm) / width
        inside = (s > 0.0) & (s < 1.0)
        return np.where(inside, -6.0 * s * (1.0 - s) / width, 0.0)

    def _turn(self, points_mm, sign: float) -> np.ndarray:
        p = np.array(points_mm, dtype=float).reshape(-1, 3)
        dx, dz = p[:, 0] - self.centre_xz_mm[0], p[:, 2] - self.centre_xz_mm[1]
        beta = sign * np.radians(self.angle_deg) * self._weight(np.hypot(dx, dz))
        c, s = np.cos(beta), np.sin(beta)
        # R_y(beta): x' = c x + s z, z' = -s x + c z (phantoms.zone.rotation_matrix)
        p[:, 0] = self.centre_xz_mm[0] + c * dx + s * dz
        p[:, 2] = self.centre_xz_mm[1] - s * dx + c * dz
        return p

    def to_world(self, reference_mm) -> np.ndarray:
        """(N, 3) world points of (N, 3) reference (aligned-mesh) points, mm."""
        return self._turn(reference_mm, 1.0)

    def to_reference(self, world_mm) -> np.ndarray:
        """(N, 3) reference points of (N, 3) world points, mm (the exact inverse)."""
        return self._turn(world_mm, -1.0)

    def inverse_jacobian(self, reference_mm) -> np.ndarray:
        """(N, 3, 3) ``dX/dx`` at (N, 3) reference points (to turn reference gradients)."""
        p = np.asarray(reference_mm, float).reshape(-1, 3)
        dx, dz = p[:, 0] - self.centre_xz_mm[0], p[:, 2] - self.centre_xz_mm[1]
        r = np.hypot(dx, dz)
        alpha = np.radians(self.angle_deg)
        beta = alpha * self._weight(r)
        c, s = np.cos(beta), np.sin(beta)
        jac = np.zeros((len(p), 3, 3))
        jac[:, 0, 0], jac[:, 0, 2], jac[:, 2, 0], jac[:, 2, 2] = c, s, -s, c
        jac[:, 1, 1] = 1.0
        # d beta / d(X, Z) = alpha w'(r) (dx, dz) / r; dR/dbeta (dx, dz)
        slope = alpha * self._weight_slope(r) / np.where(r > 0, r, 1.0)
        tx, tz = -s * dx + c * dz, -c * dx - s * dz
        jac[:, 0, 0] += tx * slope * dx
        jac[:, 0, 2] += tx * slope * dz
        jac[:, 2, 0] += tz * slope * dx
        jac[:, 2, 2] += tz * slope * dz
        return np.linalg.inv(jac)


def snap_to_lattice(lattice_axes, points_mm, tol_fraction: float = 0.25) -> np.ndarray:
    """(N, 3) points moved onto the nearest lattice node, per axis.

    A P2 edge node of a twisted cell sits at the midpoint of its turned ends, off
    the turned reference midpoint by ``O(h^2)`` times the twist's curvature; mapped
    back, it is snapped onto its lattice node.

    Raises
    ------
    RuntimeError
        When a point is more than ``tol_fraction`` of the local node spacing off.
    """
    p = np.array(points_mm, dtype=float).reshape(-1, 3)
    for i, a in enumerate(lattice_axes):
        a = np.asarray(a, float)
        k = np.clip(np.searchsorted(a, p[:, i]), 1, len(a) - 1)
        nearer = np.where(np.abs(a[k - 1] - p[:, i]) <= np.abs(a[k] - p[:, i]), k - 1, k)
        spacing = np.diff(a)[np.minimum(k - 1, len(a) - 2)]
        if np.any(np.abs(a[nearer] - p[:, i]) > tol_fraction * spacing):
            raise RuntimeError("turned mesh: a dof does not map back onto the aligned lattice")
        p[:, i] = a[nearer]
    return p
