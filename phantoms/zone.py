"""The acquisition zone: a rotated box attached to the probe face.

SCUS's local frame is x = depth, y = elevation (zone Height), z = lateral (zone
Width). ``Position`` is the centre of the probe face; the zone spans lateral
``+-W/2``, elevation ``+-H/2`` and depth ``0..D``. With ``Angle = -90`` about z the
depth axis points along world ``-y``, into the block from its top face.

The *probe frame* used for outputs orders the axes as (lateral, elevation, depth).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np


def rotation_matrix(angle_deg: float, axis) -> np.ndarray:
    """Rotation by ``angle_deg`` about ``axis`` (normalised), right-handed.

    Parameters
    ----------
    angle_deg : float
        Angle in degrees.
    axis : (3,) array_like
        Rotation axis; any non-zero length.

    Returns
    -------
    (3, 3) ndarray
        ``R`` such that ``R @ v`` rotates ``v``.
    """
    axis = np.asarray(axis, dtype=float)
    axis = axis / np.linalg.norm(axis)
    theta = np.deg2rad(angle_deg)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(theta) * k + (1 - np.cos(theta)) * (k @ k)


@dataclass(frozen=True)
class AcquisitionZone:
    """A probe pose and the box it images.

    Attributes
    ----------
    width_mm, height_mm, depth_mm : float
        Lateral extent, elevation extent and depth of the zone in mm.
    position_mm : tuple of 3 float
        Centre of the probe face in world coordinates, mm.
    angle_deg : float
        Rotation angle in degrees.
    axis : tuple of 3 float
        Rotation axis (normalised on use).
    then : tuple of (float, tuple of 3 float)
        Further rotations ``(angle_deg, axis)`` applied in order after the first, each
        about a world axis (a list ``Rotation`` in the scene: e.g. the base pose
        -90 degrees about z, then a turn about y, then a rock about x).
    """

    width_mm: float
    height_mm: float
    depth_mm: float
    position_mm: tuple[float, float, float]
    angle_deg: float = -90.0
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    then: tuple = ()

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3) matrix whose columns are the depth, elevation and lateral directions."""
        rot = rotation_matrix(self.angle_deg, self.axis)
        for angle, axis in self.then:
            rot = rotation_matrix(angle, axis) @ rot
        return rot

    @property
    def rotations(self) -> tuple:
        """Every ``(angle_deg, axis)`` of the pose, in the order applied (world axes)."""
        return ((self.angle_deg, tuple(self.axis)), *self.then)

    @property
    def depth_direction(self) -> np.ndarray:
        """(3,) unit vector along which the probe looks (and pushes), world frame."""
        return self.rotation[:, 0]

    @property
    def elevation_direction(self) -> np.ndarray:
        """(3,) unit vector of the zone's elevation (Height) axis, world frame."""
        return self.rotation[:, 1]

    @property
    def lateral_direction(self) -> np.ndarray:
        """(3,) unit vector of the zone's lateral (Width) axis, world frame."""
        return self.rotation[:, 2]

    @property
    def half_extents_mm(self) -> np.ndarray:
        """(3,) half sizes along (depth, elevation, lateral) in mm."""
        return np.array([self.depth_mm / 2, self.height_mm / 2, self.width_mm / 2])

    @property
    def centre_mm(self) -> np.ndarray:
        """(3,) centre of the zone box in world coordinates, mm."""
        return np.asarray(self.position_mm, float) + self.depth_direction * self.depth_mm / 2

    def corners_mm(self) -> np.ndarray:
        """(8, 3) corners of the zone box in world coordinates, mm."""
        signs = np.array([[i, j, k] for i in (0, 1) for j in (-1, 1) for k in (-1, 1)], float)
        local = signs * np.array([self.depth_mm, self.height_mm / 2, self.width_mm / 2])
        return np.asarray(self.position_mm, float) + local @ self.rotation.T

    def world_to_probe(self, points_mm) -> np.ndarray:
        """Express world points in the probe frame.

        Parameters
        ----------
        points_mm : (N, 3) array_like
            World coordinates x, y, z in mm.

        Returns
        -------
        (N, 3) ndarray
            (lateral, elevation, depth) in mm; lateral and elevation are 0 on the
            probe's axis, depth is 0 at the probe face.
        """
        local = (np.asarray(points_mm, float) - np.asarray(self.position_mm)) @ self.rotation
        return local[:, [2, 1, 0]]

    def probe_to_world(self, probe_mm) -> np.ndarray:
        """Inverse of :meth:`world_to_probe`: (N, 3) (lateral, elevation, depth) -> world mm."""
        local = np.asarray(probe_mm, float)[:, [2, 1, 0]]
        return local @ self.rotation.T + np.asarray(self.position_mm)

    @property
    def face_epsilon_mm(self) -> float:
        """Points this close (mm) outside a face count as on it: ``0.5e-9 (1 + size)``.

        ``size`` is the largest of ``|Position|``, Depth and Width. A point on a face
        (a lattice point of SCUS's ``regular`` sampler on a cell face that is also a
        zone face) is inside whatever the rounding of the rotation, as in SCUS.
        """
        scale = max(float(np.max(np.abs(self.position_mm))), self.depth_mm, self.width_mm)
        return 0.5e-9 * (1.0 + scale)

    def contains(self, points_mm, margin_mm=0.0) -> np.ndarray:
        """(N,) bool: which world points lie in the zone grown by ``margin_mm``.

        Faces included, to within :attr:`face_epsilon_mm`.

        Parameters
        ----------
        points_mm : (N, 3) array_like
            World coordinates in mm.
        margin_mm : float or (3,) array_like
            Growth of the zone along (lateral, elevation, depth), both sides, mm.
        """
        p = self.world_to_probe(points_mm)
        m = np.broadcast_to(np.asarray(margin_mm, float), (3,)) + self.face_epsilon_mm
        half = np.array([self.width_mm / 2, self.height_mm / 2])
        return (
            (np.abs(p[:, 0]) <= half[0] + m[0])
            & (np.abs(p[:, 1]) <= half[1] + m[1])
            & (p[:, 2] >= -m[2])
            & (p[:, 2] <= self.depth_mm + m[2])
        )

    def moved(self, offset_mm) -> AcquisitionZone:
        """A copy translated by ``offset_mm`` ((3,) world mm)."""
        pos = tuple(float(v) for v in np.asarray(self.position_mm) + np.asarray(offset_mm))
        return replace(self, position_mm=pos)

    def grown(self, margin_mm) -> AcquisitionZone:
        """The *augmented* zone: grown by ``margin_mm`` = (lateral, elevation, depth) mm.

        Lateral and elevation grow on both sides; depth grows at both ends, so the
        probe face moves back by ``margin_mm[2]`` along the depth direction.
        """
        m = np.broadcast_to(np.asarray(margin_mm, float), (3,))
        back = np.asarray(self.position_mm) - self.depth_direction * m[2]
        return replace(
            self,
            width_mm=self.width_mm + 2 * m[0],
            height_mm=self.height_mm + 2 * m[1],
            depth_mm=self.depth_mm + 2 * m[2],
            position_mm=tuple(float(v) for v in back),
        )


def separating_axes(rotation) -> np.ndarray:
    """(K, 3) unit axes of the separating-axis test of a rotated box against AABBs.

    The 3 world axes, the 3 box axes (columns of ``rotation``) and their non-zero
    cross products (parallel pairs are covered by the face axes); K <= 15.
    """
    rotation = np.asarray(rotation, float)
    axes = [np.eye(3)[a] for a in range(3)] + [rotation[:, b] for b in range(3)]
    for a in range(3):
        for b in range(3):
            cross = np.cross(np.eye(3)[a], rotation[:, b])
            norm = np.linalg.norm(cross)
            if norm > 1e-9:
                axes.append(cross / norm)
    return np.array(axes)


def zone_intersects_boxes(zone: AcquisitionZone, lower_mm, upper_mm) -> np.ndarray:
    """Exact test of which axis-aligned boxes intersect (or touch) the zone box.

    Separating-axis theorem for an oriented box against axis-aligned boxes: the 3
    world axes, the 3 zone axes and their 9 cross products.

    Parameters
    ----------
    zone : AcquisitionZone
    lower_mm, upper_mm : (M, 3) or (3,) array_like
        Lower and upper corners of the boxes, world mm.

    Returns
    -------
    (M,) ndarray of bool
        True where the box and the zone share at least one point.
    """
    lo = np.atleast_2d(np.asarray(lower_mm, float))
    hi = np.atleast_2d(np.asarray(upper_mm, float))
    box_half = (hi - lo) / 2
    offset = (lo + hi) / 2 - zone.centre_mm
    rot = zone.rotation
    zone_half = zone.half_extents_mm
    separated = np.zeros(len(offset), dtype=bool)
    for axis in separating_axes(rot):
        zone_r = np.sum(zone_half * np.abs(axis @ rot))
        box_r = box_half @ np.abs(axis)
        separated |= np.abs(offset @ axis) > zone_r + box_r + 1e-12 * (1 + zone_r)
    return ~separated
