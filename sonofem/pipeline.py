"""The thesis's workflow (Figure 3.1) as functions: deformation -> scatterers -> B-mode.

``simulate(scene)`` makes one frame. The model does only what the scene needs: no
mesh and no solve without a force or a depth, and one solve for a whole depth sweep
(linear elasticity: the displacement is proportional to the depth).
"""

from __future__ import annotations

import dataclasses
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

import imaging
import scatterers
from phantoms import AcquisitionZone, Scene


@dataclass(frozen=True)
class Frame:
    """One simulated B-mode frame and what produced it.

    Attributes
    ----------
    scene : Scene
    depth_mm : float
        Probe indentation in mm (0 without deformation).
    force_n : float or None
        Reaction force on the probe in N: 0.0 at depth 0 (the probe rests on the
        surface), None for a zone pushed into undeformed tissue (no model of the force).
    zone : AcquisitionZone
        The acquisition zone in the deformed configuration.
    scatterers : scatterers.Scatterers
        Scatterers inside ``zone``, world coordinates in mm.
    probe_positions_mm : (N, 3) ndarray
        The same scatterers in the probe frame (lateral, elevation, depth), mm.
    image : imaging.Image
        RF, envelope and B-mode (dB) arrays with their axes in mm.
    deformation : object or None
        The ``fem`` deformation used (None for a reference frame).
    timings_s : dict
        Wall time of each stage in seconds.
    """

    scene: Scene
    depth_mm: float
    force_n: float | None
    zone: AcquisitionZone
    scatterers: scatterers.Scatterers
    probe_positions_mm: np.ndarray
    image: imaging.Image
    deformation: object | None = None
    timings_s: dict = field(default_factory=dict)


def solve_deformation(scene: Scene, *, depth_mm=None, force_n=None, comm=None, progress=None):
    """The scene's deformation, or None when the scene asks for none.

    Parameters
    ----------
    scene : Scene
    depth_mm, force_n : float, optional
        Override the scene's ``Indentation`` (mm) or ``Force`` (N).
    comm : mpi4py communicator, optional
        Defaults to ``MPI.COMM_WORLD``; the solve is collective.
    progress : callable, optional
        ``progress(str)``: one line per neo-Hookean load step (``FEM.Model``).

    Returns
    -------
    fem.Deformation or None
    """
    if depth_mm is None and force_n is None:
        depth_mm, force_n = scene.indentation_mm, scene.force_n
    if not depth_mm and not force_n:
        return None
    import fem  # dolfinx only when a solve is needed

    kwargs = {} if comm is None else {"comm": comm}
    return fem.solve(scene, depths=depth_mm, forces=force_n, progress=progress, **kwargs)


def simulate(
    scene: Scene, *, deform: bool = True, deformation=None, depth_mm=None, force_n=None, comm=None
) -> Frame:
    """Simulate one B-mode frame of ``scene``.

    Parameters
    ----------
    scene : Scene
    deform : bool
        False gives the thesis's "previous work" image: the zone pushed ``depth``
        mm into *undeformed* tissue (no solve when the depth is known; a Force
        scene still needs one solve to know how deep the probe went).
    deformation : fem.Deformation, optional
        A deformation solved earlier (e.g. ``previous.scaled(k)`` in a sweep).
    depth_mm, force_n : float, optional
        Override the scene's load.
    comm : mpi4py communicator, optional
        For the solve.

    Returns
    -------
    Frame
    """
    timings = {}
    start = time.perf_counter()
    if deformation is None and (deform or (depth_mm is None and _wants_force(scene, force_n))):
        deformation = solve_deformation(scene, depth_mm=depth_mm, force_n=force_n, comm=comm)
        if deformation is not None:
            timings["deformation"] = time.perf_counter() - start
    if deformation is not None and "deformation" not in timings:  # solved by the caller
        timings.update({f"fem_{k.removesuffix('_s')}": v for k, v in deformation.timings.items()})
    grid, zone, weight = scene.grid, scene.zone, scene.phantom.weight
    start = time.perf_counter()
    if deform:
        depth = 0.0 if deformation is None else float(deformation.depth_mm)
    elif depth_mm is not None:
        depth = float(depth_mm)
    elif deformation is not None:
        depth = float(deformation.depth_mm)
    else:
        depth = float(scene.indentation_mm or 0.0)
    if deform and depth != 0:
        scat, zone = scatterers.deformed_frame(
            grid,
            zone,
            deformation.displacement_at,
            deformation.max_abs_displacement_mm,
            weight=weight,
            probe_offset_mm=_face_travel_mm(scene, deformation),
        )
    else:
        if depth != 0:
            zone = zone.moved(depth * zone.depth_direction)
        scat = scatterers.extract(grid, zone, weight=weight)
    probe = scat.in_probe_frame(zone)
    timings["scatterers"] = time.perf_counter() - start
    start = time.perf_counter()
    image = imaging.simulate_image(  # Imaging.Model: convolution or simus
        probe,
        scat.amplitudes,
        width_mm=zone.width_mm,
        depth_mm=zone.depth_mm,
        settings=scene.imaging,
    )
    timings["bmode"] = time.perf_counter() - start
    moved = deform and depth != 0
    return Frame(
        scene=scene,
        depth_mm=depth,
        force_n=float(deformation.reaction_force_n) if moved else (0.0 if depth == 0 else None),
        zone=zone,
        scatterers=scat,
        probe_positions_mm=probe,
        image=image,
        deformation=deformation if moved else None,
        timings_s=timings,
    )


def _face_travel_mm(scene: Scene, deformation):
    """Where a tilted face took the zone (:func:`fem.api.face_travel_mm`), mm; None if level.

    A level (or only turned) prescribed face keeps the thesis's rule, the zone moved by
    the displacement at ``Position`` along the depth axis (that displacement is the face's
    travel there), without importing fem; a tilted face and a contact solution move it
    along the face's axis by the face's travel.
    """
    if not _tilted(scene) and getattr(deformation, "contact_model", None) is None:
        return None
    from fem.api import face_travel_mm

    return face_travel_mm(scene, deformation)


def _tilted(scene: Scene) -> bool:
    """Whether the probe face is tilted (rocked or fanned) off level."""
    from phantoms.errors import SceneError
    from phantoms.pose import push_pose

    try:
        return push_pose(scene.zone, 90.0).tilt_deg > 0
    except SceneError:  # a pose fem does not press (e.g. lateral along y): not pressed tilted
        return False


def _resting_frame(scene: Scene) -> Frame:
    """The depth-0 frame of a deformation sweep: the probe rests on the undeformed surface.

    A level face rests at ``Position``; a tilted one where it first touches, the zone at
    ``Position + t0 n`` (:func:`fem.api.face_travel_mm` at depth 0), so that every frame of
    the sweep has the zone where the face is.
    """
    if not _tilted(scene):
        return simulate(scene, deform=False, depth_mm=0.0)
    from fem.api import face_travel_mm

    rested = dataclasses.replace(scene, zone=scene.zone.moved(face_travel_mm(scene)))
    return dataclasses.replace(simulate(rested, deform=False, depth_mm=0.0), scene=scene)


def _wants_force(scene: Scene, force_n) -> bool:
    return bool(force_n) or (scene.indentation_mm is None and bool(scene.force_n))


def sweep_forces(scene: Scene, forces_n, *, comm=None, progress=None) -> list[Frame]:
    """Frames at several forces from one solve or load path (:func:`fem.solve`).

    Linear: depth = force / stiffness of one solve; neo-Hookean (``FEM.Model``): one
    load path through every force's depth.

    Parameters
    ----------
    scene : Scene
    forces_n : sequence of float
        Probe forces in N, each >= 0.
    comm : mpi4py communicator, optional
    progress : callable, optional
        ``progress(message)`` before each frame.

    Returns
    -------
    list of Frame
        One frame per force, ``frame.force_n`` equal to it; force 0 is the reference.
    """
    forces = [float(f) for f in forces_n]
    progress = progress or (lambda message: None)
    solved = {}
    positive = sorted({f for f in forces if f > 0})
    if positive:
        with warnings.catch_warnings():  # each force's frame checks its own depth
            warnings.filterwarnings("ignore", message=r"min det\(I \+ grad u\)")
            import fem  # one linear solve or one load path (fem.plan decides which)

            kwargs = {} if comm is None else {"comm": comm}
            solved = dict(zip(positive, fem.solve(scene, forces=positive, progress=progress,
                                                  **kwargs), strict=True))
    frames = []
    for i, f in enumerate(forces):
        progress(f"frame {i + 1}/{len(forces)}: force {f:g} N")
        if f == 0:
            frames.append(_resting_frame(scene))
        else:  # (re)checks its linear range
            frames.append(simulate(scene, deformation=solved[f].scaled(1.0)))
    return frames


def sweep(scene: Scene, depths_mm, *, deform: bool = True, comm=None,
          progress=None) -> list[Frame]:
    """Frames at several indentation depths from a single solve.

    Parameters
    ----------
    scene : Scene
    depths_mm : sequence of float
        Indentation depths in mm, each >= 0.
    deform : bool
        False: the zone pushed into undeformed tissue (no solve at all).
    comm : mpi4py communicator, optional
        For the solve; with several ranks the frames are then shared among them
        (:func:`sonofem.ranks.share`) and gathered, so every rank returns them all.
    progress : callable, optional
        ``progress(message)`` is called before each frame (the CLI's stage lines).

    Returns
    -------
    list of Frame
        One frame per depth; depth 0 is the reference frame.
    """
    from sonofem.ranks import portable_frame, share

    progress = progress or (lambda message: None)
    depths = [float(d) for d in depths_mm]
    if not deform:
        def undeformed(i):
            progress(f"frame {i + 1}/{len(depths)}: depth {depths[i]:g} mm (undeformed)")
            return simulate(scene, deform=False, depth_mm=depths[i])

        return share(comm, len(depths), undeformed)  # under MPI: frames shared among ranks
    deepest = max(depths)
    solved = {}
    if deepest > 0:
        # the linear-range check of each depth is made once, by its frame, in the order given
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=r"min det\(I \+ grad u\)")
            import fem  # one linear solve, or one neo-Hookean load path through every depth

            positive = sorted({d for d in depths if d > 0})
            kwargs = {} if comm is None else {"comm": comm}
            solved = dict(zip(positive, fem.solve(scene, depths=positive, progress=progress,
                                                  **kwargs), strict=True))
    def frame(i):
        d = depths[i]
        progress(f"frame {i + 1}/{len(depths)}: depth {d:g} mm")
        if d == 0:  # depth 0: the probe rests on the surface
            return _resting_frame(scene)
        return simulate(scene, deformation=solved[d].scaled(1.0))  # (re)checks its range

    # under MPI the frames are shared among the ranks and gathered; a frame from another
    # rank gets this rank's own (equal) deformation back: every rank has the solution
    frames = share(comm, len(depths), frame, pack=portable_frame)
    return [f if f.deformation is None or hasattr(f.deformation, "displacement_at")
            else dataclasses.replace(f, deformation=solved[d])
            for f, d in zip(frames, depths, strict=True)]
