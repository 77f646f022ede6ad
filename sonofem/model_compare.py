"""Linear against neo-Hookean on one scene: forces, scatterer displacements, B-modes (issue 13).

:func:`compare_models` solves the linear model once and walks the neo-Hookean load
path once through the depths, then per depth: the force of each model, the
difference of the two displacements at the reference positions of the zone's
scatterers (where the scatterers differ, um), and one B-mode frame per model with
their normalised cross-correlation (:func:`imaging.metrics.ncc`). Used by
``notebooks/06_large_deformation.py`` and ``benchmarks/bench_model_bmode.py``.
"""

from __future__ import annotations

import re
import time
import warnings
from dataclasses import dataclass, field, replace

import numpy as np

from imaging import metrics
from phantoms import Scene


def scatterer_difference_um(first, second, points_mm) -> np.ndarray:
    """``|u_second - u_first|`` at reference points, um (NaN outside the block).

    Parameters
    ----------
    first, second : fem.Deformation
        Anything with ``displacement_at((N, 3) mm) -> (N, 3) mm``.
    points_mm : (N, 3) array_like
        Reference-configuration world points, mm.

    Returns
    -------
    (N,) ndarray of float
    """
    pts = np.asarray(points_mm, float)
    return 1e3 * np.linalg.norm(second.displacement_at(pts) - first.displacement_at(pts), axis=1)


@dataclass
class Comparison:
    """Both models on one scene (see :func:`compare_models`).

    Attributes
    ----------
    scene : Scene
    depths_mm : list of float
        Depths both models reached, mm.
    rows : list of dict
        Per depth: ``depth_mm``, ``force_linear_n``, ``force_nh_n``, ``force_ratio``,
        ``max_um``, ``rms_um`` (scatterer displacement difference), ``ncc`` (B-modes),
        ``linear_compression`` (``1 - min det(I + grad u)`` outside the rim layer),
        ``nh_jmin``, ``newton_iterations``.
    points_mm : (N, 3) ndarray
        Reference positions of the zone's scatterers, world mm.
    probe_points_mm : (N, 3) ndarray
        The same in the probe frame (lateral, elevation, depth below the face at rest), mm.
    difference_um : dict of float to (N,) ndarray
        Per depth, the scatterer displacement difference, um.
    frames : dict of str to list of sonofem.pipeline.Frame
        ``"linear"`` and ``"neo-hookean"`` frames per depth (when ``images``).
    stopped : str or None
        The neo-Hookean solver's message when it could not reach every depth.
    seconds : dict of str to float
        ``linear``, ``neo-hookean`` (path), ``frames``.
    """

    scene: Scene
    depths_mm: list
    rows: list
    points_mm: np.ndarray
    probe_points_mm: np.ndarray
    difference_um: dict
    frames: dict = field(default_factory=dict)
    stopped: str | None = None
    seconds: dict = field(default_factory=dict)


def _neo_hookean_path(scene, depths, comm, progress):
    """The neo-Hookean deformations; on a failed step, the depths below the one reached."""
    import fem

    try:
        return fem.solve(scene, depths=depths, model="neo-hookean", comm=comm,
                         progress=progress), None
    except fem.FemSolverError as exc:
        found = re.search(r"reached ([0-9.]+) mm", str(exc))
        reached = float(found.group(1)) if found else 0.0
        below = [d for d in depths if d <= reached + 1e-9]
        if not below:
            return [], str(exc)
        return fem.solve(scene, depths=below, model="neo-hookean", comm=comm,
                         progress=progress), str(exc)


def compare_models(scene: Scene, depths_mm, *, edge_radius_mm=0.0, images=True, comm=None,
                   progress=None) -> Comparison:
    """The linear and neo-Hookean models of ``scene`` at several depths.

    Parameters
    ----------
    scene : Scene
        Its ``FEM`` settings (preset, resolution) are used by both models.
    depths_mm : sequence of float
        Depths > 0, mm, increasing.
    edge_radius_mm : float
        The neo-Hookean probe face's edge radius, mm (0: the linear model's sharp patch,
        so that the two differ only by the material model).
    images : bool
        Also simulate one B-mode frame per model and depth (and their NCC).
    comm : MPI communicator, optional
    progress : callable, optional
        ``progress(str)``: one line per neo-Hookean load step.

    Returns
    -------
    Comparison
        When the neo-Hookean path stops early, the depths it reached (``stopped`` says why).
    """
    from mpi4py import MPI

    import fem
    import scatterers
    from sonofem import pipeline

    comm = MPI.COMM_WORLD if comm is None else comm
    scene = replace(scene, fem=replace(scene.fem, edge_radius_mm=float(edge_radius_mm)))
    depths = [float(d) for d in depths_mm]
    seconds = {}
    start = time.perf_counter()
    with warnings.catch_warnings():  # the linear range is what is being measured here
        warnings.simplefilter("ignore", fem.LinearRangeWarning)
        linear = fem.solve(scene, depths=depths, model="linear", comm=comm)
        seconds["linear"] = time.perf_counter() - start
        start = time.perf_counter()
        nonlinear, stopped = _neo_hookean_path(scene, depths, comm, progress)
        seconds["neo-hookean"] = time.perf_counter() - start
        scat = scatterers.extract(scene.grid, scene.zone, weight=scene.phantom.weight)
        points = scat.positions_mm
        rows, diffs, frames = [], {}, {"linear": [], "neo-hookean": []}
        start = time.perf_counter()
        for lin, nh in zip(linear, nonlinear, strict=False):
            d = nh.depth_mm
            diff = scatterer_difference_um(lin, nh, points)
            diffs[d] = diff
            row = {
                "depth_mm": d, "force_linear_n": lin.reaction_force_n,
                "force_nh_n": nh.reaction_force_n,
                "force_ratio": nh.reaction_force_n / lin.reaction_force_n,
                "max_um": float(np.nanmax(diff)), "rms_um": float(np.sqrt(np.nanmean(diff ** 2))),
                "linear_compression": 1.0 - float(lin.min_jacobian),
                "nh_jmin": float(nh.min_jacobian), "newton_iterations": nh.newton_iterations,
                "ncc": float("nan"),
            }
            if images:
                pair = [pipeline.simulate(scene, deformation=lin),
                        pipeline.simulate(scene, deformation=nh)]
                frames["linear"].append(pair[0])
                frames["neo-hookean"].append(pair[1])
                row["ncc"] = metrics.ncc(pair[0].image.bmode_db, pair[1].image.bmode_db)
            rows.append(row)
        seconds["frames"] = time.perf_counter() - start
    return Comparison(scene, [r["depth_mm"] for r in rows], rows, points,
                      scat.in_probe_frame(scene.zone), diffs, frames if images else {}, stopped,
                      seconds)


def markdown_table(name: str, comparison: Comparison) -> str:
    """The rows as a Markdown table (um, N; one line per depth)."""
    out = ["| scene | depth mm | max diff um | RMS diff um | F_nh / F_lin | F_lin N | F_nh N | "
           "B-mode NCC | linear 1 - J_min | nh J_min |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for r in comparison.rows:
        out.append(f"| {name} | {r['depth_mm']:g} | {r['max_um']:.1f} | {r['rms_um']:.1f} | "
                   f"{r['force_ratio']:.3f} | {r['force_linear_n']:.3f} | {r['force_nh_n']:.3f} | "
                   f"{r['ncc']:.3f} | {r['linear_compression']:.3f} | {r['nh_jmin']:.3f} |")
    return "\n".join(out)
