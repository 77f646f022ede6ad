"""Steps 2-5 of a real-time frame, shared by the linear and the reduced responses.

:func:`zone_at` moves the scene's acquisition zone to a probe position on the top face;
:func:`image_frame` makes the frame there: the scatterers of the moved zone (moved by the
deformation, thesis steps 2-5) and the B-mode. :mod:`sonofem.realtime` (the condensed
linear response) and :mod:`sonofem.realtime_reduced` (the trained neo-Hookean one) both
end their frames here, so neither imports the other's module for it.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

import imaging
import scatterers
from phantoms import Scene
from sonofem.pipeline import Frame


def zone_at(scene: Scene, centre_xz_mm):
    """The scene's acquisition zone moved so its position is ``centre_xz_mm`` on the top face."""
    x, z = centre_xz_mm
    target = np.array([x, scene.grid.dimension_mm[1], z], dtype=float)
    return scene.zone.moved(target - np.asarray(scene.zone.position_mm, float))


def image_frame(scene: Scene, zone, deformation, depth_mm: float, force_n, timings, *,
                deformed=None) -> Frame:
    """Thesis steps 2-5 of a real-time frame: scatterers of the moved zone, B-mode.

    Parameters
    ----------
    scene : Scene
    zone : phantoms.AcquisitionZone
        The zone at the probe's position (:func:`zone_at`).
    deformation : object or None
        ``displacement_at`` and ``max_abs_displacement_mm``; None: undeformed tissue.
    depth_mm : float
        Indentation, mm.
    force_n : float or None
        The frame's force, N.
    timings : dict
        Stage times so far (s); ``scatterers`` and ``bmode`` are added.
    deformed : (Scatterers, AcquisitionZone), optional
        Steps 2-5 already made by the caller (the reduced response's own update,
        :func:`sonofem.realtime_reduced.deformed_scatterers`; its time is in
        ``timings["scatterers"]``); default :func:`scatterers.deformed_frame`.

    Returns
    -------
    sonofem.pipeline.Frame
    """
    start = time.perf_counter() - timings.get("scatterers", 0.0)
    weight = scene.phantom.weight
    if deformed is not None:
        scat, zone_def = deformed
    elif deformation is not None:
        scat, zone_def = scatterers.deformed_frame(
            scene.grid, zone, deformation.displacement_at, deformation.max_abs_displacement_mm,
            weight=weight,
        )
    else:
        scat, zone_def = scatterers.extract(scene.grid, zone, weight=weight), zone
    probe = scat.in_probe_frame(zone_def)
    timings["scatterers"] = time.perf_counter() - start
    start = time.perf_counter()
    image = imaging.simulate_bmode(probe, scat.amplitudes, width_mm=zone.width_mm,
                                   depth_mm=zone.depth_mm, settings=scene.imaging)
    timings["bmode"] = time.perf_counter() - start
    return Frame(
        scene=replace(scene, zone=zone),
        depth_mm=float(depth_mm),
        force_n=force_n,
        zone=zone_def,
        scatterers=scat,
        probe_positions_mm=probe,
        image=image,
        deformation=deformation,
        timings_s=timings,
    )
