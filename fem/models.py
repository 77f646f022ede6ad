"""The constitutive models' builders and ``auto``'s runtime check (:func:`linear_out_of_range`).

Which model solves a scene is decided once, before any mesh, by :func:`fem.plan.make_plan`;
:func:`fem.api.solve` runs it. ``FEM.Model`` = linear, neo-hookean or auto:

``auto`` solves the linear model first (one factorisation, any depth) and switches
to the neo-Hookean model (:mod:`fem.hyperelastic.model`) when the linear solution is out
of its range: when its compression outside the footprint's rim layer,
``1 - min det(I + grad u)``, exceeds :data:`AUTO_MAX_COMPRESSION`. It says so in one
line on stderr with the figure that decided. ``auto`` is the default (issue 13).

The neo-Hookean model presses a level probe, aligned with the block or turned about the
surface normal by any angle (the aligned mesh twisted, :mod:`fem.mesh.turn`; the face's gap
in the footprint's own axes, :mod:`fem.mesh.probe_face`). Where it cannot press the scene
(:func:`fem.plan.linear_only`: a tilted probe, ``FEM.Patch "contact"``, ``FEM.Element`` P1,
P2 with ``nu >= 0.499``) or its load path stops short of the depth, ``auto`` keeps the linear
solution and, when that is out of its range, says so in one stderr line naming why (the
frame's ``fem_model`` is ``linear``). An explicit ``"neo-hookean"`` is refused for such
scenes instead. The precomputed neo-Hookean response of ``sweep --path`` (fem/reduced/)
slides an aligned probe only (:func:`fem.plan.linear_only` of kind ``path``).
"""

from __future__ import annotations

import sys
from dataclasses import replace

from mpi4py import MPI

from fem import presets
from fem.hyperelastic.mixed import MixedHyperelasticFEM
from fem.hyperelastic.model import HyperelasticFEM
from fem.mesh.contact_band import ROUNDED_FACE_PRESETS, contact_axes
from fem.mesh.probe import Probe
from fem.mesh.probe_face import contact_margin_mm, edge_radius_mm
from fem.mesh.volume import Volume
from fem.plan import nonlinear_element, tangent_solver
from fem.solvers.iterative import tangent_name as iterative_name
from fem.solvers.limits import check_direct_size, tensor_mesh_dofs
from phantoms.scene import AUTO_MAX_COMPRESSION as SCENE_AUTO_MAX_COMPRESSION
from phantoms.scene import Scene

AUTO_MAX_COMPRESSION = SCENE_AUTO_MAX_COMPRESSION
"""``auto`` keeps the linear model while ``1 - min det(I + grad u) <= 0.07`` outside the rim
layer. Measured (docs/bench-hyperelastic.md, thesis homogeneous scene, sharp patch): the
zone's scatterers move 15 um (max) differently in the two models at 0.5 mm, where the linear
compression is 0.022, and 52 um at 1 mm, where it is 0.074: the balanced preset's 50 um
accuracy target is reached at a compression of about 0.07."""


def build_hyperelastic(scene: Scene, max_depth_mm: float, *, comm=MPI.COMM_WORLD,
                       **overrides) -> HyperelasticFEM:
    """The neo-Hookean model of a scene, meshed for depths up to ``max_depth_mm``.

    With a rounded face and a preset of :data:`ROUNDED_FACE_PRESETS` the mesh is the
    linear model's of the preset named there; otherwise the preset's with a band of small
    elements wherever the rounded face touches at ``max_depth_mm`` (:mod:`fem.mesh.contact_band`).
    """
    m = hyperelastic_mesh(scene, max_depth_mm, **overrides)
    element, r, radius = m["element"], m["resolved"], m["radius"]
    amg = tangent_amg(m["axes"], element, r.solver, comm, m["what"], m["hint"])  # no mesh yet
    volume = Volume(scene.grid, scene.phantom, m["probe"], m["sizes"], symmetry=m["symmetry"],
                    axes_mm=m["axes"], comm=comm)
    if amg:
        return m["cls"](volume, element=element, contact=r.contact, edge_radius_mm=radius,
                        amg=amg)
    return m["cls"](volume, element=element, contact=r.contact, edge_radius_mm=radius)


def hyperelastic_mesh(scene: Scene, max_depth_mm: float, **overrides) -> dict:
    """What :func:`build_hyperelastic` meshes, decided without a mesh (no solve).

    Returns
    -------
    dict
        ``resolved``, ``radius`` (mm), ``probe``, ``symmetry``, ``sizes``, ``axes`` (3 node
        arrays, mm), ``element``, ``cls`` (the model's class), ``dofs``, and ``what`` and
        ``hint`` (the size refusal's words, :func:`tangent_amg`).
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
    cls = hyperelastic_class(scene.phantom, settings.element)  # refused before the mesh
    # a turned footprint: the aligned probe's axes, twisted by the Volume (fem.mesh.turn)
    axes = contact_axes(scene.grid, scene.phantom, probe.reference(), sizes, symmetry, margin)
    element = "TH" if cls is MixedHyperelasticFEM else (settings.element or "P2")
    what = (f"the neo-Hookean mesh of FEM.Preset {settings.preset!r}"
            + (f" with a {radius:g} mm rounded face (a contact band of "
               f"{sizes.h_min_mm:g} mm elements)" if margin > 0 else ""))
    hint = ('use FEM.Preset "balanced" (22 um from the banded reference with a rounded face, '
            'docs/bench-hyperelastic.md), FEM.EdgeRadius 0, a larger FEM.Resolution, '
            'FEM.Solver "auto" (iterative beyond the direct limit), or FEM.Model "linear"')
    return {"resolved": r, "radius": radius, "probe": probe, "symmetry": symmetry,
            "sizes": sizes, "axes": axes, "element": element, "cls": cls, "what": what,
            "hint": hint, "dofs": tensor_mesh_dofs(axes, element)}


def tangent_amg(axes, element: str, requested: str, comm, what: str, hint: str):
    """The AMG of the neo-Hookean tangent's Newton-Krylov solve, or None to factorise it.

    :func:`fem.plan.tangent_solver` on the banded mesh's dofs (rank 0's decision on every
    rank); a direct request beyond :data:`fem.solvers.limits.MAX_DIRECT_DOFS` is refused
    (:func:`fem.solvers.limits.check_direct_size`). A switch to the iterative solver is
    said in one line.
    """
    if requested == "mumps" or element == "TH":
        check_direct_size(axes, element, what, hint)
    dofs = tensor_mesh_dofs(axes, element)
    decision = tangent_solver(dofs, element, requested, comm.size, what)
    solver = comm.bcast(decision.solver, root=0)
    if solver == "mumps":
        return None
    if requested == "auto":
        announce(comm, f"FEM.Solver {decision.reason}: Newton-Krylov "
                       f"({iterative_name(solver)})")
    return solver


def hyperelastic_class(phantom, element=None):
    """The neo-Hookean model for these materials: P2 displacement, or mixed P2-P1 (Taylor-Hood).

    As :func:`fem.plan.nonlinear_element` decides (``TH`` for ``FEM.Element "TH"``, or no
    element and some ``nu >= 0.499``): :class:`fem.hyperelastic.mixed.MixedHyperelasticFEM`,
    else :class:`fem.hyperelastic.model.HyperelasticFEM`.

    Raises
    ------
    phantoms.SceneError
        ``FEM.Element "P1"``, or ``"P2"`` with ``nu >= 0.499``.
    """
    if nonlinear_element(phantom, element) == "TH":
        return MixedHyperelasticFEM
    return HyperelasticFEM


def announce(comm, text: str) -> None:
    """``text`` as one ``sonofem:`` line on stderr, from rank 0."""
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
