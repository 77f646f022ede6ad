"""Peak memory of a condensed probe response's precompute, predicted before the mesh.

``sonofem sweep --path`` builds a :class:`fem.realtime.response.ProbeResponse` on a cache
miss: the bottom-clamped stiffness is factorised (MUMPS) and solved for every top dof the
footprints touch, and ``G`` (top dofs squared) and ``Z`` (region values x top dofs) are
kept in float64 for the frames. At ``FEM.Preset "accurate"`` on a 10 x 6 x 10 mm block that
ran a 24 GB machine out of memory (issue 25): :func:`check_precompute` now refuses it
before the mesh, with the predicted and the available memory and what to do.

The model (:func:`precompute_estimate`), fitted by least squares to the peak resident
memory of the whole command at 18.5k-248k dofs (9 runs) (``benchmarks/bench_precompute_memory.py``,
docs/benchmarks.md "Precompute memory": predictions -10 % to +36 % of the measured peaks):

    peak = BASE_BYTES + FACTOR_BYTES_AT_100K x (dofs / 1e5)^FACTOR_EXPONENT
           + ARRAY_COPIES x (G + Z)

No mesh is built; the module imports the dolfinx-side planner (:mod:`fem.realtime.plan`).
"""

from __future__ import annotations

from fem.solvers.memory import available_bytes
from phantoms.errors import SceneError

BASE_BYTES = 0.36e9
"""Python, dolfinx, PETSc, the scene and the frames' other arrays (fitted: 0.36 GB)."""

FACTOR_BYTES_AT_100K = 0.68e9
FACTOR_EXPONENT = 1.27
"""Resident memory of MUMPS's factorisation of the bottom-clamped P2 stiffness,
``FACTOR_BYTES_AT_100K x (dofs / 1e5)^FACTOR_EXPONENT``: MUMPS's own figure (INFOG(22)) fits
``0.77 GB x (dofs / 1e5)^1.27`` from 18.5k to 248k dofs; the peak's fit takes 0.88 x that."""

ARRAY_COPIES = 2.6
"""Peak bytes per byte of ``G`` and ``Z`` (fitted: 2.60): the arrays themselves, and the
frames' slab of ``Z`` (:meth:`fem.realtime.response.ProbeResponse.unit_patch`) or their point
table (up to 1.25 x ``Z``, :data:`sonofem.realtime.POINT_TABLE_MAX_RATIO`)."""

MEMORY_FRACTION = 0.7
"""Most of the available memory a precompute may be predicted to use (other processes
share the machine; the fit is not exact): beyond it the path is refused."""


def estimate_bytes(dofs: int, array_bytes: float) -> dict:
    """The model's terms for ``dofs`` unknowns and ``array_bytes`` of ``G`` and ``Z``.

    Returns
    -------
    dict
        ``factor_bytes``, ``arrays_bytes`` and ``peak_bytes``, bytes.
    """
    factor = FACTOR_BYTES_AT_100K * (float(dofs) / 1e5) ** FACTOR_EXPONENT
    peak = BASE_BYTES + factor + ARRAY_COPIES * float(array_bytes)
    return {"factor_bytes": factor, "arrays_bytes": float(array_bytes), "peak_bytes": peak}


def precompute_estimate(scene, centres_mm, max_depth_mm: float, sizes=None) -> dict:
    """Sizes and predicted peak memory of the response for ``centres_mm`` (no mesh).

    Parameters
    ----------
    scene : phantoms.Scene
    centres_mm : sequence of (2,) float
        Footprint centres (x, z) on the top face, world mm.
    max_depth_mm : float
    sizes : fem.MeshSizes, optional

    Returns
    -------
    dict
        :meth:`fem.realtime.plan.ResponsePlan.estimate` (``dofs``, ``top_dofs``,
        ``region_values``, ``bytes``) and :func:`estimate_bytes`'s terms, bytes.
    """
    from fem.realtime.plan import plan_response

    plan = plan_response(scene, centres_mm, max_depth_mm=max_depth_mm, sizes=sizes)
    return plan_estimate(plan)


def plan_estimate(plan) -> dict:
    """:func:`precompute_estimate` of a :class:`fem.realtime.plan.ResponsePlan`."""
    est = plan.estimate()
    return {**est, **estimate_bytes(est["dofs"], est["bytes"])}


def check_precompute(est: dict, preset: str, available: float | None = None) -> None:
    """Refuse a precompute predicted above :data:`MEMORY_FRACTION` of the available memory.

    Parameters
    ----------
    est : dict
        :func:`plan_estimate`'s figures.
    preset : str
        The scene's ``FEM.Preset`` (named in the message).
    available : float, optional
        Bytes (default :func:`available_bytes`).

    Raises
    ------
    phantoms.SceneError
        ``FEM.Preset``: predicted GB, available GB, and what to do.
    """
    available = available_bytes() if available is None else float(available)
    need = est["peak_bytes"]
    if need <= MEMORY_FRACTION * available:
        return
    coarser = {"accurate": '"balanced"', "balanced": '"fast"'}.get(preset)
    raise SceneError(
        f"the probe response of this path ({est['dofs']:,} dofs, {est['top_dofs']:,} top "
        f"dofs) needs about {need / 1e9:.1f} GB to precompute (G and Z "
        f"{est['arrays_bytes'] / 1e9:.1f} GB, factorisation {est['factor_bytes'] / 1e9:.1f} GB), "
        f"more than {MEMORY_FRACTION:g} x the {available / 1e9:.1f} GB available; use "
        + (f"FEM.Preset {coarser} or " if coarser else "")
        + "a larger FEM.Resolution, fewer or closer --path positions, or `sonofem run` at "
        "each position", "FEM.Preset")
