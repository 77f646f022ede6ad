"""Elastography ground truth: a compression sequence with the true motion between frames.

``simulate_sequence(scene, depths)`` images the scene at increasing probe depths
(one FEM solve for a linear model, one load path for the neo-Hookean model: as
:func:`sonofem.pipeline.sweep`) and, for each consecutive pair of frames, computes on
frame ``k``'s RF grid

* the **true** inter-frame displacement (axial, lateral; mm) and axial strain
  (:func:`scatterers.motion.pair_motion`: frame ``k``'s pixel sees the tissue
  point ``X`` with ``X + u_k(X) = x``, which frame ``k + 1`` sees at
  ``X + u_{k+1}(X)`` in its own probe frame);
* the **estimate** of a speckle tracker (:func:`imaging.tracking.track_pair`,
  pymust's ``sptrack``) and its least-squares strain, the user's baseline.

A pair whose frames decorrelate (median correlation after motion compensation
below :data:`imaging.tracking.MIN_CORRELATION`) gets a :class:`TrackingWarning`
naming the step and the measured correlation.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from phantoms import Scene, SceneError, SceneWarning
from scatterers.motion import image_grid_points, pair_motion
from sonofem.ranks import share


class TrackingWarning(SceneWarning):
    """A depth step too large for speckle tracking: the frames decorrelate."""


@dataclass(frozen=True, eq=False)
class Sequence:
    """A compression sequence with its true and estimated inter-frame motion.

    Attributes
    ----------
    frames : list of sonofem.pipeline.Frame
        K frames, increasing depth.
    depth_mm : (Nz,) ndarray
        RF grid along depth (probe frame, 0 at the face), mm.
    lateral_mm : (Nx,) ndarray
        RF grid along the lateral axis, mm.
    rf : (K, Nz, Nx) ndarray of float
        RF frames (real part of the analytic signal), arbitrary units.
    iq : (K, Nz, Nx) ndarray of complex
        I/Q frames (:attr:`imaging.Image.iq`): ``rf = Re(iq exp(i k z))``, ``k`` =
        :attr:`carrier_rad_mm`, ``z`` = :attr:`depth_mm`; ``|iq|`` is the envelope.
    true_displacement_mm, estimated_displacement_mm : (K-1, 2, Nz, Nx) ndarray
        Axial (positive away from the probe) then lateral displacement of frame
        ``k``'s pixels into frame ``k + 1``, mm (NaN: no tissue / no estimate).
    true_strain, estimated_strain : (K-1, Nz, Nx) ndarray
        Axial strain (negative in compression).
    correlation : (K-1,) ndarray
        Median correlation of each pair after motion compensation.
    tracking : dict
        Window and strain-kernel sizes, mm.
    timings_s : dict
    """

    frames: list
    depth_mm: np.ndarray
    lateral_mm: np.ndarray
    rf: np.ndarray
    true_displacement_mm: np.ndarray
    true_strain: np.ndarray
    estimated_displacement_mm: np.ndarray | None
    estimated_strain: np.ndarray | None
    correlation: np.ndarray | None
    tracking: dict = field(default_factory=dict)
    timings_s: dict = field(default_factory=dict)
    iq: np.ndarray | None = None

    @property
    def carrier_rad_mm(self) -> float:
        """Carrier wavenumber ``k`` of :attr:`iq` (``2 pi f / c``), rad/mm."""
        return float(self.frames[0].image.psf.wavenumber_rad_mm)

    @property
    def frame_depths_mm(self) -> np.ndarray:
        """(K,) probe depth of each frame, mm."""
        return np.array([f.depth_mm for f in self.frames])

    @property
    def forces_n(self) -> np.ndarray:
        """(K,) reaction force of each frame, N."""
        return np.array([np.nan if f.force_n is None else f.force_n for f in self.frames])


def check_depths(depths_mm, option: str = "--depths") -> list[float]:
    """The sequence's depths, checked: at least two, strictly increasing, >= 0 mm.

    Raises
    ------
    phantoms.SceneError
        Naming ``option`` and the fix.
    """
    depths = [float(d) for d in depths_mm]
    if len(depths) < 2:
        raise SceneError(f"an elastography sequence needs at least 2 frames (got "
                         f"{len(depths)}: {depths}); give START:STOP:STEP with STOP > START",
                         option)
    steps = np.diff(depths)
    if np.any(steps <= 0):
        i = int(np.flatnonzero(steps <= 0)[0])
        raise SceneError(f"depths must increase (compression): {depths[i]:g} is followed by "
                         f"{depths[i + 1]:g} mm; list them in increasing order", option)
    if min(depths) < 0:
        raise SceneError("depths must be >= 0 mm", option)
    return depths


def rim_layer_mask(scene: Scene, points_mm) -> np.ndarray:
    """(...) bool: probe-frame points within the rim layer of the probe face's rim.

    The rim is the footprint's outline on the face (depth 0 of the probe frame,
    ``FEM.Footprint`` or the default face, centred on the zone). Within
    :data:`fem.evaluation.deformation.RIM_LAYER_MM` of it a sharp face's linear field is
    singular: on a fine mesh (``FEM.Preset "accurate"``, 0.0625 mm) its gradient reaches 1
    there, so no tissue point maps one-to-one to the pixel (the layer ``auto``'s range
    check leaves out too).

    Parameters
    ----------
    scene : Scene
    points_mm : (..., 3) array_like
        Probe-frame points (lateral, elevation, depth), mm.
    """
    from fem import presets
    from fem.evaluation.deformation import RIM_LAYER_MM
    from fem.mesh.probe import Probe
    from phantoms.pose import MAX_TILT_DEG

    probe = Probe.from_zone(scene.zone, scene.grid, presets.resolve(scene.fem).footprint_mm,
                            max_tilt_deg=MAX_TILT_DEG)  # a rocked face's outline too
    p = np.asarray(points_mm, float)
    half = np.array([probe.width_mm, probe.elevation_mm]) / 2.0
    off = np.abs(p[..., :2]) - half  # > 0 outside the footprint along that axis
    outside = np.hypot(*np.moveaxis(np.maximum(off, 0.0), -1, 0))
    in_plane = np.where((off <= 0).all(axis=-1), -off.max(axis=-1), outside)
    return np.hypot(in_plane, p[..., 2]) < RIM_LAYER_MM


def true_motion(frame_k, frame_next, points_mm):
    """:func:`scatterers.motion.pair_motion` of two pipeline frames at probe-frame points.

    A pixel within the rim layer of frame ``k``'s face (:func:`rim_layer_mask`) whose
    inverse map does not converge (a sharp face's singular rim) has no truth (NaN).
    """
    u_k = None if frame_k.deformation is None else frame_k.deformation.displacement_at
    u_n = None if frame_next.deformation is None else frame_next.deformation.displacement_at
    singular = None if u_k is None else rim_layer_mask(frame_k.scene, points_mm)
    return pair_motion(points_mm, frame_k.zone, frame_next.zone, u_k, u_n, singular=singular)


def simulate_sequence(scene: Scene, depths_mm, *, track: bool = True, base=None, comm=None,
                      progress=None) -> Sequence:
    """Image a compression sequence and compute its true (and estimated) motion.

    Parameters
    ----------
    scene : Scene
        ``FEM.Model`` linear (one solve), neo-hookean or auto (one load path).
    depths_mm : sequence of float
        Probe depths, mm, strictly increasing, at least two.
    track : bool
        Also run the speckle tracker (needs pymust).
    base : fem.Deformation, optional
        A linear deformation solved earlier: the frames use ``base.scaled(d / depth)``
        (no solve; e.g. several sequences from one solve).
    comm : mpi4py communicator, optional
        For the solve; with several ranks the frames (:func:`sonofem.pipeline.sweep`) and
        then the pairs (true motion, tracking) are shared among them and gathered
        (:func:`sonofem.ranks.share`), so every rank returns the whole sequence.
    progress : callable, optional
        ``progress(message)``: one line per stage.

    Returns
    -------
    Sequence

    Warns
    -----
    TrackingWarning
        For a pair whose frames decorrelate (step too large for tracking).
    """
    from sonofem import pipeline

    progress = progress or (lambda message: None)
    depths = check_depths(depths_mm)
    timings = {}
    start = time.perf_counter()
    if base is None:
        frames = pipeline.sweep(scene, depths, comm=comm, progress=progress)
    else:
        frames = [pipeline.simulate(scene, deform=False, depth_mm=0.0) if d == 0 else
                  pipeline.simulate(scene, deformation=base.scaled(d / base.depth_mm))
                  for d in depths]
    timings["frames"] = time.perf_counter() - start
    return sequence_from_frames(frames, track=track, comm=comm, progress=progress,
                                timings=timings)


def sequence_from_frames(frames, *, track: bool = True, comm=None, progress=None,
                         timings=None) -> Sequence:
    """The true (and estimated) motion of frames already made, as a :class:`Sequence`.

    Parameters
    ----------
    frames : list of sonofem.pipeline.Frame
        At least two, of increasing depth (e.g. :func:`sonofem.realtime.frame_at` frames
        at one position: ``sonofem live`` records them).
    track, comm, progress
        As for :func:`simulate_sequence`.
    timings : dict, optional
        Stage times so far (s); the motion's are added.

    Returns
    -------
    Sequence
    """
    progress = progress or (lambda message: None)
    depths = check_depths([f.depth_mm for f in frames], "frames")
    timings = dict(timings or {})
    image = frames[0].image
    depth, lateral = np.asarray(image.rf_depth_mm), np.asarray(image.rf_lateral_mm)
    points = image_grid_points(depth, lateral)
    rf = np.stack([np.asarray(f.image.rf) for f in frames])

    def pair(k):
        progress(f"pair {k + 1}/{len(frames) - 1}: true motion"
                 + (" and speckle tracking" if track else ""))
        return _pair(frames[k], frames[k + 1], rf[k], rf[k + 1], points, track)

    pairs = share(comm, len(frames) - 1, pair)  # under MPI: the pairs shared among ranks
    for key in ("truth", "tracking"):
        timings[key] = sum(p[f"{key}_s"] for p in pairs)
    tracking = pairs[0]["tracking"] if track else {}
    if track:
        from imaging.tracking import MIN_CORRELATION

        for k, p in enumerate(pairs):
            if p["correlation"] < MIN_CORRELATION:
                warnings.warn(
                    f"depth step {depths[k]:g} -> {depths[k + 1]:g} mm is too large for "
                    f"speckle tracking: the frames decorrelate (median correlation "
                    f"{p['correlation']:.2f} after motion compensation, below "
                    f"{MIN_CORRELATION}); use smaller --depths steps (0.5 % of the block "
                    "height is typical)", TrackingWarning, stacklevel=2)

    def stack(key):
        return np.stack([p[key] for p in pairs]) if track else None

    return Sequence(
        frames=frames, depth_mm=depth, lateral_mm=lateral, rf=rf,
        true_displacement_mm=np.stack([p["true_u"] for p in pairs]),
        true_strain=np.stack([p["true_e"] for p in pairs]),
        estimated_displacement_mm=stack("est_u"), estimated_strain=stack("est_e"),
        correlation=np.array([p["correlation"] for p in pairs]) if track else None,
        tracking=tracking, timings_s=timings,
        iq=np.stack([f.image.iq for f in frames]) if all(
            f.image.iq is not None for f in frames) else None,
    )


def _pair(frame_k, frame_next, rf_k, rf_next, points, track: bool) -> dict:
    """True motion (and the tracker's estimate) of one pair, with their times."""
    start = time.perf_counter()
    motion = true_motion(frame_k, frame_next, points)
    out = {"true_u": motion.displacement_mm, "true_e": motion.axial_strain,
           "truth_s": time.perf_counter() - start, "tracking_s": 0.0}
    if track:
        from imaging.tracking import track_pair

        start = time.perf_counter()
        est = track_pair(rf_k, rf_next, points[:, 0, 2], points[0, :, 0])
        out.update(est_u=est.displacement_mm, est_e=est.axial_strain,
                   correlation=est.correlation, tracking_s=time.perf_counter() - start,
                   tracking={"window_axial_mm": est.window_mm[0],
                             "window_lateral_mm": est.window_mm[1],
                             "strain_kernel_mm": est.kernel_mm})
    return out
