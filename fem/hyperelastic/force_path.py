"""Several probe forces from one load path (force sweeps, issue 13).

The linear model solves once and scales (depth = force / stiffness). The neo-Hookean
model does not scale: :func:`walk_forces` walks its load path once, upwards, and
stops at the depth of each requested force in turn (the force grows monotonically
with the depth), as :meth:`fem.hyperelastic.model.HyperelasticFEM.solve_force` does for
one force: walk until the force is bracketed, then Illinois regula-falsi steps,
each a converged load step from the last state, to ``rtol`` relative force. With a
rounded face the contact set of a step depends only on its depth (it releases points as
well as adding them), so a frame does not depend on the steps taken to it.
"""

from __future__ import annotations

import time

import numpy as np

from fem.evaluation.deformation import FemSolverError
from fem.solvers.newton import NewtonFailure, PathReport, StepReport, walk
from phantoms.errors import SceneError

MAX_SECANT_STEPS = 30
"""Regula-falsi steps per force before the search gives up."""


class _Bracketed(Exception):
    """The walk passed the force sought (internal)."""


def walk_forces(model, forces_n, *, progress=None, rtol=1e-6, first_step_mm=0.5,
                min_step_mm=0.02, max_step_mm=1.0):
    """Deformations of a neo-Hookean model at several push forces, from one load path.

    Parameters
    ----------
    model : fem.hyperelastic.model.HyperelasticFEM
        Or its mixed subclass; left at the strongest force's state.
    forces_n : sequence of float
        Push forces, N (> 0; any order, repeats allowed).
    progress : callable, optional
        ``progress(str)``: one line per accepted load step.
    rtol : float
        Relative force tolerance of each frame.
    first_step_mm, min_step_mm, max_step_mm : float
        Load-step control of the walk, mm.

    Returns
    -------
    list of fem.evaluation.nonlinear.NonlinearDeformation
        In the order of ``forces_n``; ``reaction_force_n`` equals the force to ``rtol``.

    Raises
    ------
    phantoms.SceneError
        For a force that is not a finite number > 0.
    fem.FemSolverError
        When the path cannot reach a force (the block's 95 % height, or a failed step).
    """
    forces = [float(f) for f in forces_n]
    for f in forces:
        if not (np.isfinite(f) and f > 0):
            raise SceneError(f"force must be a finite number > 0 N, got {f}", "Force")
    limit = 0.95 * model.volume.grid.dimension_mm[1]
    model.start_path()
    known = [(0.0, 0.0)]  # accepted (depth mm, force N), the current state last
    results = {}
    start = time.perf_counter()
    step = float(first_step_mm)
    try:
        for target in sorted(set(forces)):
            if max(f for _, f in known) < target:
                step = _walk_until(model, target, known, limit, progress, step,
                                   min_step_mm, max_step_mm)
            depth = _refine(model, target, known, progress, rtol)
            results[target] = model.deformation_at(depth)
    finally:
        model.timings["newton_s"] = time.perf_counter() - start
    return [results[f] for f in forces]


def _accept(model, depth, its, res, seconds, known, progress):
    rep = StepReport(float(depth), int(its), float(res), float(seconds))
    model.report.steps.append(rep)
    model.accept_step(rep, progress)
    known.append((rep.depth_mm, model.reaction_n()))


def _walk_until(model, target, known, limit, progress, step, min_step_mm, max_step_mm):
    """Walk up from the current state until the force reaches ``target``; returns the step."""
    base = known[-1][0]
    last = {"step": step}

    def attempt(t):
        return model.attempt_step(base + t)

    def on_step(rep, is_stop):
        last["step"] = rep.depth_mm - (known[-1][0] - base)
        _accept(model, base + rep.depth_mm, rep.iterations, rep.residual, rep.seconds, known,
                progress)
        if known[-1][1] >= target:
            raise _Bracketed

    scratch = PathReport()
    try:
        walk([limit - base], attempt, on_step=on_step, report=scratch,
             first_step_mm=step, min_step_mm=min_step_mm, max_step_mm=max_step_mm)
    except _Bracketed:
        return min(max(last["step"], min_step_mm), max_step_mm)
    except NewtonFailure as exc:
        raise FemSolverError(f"neo-Hookean model: {exc} (at {known[-1][1]:.4g} N, before the "
                             f"force {target:g} N); use a smaller Force, a larger "
                             'FEM.EdgeRadius or FEM.Model "linear"') from None
    finally:
        model.report.cuts += scratch.cuts
    raise FemSolverError(f"neo-Hookean model: {known[-1][1]:.4g} N at {limit:g} mm, less than "
                         f"the Force {target:g} N; use a smaller Force")


def _refine(model, target, known, progress, rtol):
    """Illinois regula falsi on the known (depth, force) pairs around ``target``; the depth."""
    pairs = sorted(known)
    d_cur, f_cur = known[-1]
    if abs(f_cur / target - 1.0) <= rtol:
        return d_cur
    (d0, f0) = max((p for p in pairs if p[1] < target), key=lambda p: p[0])
    (d1, f1) = min((p for p in pairs if p[1] >= target), key=lambda p: p[0])
    side = 0
    for _ in range(MAX_SECANT_STEPS):
        depth = d0 + (target - f0) * (d1 - d0) / (f1 - f0)
        begin = time.perf_counter()
        # a step back starts from the deeper state's contact set: the active set releases
        # the points the face would pull (fem.hyperelastic.model.HyperelasticFEM._update_contact)
        try:
            its, res = model.attempt_step(depth)
        except NewtonFailure as exc:
            raise FemSolverError(f"neo-Hookean model: force search failed at {depth:.4g} mm "
                                 f"({exc})") from None
        _accept(model, depth, its, res, time.perf_counter() - begin, known, progress)
        f = known[-1][1]
        if abs(f / target - 1.0) <= rtol:
            return depth
        if f < target:
            d0, f0 = depth, f
            if side == -1:  # Illinois: halve the stale end's weight
                f1 = target + 0.5 * (f1 - target)
            side = -1
        else:
            d1, f1 = depth, f
            if side == 1:
                f0 = target + 0.5 * (f0 - target)
            side = 1
    raise FemSolverError(f"neo-Hookean model: the force search did not reach {target:g} N")
