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
    from sonofem.realtime import image_frame, zone_at

    timings = {}
    start = time.perf_counter()
    zone = zone_at(scene, centre_xz_mm)
    deformation = response.deformation(centre_xz_mm, float(depth_mm))
    timings["deformation"] = time.perf_counter() - start
    if deformation.depth_mm > 0:
        return image_frame(scene, zone, deformation, depth_mm,
                           float(deformation.reaction_force_n), timings)
    return image_frame(scene, zone, None, depth_mm, 0.0, timings)


def wants_nonlinear(scene: Scene, max_depth_mm: float) -> bool:
    """Whether the full frame's ``FEM.Model`` rule makes frames to ``max_depth_mm`` neo-Hookean.

    ``neo-hookean``: yes; ``linear`` or a pose the neo-Hookean model cannot press
    (:func:`fem.models.linear_only`): no; ``auto``: when the linear solution at the scene's
    pose and ``max_depth_mm`` is out of its range (:func:`fem.models.linear_out_of_range`,
    one linear solve).
    """
    from mpi4py import MPI

    from fem import models
    from fem.linear.build import build

    name = models.resolve_model(scene)
    if name == "linear" or models.linear_only(scene, name) or max_depth_mm <= 0:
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
