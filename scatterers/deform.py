"""The deformation update of the thesis (section 3.3, steps 2-5).

Given any displacement field ``displacement_at`` ((N, 3) world mm -> (N, 3) mm,
e.g. the FEM solution's evaluator):

2. augmented zone: the deformed zone grown by the largest displacement, so that
   every reference position that can land in the deformed zone is extracted;
3. the augmented zone's scatterers (reference configuration, amplitudes from the
   reference positions) are moved to ``p + u(p)``;
4. the zone moves with the probe, ``p_def = p_ref + |u(p_ref)| (.) d`` (a level face,
   where ``u(p_ref)`` is the face's travel; for a tilted face the caller passes the
   face's travel along its axis instead, ``probe_offset_mm``);
5. the displaced scatterers are kept when they lie in the deformed zone and in
   the block.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from phantoms.scene import Grid
from phantoms.zone import AcquisitionZone
from scatterers.cells import zone_contains
from scatterers.extraction import WeightFn, concatenate_parts, evaluate_weight, iter_chunks
from scatterers.model import Scatterers

DisplacementFn = Callable[[np.ndarray], np.ndarray]
NAN_POLICIES = ("raise", "drop")
PROBE_SHIFTS = ("thesis", "norm")


def evaluate_displacement(displacement_at: DisplacementFn, points_mm: np.ndarray) -> np.ndarray:
    """Call ``displacement_at`` and check its answer's shape.

    Returns
    -------
    (N, 3) ndarray of float64
        Displacement in mm; may contain NaN (the caller decides).

    Raises
    ------
    ValueError
        When the callable does not return an (N, 3) array for N points.
    """
    points_mm = np.asarray(points_mm, dtype=np.float64)
    u = np.asarray(displacement_at(points_mm), dtype=np.float64)
    if u.shape != points_mm.shape:
        raise ValueError(
            f"displacement_at must map (N, 3) points in mm to an (N, 3) displacement in mm; "
            f"for N = {len(points_mm)} it returned shape {u.shape}"
        )
    return u


def _non_finite_error(points_mm: np.ndarray, bad: np.ndarray) -> ValueError:
    return ValueError(
        f"displacement_at returned NaN or inf at {int(bad.sum())} of {len(bad)} points, "
        f"e.g. at {points_mm[bad][0].tolist()} mm (outside the mesh?); fix the field or "
        f"pass nan_policy='drop' to drop those scatterers"
    )


def displace(
    scatterers: Scatterers, displacement_at: DisplacementFn, *, nan_policy: str = "raise"
) -> Scatterers:
    """Move every scatterer by the displacement at its position: ``p + u(p)``.

    Parameters
    ----------
    scatterers : Scatterers
        Reference configuration (world mm).
    displacement_at : callable
        (N, 3) world mm -> (N, 3) displacement in mm.
    nan_policy : {"raise", "drop"}
        What to do with non-finite displacements: raise ``ValueError``, or drop
        those scatterers.

    Returns
    -------
    Scatterers
        Same amplitudes and identities, displaced positions.
    """
    if nan_policy not in NAN_POLICIES:
        raise ValueError(f"nan_policy must be one of {NAN_POLICIES}, got {nan_policy!r}")
    u = evaluate_displacement(displacement_at, scatterers.positions_mm)
    ok = np.isfinite(u[:, 0] + u[:, 1] + u[:, 2])  # NaN or inf anywhere in the row
    if not ok.all():
        if nan_policy == "raise":
            raise _non_finite_error(scatterers.positions_mm, ~ok)
        scatterers, u = scatterers.select(ok), u[ok]
    return scatterers.with_positions(scatterers.positions_mm + u)


def probe_offset(u_probe_mm: np.ndarray, depth_direction: np.ndarray, rule: str) -> np.ndarray:
    """(3,) world offset of the probe (thesis step 4).

    ``thesis``: ``|u(p_ref)| (.) d``, element-wise absolute value times the depth
    direction, as written in the thesis (equation of step 4). ``norm``:
    ``||u(p_ref)|| d``, the probe moved along its axis by the displacement's
    length. Both agree for a probe aligned with a world axis (the thesis's case).
    """
    if rule not in PROBE_SHIFTS:
        raise ValueError(f"probe_shift must be one of {PROBE_SHIFTS}, got {rule!r}")
    u = np.asarray(u_probe_mm, float).reshape(3)
    d = np.asarray(depth_direction, float)
    return np.abs(u) * d if rule == "thesis" else np.linalg.norm(u) * d


def augmented_zone(zone_def: AcquisitionZone, max_abs_displacement_mm) -> AcquisitionZone:
    """The zone whose reference scatterers can land in ``zone_def`` (thesis step 2).

    ``zone_def`` grown by the bound on ``|u|`` expressed in its own axes,
    ``|R|^T @ umax`` (an upper bound of each local component of any ``u`` with
    ``|u_i| <= umax_i``), on both sides of every axis. This is the thesis's
    ``AZ(+-|u.max()|)`` built around the *deformed* zone, which (unlike growing the
    reference zone) also covers the depth the probe has gained.
    """
    umax = np.broadcast_to(np.asarray(max_abs_displacement_mm, float), (3,))
    depth, elevation, lateral = np.abs(zone_def.rotation).T @ umax
    return zone_def.grown((lateral, elevation, depth))


def _max_abs_per_axis(u: np.ndarray) -> np.ndarray:
    """(3,) max |u_i| over the rows of (N, 3) ``u`` (column reductions: 3x faster)."""
    return np.array([max(u[:, a].max(initial=0.0), -u[:, a].min(initial=0.0)) for a in range(3)])


def _check_bound(max_abs_displacement_mm) -> np.ndarray:
    try:
        umax = np.broadcast_to(np.asarray(max_abs_displacement_mm, dtype=float), (3,)).copy()
    except ValueError as err:
        raise ValueError(
            f"max_abs_displacement_mm must be a number or 3 numbers (x, y, z) in mm, "
            f"got {max_abs_displacement_mm!r}"
        ) from err
    if not np.all(np.isfinite(umax)) or np.any(umax < 0):
        raise ValueError(f"max_abs_displacement_mm must be finite and >= 0, got {umax.tolist()}")
    return umax


def deformed_frame(
    grid: Grid,
    zone: AcquisitionZone,
    displacement_at: DisplacementFn,
    max_abs_displacement_mm,
    weight: WeightFn | None = None,
    *,
    probe_shift: str = "thesis",
    nan_policy: str = "drop",
    probe_offset_mm=None,
) -> tuple[Scatterers, AcquisitionZone]:
    """The scatterers the probe sees in the deformed configuration (steps 2-5).

    Parameters
    ----------
    grid : Grid
    zone : AcquisitionZone
        Zone in the reference configuration (probe on the undeformed surface).
    displacement_at : callable
        (N, 3) world mm -> (N, 3) displacement in mm.
    max_abs_displacement_mm : float or (3,) array_like
        Bound on ``|u_x|, |u_y|, |u_z|`` over the block, mm (e.g. the FEM nodal
        maximum). If the displacements met in the augmented zone exceed it, the
        bound is raised to what was met (times 1.25) and the frame recomputed.
    weight : callable, optional
        (N, 3) world mm -> (N,) echogenicity, evaluated at reference positions.
    probe_shift : {"thesis", "norm"}
        How the zone follows the probe, see :func:`probe_offset`.
    nan_policy : {"drop", "raise"}
        Scatterers whose displacement is NaN (e.g. outside the mesh) are dropped,
        or make it raise. A NaN at the probe position always raises.
    probe_offset_mm : (3,) array_like, optional
        The probe face's travel from the reference zone, world mm, when the caller
        knows it (a tilted face: its travel along its own axis,
        ``fem.api.face_travel_mm``); it replaces the ``probe_shift`` rule, which
        assumes the displacement at ``Position`` is the probe's (true for a level
        face, not for a tilted one that touches with one end).

    Returns
    -------
    scatterers : Scatterers
        Deformed positions (world mm) inside the deformed zone and the block;
        amplitudes and identities of the reference scatterers.
    zone_def : AcquisitionZone
        The zone moved with the probe (``zone.moved(probe_offset(...))``, or by
        ``probe_offset_mm``).
    """
    if nan_policy not in NAN_POLICIES:
        raise ValueError(f"nan_policy must be one of {NAN_POLICIES}, got {nan_policy!r}")
    umax = _check_bound(max_abs_displacement_mm)
    probe = np.asarray(zone.position_mm, float)[None]
    u_probe = evaluate_displacement(displacement_at, probe)
    if not np.all(np.isfinite(u_probe)):
        raise ValueError(
            f"displacement_at is not finite at the probe position {probe[0].tolist()} mm; "
            "the zone's AcquisitionZone.Position must lie on the mesh"
        )
    if probe_offset_mm is None:
        offset = probe_offset(u_probe, zone.depth_direction, probe_shift)
    else:
        offset = np.asarray(probe_offset_mm, dtype=float).reshape(-1)
        if offset.shape != (3,) or not np.all(np.isfinite(offset)):
            raise ValueError(f"probe_offset_mm must be 3 finite numbers (x, y, z) in mm, "
                             f"got {probe_offset_mm!r}")
    zone_def = zone.moved(offset)
    block = np.asarray(grid.dimension_mm, float)
    for _attempt in range(4):
        parts, met = _displaced_chunks(
            grid, zone_def, augmented_zone(zone_def, umax), umax, displacement_at, nan_policy, block
        )
        if parts is not None:
            break
        umax = np.maximum(umax, 1.25 * met)
    else:
        raise ValueError(
            "displacement_at keeps exceeding max_abs_displacement_mm; pass a bound on "
            f"|u| per axis (met {met.tolist()} mm)"
        )
    if not parts:
        return Scatterers.empty(), zone_def
    moved, amp, cells, samples, reference = concatenate_parts(parts)
    del parts
    if weight is not None:
        amp *= evaluate_weight(weight, reference)  # echogenicity of the reference position
    return Scatterers(moved, amp, cells, samples), zone_def


def _displaced_chunks(grid, zone_def, augmented, umax, displacement_at, nan_policy, block):
    """Steps 3 and 5 chunk by chunk; ``(None, met)`` as soon as ``|u|`` exceeds ``umax``."""
    parts = []
    corners = zone_def.corners_mm()
    slack = 1e-9 * (1.0 + float(block.max()))  # zone faces on the block's faces count too
    outside_axes = [
        a for a in range(3) if corners[:, a].min() < slack or corners[:, a].max() > block[a] - slack
    ]
    for pos, amp, cells, samples in iter_chunks(grid, augmented):
        u = evaluate_displacement(displacement_at, pos)
        ok = np.isfinite(u[:, 0] + u[:, 1] + u[:, 2])  # NaN or inf anywhere in the row
        all_ok = bool(ok.all())
        if not all_ok and nan_policy == "raise":
            raise _non_finite_error(pos, ~ok)
        met = _max_abs_per_axis(u if all_ok else u[ok])
        if np.any(met > umax * (1 + 1e-9) + 1e-12):
            return None, met
        moved = pos + (u if all_ok else np.where(ok[:, None], u, 0.0))
        keep = zone_contains(zone_def, moved)
        if not all_ok:
            keep &= ok
        for axis in outside_axes:  # the zone reaches beyond the block along these axes
            keep &= (moved[:, axis] >= 0.0) & (moved[:, axis] <= block[axis])
        parts.append((moved[keep], amp[keep], cells[keep], samples[keep], pos[keep]))
    return parts, None
