"""The one entry point of fem: :func:`solve` a scene at depths or forces.

:func:`solve` makes the scene's :class:`fem.plan.Plan` (the one model decision, before any
mesh) and runs its route: the linear model, the contact model, the neo-Hookean model, or
``auto`` (the linear model, then the neo-Hookean one when :func:`fem.models.linear_out_of_range`
finds the linear solution out of its range; that runtime check is made here only).
Every result has the :class:`fem.evaluation.deformation.Deformation` protocol
(``displacement_at``, ``gradient_at``, ``reaction_force_n``, ``min_jacobian``, ``depth_mm``,
``scaled``).
"""

from __future__ import annotations

import warnings

import numpy as np
from mpi4py import MPI

from fem import models
from fem.evaluation.deformation import FemSolverError, LinearRangeWarning
from fem.linear.build import build
from fem.plan import Plan, make_plan
from phantoms.errors import SceneError
from phantoms.scene import Scene


def face_travel_mm(scene: Scene, deformation=None) -> np.ndarray | None:
    """(3,) travel of a tilted probe face from ``Position`` at the deformation's depth, mm.

    The zone is attached to the probe face (issue 16): under deformation it moves with
    the face, whose centre :mod:`fem.linear.contact` puts at ``Position + (d + t0) n``
    (``d`` the depth, counted from first touch; ``n`` the zone's depth direction; ``t0 <= 0``
    where the face first touches the undeformed top face, :func:`touch_offset_mm`, with the
    edge radius for ``FEM.Patch "contact"`` and 0 for the prescribed face's plane). For a
    level face ``t0 = 0`` and the displacement at ``Position`` is the face's travel: the
    thesis's rule (:func:`scatterers.probe_offset`) applies and this returns None, except
    for a contact solution (``contact_model``, a ``ContactDeformation``, fem/evaluation/):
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
    from fem.mesh.probe import Probe
    from fem.mesh.probe_face import edge_radius_mm, touch_offset_mm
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


def _loads(scene: Scene, depths, forces):
    """(kind ``depth``/``force``, values, single) of a call of :func:`solve`."""
    if depths is not None and forces is not None:
        if np.any(np.asarray(depths, float)) and np.any(np.asarray(forces, float)):
            raise SceneError("give either depths or forces, not both", "Indentation")
        depths, forces = (depths, None) if np.any(np.asarray(depths, float)) else (None, forces)
    if depths is None and forces is None:
        depths, forces = scene.indentation_mm, scene.force_n
        if depths is not None and forces is not None:
            forces = None  # the indentation wins, as documented in the scene format
    if depths is None and forces is None:
        raise SceneError("the scene asks for no deformation: set Indentation (mm) or Force (N)",
                         "Indentation")
    kind, given = ("depth", depths) if depths is not None else ("force", forces)
    single = np.ndim(given) == 0
    values = [float(v) for v in np.atleast_1d(np.asarray(given, float))]
    if not values:
        raise SceneError(f"no {kind}s given", "Indentation")
    return kind, values, single


def solve(scene: Scene, depths=None, forces=None, *, comm=MPI.COMM_WORLD, model=None,
          progress=None, plan: Plan | None = None):
    """Deform a scene's block by its probe: at one or several depths, or forces.

    Parameters
    ----------
    scene : phantoms.Scene
        Uses ``scene.fem`` for the model, element, mesh and solver, and
        ``scene.indentation_mm`` / ``scene.force_n`` when neither ``depths`` nor ``forces``
        is given (the indentation wins when both are set).
    depths : float or sequence of float, optional
        Indentation depths, mm (>= 0): one solve (linear: scaled to each depth) or one
        neo-Hookean load path through them all.
    forces : float or sequence of float, optional
        Push forces, N (> 0), instead of depths.
    comm : MPI communicator
        Every rank must call; every rank gets the same deformations.
    model : str, optional
        ``linear``, ``neo-hookean`` or ``auto``: overrides ``FEM.Model``
        (:func:`fem.plan.make_plan`).
    progress : callable, optional
        ``progress(str)``: one line per nonlinear load step.
    plan : fem.plan.Plan, optional
        A plan made by the caller (default: :func:`fem.plan.make_plan` of the scene).

    Returns
    -------
    Deformation or list of Deformation
        One for a scalar (or the scene's load), else one per value, in the given order.

    Raises
    ------
    phantoms.SceneError
        For bad settings (from the plan, before any mesh), a probe off the top face,
        materials the element cannot take, a depth beyond the block or a failed solve.
    """
    kind, values, single = _loads(scene, depths, forces)
    if kind == "depth" and max(values) == 0:  # the probe resting on the surface
        linear = build(scene, comm=comm)
        try:
            out = [linear.solve(0.0) for _ in values]
        finally:
            linear.release()
        return out[0] if single else out
    if plan is None:
        sweep = "frame" if single else f"{kind}-sweep"
        plan = make_plan(scene, model=model, kind=sweep, deform=True)
    run = {"linear": _linear, "contact": _contact, "neo-hookean": _neo_hookean,
           "auto": _linear}.get(plan.route)
    if run is None:
        raise SceneError(f"fem.solve does not run a plan of route {plan.route!r} "
                         f"(kind {plan.kind})", "FEM.Model")
    if plan.route == "neo-hookean":
        solved = run(scene, kind, values, single, comm=comm, progress=progress)
        return solved[0] if single else solved
    with warnings.catch_warnings(record=True) as caught:  # said once auto has decided
        warnings.simplefilter("always", LinearRangeWarning)
        solved = run(scene, kind, values, single, comm=comm, progress=progress)
    first = max(solved, key=lambda d: d.depth_mm)  # the linear solution at the strongest load
    if plan.may_switch or plan.keep_linear:
        out, compression = models.linear_out_of_range(first)  # auto's runtime check: here only
        if out and plan.keep_linear:
            models.announce(comm, f"FEM.Model auto: linear compression 1 - min det(I + grad u) "
                                  f"= {compression:.3f} > {models.AUTO_MAX_COMPRESSION} at "
                                  f"{first.depth_mm:.3g} mm, but {plan.keep_linear}: keeping "
                                  "the linear model")
        elif out and plan.may_switch:
            models.announce(comm, f"FEM.Model auto: linear compression 1 - min det(I + grad u) "
                                  f"= {compression:.3f} > {models.AUTO_MAX_COMPRESSION} at "
                                  f"{first.depth_mm:.3g} mm, solving neo-Hookean")
            try:
                solved = _neo_hookean(scene, kind, values, single, comm=comm,
                                      progress=progress, guess_mm=first.depth_mm)
                return solved[0] if single else solved
            except FemSolverError as exc:
                models.announce(comm, f"FEM.Model auto: the neo-Hookean model failed ({exc}); "
                                      f"keeping the linear solution (compression "
                                      f"{compression:.3f} at {first.depth_mm:.3g} mm, out of "
                                      "its range)")
    _replay(caught)
    return solved[0] if single else solved


def _replay(caught) -> None:
    for w in caught:
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)


def _linear(scene, kind, values, single, *, comm, progress=None):
    """The linear model: one solve at the strongest load, scaled to the others."""
    model = build(scene, comm=comm)
    try:
        strongest = max(values)
        if kind == "depth":
            first = model.solve(strongest)
        else:
            first = model.solve_force(strongest)
    finally:
        model.release()  # the model is not reused: free the factorisation now
    if single:
        return [first]
    return [first.scaled(v / strongest) for v in values]


def _contact(scene, kind, values, single, *, comm, progress=None):
    """The contact model (fem.linear.contact): one mesh, one solve per depth (or a force)."""
    from fem.linear import contact

    if kind == "force":
        if not single:
            raise SceneError('a force sweep is not solved for FEM.Patch "contact" or a tilted '
                             "probe; sweep depths", "--forces")
        reach = 0.95 * float(scene.grid.dimension_mm[1])
        model = contact.build(scene, min(reach, 5.0), comm=comm, patch=scene.fem.patch)
        try:
            return [model.solve_force(values[0], progress=progress, max_depth_mm=reach)]
        finally:
            model.release()
    model = contact.build(scene, max(values), comm=comm, patch=scene.fem.patch)
    try:
        return [model.solve(d, progress=progress) for d in values]
    finally:
        model.release()


def _neo_hookean(scene, kind, values, single, *, comm, progress=None, guess_mm=None):
    """The neo-Hookean model: one load path through the depths (or forces)."""
    if kind == "depth":
        hyper = models.build_hyperelastic(scene, max(values), comm=comm)
        try:
            return hyper.solve_path(values, progress=progress)
        finally:
            hyper.release()
    from fem.hyperelastic.force_path import walk_forces

    height = scene.grid.dimension_mm[1]
    reach = min(0.95 * height, 2.0 * guess_mm) if guess_mm else 0.95 * height
    hyper = models.build_hyperelastic(scene, reach, comm=comm)
    try:
        if single:
            return [hyper.solve_force(values[0], progress=progress)]
        return walk_forces(hyper, values, progress=progress)
    finally:
        hyper.release()
