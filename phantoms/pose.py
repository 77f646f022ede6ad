"""Where the probe looks and presses, in world axes, and which poses the FEM can push.

No dolfinx here: ``sonofem validate`` uses it to print the probe's directions and
footprint, and :class:`fem.mesh.probe.Probe` uses the same checks before any mesh is built.

SCUS's zone frame is (depth, elevation, lateral) = the columns of the zone's
rotation matrix. With the default ``Rotation`` (-90 degrees about z) the probe
looks along world -y (down, into the top face), its lateral (``Width``) axis is
world +z and its elevation (``Height``) axis is world +x.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from phantoms.errors import SceneError
from phantoms.zone import AcquisitionZone

_AXIS_TOL = 1e-6
"""Directions within this (about 6e-5 degrees) of a world axis count as that axis."""
AXIS_NAMES = ("x", "y", "z")
POSES = {
    "z": (-90.0, (0.0, 0.0, 1.0)),
    "x": (-120.0, (1.0, -1.0, 1.0)),
}
"""Rotations (Angle degrees, Axis) that look along world -y with the lateral axis along
world +z (SCUS/thesis default) or world +x (the probe turned 90 degrees about y)."""


def axis_label(direction) -> str:
    """``"world -y"`` for a unit vector along a world axis, else its components.

    Parameters
    ----------
    direction : (3,) array_like
        A unit vector in world coordinates.
    """
    v = np.asarray(direction, float)
    i = int(np.argmax(np.abs(v)))
    if abs(abs(v[i]) - 1.0) < _AXIS_TOL:
        return f"world {'+' if v[i] > 0 else '-'}{AXIS_NAMES[i]}"
    return "(" + ", ".join(f"{round(c, 4) + 0.0:+.4f}" for c in v) + ") (not a world axis)"


def rotation_json(lateral_axis: str) -> str:
    """The scene's ``Rotation`` text for a pushing pose with lateral along ``x`` or ``z``."""
    angle, axis = POSES[lateral_axis]
    return (f'"Rotation": {{"Angle": {angle:g}, "Axis": {{"x": {axis[0]:g}, '
            f'"y": {axis[1]:g}, "z": {axis[2]:g}}}}}')


def _angle_deg(a, b) -> float:
    return float(np.degrees(np.arccos(np.clip(np.dot(a, b), -1.0, 1.0))))


MAX_TILT_DEG = 30.0
"""Largest tilt of the probe axis off world -y (rocking and fanning together), degrees,
that the FEM presses (both ``FEM.Patch`` values, :mod:`fem.linear.contact`)."""


@dataclass(frozen=True)
class PushPose:
    """How the probe stands on the top face: a turn about the normal and a tilt.

    Attributes
    ----------
    lateral_axis : int
        The world axis (2 = z, 0 = x) nearest to the lateral direction: the mesh is
        built for the probe along it, then turned by ``turn_deg``.
    turn_deg : float
        Rotation about world +y from that axis to the lateral direction, in [-45, 45].
    tilt_deg : float
        Angle between the probe's depth axis and world -y.
    rock_deg, fan_deg : float
        The tilt's parts: towards the lateral direction (rocking, in the imaging plane)
        and towards the elevation direction (fanning, out of plane).
    frame : (3, 3) ndarray
        Columns: the lateral, elevation and depth unit vectors (world).
    """

    lateral_axis: int
    turn_deg: float
    tilt_deg: float
    rock_deg: float
    fan_deg: float
    frame: np.ndarray

    @property
    def aligned(self) -> bool:
        """Whether the footprint's edges are along world x and z and the face is level."""
        return abs(self.turn_deg) < _ANGLE_TOL_DEG and self.tilt_deg < _ANGLE_TOL_DEG


_ANGLE_TOL_DEG = float(np.degrees(_AXIS_TOL))


def push_pose(zone: AcquisitionZone, max_tilt_deg: float = 0.0) -> PushPose:
    """Decompose the zone's rotation into a turn about the normal and a tilt.

    Parameters
    ----------
    zone : AcquisitionZone
    max_tilt_deg : float
        Largest tilt accepted, degrees (0: the prescribed face, level only).

    Raises
    ------
    SceneError
        Naming ``AcquisitionZone.Rotation`` when the tilt is larger than allowed.
    """
    depth, lateral, elevation = (zone.depth_direction, zone.lateral_direction,
                                 zone.elevation_direction)
    tilt = _angle_deg(depth, [0.0, -1.0, 0.0])
    if tilt > max_tilt_deg + _ANGLE_TOL_DEG:
        fix = (f"write {rotation_json('z')} (lateral along world z, the thesis pose) or "
               f"{rotation_json('x')} (lateral along world x)")
        if max_tilt_deg > 0:
            what = (f"more than the {max_tilt_deg:g} degrees of tilt (rocking and fanning) "
                    f"the FEM presses; {fix}, then tilt it by at most {max_tilt_deg:g}")
        else:
            what = (f"{fix} (real-time sliding, --path, and the neo-Hookean model take no "
                    "tilt)")
        raise SceneError(
            f"the FEM pushes the probe straight down (world -y) into the top face, but this "
            f"rotation points the depth axis along {axis_label(depth)}, {tilt:.3g} degrees off "
            f"world -y; {what}",
            "AcquisitionZone.Rotation",
        )
    flat = np.array([lateral[0], 0.0, lateral[2]])
    if np.linalg.norm(flat) < 1e-6:
        raise SceneError("the lateral (Width) axis points along world y: the probe face "
                         "would stand on its edge; turn it about the depth axis",
                         "AcquisitionZone.Rotation")
    flat /= np.linalg.norm(flat)
    side = np.cross(flat, [0.0, 1.0, 0.0])  # horizontal, perpendicular to the lateral one
    phi = float(np.degrees(np.arctan2(flat[0], flat[2])))  # about +y from +z
    phi = (phi + 90.0) % 180.0 - 90.0  # the footprint is symmetric: turns mod 180
    axis, turn = (2, phi) if abs(phi) <= 45.0 + 1e-9 else (0, (phi % 180.0) - 90.0)
    if abs(turn) < _ANGLE_TOL_DEG:
        turn = 0.0
    rock = float(np.degrees(np.arcsin(np.clip(depth @ flat, -1.0, 1.0))))
    fan = float(np.degrees(np.arcsin(np.clip(depth @ side, -1.0, 1.0))))
    frame = np.stack([lateral, elevation, depth], 1)
    return PushPose(axis, float(turn), tilt if tilt > _ANGLE_TOL_DEG else 0.0, rock, fan, frame)


def neo_hookean_tilt_message(requested: str, pose: PushPose) -> str:
    """The refusal of ``FEM.Model`` ``requested`` (neo-hookean) for a tilted probe.

    The neo-Hookean face (fem/mesh/probe_face.py) is level: turned about the surface
    normal by any angle, not rocked or fanned (the linear models press those).
    """
    return (f"FEM.Model {requested!r} presses a level probe only (turned about the surface "
            f"normal by any angle, not tilted); this pose is tilted {pose.tilt_deg:.3g} deg "
            f"(rocked {pose.rock_deg:+.3g}, fanned {pose.fan_deg:+.3g}): set "
            'FEM.Model "linear" (or "auto"), or AcquisitionZone.Rotation to a level pose')


def check_push_pose(zone: AcquisitionZone, max_tilt_deg: float = 0.0) -> int:
    """Check that the FEM can push with this pose; return the nearest lateral world axis.

    Any turn about the surface normal is accepted (the footprint is a rotated
    rectangle); the depth axis must be world -y within ``max_tilt_deg``.

    Raises
    ------
    SceneError
        Naming ``AcquisitionZone.Rotation``, the angle off world -y and the
        ``Rotation`` to write instead.
    """
    return push_pose(zone, max_tilt_deg).lateral_axis


TURN_MARGIN_MM = 0.5
"""A turned footprint's mesh (:mod:`fem.mesh.turn`) turns rigidly the disc of its half
diagonal + this (mm) and blends the turn out to the nearest side face."""

TURN_MIN_BLEND_MM = 1.0
"""The blend ring must be at least this wide (mm)."""


def turn_radii_mm(centre_mm, footprint_mm, dimension_mm, turn_deg: float):
    """(r_in, r_out) of a turned footprint's mesh twist, mm, checked.

    Raises
    ------
    SceneError
        Naming ``AcquisitionZone.Position`` when the footprint's corners come closer
        than :data:`TURN_MIN_BLEND_MM` to a side face (the twist needs room).
    """
    dim = np.asarray(dimension_mm, float)
    cx, cz = float(centre_mm[0]), float(centre_mm[2])
    r_in = 0.5 * float(np.hypot(*footprint_mm)) + TURN_MARGIN_MM
    r_out = float(min(cx, dim[0] - cx, cz, dim[2] - cz))
    if r_out - r_in < TURN_MIN_BLEND_MM:
        raise SceneError(
            f"a probe turned {turn_deg:+.3g} degrees off the block's axes needs its centre "
            f"{r_in + TURN_MIN_BLEND_MM:.3g} mm from every side face (the footprint's half "
            f"diagonal + {TURN_MARGIN_MM + TURN_MIN_BLEND_MM:g} mm), but it is {r_out:.3g} mm "
            "from the nearest: move AcquisitionZone.Position, enlarge Grid.Dimension, or turn "
            "it by a multiple of 90 degrees", "AcquisitionZone.Position")
    return r_in, r_out


def footprint_corners_mm(zone: AcquisitionZone, footprint_mm) -> np.ndarray:
    """(4, 3) world corners of the probe face's footprint on the top face, mm.

    The face rectangle (``footprint_mm`` = lateral x elevation) centred on
    ``Position``, spanned by the lateral and elevation directions, projected along y
    onto the top face (``y`` = Position.y).
    """
    c = np.asarray(zone.position_mm, float)
    out = []
    for a in (-1.0, 1.0):
        for b in (-1.0, 1.0):
            p = c + a * footprint_mm[0] / 2 * zone.lateral_direction + (
                b * footprint_mm[1] / 2 * zone.elevation_direction)
            out.append([p[0], c[1], p[2]])
    return np.array(out)


def zone_footprint_mm(zone: AcquisitionZone) -> tuple[float, float]:
    """The zone's ``Width`` x ``Height``, mm: the thesis's footprint (``fem.Probe``'s default)."""
    return float(zone.width_mm), float(zone.height_mm)


DEFAULT_ELEVATION_MM = 5.0
"""Elevation extent of the default probe face, mm: the element height of the linear arrays
in MUST's probe table (``pymust.getparam``: L11-5v and L12-3v, 5 mm; phantoms/probes.py)."""


def default_footprint_mm(zone: AcquisitionZone, dimension_mm=None) -> tuple[float, float]:
    """The probe face pressed by the FEM when ``FEM.Footprint`` is unset, (width, height) mm.

    A linear array's face: laterally its aperture, which for a linear array is the
    image width (the zone's ``Width``); in elevation its element height,
    :data:`DEFAULT_ELEVATION_MM` (never less than the zone's ``Height``). The
    elevation extent is bounded to the top face around ``Position`` (given
    ``dimension_mm``); the lateral one is not (a probe hanging over the edge is an
    error to fix, see :func:`check_footprint_on_face`).

    The zone's own 1 mm ``Height`` (the thesis's footprint) is a 1 mm wide punch:
    at 3 mm it crushes the tissue under it (about 60 % strain) and the linear
    model warns on nearly every run.
    """
    width, height = float(zone.width_mm), float(zone.height_mm)
    elevation = max(height, DEFAULT_ELEVATION_MM)
    if dimension_mm is not None:
        try:
            axis = 2 - check_push_pose(zone, MAX_TILT_DEG)
        except SceneError:
            return width, height
        c, d = float(zone.position_mm[axis]), float(dimension_mm[axis])
        elevation = max(height, min(elevation, 2 * min(c, d - c)))
    return width, elevation


def footprint_extent_mm(zone: AcquisitionZone, footprint_mm, lateral_axis=None) -> np.ndarray:
    """(2, 3) lower and upper world corners of the footprint's bounding box (y = the face's y).

    ``lateral_axis`` is ignored (kept for callers of the axis-aligned version): the
    box bounds the turned (and tilted) face's :func:`footprint_corners_mm`.
    """
    del lateral_axis
    corners = footprint_corners_mm(zone, footprint_mm)
    return np.array([corners.min(axis=0), corners.max(axis=0)])


def check_footprint_on_face(centre_mm, bounds_mm, dimension_mm, size_field: str,
                            tol_mm: float = 1e-6) -> None:
    """Raise :class:`SceneError` unless the footprint lies on the block's top face.

    Parameters
    ----------
    centre_mm : (3,) array_like
        Footprint centre (the zone's ``Position``), world mm.
    bounds_mm : (2, 3) array_like
        Lower and upper world corners of the footprint, mm.
    dimension_mm : (3,) array_like
        The block ``[0, Dimension]``, mm.
    size_field : str
        The setting the footprint's size came from (``FEM.Footprint`` or
        ``AcquisitionZone.Dimension``), named when the footprint is wider than the face.
    """
    dim = np.asarray(dimension_mm, float)
    y = float(centre_mm[1])
    if abs(y - dim[1]) > tol_mm:
        raise SceneError(
            f"the probe face is at y = {y:g} mm but the top face of the block is at "
            f"y = {dim[1]:g} mm: the probe does not touch the tissue (set Position.y to "
            f"{dim[1]:g})",
            "AcquisitionZone.Position",
        )
    lo, hi = np.asarray(bounds_mm, float)
    for i, name in ((0, "x"), (2, "z")):
        if lo[i] < -tol_mm or hi[i] > dim[i] + tol_mm:
            too_wide = hi[i] - lo[i] > dim[i] + tol_mm
            raise SceneError(
                f"the probe footprint spans {name} = [{lo[i]:g}, {hi[i]:g}] mm, off the top "
                f"face [0, {dim[i]:g}] mm; "
                + ("shrink the footprint" if too_wide else "move the probe"),
                size_field if too_wide else "AcquisitionZone.Position",
            )


def describe(zone: AcquisitionZone, footprint_mm=None, footprint_source="",
             dimension_mm=None) -> list[str]:
    """Summary lines: the probe's directions in world axes and the footprint's world extent.

    Parameters
    ----------
    zone : AcquisitionZone
    footprint_mm : (2,) tuple of float, optional
        (width, elevation) in mm; default :func:`default_footprint_mm`.
    footprint_source : str
        Where the size came from, printed after it.
    """
    lines = [
        f"probe      depth (push) along {axis_label(zone.depth_direction)}, "
        f"lateral (Width) along {axis_label(zone.lateral_direction)}, "
        f"elevation (Height) along {axis_label(zone.elevation_direction)}",
    ]
    try:
        pose = push_pose(zone, MAX_TILT_DEG)
    except SceneError:
        lines.append("footprint  none: this pose cannot be pushed by the FEM (scatterers and "
                     "--no-deform only)")
        return lines
    if not pose.aligned:
        lines.append(
            f"pose       turned {pose.turn_deg:+.4g} deg about world +y from lateral along "
            f"world {AXIS_NAMES[pose.lateral_axis]}; tilt {pose.tilt_deg:.4g} deg off world -y "
            f"(rock {pose.rock_deg:+.4g}, fan {pose.fan_deg:+.4g} deg)")
    size = footprint_mm if footprint_mm is not None else zone_footprint_mm(zone)
    lo, hi = footprint_extent_mm(zone, size)
    src = f" ({footprint_source})" if footprint_source else ""
    box = "" if pose.aligned else " (bounding box of the turned face)"
    lines.append(
        f"footprint  {size[0]:g} (lateral) x {size[1]:g} (elevation) mm{src}: "
        f"x [{lo[0]:g}, {hi[0]:g}] mm, z [{lo[2]:g}, {hi[2]:g}] mm at y = {lo[1]:g} mm{box}"
    )
    return lines


def scene_default_footprint(zone: AcquisitionZone, dimension_mm):
    """:func:`default_footprint_mm` when the FEM can press it (pose and face), else None."""
    try:
        check_push_pose(zone, MAX_TILT_DEG)
        size = default_footprint_mm(zone, dimension_mm)
        bounds = footprint_extent_mm(zone, size)
        check_footprint_on_face(zone.position_mm, bounds, dimension_mm, "FEM.Footprint")
    except SceneError:
        return None  # the error is reported, naming the zone, when a deformation is asked
    return size


__all__ = ["MAX_TILT_DEG", "PushPose", "axis_label", "check_push_pose",
           "default_footprint_mm", "describe", "footprint_corners_mm", "footprint_extent_mm",
           "push_pose", "rotation_json", "scene_default_footprint", "turn_radii_mm",
           "zone_footprint_mm"]
