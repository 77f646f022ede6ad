"""Which constitutive model solves a scene: ``FEM.Model`` = linear, neo-hookean or auto.

``auto`` solves the linear model first (one factorisation, any depth) and switches
to the neo-Hookean model (:mod:`fem.hyperelastic.model`) when the linear solution is out
of its range: when its compression outside the footprint's rim layer,
``1 - min det(I + grad u)``, exceeds :data:`AUTO_MAX_COMPRESSION`. It says so in one
line on stderr with the figure that decided. ``auto`` is the default (issue 13).

Where the neo-Hookean model cannot press the scene (:func:`linear_only`: a turned or
tilted probe, ``FEM.Patch "contact"``, ``FEM.Element`` P1, P2 with ``nu >= 0.499``) or its
load path stops short of the depth, ``auto`` keeps the linear solution and, when that is
out of its range, says so in one stderr line naming why (the frame's ``fem_model`` is
``linear``). An explicit ``"neo-hookean"`` is refused for such scenes instead.
"""

from __future__ import annotations

import sys
import warnings
from dataclasses import replace

import numpy as np
from mpi4py import MPI

from fem import presets
from fem.evaluation.deformation import FemSolverError, LinearRangeWarning
from fem.hyperelastic.mixed import MixedHyperelasticFEM
from fem.hyperelastic.model import MAX_NU, HyperelasticFEM
from fem.mesh.contact_band import ROUNDED_FACE_PRESETS, contact_axes
from fem.mesh.probe import Probe
from fem.mesh.probe_face import contact_margin_mm, edge_radius_mm
from fem.mesh.volume import Volume
from phantoms.errors import SceneError
from phantoms.scene import AUTO_MAX_COMPRESSION as SCENE_AUTO_MAX_COMPRESSION
from phantoms.scene import MODELS, Scene

AUTO_MAX_COMPRESSION = SCENE_AUTO_MAX_COMPRESSION
"""``auto`` keeps the linear model while ``1 - min det(I + grad u) <= 0.07`` outside the rim
layer. Measured (docs/bench-hyperelastic.md, thesis homogeneous scene, sharp patch): the
zone's scatterers move 15 um (max) differently in the two models at 0.5 mm, where the linear
compression is 0.022, and 52 um at 1 mm, where it is 0.074: the balanced preset's 50 um
accuracy target is reached at a compression of about 0.07."""


def resolve_model(scene: Scene, model=None) -> str:
    """``model`` or the scene's ``FEM.Model``, checked."""
    name = model or scene.fem.model or "auto"
    if name not in MODELS:
        raise SceneError(f"unknown model {name!r}; use one of {list(MODELS)}", "FEM.Model")
    return name


def build_hyperelastic(scene: Scene, max_depth_mm: float, *, comm=MPI.COMM_WORLD,
                       **overrides) -> HyperelasticFEM:
    """The neo-Hookean model of a scene, meshed for depths up to ``max_depth_mm``.

    With a rounded face and a preset of :data:`ROUNDED_FACE_PRESETS` the mesh is the
    linear model's of the preset named there; otherwise the preset's with a band of small
    elements wherever the rounded face touches at ``max_depth_mm`` (:mod:`fem.mesh.contact_band`).
    """
    from fem.mesh.symmetry import detect_symmetry

    settings = replace(scene.fem, **overrides) if overrides else scene.fem
    r = presets.resolve(settings)
    radius = edge_radius_mm(replace(scene, fem=settings))
    probe = Probe.from_zone(scene.zone, scene.grid, r.footprint_mm)
    symmetry = detect_symmetry(scene, probe) if r.symmetry else (False, False)
    sizes, margin = r.sizes, contact_margin_mm(max_depth_mm, radius)
    if radius > 0 and settings.preset in ROUNDED_FACE_PRESETS:
        coarse = replace(settings, preset=ROUNDED_FACE_PRESETS[settings.preset])
        sizes, margin = presets.resolve(coarse).sizes, 0.0
    axes = contact_axes(scene.grid, scene.phantom, probe, sizes, symmetry, margin)
    volume = Volume(scene.grid, scene.phantom, probe, sizes, symmetry=symmetry,
                    axes_mm=axes, comm=comm)
    cls = hyperelastic_class(scene.phantom, settings.element)
    element = "TH" if cls is MixedHyperelasticFEM else (settings.element or "P2")
    return cls(volume, element=element, contact=r.contact, edge_radius_mm=radius)


def hyperelastic_class(phantom, element=None):
    """The neo-Hookean model for these materials: P2 displacement, or mixed P2-P1 (Taylor-Hood).

    ``FEM.Element`` ``"TH"``, or no element and some ``nu >= 0.499``
    (:data:`fem.hyperelastic.model.MAX_NU`), give
    :class:`fem.hyperelastic.mixed.MixedHyperelasticFEM`;
    ``nu > 0.5`` is refused by its material check.

    Raises
    ------
    phantoms.SceneError
        ``FEM.Element`` ``"P1"`` (the neo-Hookean model is P2 or Taylor-Hood), or ``"P2"``
        with ``nu >= 0.499``.
    """
    if element not in (None, "P2", "TH"):
        raise SceneError(f"the neo-Hookean model uses P2 displacement (or TH), not {element}; "
                         'remove FEM.Element or set it to "P2" or "TH"', "FEM.Element")
    nu_name, nu = max(((name, nu) for name, _, nu in phantom.materials()), key=lambda m: m[1])
    if element == "TH" or (element is None and nu >= MAX_NU):
        return MixedHyperelasticFEM
    if nu >= MAX_NU:
        raise SceneError(f"the neo-Hookean model with FEM.Element {element!r} (displacement only) "
                         f"needs nu < {MAX_NU}, got {nu}; remove FEM.Element (the mixed P2-P1 "
                         'form is used) or set it to "TH"', f"{nu_name}.nu")
    return HyperelasticFEM


def _announce(comm, text: str) -> None:
    if comm.rank == 0:
        print(f"sonofem: {text}", file=sys.stderr, flush=True)


def linear_out_of_range(deformation) -> tuple[bool, float]:
    """Whether ``auto`` switches away from this linear deformation, and the deciding figure.

    Returns
    -------
    (bool, float)
        The decision and the compression ``1 - min det(I + grad u)`` outside the rim layer.
    """
    compression = 1.0 - float(deformation.min_jacobian)
    return compression > AUTO_MAX_COMPRESSION, compression


def linear_only(scene: Scene, model=None) -> str | None:
    """Why ``auto`` must keep the linear model for this scene, or None.

    :func:`phantoms.preflight.linear_only` (pose, contact patch), plus materials the
    displacement-only neo-Hookean element cannot take (``FEM.Element`` P1/P2 with
    ``nu >= 0.499``). No mesh, no solve.
    """
    from phantoms.preflight import linear_only as pose_reason

    settings = scene.fem if model is None else replace(scene.fem, model=model)
    reason = pose_reason(replace(scene, fem=settings))
    if reason is None:
        try:
            hyperelastic_class(scene.phantom, settings.element)
        except SceneError as exc:
            reason = f"the neo-Hookean model cannot take these materials ({exc})"
    return reason


def keep_linear(deformation, reason: str, *, comm=MPI.COMM_WORLD) -> bool:
    """``auto`` on a scene the neo-Hookean model cannot press: announce when out of range.

    Parameters
    ----------
    deformation : fem.Deformation
        The linear solution (at the deepest depth or strongest force).
    reason : str
        Why the neo-Hookean model is not used (:func:`linear_only`).
    comm : MPI communicator

    Returns
    -------
    bool
        Whether the linear solution is out of its range (and the line was printed).
    """
    out, compression = linear_out_of_range(deformation)
    if out:
        _announce(comm, f"FEM.Model auto: linear compression 1 - min det(I + grad u) = "
                        f"{compression:.3f} > {AUTO_MAX_COMPRESSION} at "
                        f"{deformation.depth_mm:.3g} mm, but {reason}: keeping the linear model")
    return out


def _replay(caught) -> None:
    for w in caught:
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)


def _nonlinear_failed(comm, linear, exc) -> None:
    _announce(comm, f"FEM.Model auto: the neo-Hookean model failed ({exc}); keeping the linear "
                    f"solution (compression {linear_out_of_range(linear)[1]:.3f} at "
                    f"{linear.depth_mm:.3g} mm, out of its range)")


def solve_depths(scene: Scene, depths_mm, *, model=None, comm=MPI.COMM_WORLD, progress=None):
    """Deformations at several depths: one linear solve, or one neo-Hookean load path.

    ``auto`` decides once, from the linear solution at the deepest depth; it keeps the
    linear one (scaled) where the neo-Hookean model cannot go (:func:`linear_only`) or
    fails (``FemSolverError``), saying so on stderr.

    Parameters
    ----------
    scene : Scene
    depths_mm : sequence of float
        Depths > 0, mm.
    model : str, optional
        Overrides ``scene.fem.model``.
    comm : MPI communicator
    progress : callable, optional
        One line per neo-Hookean load step.

    Returns
    -------
    list of fem.Deformation
    """
    from fem.linear.build import build

    depths = [float(d) for d in depths_mm]
    name = resolve_model(scene, model)
    deepest, caught = None, []
    if name != "neo-hookean":
        linear = build(scene, comm=comm)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", LinearRangeWarning)
            try:
                deepest = linear.solve(max(depths))
            finally:
                linear.release()
        reason = linear_only(scene, name) if name == "auto" else None
        if name == "linear" or not linear_out_of_range(deepest)[0] or (
                reason and keep_linear(deepest, reason, comm=comm)):
            _replay(caught)
            return [deepest.scaled(d / max(depths)) for d in depths]
        _announce(comm, _switch_text(deepest))
    hyper = build_hyperelastic(scene, max(depths), comm=comm)
    try:
        return hyper.solve_path(depths, progress=progress)
    except FemSolverError as exc:
        if deepest is None:
            raise
        _nonlinear_failed(comm, deepest, exc)
        _replay(caught)
        return [deepest.scaled(d / max(depths)) for d in depths]
    finally:
        hyper.release()


def _switch_text(linear) -> str:
    compression = linear_out_of_range(linear)[1]
    return (f"FEM.Model auto: linear compression 1 - min det(I + grad u) = {compression:.3f} > "
            f"{AUTO_MAX_COMPRESSION} at {linear.depth_mm:.3g} mm, solving neo-Hookean")


def solve_force(scene: Scene, force_n: float, *, model=None, comm=MPI.COMM_WORLD,
                progress=None):
    """The deformation whose reaction force is ``force_n`` (N) under the scene's model.

    ``auto`` as :func:`solve_depths`, from the linear solution at that force.
    """
    from fem.linear.build import build

    name = resolve_model(scene, model)
    guess = d = None
    caught = []
    if name != "neo-hookean":
        linear = build(scene, comm=comm)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", LinearRangeWarning)
            try:
                d = linear.solve_force(float(np.asarray(force_n)))
            finally:
                linear.release()
        reason = linear_only(scene, name) if name == "auto" else None
        if name == "linear" or not linear_out_of_range(d)[0] or (
                reason and keep_linear(d, reason, comm=comm)):
            _replay(caught)
            return d
        _announce(comm, _switch_text(d))
        guess = d.depth_mm
    height = scene.grid.dimension_mm[1]
    reach = min(0.95 * height, 2.0 * guess) if guess else 0.95 * height
    hyper = build_hyperelastic(scene, reach, comm=comm)
    try:
        return hyper.solve_force(float(force_n), progress=progress)
    except FemSolverError as exc:
        if d is None:
            raise
        _nonlinear_failed(comm, d, exc)
        _replay(caught)
        return d
    finally:
        hyper.release()


def solve_forces(scene, forces_n, *, model=None, comm=MPI.COMM_WORLD, progress=None):
    """Deformations of a scene at several push forces under its ``FEM.Model``.

    Linear: one solve at the strongest force, scaled to each (no re-solve). ``auto``:
    the linear solution at the strongest force decides (:func:`fem.models.linear_out_of_range`).
    Neo-Hookean: one load path through every force (:func:`walk_forces`).

    Parameters
    ----------
    scene : phantoms.Scene
    forces_n : sequence of float
        Push forces, N (> 0).
    model : str, optional
        Overrides ``scene.fem.model``.
    comm : MPI communicator
    progress : callable, optional
        One line per neo-Hookean load step.

    Returns
    -------
    list of fem.Deformation
        In the order of ``forces_n``.
    """
    from fem.hyperelastic.force_path import walk_forces
    from fem.linear.build import build

    forces = [float(f) for f in forces_n]
    strongest = max(forces)
    name = resolve_model(scene, model)
    guess = None
    if name != "neo-hookean":
        linear = build(scene, comm=comm)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", LinearRangeWarning)
            try:
                deepest = linear.solve_force(strongest)
            finally:
                linear.release()
        if name == "linear" or not linear_out_of_range(deepest)[0]:
            for w in caught:
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
            return [deepest.scaled(f / strongest) for f in forces]
        _announce(comm, _switch_text(deepest))
        guess = deepest.depth_mm
    height = scene.grid.dimension_mm[1]
    reach = min(0.95 * height, 2.0 * guess) if guess else 0.95 * height
    hyper = build_hyperelastic(scene, reach, comm=comm)
    try:
        return walk_forces(hyper, forces, progress=progress)
    finally:
        hyper.release()
