"""Real-time frames of the default (large-deformation) model from the reduced response.

:func:`frame_at` is :func:`sonofem.realtime.frame_at` for a
:class:`fem.reduced.response.ReducedResponse`: the interpolated neo-Hookean (or, below
``auto``'s switch depth, linear) displacement, the scatterer update of the thesis
(steps 2-5) and the convolution B-mode. :func:`reduced_response` trains a response or
reads it from the cache (:mod:`fem.reduced.cache`); :func:`choose_response` applies the
full frame's ``FEM.Model`` rule to pick it or the exact condensed linear response.
"""

from __future__ import annotations

import time
import weakref
from typing import NamedTuple

import numpy as np

from phantoms import Scene
from sonofem.pipeline import Frame


def frame_at(scene: Scene, response, centre_xz_mm, depth_mm: float) -> Frame:
    """One frame with the footprint at ``centre_xz_mm`` (world mm) pushed ``depth_mm`` (mm).

    Parameters
    ----------
    scene : Scene
        The scene the response was trained for (its zone position is slide 0).
    response : fem.reduced.response.ReducedResponse
    centre_xz_mm : (2,) float
        Footprint centre (x, z), world mm, on the trained slide line.
    depth_mm : float
        0 .. the trained maximum, mm.

    Returns
    -------
    sonofem.pipeline.Frame
        ``deformation`` is a :class:`fem.reduced.response.ReducedDeformation` (its ``kind``
        and ``error_bound_mm``); ``timings_s`` has ``deformation`` (the interpolation
        weights), ``scatterers`` (field at the scatterers and steps 2-5) and ``bmode`` (s).

    Raises
    ------
    phantoms.SceneError
        A pose outside the trained range (never extrapolated).
    """
    from sonofem.realtime_frame import image_frame, zone_at

    timings = {}
    start = time.perf_counter()
    zone = zone_at(scene, centre_xz_mm)
    deformation = response.deformation(centre_xz_mm, float(depth_mm))
    timings["deformation"] = time.perf_counter() - start
    if deformation.depth_mm > 0:
        start = time.perf_counter()
        deformed = deformed_scatterers(scene, zone, deformation)
        timings["scatterers"] = time.perf_counter() - start
        return image_frame(scene, zone, deformation, depth_mm,
                           float(deformation.reaction_force_n), timings, deformed=deformed)
    return image_frame(scene, zone, None, depth_mm, 0.0, timings)


_REGIONS = weakref.WeakKeyDictionary()  # response -> (grid, phantom, Region)


class Region(NamedTuple):
    """The scatterers a reduced response can move (:func:`region_scatterers`).

    Attributes
    ----------
    scatterers : scatterers.Scatterers
        Reference positions (world mm), amplitudes weighted by ``scene.phantom.weight`` at
        them (as :func:`scatterers.deformed_frame` weights them), identities; ordered by
        the cell along the response's lateral axis (then the other axes, then the tile).
    lateral_cell : (N,) ndarray of int64
        Each scatterer's cell index along the lateral axis (non-decreasing).
    """

    scatterers: object
    lateral_cell: np.ndarray

    def window(self, lo_mm: float, hi_mm: float, cell_mm: float) -> slice:
        """The rows whose cell overlaps lateral ``[lo_mm, hi_mm]`` (world mm)."""
        a = int(np.searchsorted(self.lateral_cell, int(np.floor(lo_mm / cell_mm)), "left"))
        b = int(np.searchsorted(self.lateral_cell, int(np.floor(hi_mm / cell_mm)), "right"))
        return slice(a, b)


def region_scatterers(scene: Scene, response) -> Region:
    """The scene's scatterers the response can move: those in the box its lattice sweeps.

    Built once per response and grid (kept in memory while the response lives), from
    the scene's fixed per-cell streams (:func:`scatterers.cell_scatterers`).
    """
    import scatterers

    entry = _REGIONS.get(response)
    if entry is not None and entry[0] == scene.grid and entry[1] is scene.phantom:
        return entry[2]
    n = np.array(response.nonlinear.shape[:3])
    lo = np.array(response.origin_mm, float)
    hi = lo + np.asarray(response.step_mm, float) * (n - 1)
    c0 = np.array([response.centre_xz_mm[0], 0.0, response.centre_xz_mm[1]])
    lat = 0 if response.lateral_axis == 0 else 2
    lo, hi = lo + c0, hi + c0
    lo[lat] += float(response.slides_mm[0])
    hi[lat] += float(response.slides_mm[-1])
    grid = scene.grid
    cell = float(grid.cell_dim_mm)
    cells = np.rint(np.asarray(grid.dimension_mm, float) / cell).astype(np.int64)
    first = np.clip(np.floor(lo / cell).astype(np.int64), 0, cells - 1)
    last = np.clip(np.ceil(hi / cell).astype(np.int64), first + 1, cells)
    order = [lat] + [a for a in range(3) if a != lat]  # the lateral axis outermost
    mesh = np.meshgrid(*[np.arange(first[a], last[a]) for a in order], indexing="ij")
    ijk = np.stack([mesh[order.index(a)] for a in range(3)], -1).reshape(-1, 3)
    found = scatterers.cell_scatterers(grid, ijk, weight=scene.phantom.weight)
    p = found.positions_mm
    rows = np.flatnonzero(((p >= lo - 1e-9) & (p <= hi + 1e-9)).all(1))
    per_cell = len(p) // max(len(ijk), 1)
    region = Region(found.select(rows), ijk[rows // per_cell, lat].astype(np.int64))
    _REGIONS[response] = (scene.grid, scene.phantom, region)
    return region


def deformed_scatterers(scene: Scene, zone, deformation):
    """Thesis steps 2-5 for a reduced-response frame: the scatterers that land in the zone.

    The result of :func:`scatterers.deformed_frame` (the same scatterers, positions bit for
    bit, in another order) with the field evaluated only where a scatterer can land
    (:meth:`fem.reduced.response.ReducedDeformation.landing`), on the response's
    :func:`region_scatterers` (generated once, not per frame).

    Parameters
    ----------
    scene : Scene
    zone : phantoms.AcquisitionZone
        The reference zone at the probe's position.
    deformation : fem.reduced.response.ReducedDeformation

    Returns
    -------
    scatterers : scatterers.Scatterers
        Deformed positions (world mm) in the deformed zone and the block.
    zone_def : phantoms.AcquisitionZone
        The zone moved with the probe (thesis step 4).
    """
    import scatterers

    probe = np.asarray(zone.position_mm, float)[None]
    u_probe = deformation.displacement_at(probe)
    if not np.all(np.isfinite(u_probe)):
        raise ValueError(f"the reduced response has no displacement at the probe position "
                         f"{probe[0].tolist()} mm")
    zone_def = zone.moved(scatterers.probe_offset(u_probe[0], zone.depth_direction, "thesis"))
    corners = zone_def.corners_mm()
    lo, hi = corners.min(0), corners.max(0)
    region = region_scatterers(scene, deformation.response)
    lat = 0 if deformation.response.lateral_axis == 0 else 2
    reach = float(deformation.max_abs_displacement_mm[lat])  # no farther laterally
    rows = region.window(lo[lat] - reach, hi[lat] + reach, float(scene.grid.cell_dim_mm))
    region = region.scatterers  # the window's rows are a view: no copy per frame
    index, u = deformation.landing(region.positions_mm[rows], lo, hi)
    index += rows.start
    moved = region.positions_mm[index] + u
    keep = scatterers.zone_contains(zone_def, moved) & np.isfinite(u).all(1)
    block = np.asarray(scene.grid.dimension_mm, float)
    slack = 1e-9 * (1.0 + float(block.max()))  # as scatterers.deform: faces on the block's
    for axis in range(3):
        if corners[:, axis].min() < slack or corners[:, axis].max() > block[axis] - slack:
            keep &= (moved[:, axis] >= 0.0) & (moved[:, axis] <= block[axis])
    rows = index[keep]
    return (scatterers.Scatterers(moved[keep], region.amplitudes[rows], region.cell_index[rows],
                                  region.sample_index[rows]), zone_def)


def wants_nonlinear(scene: Scene, max_depth_mm: float) -> bool:
    """Whether the full frame's ``FEM.Model`` rule makes frames to ``max_depth_mm`` neo-Hookean.

    ``neo-hookean``: yes; ``linear`` or a pose the neo-Hookean model cannot press
    (:func:`fem.plan.linear_only` of kind ``path``): no; ``auto``: when the linear solution
    at the scene's pose and ``max_depth_mm`` is out of its range
    (:func:`fem.models.linear_out_of_range`, one linear solve).
    """
    from mpi4py import MPI

    from fem import models
    from fem.linear.build import build
    from fem.plan import linear_only, requested_model

    name = requested_model(scene)
    if name == "linear" or linear_only(scene, kind="path") or max_depth_mm <= 0:
        return False
    if name == "neo-hookean":
        return True
    linear = build(scene, comm=MPI.COMM_SELF)
    try:
        unit = linear.solve(1.0)
    finally:
        linear.release()
    from fem.evaluation.lattice import min_jacobian

    compression = 1.0 - min_jacobian(unit.unit.jacobian_coefficients(), float(max_depth_mm))
    return compression > models.AUTO_MAX_COMPRESSION


def path_model(scene: Scene, depth_mm: float, comm=None) -> tuple[bool, str | None]:
    """Whether ``sweep --path`` at ``depth_mm`` takes the reduced neo-Hookean response.

    The full frame's ``FEM.Model`` rule (:func:`wants_nonlinear`): ``neo-hookean``: yes;
    ``linear``: no; ``auto``: no where the neo-Hookean model cannot press the pose
    (:func:`fem.plan.linear_only` of kind ``path``), else yes when the linear solution at
    the scene's position and ``depth_mm`` is out of its range (one linear solve, on rank 0
    of ``comm``).

    Returns
    -------
    reduced : bool
    note : str or None
        The one line that says which response and why (None for ``linear`` or depth 0).
    """
    from fem import models
    from fem.plan import linear_only, requested_model

    name = requested_model(scene)
    if depth_mm <= 0 or name == "linear":
        return False, None
    reduced_line = ("--path uses the precomputed neo-Hookean response (fem.reduced: trained "
                    "once, cached)")
    if name == "neo-hookean":
        return True, f"FEM.Model neo-hookean: {reduced_line}"
    reason = linear_only(scene, kind="path")
    if reason:
        return False, f"FEM.Model auto: --path keeps the linear probe response: {reason}"
    rank = 0 if comm is None else comm.rank
    out = wants_nonlinear(scene, float(depth_mm)) if rank == 0 else None
    out = out if comm is None or comm.size == 1 else comm.bcast(out, root=0)
    if out:
        return True, (f"FEM.Model auto: the linear solution at {depth_mm:g} mm is out of its "
                      f"range at the scene's position (1 - min det(I + grad u) > "
                      f"{models.AUTO_MAX_COMPRESSION:g}): {reduced_line}")
    return False, (f"FEM.Model auto: the linear solution at {depth_mm:g} mm stays in its range "
                   "at the scene's position: --path uses the exact linear probe response")


def reduced_response(scene: Scene, positions_mm, *, max_depth_mm: float, cache_dir=None,
                     use_cache: bool = True, progress=None, slide_step_mm=1.0, **train):
    """The trained neo-Hookean response covering a probe path (cached on disk).

    Parameters
    ----------
    scene : Scene
    positions_mm : sequence of float
        Lateral offsets of the path, mm (:func:`sonofem.realtime.footprint_centres`); the
        training slides cover their range with a step of at most ``slide_step_mm``.
    max_depth_mm : float
        Deepest frame, mm.
    cache_dir, use_cache, progress, **train
        For :func:`fem.reduced.cache.reduced_response`.

    Returns
    -------
    fem.reduced.response.ReducedResponse
    """
    from fem.reduced.cache import reduced_response as cached
    from phantoms import SceneError

    offsets = np.asarray(positions_mm, float)
    if offsets.ndim != 1:
        raise SceneError("the neo-Hookean real-time response takes lateral offsets (mm) along "
                         "the probe's lateral axis, not (x, z) centres", "--path")
    lo, hi = float(offsets.min()), float(offsets.max())
    n = max(int(np.ceil((hi - lo) / float(slide_step_mm) - 1e-9)), 1) + 1
    slides = np.linspace(lo, hi, n) if hi > lo else np.array([lo])
    return cached(scene, slides, float(max_depth_mm), cache_dir=cache_dir, use_cache=use_cache,
                  progress=progress, **train)


def compare_frames(reduced: Frame, full: Frame) -> dict:
    """How far a reduced frame is from the full frame at the same pose.

    Returns
    -------
    dict
        ``max_position_mm`` (largest distance between the deformed positions of the
        scatterers both frames hold), ``force_rel`` (relative force difference),
        ``common`` and ``differing_fraction`` (scatterers in one frame only, over the
        full frame's count).
    """
    def keys(frame):
        s = frame.scatterers
        return np.asarray(s.cell_index, np.int64) * 65536 + np.asarray(s.sample_index, np.int64)

    kr, kf = keys(reduced), keys(full)
    common, i, j = np.intersect1d(kr, kf, assume_unique=True, return_indices=True)
    dev = float(np.linalg.norm(reduced.scatterers.positions_mm[i]
                               - full.scatterers.positions_mm[j], axis=1).max()) if len(
        common) else float("nan")
    pairs = common
    n_full, n_red = len(kf), len(kr)
    differ = (n_full - len(pairs)) + (n_red - len(pairs))
    return {"max_position_mm": dev,
            "force_rel": abs(reduced.force_n / full.force_n - 1.0) if full.force_n else 0.0,
            "common": len(pairs), "differing_fraction": differ / max(n_full, 1)}
