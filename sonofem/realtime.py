"""Real-time frame sequences: a probe sliding along the top face, or pushing deeper.

Both use the condensed probe response (:class:`fem.realtime.response.ProbeResponse`,
computed once per scene and cached on disk): each frame is a small dense patch
solve, a superposition, the scatterer update of the thesis (steps 2-5) and the
convolution B-mode. When the scatterers are no denser than the mesh's lattice, the
superposition is done directly at the scene's scatterers of the region the zone
can reach (:func:`point_table`, built once per response and scatterer grid, in
memory) rather than on the lattice. The scatterers come from the scene's fixed
per-cell streams, so frames are spatially coherent: a scatterer seen by two
overlapping zones has the same identity and amplitude in both.
"""

from __future__ import annotations

import pickle
import time
import weakref

import numpy as np

import scatterers
from phantoms import Scene, SceneError
from sonofem.pipeline import Frame
from sonofem.realtime_frame import image_frame, zone_at


def _lateral_axis(scene: Scene) -> int:
    lateral = scene.zone.lateral_direction
    return int(np.argmax(np.abs(lateral)))


def _turned_lateral(scene: Scene):
    """(x, z) unit step of a lateral offset for a probe turned off the world axes, else None.

    The footprint's lateral edge: its nearest world axis (+x or +z) turned by the
    probe's turn about +y (:func:`phantoms.pose.push_pose`), so a turn of 0 gives the
    aligned probe's step.
    """
    from phantoms.pose import MAX_TILT_DEG, push_pose
    from phantoms.zone import rotation_matrix

    try:
        pose = push_pose(scene.zone, MAX_TILT_DEG)
    except SceneError:  # refused with its own message when the response is planned
        return None
    if pose.turn_deg == 0.0:
        return None
    step = rotation_matrix(pose.turn_deg, (0.0, 1.0, 0.0)) @ np.eye(3)[pose.lateral_axis]
    return float(step[0]), float(step[2])


def footprint_centres(scene: Scene, positions_mm) -> list[tuple[float, float]]:
    """Footprint centres (x, z) in world mm from a probe path.

    Parameters
    ----------
    scene : Scene
    positions_mm : sequence of float, or sequence of (2,) float
        Lateral offsets (mm) of the probe from the scene's zone position along its
        lateral axis (world x or z; for a probe turned off them, along its footprint's
        lateral edge, the world axis nearest it turned with the probe), or absolute
        (x, z) centres on the top face (mm).

    Returns
    -------
    list of (x, z) tuples, mm
    """
    p = np.asarray(positions_mm, dtype=float)
    if p.size == 0:
        raise SceneError("the probe path is empty: give at least one position", "positions_mm")
    x0, _, z0 = (float(v) for v in scene.zone.position_mm)
    if p.ndim == 1:
        step = _turned_lateral(scene)
        if step is not None:
            return [(x0 + o * step[0], z0 + o * step[1]) for o in p.tolist()]
        lat = _lateral_axis(scene)
        return [(x0 + o, z0) if lat == 0 else (x0, z0 + o) for o in p.tolist()]
    if p.ndim != 2 or p.shape[1] != 2:
        raise SceneError(f"positions must be lateral offsets (N,) or (x, z) pairs (N, 2) in mm, "
                         f"got shape {p.shape}", "positions_mm")
    return [(float(x), float(z)) for x, z in p]


def parse_path(text: str):
    """A probe path from the command line.

    ``"START:STOP:STEP"`` (stop included) or ``"a,b,c"``: lateral offsets in mm from
    the scene's zone position; ``"x z; x z; ..."``: absolute (x, z) centres in mm.

    Returns
    -------
    list of float, or list of (x, z) tuples
        For :func:`footprint_centres`.

    Raises
    ------
    phantoms.SceneError
        When the text is none of these forms.
    """
    text = text.strip()
    try:
        if ";" in text or (" " in text and "," not in text and ":" not in text):
            pairs = [tuple(float(v) for v in item.split()) for item in text.split(";")
                     if item.strip()]
            if not pairs or any(len(p) != 2 for p in pairs):
                raise ValueError
            return pairs
        if ":" in text:
            start, stop, step = (float(v) for v in text.split(":"))
            if step <= 0 or stop < start:
                raise ValueError
            n = int(np.floor((stop - start) / step + 1e-9)) + 1
            return [round(start + i * step, 12) for i in range(n)]
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise SceneError(
            f"{text!r} is not START:STOP:STEP (step > 0), a comma list of lateral offsets in "
            "mm, or 'x z; x z; ...' centres in mm", "--path") from None


def probe_response(scene: Scene, positions_mm, *, max_depth_mm: float, sizes=None,
                   cache_dir=None, use_cache: bool = True):
    """The scene's condensed probe response for a path (read from the cache when possible).

    Parameters
    ----------
    scene : Scene
    positions_mm : sequence
        See :func:`footprint_centres`.
    max_depth_mm : float
        Deepest indentation the frames will use, mm.
    sizes : fem.MeshSizes, optional
        Mesh sizes (default the scene's preset).
    cache_dir : path, optional
        Default ``$SONOFEM_CACHE_DIR`` or ``~/.cache/sonofem``.
    use_cache : bool

    Returns
    -------
    fem.realtime.response.ProbeResponse
    """
    from fem.realtime.response import ProbeResponse  # dolfinx only when a response is built

    return ProbeResponse.for_scene(scene, footprint_centres(scene, positions_mm),
                                   max_depth_mm=max_depth_mm, sizes=sizes,
                                   cache_dir=cache_dir, use_cache=use_cache)


_TABLES = weakref.WeakKeyDictionary()  # response -> {grid: [points or PointTable, worth]}


def region_scatterers_mm(grid, response) -> np.ndarray:
    """(N, 3) reference positions (mm) of the grid's scatterers the response's region holds.

    The region's box, mirrored about the response's symmetry planes (the model is cut
    there: the scatterers on the other side are served by reflection). For a turned
    probe the box is on the aligned lattice: the scatterers are those whose reference
    point (:meth:`fem.realtime.response.ProbeResponse.to_reference`) lies in it.
    """
    axes = response.region_locator.axes_mm
    lo = np.array([a[0] for a in axes])
    hi = np.array([a[-1] for a in axes])
    for axis, plane in response.symmetry_planes.items():
        lo[axis] = min(lo[axis], 2.0 * plane - hi[axis])
    ref_lo, ref_hi = lo, hi
    turned = getattr(response, "turn_map", None) is not None
    if turned:  # the world box of the twisted region: its outline (y is not twisted)
        t = np.linspace(0.0, 1.0, 401)
        x = lo[0] + t * (hi[0] - lo[0])
        z = lo[2] + t * (hi[2] - lo[2])
        outline = np.concatenate([np.stack([x, np.full_like(x, lo[1]), np.full_like(x, v)], 1)
                                  for v in (lo[2], hi[2])]
                                 + [np.stack([np.full_like(z, v), np.full_like(z, lo[1]), z], 1)
                                    for v in (lo[0], hi[0])])
        world = response.turn_map.to_world(outline)
        pad = float(np.max(hi - lo)) / 400.0  # chords of the outline's curved parts
        lo = np.array([world[:, 0].min() - pad, lo[1], world[:, 2].min() - pad])
        hi = np.array([world[:, 0].max() + pad, hi[1], world[:, 2].max() + pad])
    cell = float(grid.cell_dim_mm)
    n = np.rint(np.asarray(grid.dimension_mm, float) / cell).astype(np.int64)
    first = np.clip(np.floor(lo / cell).astype(np.int64), 0, n - 1)
    last = np.clip(np.ceil(hi / cell).astype(np.int64), first + 1, n)
    ijk = np.stack(np.meshgrid(*[np.arange(a, b) for a, b in zip(first, last, strict=True)],
                               indexing="ij"), -1).reshape(-1, 3)
    pos = scatterers.cell_scatterers(grid, ijk).positions_mm
    ref = response.to_reference(pos) if turned else pos
    inside = ((ref >= ref_lo - 1e-9) & (ref <= ref_hi + 1e-9)).all(axis=1)
    return pos[inside]


POINT_TABLE_MAX_RATIO = 1.25
"""Frames use the point table when it has at most this many rows per lattice value.

A row of ``H`` (one scatterer component) costs what a lattice value of ``Z`` costs in
the superposition, and the table also saves the field evaluation: it pays when the
scatterers are no denser than the lattice (thesis scene: 0.96 rows per value with the
``balanced`` sizes, a frame 50 -> 37 ms; 3.1 with ``fast``, where the superposition
would take 4.8 ms instead of 2.4). The first frame for a grid builds the table
(``balanced``: about 5 s and 726 MB).
"""


def point_table(scene: Scene, response):
    """The response at the scene's scatterers of its region (built once, kept in memory).

    Parameters
    ----------
    scene : Scene
        Its grid decides the scatterers (positions are fixed per cell).
    response : fem.realtime.response.ProbeResponse

    Returns
    -------
    fem.realtime.points.PointTable
        Remembered per response (while it lives) and grid.
    """
    return _table(scene, response, always=True)


def frame_table(scene: Scene, response):
    """The point table frames use, or None when they are cheaper on the lattice.

    See :data:`POINT_TABLE_MAX_RATIO`; built on first use, like :func:`point_table`.
    """
    return _table(scene, response, always=False)


def _table(scene: Scene, response, always: bool):
    """The point table, or None when frames are cheaper on the lattice (unless ``always``)."""
    tables = _TABLES.setdefault(response, {})
    if scene.grid not in tables:
        tables.clear()  # one grid at a time: a table is about 24 x points x top dofs bytes
        points = region_scatterers_mm(scene.grid, response)
        worth = 3 * len(points) <= POINT_TABLE_MAX_RATIO * response.region_values
        tables[scene.grid] = [points, worth]
    entry = tables[scene.grid]
    if not (always or entry[1]):
        return None
    if isinstance(entry[0], np.ndarray):  # positions only so far
        entry[0] = response.point_table(entry[0])
    return entry[0]


def frame_at(scene: Scene, response, centre_xz_mm, depth_mm: float, *, unit=None) -> Frame:
    """One deformed frame with the footprint at ``centre_xz_mm`` pushed ``depth_mm``.

    Parameters
    ----------
    scene : Scene
    response : fem.realtime.response.ProbeResponse or fem.reduced.response.ReducedResponse
        The exact condensed linear response, or the precomputed neo-Hookean one
        (:func:`sonofem.realtime_reduced.frame_at`; :func:`auto_response` picks by the
        scene's ``FEM.Model``).
    centre_xz_mm : (2,) float
        Footprint centre (x, z), world mm.
    depth_mm : float
        Indentation, mm; 0 gives the undeformed reference frame at that position.
    unit : fem.realtime.response.UnitPatch, optional
        The 1 mm response of this footprint, when already solved (depth sequences).

    Returns
    -------
    sonofem.pipeline.Frame
        ``scene`` has the moved zone; ``timings_s`` has ``deformation``,
        ``scatterers`` and ``bmode`` (s).

    Raises
    ------
    phantoms.SceneError
        When ``response`` was built for another scene (see
        :meth:`fem.realtime.response.ProbeResponse.check_scene`), or for a footprint or depth
        it does not cover.
    """
    from fem.realtime.response import PatchDeformation

    if getattr(response, "is_reduced", False):  # the precomputed neo-Hookean response
        from sonofem import realtime_reduced

        return realtime_reduced.frame_at(scene, response, centre_xz_mm, depth_mm)
    timings = {}
    zone = zone_at(scene, centre_xz_mm)
    start = time.perf_counter()
    response.check_scene(scene)
    response.check_depth(depth_mm)
    deformation = None
    if depth_mm > 0:
        if unit is None:
            unit = response.unit_patch(centre_xz_mm, zone_width_mm=scene.zone.width_mm,
                                       points=frame_table(scene, response))
        deformation = PatchDeformation(unit, float(depth_mm))
    timings["deformation"] = time.perf_counter() - start
    force = (0.0 if float(depth_mm) == 0 else None) if deformation is None \
        else float(deformation.reaction_force_n)
    return image_frame(scene, zone, deformation, depth_mm, force, timings)


def auto_response(scene: Scene, positions_mm, *, max_depth_mm: float, cache_dir=None,
                  use_cache: bool = True, progress=None, **train):
    """The response real-time frames use, by the full frame's ``FEM.Model`` rule.

    ``linear``, a pose the neo-Hookean model cannot press (:func:`fem.plan.linear_only`),
    or ``auto`` whose linear solution at ``max_depth_mm`` stays in its range
    (:func:`fem.models.linear_out_of_range`): the exact condensed linear response
    (:func:`probe_response`). Otherwise the precomputed neo-Hookean response over the
    path's slide range (:func:`sonofem.realtime_reduced.reduced_response`; its frames
    below ``auto``'s switch depth are linear, as the full frame's).

    Parameters
    ----------
    scene : Scene
    positions_mm : sequence
        Lateral offsets (mm) of the path (see :func:`footprint_centres`).
    max_depth_mm : float
        Deepest frame, mm.
    cache_dir, use_cache
        Cache folder (default :func:`fem.realtime.cache.cache_dir`) and whether to use it.
    progress : callable, optional
        One line per training stage.
    **train
        For :func:`fem.reduced.train.train` (``depth_step_mm``, ``spacing_mm``, ...).

    Returns
    -------
    fem.realtime.response.ProbeResponse or fem.reduced.response.ReducedResponse
    """
    from sonofem import realtime_reduced

    if not realtime_reduced.wants_nonlinear(scene, max_depth_mm):
        return probe_response(scene, positions_mm, max_depth_mm=max_depth_mm,
                              cache_dir=cache_dir, use_cache=use_cache)
    return realtime_reduced.reduced_response(scene, positions_mm, max_depth_mm=max_depth_mm,
                                             cache_dir=cache_dir, use_cache=use_cache,
                                             progress=progress, **train)


def probe_path_frames(scene: Scene, positions_mm, depth_mm: float, *, response=None,
                      sizes=None, cache_dir=None, comm=None) -> list[Frame]:
    """Frames of the probe sliding along the top face at a fixed depth.

    Parameters
    ----------
    scene : Scene
    positions_mm : sequence
        Lateral offsets (mm) from the scene's zone position, or (x, z) centres
        (see :func:`footprint_centres`).
    depth_mm : float
        Indentation at every position, mm.
    response : fem.realtime.response.ProbeResponse, optional
        A response covering the path; default :func:`probe_response` for this path
        and depth (cached on disk).
    sizes, cache_dir
        For :func:`probe_response`.
    comm : mpi4py communicator, optional
        With several ranks the frames are shared among them and gathered
        (:func:`sonofem.ranks.share`; every rank returns them all, the deformation of a
        frame from another rank as a :class:`sonofem.ranks.DeformationRecord`). The
        response is built (serially) by rank 0 first, the others then read it from the
        disk cache.

    Returns
    -------
    list of Frame
        One per position, in order.
    """
    from sonofem.ranks import portable_frame, share

    centres = footprint_centres(scene, positions_mm)
    if response is None:
        def build():
            return probe_response(scene, centres, max_depth_mm=max(float(depth_mm), 1e-3),
                                  sizes=sizes, cache_dir=cache_dir)

        response = _rank_zero_first(comm, build)
    return share(comm, len(centres), lambda i: frame_at(scene, response, centres[i], depth_mm),
                 pack=portable_frame)


def depth_frames(scene: Scene, depths_mm, *, position_mm=None, response=None, sizes=None,
                 cache_dir=None) -> list[Frame]:
    """Frames of one footprint pushed to several depths (one patch solve, scaled).

    Parameters
    ----------
    scene : Scene
    depths_mm : sequence of float
        Indentations, mm (0 gives the reference frame).
    position_mm : float or (2,) float, optional
        Lateral offset or (x, z) centre of the footprint; default the scene's zone.
    response, sizes, cache_dir
        As for :func:`probe_path_frames`.

    Returns
    -------
    list of Frame
    """
    depths = [float(d) for d in depths_mm]
    where = [0.0] if position_mm is None else [position_mm]
    centre = footprint_centres(scene, where)[0]
    if response is None:
        response = probe_response(scene, [centre], max_depth_mm=max(max(depths), 1e-3),
                                  sizes=sizes, cache_dir=cache_dir)
    unit = None
    if any(d > 0 for d in depths):
        unit = response.unit_patch(centre, zone_width_mm=scene.zone.width_mm,
                                   points=frame_table(scene, response))
    return [frame_at(scene, response, centre, d, unit=unit) for d in depths]


def _rank_zero_first(comm, build):
    """``build()`` on rank 0, then on the other ranks (which find rank 0's cache file).

    Any rank's error is raised on every rank (none is left waiting in a collective call).
    """
    if comm is None or comm.size == 1:
        return build()
    # importing dolfinx initialises PETSc, collectively on COMM_WORLD: on every rank now,
    # not inside rank 0's build while the others wait in a bcast (mismatched collectives:
    # rank 1 aborted with "stack smashing detected")
    import fem.realtime.response  # noqa: F401
    error, result = None, None
    if comm.rank == 0:
        try:
            result = build()
        except Exception as exc:  # noqa: BLE001 - every rank raises below
            error = exc
    if not comm.bcast(error is not None, root=0) and comm.rank != 0:
        try:
            result = build()
        except Exception as exc:  # noqa: BLE001 - every rank raises below
            error = exc
    failed = comm.allgather(error is not None)
    if any(failed):
        # every rank raises the failing rank's own error (a SceneError: one line from rank
        # 0, exit 2 on every rank, no traceback on the others); a RuntimeError where it
        # cannot be sent (it does not pickle)
        root = failed.index(True)
        payload = None
        if comm.rank == root:
            try:
                pickle.dumps(error)
                payload = error
            except Exception:  # noqa: BLE001 - an exception that does not pickle
                payload = None
        payload = comm.bcast(payload, root=root)
        if error is not None:
            raise error
        if isinstance(payload, Exception):
            raise payload
        raise RuntimeError(f"MPI rank {root} could not build the probe response "
                           "(its error is printed above)")
    return result
