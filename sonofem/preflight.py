"""What ``sonofem validate`` adds to :func:`phantoms.preflight.check`: the command's sizes.

``sonofem validate SCENE --path P [--depths D]`` predicts what ``sonofem sweep SCENE --path
P`` would refuse before its mesh: the plan of the path (:func:`fem.plan.make_plan`) and the
memory of the condensed probe response's precompute (:mod:`fem.realtime.memory`), the
same one-line refusal (``FEM.Preset``, exit 2) the sweep gives. Nothing is meshed or
solved; the planner imports dolfinx (the mesh axes of the response live beside it).
"""

from __future__ import annotations

from phantoms.scene import Scene


def path_lines(scene: Scene, positions_mm, depth_mm: float, cache_dir=None) -> list[str]:
    """The lines ``validate --path`` prints: the path's plan and its precompute's memory.

    Parameters
    ----------
    scene : Scene
    positions_mm : sequence
        Lateral offsets or (x, z) centres (:func:`sonofem.realtime.parse_path`).
    depth_mm : float
        The path's depth, mm.
    cache_dir : path, optional
        The probe-response cache (default :func:`fem.realtime.cache.cache_dir`): a response
        already there is read, not precomputed.

    Returns
    -------
    list of str

    Raises
    ------
    phantoms.SceneError
        What ``sweep --path`` refuses before its mesh: the plan's refusals, the path's
        (``positions_mm``, ``FEM.Patch``, ...) and a precompute that does not fit
        (``FEM.Preset``, :func:`fem.realtime.memory.check_precompute`).
    """
    from fem.plan import linear_only, make_plan, requested_model
    from fem.realtime import cache, memory
    from fem.realtime.plan import plan_response
    from sonofem import realtime

    plan = make_plan(scene, kind="path")
    lines = plan.lines()
    reduced = ("precompute the neo-Hookean response (fem.reduced): its training estimate and "
               "budget are checked when it starts")
    name = requested_model(scene)
    maybe = name == "auto" and depth_mm > 0 and linear_only(scene, kind="path") is None
    if name == "neo-hookean" and depth_mm > 0:
        return lines + [reduced]
    centres = realtime.footprint_centres(scene, positions_mm)
    response = plan_response(scene, centres, max_depth_mm=max(float(depth_mm), 1e-3))
    est = memory.plan_estimate(response)
    key = cache.cache_key(response.description(scene.phantom))
    if cache.entry_path(key, cache_dir).is_file():
        return lines + [f"precompute cached ({est['arrays_bytes'] / 1e9:.2g} GB of G and Z "
                        "to read)"]
    available = memory.available_bytes()
    line = (f"precompute {est['dofs']:,} dofs, {est['top_dofs']:,} top dofs: about "
            f"{est['peak_bytes'] / 1e9:.2g} GB predicted (G and Z "
            f"{est['arrays_bytes'] / 1e9:.2g} GB), {available / 1e9:.1f} GB available")
    if maybe:  # sweep decides with one linear solve (sonofem.realtime_reduced.path_model)
        return lines + [f"precompute FEM.Model auto: the linear probe response if the linear "
                        f"solution at {depth_mm:g} mm stays in its range (one solve when the "
                        "sweep starts), else " + reduced.removeprefix("precompute "),
                        line + (" (refused if the linear response is taken)" if
                                est["peak_bytes"] > memory.MEMORY_FRACTION * available else "")]
    memory.check_precompute(est, scene.fem.preset, available)
    return lines + [line]


def model_lines(scene: Scene, plan) -> list[str]:
    """The mesh size of the model ``run`` would solve, refused as ``run`` refuses it.

    Before any mesh: the contact model's mesh (:func:`fem.linear.contact.contact_mesh`)
    against the direct factorisation's limit (:data:`fem.solvers.limits.MAX_DIRECT_DOFS`,
    ``FEM.Preset``), and the neo-Hookean model's banded mesh
    (:func:`fem.models.hyperelastic_mesh`) against that limit with ``FEM.Solver "mumps"`` or
    TH and against the memory (:func:`fem.plan.tangent_solver`, ``FEM.Solver``), at the
    scene's ``Indentation`` (a ``Force`` scene: the depth ``run`` meshes for). Under ``auto``
    a neo-Hookean mesh that would be refused is said, not refused: ``run`` then keeps the
    linear solution.

    Returns
    -------
    list of str
        ``mesh ...`` lines (none for the linear model: its size is the plan's solver line).
    """
    height = float(scene.grid.dimension_mm[1])
    if plan.route == "contact":
        from fem.linear.contact import contact_mesh

        depth = scene.indentation_mm if scene.indentation_mm is not None else min(
            0.95 * height, 5.0)
        mesh = contact_mesh(scene, float(depth))
        return [f"mesh       contact model: {mesh['dofs']:,} {mesh['element']} dofs at "
                f"{float(depth):g} mm (direct factorisation)"]
    if plan.route not in ("neo-hookean", "auto"):
        return []
    from fem import models
    from fem.plan import mpi_ranks, tangent_solver
    from fem.solvers.limits import check_direct_size
    from phantoms.errors import SceneError

    depth = float(scene.indentation_mm if scene.indentation_mm is not None else 0.95 * height)
    try:
        mesh = models.hyperelastic_mesh(scene, depth)
        solver = mesh["resolved"].solver
        if solver == "mumps" or mesh["element"] == "TH":
            check_direct_size(mesh["axes"], mesh["element"], mesh["what"], mesh["hint"])
        decision = tangent_solver(mesh["dofs"], mesh["element"], solver, mpi_ranks(),
                                  mesh["what"])
    except SceneError as exc:
        if plan.route == "neo-hookean":
            raise
        return [f"mesh       neo-Hookean model if auto switches: refused ({exc}); run then "
                "keeps the linear solution"]
    return [f"mesh       neo-Hookean model{' if auto switches' * (plan.route == 'auto')}: "
            f"{mesh['dofs']:,} {mesh['element']} dofs at {depth:g} mm; tangent "
            f"{decision.solver}: {decision.reason}"]
