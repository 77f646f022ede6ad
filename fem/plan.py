"""The one decision of how a scene is solved: :func:`make_plan` -> :class:`Plan`.

Made once, from the scene and the command line's overrides (``--model``, ``--preset``) and
the kind of command (a frame, a depth or force sweep, a probe path, elastography, bench),
before any mesh: which model (``FEM.Model`` linear, neo-hookean or auto), which element,
patch, pose, solver and symmetry, and why. Combinations no model solves are refused here,
with one :class:`phantoms.SceneError` naming the field. :func:`fem.solve`, the pipeline,
``sonofem validate`` (which prints :meth:`Plan.lines`), real time, elastography and bench
read the plan; ``"auto"`` is compared in this module only.

The part of ``auto`` that needs a solution, the linear compression check
(:func:`fem.models.linear_out_of_range`), is made at run time by :func:`fem.api.solve`.

No dolfinx here: ``sonofem validate`` imports this module without it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from fem import presets
from fem.mesh.axes import build_axes
from fem.mesh.probe import Probe
from fem.mesh.symmetry import detect_symmetry
from fem.solvers import memory
from fem.solvers.limits import MAX_DIRECT_DOFS, tensor_mesh_dofs
from phantoms.errors import SceneError
from phantoms.pose import MAX_TILT_DEG, neo_hookean_tilt_message, push_pose
from phantoms.scene import AUTO_MAX_COMPRESSION, MODELS, Scene

KINDS = ("frame", "depth-sweep", "force-sweep", "path", "elastography", "bench")
"""What the plan is made for: one frame (``run``, :func:`fem.solve` at one load), a sweep of
depths or forces (``sweep``), a probe path (``sweep --path``: the precomputed linear probe
response), elastography, bench (the linear model's configurations)."""

ROUTES = ("none", "linear", "contact", "neo-hookean", "auto", "realtime")
"""Which solver a plan takes: no solve, the linear model (:mod:`fem.linear.model`), the contact
model (:mod:`fem.linear.contact`), the neo-Hookean model (:mod:`fem.hyperelastic`), ``auto``
(the linear model, then the neo-Hookean one when the linear solution is out of its range),
the precomputed probe response (:mod:`fem.realtime`)."""

MAX_NU = 0.499
"""Largest Poisson ratio the displacement-only (P2) neo-Hookean element takes: it locks as
``nu -> 0.5``; from ``MAX_NU`` on, the mixed P2-P1 (Taylor-Hood) form is used."""


NEAR_INCOMPRESSIBLE_SOLVER = "cg-hypre"
"""``auto``'s iterative solver for P2 when some ``nu >= MAX_NU``: measured on the thesis
scene's 27,531 dofs (docs/bench-fem.md), nu = 0.4999: BoomerAMG 906 CG iterations, GAMG
not converged in 1,000 (1e-7 reached); at nu = 0.499 319 against 649 (the same time).
BoomerAMG is now ``auto``'s iterative solver at every ``nu`` (``fem.solvers.memory.ITERATIVE``:
fewer iterations, less memory); this keeps it for these scenes if that order changes."""


@dataclass(frozen=True)
class Choice:
    """One decided value and the reason for it.

    Attributes
    ----------
    value : object
    reason : str
    """

    value: object
    reason: str


@dataclass(frozen=True)
class Plan:
    """How a scene is solved, decided once before any mesh (:func:`make_plan`).

    Attributes
    ----------
    kind : str
        One of :data:`KINDS`.
    requested : str
        The ``FEM.Model`` asked for (scene or ``--model``): ``auto``, ``linear`` or
        ``neo-hookean``.
    route : str
        One of :data:`ROUTES`: which solver runs.
    model : Choice
        ``linear``, ``neo-hookean``, ``auto`` (linear first, the runtime check may switch)
        or ``none``, and why.
    element : Choice
        The first solve's element (``P1``, ``P2`` or ``TH``); ``value`` None without a solve.
    nonlinear_element : str or None
        ``P2`` or ``TH``: the neo-Hookean model's element when it may be solved.
    patch : Choice
        ``prescribed`` or ``contact``.
    pose : Choice
        The probe pose (:func:`phantoms.pose.describe`).
    solver : Choice
        The linear or nonlinear solver.
    symmetry : Choice
        ``(x, z)`` mirror planes cut off the mesh (a half or quarter model), or None.
    keep_linear : str or None
        ``auto`` only: why the neo-Hookean model cannot go where the linear solution is
        out of its range (the runtime check then only says so); None otherwise.
    notes : tuple of str
        Lines to print when the plan is used (e.g. ``--path`` under ``auto``).
    """

    kind: str
    requested: str
    route: str
    model: Choice
    element: Choice
    nonlinear_element: str | None
    patch: Choice
    pose: Choice
    solver: Choice
    symmetry: Choice
    keep_linear: str | None = None
    notes: tuple[str, ...] = ()

    @property
    def may_switch(self) -> bool:
        """Whether the runtime check may switch from the linear to the neo-Hookean model."""
        return self.route == "auto"

    def lines(self) -> list[str]:
        """The plan as ``sonofem validate`` prints it: one line per choice, with its reason."""
        out = []
        for name, choice in (("model", self.model), ("element", self.element),
                             ("patch", self.patch), ("pose", self.pose),
                             ("solver", self.solver), ("symmetry", self.symmetry)):
            value = choice.value
            if name == "symmetry" and value is not None:
                value = {(False, False): "full model", (True, False): "half (x plane)",
                         (False, True): "half (z plane)", (True, True): "quarter"}[tuple(value)]
            if value is None:
                value = "-"
            out.append(f"  {name:<9}{value}: {choice.reason}")
        return [f"plan       {self.kind}, FEM.Model {self.requested} -> {self.route}", *out]


def requested_model(scene: Scene, model: str | None = None) -> str:
    """``model`` (an override such as ``--model``) or the scene's ``FEM.Model``, checked."""
    name = model or scene.fem.model or "auto"
    if name not in MODELS:
        raise SceneError(f"unknown model {name!r}; use one of {list(MODELS)}", "FEM.Model")
    return name


def needs_contact(scene: Scene) -> bool:
    """Whether the contact model solves the scene: ``FEM.Patch "contact"`` or a tilted face.

    A tilted probe's prescribed face is its plane held on the footprint, which does not
    scale with depth: the contact module's bilateral variant solves it.
    """
    if scene.fem.patch == "contact":
        return True
    return push_pose(scene.zone, MAX_TILT_DEG).tilt_deg > 0


def nonlinear_element(phantom, element=None) -> str:
    """The neo-Hookean element for these materials: ``P2`` or ``TH`` (mixed P2-P1).

    ``FEM.Element "TH"``, or no element and some ``nu >= MAX_NU``, give ``TH``.

    Raises
    ------
    phantoms.SceneError
        ``FEM.Element "P1"`` (the neo-Hookean model is P2 or TH), or ``"P2"`` with
        ``nu >= MAX_NU`` (naming the material's ``nu``).
    """
    if element not in (None, "P2", "TH"):
        raise SceneError(f"the neo-Hookean model uses P2 displacement (or TH), not {element}; "
                         'remove FEM.Element or set it to "P2" or "TH"', "FEM.Element")
    nu_name, nu = max(((name, nu) for name, _, nu in phantom.materials()), key=lambda m: m[1])
    if element == "TH" or (element is None and nu >= MAX_NU):
        return "TH"
    if nu >= MAX_NU:
        raise SceneError(f"the neo-Hookean model with FEM.Element {element!r} (displacement only) "
                         f"needs nu < {MAX_NU}, got {nu}; remove FEM.Element (the mixed P2-P1 "
                         'form is used) or set it to "TH"', f"{nu_name}.nu")
    return "P2"


def linear_only(scene: Scene, kind: str = "frame") -> str | None:
    """Why the neo-Hookean model cannot press this scene, or None when it can (no mesh).

    The neo-Hookean face (:mod:`fem.mesh.probe_face`) is pressed by a level probe, aligned
    with the block or turned about the surface normal by any angle (the aligned mesh
    twisted, :mod:`fem.mesh.turn`), with a prescribed patch, with a P2 or TH element that
    takes the materials. ``kind`` ``"path"``: the precomputed neo-Hookean response of a
    probe path (fem/reduced/, its probe-frame lattice along world x or z) also needs the
    probe aligned with the block.
    """
    if scene.fem.patch == "contact":
        return 'FEM.Patch "contact" is solved with the linear model only'
    pose = push_pose(scene.zone, MAX_TILT_DEG)
    if pose.tilt_deg > 0:
        return (f"the neo-Hookean model presses level probes only (this one is tilted "
                f"{pose.tilt_deg:.3g} deg; turned about the normal is taken)")
    if kind == "path" and not pose.aligned:
        return (f"the precomputed neo-Hookean response (fem.reduced) slides probes aligned "
                f"with the block only (this one is turned {pose.turn_deg:+.3g} deg)")
    try:
        nonlinear_element(scene.phantom, scene.fem.element)
    except SceneError as exc:
        return f"the neo-Hookean model cannot take these settings ({exc})"
    return None


def _refuse_neo_hookean(scene: Scene, requested: str) -> None:
    """An explicit ``neo-hookean`` where it cannot go: the field and the fix."""
    pose = push_pose(scene.zone, MAX_TILT_DEG)
    if scene.fem.patch == "contact":
        raise SceneError(
            f'FEM.Patch "contact" is solved for FEM.Model "linear" only, not {requested!r}; '
            'set FEM.Model "linear" (or "auto") or FEM.Patch "prescribed"', "FEM.Patch")
    if pose.tilt_deg > 0:
        raise SceneError(neo_hookean_tilt_message(requested, pose), "FEM.Model")
    nonlinear_element(scene.phantom, scene.fem.element)  # raises for P1 or a locking nu


def _refuse_reduced(scene: Scene, requested: str) -> None:
    """An explicit ``neo-hookean`` probe path where the precomputed response cannot slide."""
    pose = push_pose(scene.zone, MAX_TILT_DEG)
    if not pose.aligned and pose.tilt_deg == 0:
        raise SceneError(
            f"FEM.Model {requested!r} slides a probe path with the precomputed neo-Hookean "
            f"response (fem.reduced), which takes a probe aligned with the block only; this "
            f"one is turned {pose.turn_deg:+.3g} deg: set FEM.Model \"linear\" (or \"auto\"), "
            "or AcquisitionZone.Rotation to an aligned pose (a single frame, run or sweep "
            "--depths, takes the turn)", "AcquisitionZone.Rotation")


def _symmetry(scene: Scene, resolved, tilted_probe: bool) -> Choice:
    if not resolved.symmetry:
        return Choice((False, False), "FEM.Symmetry false")
    probe = Probe.from_zone(scene.zone, scene.grid, resolved.footprint_mm,
                            max_tilt_deg=MAX_TILT_DEG if tilted_probe else 0.0)
    planes = detect_symmetry(scene, probe)
    why = ("the block and every object are mirror-symmetric about the probe's plane(s)"
           if any(planes) else "no mirror plane through the footprint centre (block, objects "
           "or a turned probe)")
    return Choice(planes, why)


def mpi_ranks() -> int:
    """MPI ranks of this run from the launcher's environment (no MPI call), else 1."""
    import os

    for key in ("OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "MV2_COMM_WORLD_SIZE"):
        value = os.environ.get(key, "")
        if value.isdigit() and int(value) > 0:
            return int(value)
    return 1


def linear_dofs(scene: Scene, resolved=None) -> int:
    """Unknowns of the scene's linear mesh, counted from its node axes (no mesh).

    The axes are the aligned reference probe's, as :class:`fem.mesh.volume.Volume` builds
    them (a turned probe's mesh is the aligned one twisted, :mod:`fem.mesh.turn`).
    """
    r = resolved or presets.resolve(scene.fem)
    probe = Probe.from_zone(scene.zone, scene.grid, r.footprint_mm)
    symmetry = detect_symmetry(scene, probe) if r.symmetry else (False, False)
    axes = build_axes(scene.grid, scene.phantom, probe.reference(), r.sizes, symmetry)
    return tensor_mesh_dofs(axes, r.element)


def linear_solver(scene: Scene, resolved=None, ranks: int | None = None) -> memory.Decision:
    """The linear model's solver: ``FEM.Solver`` checked, ``auto`` decided (no mesh).

    :func:`fem.solvers.memory.choose_solver` on the dofs of the scene's mesh
    (:func:`linear_dofs`) and the memory of this node; the linear model's build
    (:func:`fem.linear.build.build`) takes the same decision, rank 0's under MPI.

    Raises
    ------
    phantoms.SceneError
        ``FEM.Solver``: an iterative solver with TH, or a system predicted not to fit.
    """
    r = resolved or presets.resolve(scene.fem)
    if r.element == "TH" and r.solver in memory.ITERATIVE:
        raise SceneError(
            f"FEM.Solver {r.solver!r} (conjugate gradients) needs a positive definite system "
            "(P1 or P2); TH's saddle point is indefinite: use FEM.Solver \"mumps\" (or "
            '"auto"), or FEM.Element "P2" for nu < 0.5 (docs/bench-fem.md, nu -> 0.5)',
            "FEM.Solver")
    nu = max(nu for _, _, nu in scene.phantom.materials())
    return memory.choose_solver(linear_dofs(scene, r), r.element, r.solver,
                                ranks=ranks or mpi_ranks(),
                                what=f"the linear system of FEM.Preset {scene.fem.preset!r}",
                                iterative=NEAR_INCOMPRESSIBLE_SOLVER if nu >= MAX_NU else None)


def tangent_solver(dofs: int, element: str, requested: str, ranks: int = 1,
                   what: str = "the neo-Hookean tangent") -> memory.Decision:
    """The neo-Hookean tangent's solver for ``dofs`` (its banded mesh's, before the mesh).

    ``mumps`` (factorised: CHOLMOD or MUMPS, :mod:`fem.solvers.newton`) or an AMG of
    :data:`fem.solvers.memory.ITERATIVE` (Newton-Krylov). ``auto`` factorises up to
    :data:`fem.solvers.limits.MAX_DIRECT_DOFS` where the predicted memory fits
    (:func:`fem.solvers.memory.choose_solver`); TH is always factorised.

    Raises
    ------
    phantoms.SceneError
        ``FEM.Solver``: an iterative solver with TH, or a system predicted not to fit.
    """
    if element == "TH" and requested in memory.ITERATIVE:
        raise SceneError(f"FEM.Solver {requested!r} does not solve the mixed (TH) neo-Hookean "
                         'tangent; use "auto" or "mumps", or nu < 0.499 (P2)', "FEM.Solver")
    if requested == "mumps" or element == "TH":
        requested = "mumps"
    return memory.choose_solver(dofs, element, requested, ranks=ranks,
                                direct_ok=dofs <= MAX_DIRECT_DOFS, what=what)


def make_plan(scene: Scene, *, model: str | None = None, preset: str | None = None,
              kind: str = "frame", deform: bool | None = None) -> Plan:
    """Decide how ``scene`` is solved (no mesh, no solve, no dolfinx).

    Parameters
    ----------
    scene : phantoms.Scene
    model : str, optional
        ``--model``: overrides ``FEM.Model`` (``auto``, ``linear``, ``neo-hookean``).
    preset : str, optional
        ``--preset``: overrides ``FEM.Preset``.
    kind : str
        One of :data:`KINDS`.
    deform : bool, optional
        Whether the probe deforms the tissue (default: the scene has a load, or a sweep).

    Returns
    -------
    Plan

    Raises
    ------
    phantoms.SceneError
        Unknown model, kind or preset; ``neo-hookean`` with the contact patch, a tilted
        probe (a turned one for a probe path), ``FEM.Element "P1"`` or ``"P2"`` with
        ``nu >= 0.499``; a force sweep of the contact model.
    """
    if kind not in KINDS:
        raise ValueError(f"unknown plan kind {kind!r}; use one of {list(KINDS)}")
    requested = requested_model(scene, model)
    settings = replace(scene.fem, model=requested, **({"preset": preset} if preset else {}))
    scene = replace(scene, fem=settings)
    resolved = presets.resolve(settings)
    deform = (scene.deforms or kind != "frame") if deform is None else deform
    if not deform:  # any pose: SCUS's job needs no model
        none = Choice(None, "no deformation asked: no mesh, no solve")
        return Plan(kind, requested, "none", Choice("none", none.reason), none, None,
                    Choice(settings.patch, "unused"), Choice(None, "unused"),
                    none, none)
    pose = push_pose(scene.zone, MAX_TILT_DEG)
    contact = needs_contact(scene)
    pose_choice = Choice(f"turned {pose.turn_deg:+.3g} deg, tilted {pose.tilt_deg:.3g} deg",
                         "aligned with the block" if pose.aligned else
                         "turned about the normal: the aligned mesh, twisted (fem.mesh.turn)"
                         if pose.tilt_deg == 0 else
                         "not aligned with the block: the mesh follows the face")
    patch = Choice(settings.patch, 'unilateral contact with the rounded face (FEM.Patch "contact")'
                   if settings.patch == "contact" else "the footprint's displacement imposed")
    if contact and settings.patch != "contact":
        patch = Choice(settings.patch, "the tilted face's plane held on the footprint "
                                       "(fem.linear.contact's bilateral variant)")
    def solver_choice():  # not for the contact model or a path (their own solvers)
        decision = linear_solver(scene, resolved)
        return Choice(decision.solver, decision.reason)

    def plan(route, model_choice, element, nl_element, solver, keep=None, notes=()):
        sym = _symmetry(scene, resolved, contact)
        return Plan(kind, requested, route, model_choice, element, nl_element, patch,
                    pose_choice, solver, sym, keep, tuple(notes))

    linear_element = Choice(resolved.element, "FEM.Element" if settings.element else
                            f"preset {settings.preset}")
    if kind == "path":  # the response is chosen as the frame's model (sonofem.realtime_reduced)
        if requested == "neo-hookean":
            _refuse_reduced(scene, requested)
        reason = linear_only(scene, kind="path") if requested == "auto" else None
        if requested == "linear" or reason:
            return plan("realtime", Choice("linear", f"auto, linear here: {reason}" if reason
                                           else "a probe path slides the precomputed linear "
                                           "probe response (fem.realtime)"),
                        linear_element, None, Choice("condensed probe response", "fem.realtime, "
                                                     "cached"), keep=reason)
        why = ("the precomputed neo-Hookean response (fem.reduced)" if requested == "neo-hookean"
               else "the precomputed neo-Hookean response (fem.reduced) where the linear "
               "solution at the path's depth is out of its range at the scene's position "
               f"(1 - min det(I + grad u) > {AUTO_MAX_COMPRESSION:g}), else the exact linear "
               "probe response (fem.realtime)")
        nl_element = nonlinear_element(scene.phantom, settings.element)
        if requested == "neo-hookean":
            return plan("realtime", Choice(requested, why), Choice(nl_element, "the neo-Hookean "
                        "model's element (fem.reduced trains it)"), nl_element,
                        Choice("trained probe-frame snapshots", "fem.reduced, cached"))
        return plan("realtime", Choice(requested, why), linear_element, nl_element,
                    Choice("condensed probe response or trained probe-frame snapshots",
                           "fem.realtime or fem.reduced, cached"))
    if requested == "neo-hookean":
        _refuse_neo_hookean(scene, requested)
    if contact:
        if kind == "force-sweep":
            raise SceneError('a force sweep is solved for FEM.Patch "prescribed" with a level '
                             'probe only; sweep depths (--depths) with FEM.Patch "contact" or a '
                             "tilted probe", "--forces")
        reason = linear_only(scene) or "the probe is tilted (fem.linear.contact)"
        keep = reason if requested == "auto" else None
        why = f"auto, linear here: {reason}" if keep else f"FEM.Model linear; {reason}"
        return plan("contact", Choice("linear", why), Choice(settings.element or "P2",
                    "FEM.Element" if settings.element else "P2 (fem.linear.contact)"), None,
                    Choice("active set on the linear system", "fem.linear.contact"), keep)
    if requested == "linear":
        return plan("linear", Choice("linear", "FEM.Model linear" if model is None else
                                     "--model linear"), linear_element, None, solver_choice())
    newton = Choice("Newton (PETSc SNES) with load steps",
                    "the neo-Hookean model's load path; its tangent " + (
                        f"with FEM.Solver {resolved.solver}" if resolved.solver != "auto" else
                        f"factorised up to {MAX_DIRECT_DOFS:,} dofs where the predicted memory "
                        f"fits, else GMRES + {memory.ITERATIVE[0]}") + " (fem.models, from "
                    "the banded mesh's dofs)")
    if requested == "neo-hookean":
        element = nonlinear_element(scene.phantom, settings.element)
        return plan("neo-hookean", Choice("neo-hookean", "FEM.Model neo-hookean" if model is None
                                          else "--model neo-hookean"),
                    Choice(element, "mixed P2-P1 for nu >= 0.499" if element == "TH" and
                           settings.element is None else "P2 displacement" if element == "P2"
                           else "FEM.Element"), element, newton)
    reason = linear_only(scene)
    if reason is not None:
        return plan("linear", Choice("linear", f"auto, linear here: {reason}"), linear_element,
                    None, solver_choice(), keep=reason)
    return plan("auto", Choice("auto", "linear, or neo-Hookean where the linear 1 - min "
                                       f"det(I + grad u) outside the rim layer exceeds "
                                       f"{AUTO_MAX_COMPRESSION:g}"),
                linear_element, nonlinear_element(scene.phantom, settings.element),
                _then_newton(solver_choice()))


def _then_newton(linear: Choice) -> Choice:
    return Choice(f"{linear.value}, then Newton if switched", linear.reason)
