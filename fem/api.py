"""One-call deformation of a scene: :func:`solve`."""

from __future__ import annotations

import numpy as np
from mpi4py import MPI

from fem.evaluation.deformation import Deformation
from fem.linear.build import build
from phantoms.errors import SceneError
from phantoms.scene import Scene


def needs_contact_model(scene: Scene) -> bool:
    """Whether :mod:`fem.linear.contact` solves the scene: ``FEM.Patch "contact"`` or a tilted face.

    A tilted probe's prescribed face is its plane held on the footprint, which does not
    scale with depth: the contact module's bilateral variant solves it.
    """
    from phantoms.pose import MAX_TILT_DEG, push_pose

    if scene.fem.patch == "contact":
        return True
    return push_pose(scene.zone, MAX_TILT_DEG).tilt_deg > 0


def face_travel_mm(scene: Scene, deformation=None) -> np.ndarray | None:
    """(3,) travel of a tilted probe face from ``Position`` at the deformation's depth, mm.

    The zone is attached to the probe face (issue 16): under deformation it moves with
    the face, whose centre :mod:`fem.linear.contact` puts at ``Position + (d + t0) n``
    (``d`` the depth, counted from first touch; ``n`` the zone's depth direction; ``t0 <= 0``
    where the face first touches the undeformed top face, :func:`touch_offset_mm`, with the
    edge radius for ``FEM.Patch "contact"`` and 0 for the prescribed face's plane). For a
    level face ``t0 = 0`` and the displacement at ``Position`` is the face's travel: the
    thesis's rule (:func:`scatterers.probe_offset`) applies and this returns None, except
    for a contact solution (``contact_model``, :class:`fem.linear.contact.ContactDeformation`):
    its displacement evaluated at ``Position`` is the face's travel only to the mesh's
    interpolation (7 um off at 0.3 mm on a Resolution 2 test block, 0.7 um at Resolution 1),
    so it gets ``d`` along world -y exactly.

    Parameters
    ----------
    scene : phantoms.Scene
        The scene that was solved (pose, ``FEM.Footprint``, ``FEM.EdgeRadius``).
    deformation : fem.Deformation or None
        Its ``depth_mm`` and, when it has one, ``contact_model`` (else ``FEM.Patch``);
        None: depth 0, the face resting where it first touches (a sweep's reference frame).

    Returns
    -------
    (3,) ndarray of float or None
        World mm; None for a level (or only turned) face that is not a contact solution.
    """
    from fem import presets
    from fem.linear.contact import touch_offset_mm
    from fem.mesh.probe import Probe
    from fem.mesh.probe_face import edge_radius_mm
    from phantoms.pose import MAX_TILT_DEG

    footprint = presets.resolve(scene.fem).footprint_mm  # as fem.linear.contact.build
    probe = Probe.from_zone(scene.zone, scene.grid, footprint, max_tilt_deg=MAX_TILT_DEG)
    if probe.frame is None:  # level: t0 = 0
        if not hasattr(deformation, "contact_model"):
            return None
        return float(deformation.depth_mm) * np.array([0.0, -1.0, 0.0])
    patch = getattr(deformation, "contact_model", scene.fem.patch)
    radius = edge_radius_mm(scene) if patch == "contact" else 0.0
    t0 = touch_offset_mm(probe.frame, probe.width_mm / 2, probe.elevation_mm / 2, radius)
    depth = 0.0 if deformation is None else float(deformation.depth_mm)
    return (depth + t0) * np.asarray(probe.frame, float)[:, 2]


def solve(scene: Scene, *, depth_mm=None, force_n=None, comm=MPI.COMM_WORLD, model=None,
          progress=None) -> Deformation:
    """Deform a scene's block by its probe.

    Parameters
    ----------
    scene : phantoms.Scene
        Uses ``scene.fem`` for the element, mesh and solver, and
        ``scene.indentation_mm`` / ``scene.force_n`` unless overridden.
    depth_mm : float, optional
        Indentation in mm (overrides the scene).
    force_n : float, optional
        Push force in N (overrides the scene); the model is solved at unit depth and
        scaled.
    comm : MPI communicator
        Every rank must call; every rank gets the same :class:`Deformation`.
    model : str, optional
        ``linear``, ``neo-hookean`` or ``auto`` (overrides ``scene.fem.model``,
        see :mod:`fem.models`).
    progress : callable, optional
        ``progress(str)``: one line per neo-Hookean load step.

    Returns
    -------
    Deformation

    Raises
    ------
    phantoms.SceneError
        For bad settings, a probe off the top face, materials the element cannot
        take, a depth beyond the block or a failed solve.
    """
    if depth_mm is not None and force_n is not None:
        if depth_mm and force_n:
            raise SceneError("give either depth_mm or force_n, not both", "Indentation")
        depth_mm, force_n = (depth_mm, None) if depth_mm else (None, force_n)
    if depth_mm is None and force_n is None:
        depth_mm, force_n = scene.indentation_mm, scene.force_n
        if depth_mm is not None and force_n is not None:
            force_n = None  # the indentation wins, as documented in the scene format
    if depth_mm is None and force_n is None:
        raise SceneError("the scene asks for no deformation: set Indentation (mm) or Force (N)",
                         "Indentation")
    from fem import models

    if needs_contact_model(scene) and depth_mm != 0:  # issue 16: contact, or a tilted face
        from fem.linear import contact

        name = models.resolve_model(scene, model)
        if name == "neo-hookean":
            raise SceneError('FEM.Patch "contact" and tilted probes are solved with FEM.Model '
                             '"linear" only', "FEM.Model")
        solved = contact.solve(scene, depth_mm=depth_mm, force_n=force_n, comm=comm,
                               progress=progress, patch=scene.fem.patch)
        if name == "auto":  # linear only here: say so when out of its range
            reason = models.linear_only(scene, name) or "the probe is tilted (fem.linear.contact)"
            models.keep_linear(solved, reason, comm=comm)
        return solved
    if models.resolve_model(scene, model) != "linear" and depth_mm != 0:
        if depth_mm is not None:
            return models.solve_depths(scene, [float(depth_mm)], model=model, comm=comm,
                                       progress=progress)[0]
        return models.solve_force(scene, float(np.asarray(force_n)), model=model, comm=comm,
                                  progress=progress)
    model = build(scene, comm=comm)
    try:
        if depth_mm is not None:
            return model.solve(float(depth_mm))
        return model.solve_force(float(np.asarray(force_n)))
    finally:
        model.release()  # the model is not reused: free the factorisation now
