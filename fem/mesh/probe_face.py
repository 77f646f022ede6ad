"""The rigid probe face with rounded edges: the depth it prescribes on the top surface.

Geometric-contact approximation (issue 13): the probe face is the flat footprint
rectangle continued outwards by a rounded shoulder of radius ``R`` (a lens in
elevation, rounded corners laterally). A top-surface point at horizontal distance
``s`` from the footprint rectangle lies under the face at the height
``gap(s) = R - sqrt(R^2 - s^2)`` above its flat part (``s < R``); pushed ``d`` mm
in, the face is below the undeformed surface where ``d > gap(s)`` and prescribes
the downward displacement ``d - gap(s)`` there. ``R = 0`` is the thesis's sharp
patch (``d`` on the footprint, nothing outside). :class:`fem.hyperelastic.model.HyperelasticFEM`
uses the face as a unilateral (Signorini) active set: a point outside the footprint is
pushed once it penetrates the face and released when the face would pull it (the
surface around a probe sinks, so fewer points touch than :func:`prescribed_depth_mm`
says). The indentation profile is then continuous with a continuous slope at the
contact edge as long as ``d <= R``. The footprint may be turned about the surface normal
(``Probe.turn_deg``): ``s`` is measured along its own edges, on the world positions of
the twisted mesh's top points (:mod:`fem.mesh.turn`); a tilted face is
:func:`penetration_mm`'s (the contact model's).

Pure NumPy; no dolfinx.
"""

from __future__ import annotations

import numpy as np

from fem.mesh.probe import Probe
from phantoms.scene import Scene

DEFAULT_EDGE_RADIUS_MM = 5.0
"""Default ``FEM.EdgeRadius`` (mm) of the neo-Hookean model.

A linear array's face is a silicone lens convex in elevation: a plano-convex lens of
radius ``R`` focuses at ``F = R / (1 - c_lens / c_tissue)``; with RTV silicone
(c ~ 1000 m/s) and tissue (1540 m/s), the usual 15 mm elevation focus gives
``R = 0.35 F ~ 5 mm``. 5 mm also exceeds the thesis's deepest push (4.5 mm), so the
profile stays smooth (see the module docstring) over the whole thesis range.
"""


def footprint_distance_mm(probe: Probe, points_mm) -> np.ndarray:
    """(N,) horizontal distance (mm) of (N, 3) points from the footprint rectangle (0 inside).

    Measured along the footprint's own lateral and elevation edges
    (:meth:`fem.mesh.probe.Probe.local_mm`), so a footprint turned about the surface normal
    is the turned rectangle (for an aligned one the offsets are the world x and z offsets,
    bit for bit: the edge directions are unit world axes).
    """
    half = np.array([probe.width_mm / 2, probe.elevation_mm / 2])
    over = np.maximum(np.abs(probe.local_mm(points_mm)) - half, 0.0)
    return np.hypot(over[:, 0], over[:, 1])


def face_gap_mm(distance_mm, radius_mm: float) -> np.ndarray:
    """(N,) height of the face above its flat part at a horizontal distance, mm (inf: no face).

    Parameters
    ----------
    distance_mm : (N,) array_like
        Horizontal distance from the footprint rectangle, mm.
    radius_mm : float
        Edge radius ``R`` (0: sharp patch).
    """
    s = np.asarray(distance_mm, float)
    r = float(radius_mm)
    tol = 1e-7
    if r <= 0.0:
        return np.where(s <= tol, 0.0, np.inf)
    inside = s < r
    gap = np.full_like(s, np.inf)
    gap[inside] = r - np.sqrt(r * r - s[inside] ** 2)
    return gap


def prescribed_depth_mm(probe: Probe, points_mm, depth_mm: float, radius_mm: float):
    """Which top-surface points the face touches and how far it pushes them.

    Parameters
    ----------
    probe : Probe
    points_mm : (N, 3) array_like
        Top-surface points (reference configuration), mm.
    depth_mm : float
        Push of the flat part of the face, mm (>= 0).
    radius_mm : float
        Edge radius, mm (0: sharp patch).

    Returns
    -------
    contact : (N,) ndarray of bool
        Points under the face (``depth - gap > 0``; for ``R = 0`` the whole footprint).
    push_mm : (N,) ndarray of float
        Downward displacement ``max(depth - gap, 0)`` (0 off contact), mm.
    """
    gap = face_gap_mm(footprint_distance_mm(probe, points_mm), radius_mm)
    push = float(depth_mm) - gap
    contact = (gap == 0.0) if radius_mm <= 0 else (push > 0.0)
    return contact, np.where(contact, np.maximum(push, 0.0), 0.0)


def contact_margin_mm(depth_mm: float, radius_mm: float) -> float:
    """How far (mm) beyond the footprint the face touches at ``depth_mm``: ``sqrt(2 R d - d^2)``.

    ``R`` once the face's shoulder is fully in contact (``d >= R``); 0 for a sharp patch.
    """
    r, d = float(radius_mm), float(depth_mm)
    if r <= 0 or d <= 0:
        return 0.0
    return r if d >= r else float(np.sqrt(2 * r * d - d * d))


def edge_radius_mm(scene: Scene) -> float:
    """The scene's ``FEM.EdgeRadius`` or the default, mm."""
    r = scene.fem.edge_radius_mm
    return DEFAULT_EDGE_RADIUS_MM if r is None else float(r)


def touch_offset_mm(frame, half_width_mm, half_elevation_mm, radius_mm) -> float:
    """``t0``: the face centre's travel along ``n`` from Position at first touch, mm (<= 0).

    The probe's lowest point is a corner of ``Q`` minus ``R`` in y; it reaches the top
    face (Position's y) when ``(t - R) n_y - a |l_y| - b |e_y| - R = 0``.

    Parameters
    ----------
    frame : (3, 3) array_like
        Columns: lateral ``l``, elevation ``e`` and depth ``n`` unit vectors (world).
    half_width_mm, half_elevation_mm : float
        Half sizes ``a``, ``b`` of the flat face, mm.
    radius_mm : float
        Edge radius ``R``, mm.
    """
    f = np.asarray(frame, float)
    lat, elev, n = f[:, 0], f[:, 1], f[:, 2]
    reach = radius_mm + half_width_mm * abs(lat[1]) + half_elevation_mm * abs(elev[1])
    return float(radius_mm + reach / n[1])


def penetration_mm(points_mm, frame, centre_mm, half_sizes_mm, radius_mm) -> np.ndarray:
    """(N,) ``g = R - dist(x, Q)`` of (N, 3) points against the face (> 0: inside), mm.

    ``Q`` is the rectangle of half sizes ``half_sizes_mm`` = (a, b) spanned by the
    frame's lateral and elevation vectors about ``centre_mm - R n``.
    """
    f = np.asarray(frame, float)
    lat, elev, n = f[:, 0], f[:, 1], f[:, 2]
    q0 = np.asarray(centre_mm, float) - radius_mm * n
    r = np.asarray(points_mm, float).reshape(-1, 3) - q0
    sl = np.clip(r @ lat, -half_sizes_mm[0], half_sizes_mm[0])
    se = np.clip(r @ elev, -half_sizes_mm[1], half_sizes_mm[1])
    d = r - sl[:, None] * lat - se[:, None] * elev
    return radius_mm - np.linalg.norm(d, axis=1)
