"""The load path of a Newton solve: step reports, the failure the caller cuts, :func:`walk`.

:func:`walk` walks a load parameter (the probe depth, mm) through requested stops,
halving a failed step down to a minimum and growing it again after easy ones; a remainder
of at most a quarter step before a stop joins the step (breast 4.5 mm frame: 3.25 -> 4.5 mm
in one step, 41 against 45 iterations). :func:`factorisation_estimate_s` is the rough time
of one factorisation, said to a Ctrl-C (:mod:`phantoms.interrupt`). No dolfinx here;
:mod:`fem.solvers.newton` re-exports these names.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

FACTOR_SECONDS_REFERENCE = (33_075, 0.61)
"""(dofs, s): the breast 4.5 mm frame's tangent factorised by CHOLMOD (docs/bench-
hyperelastic.md); the first factorisation of ``n`` dofs is announced to a Ctrl-C as taking
about ``0.61 s * (n / 33,075)^2`` (nested-dissection work of a 3D mesh grows as n^2), the
later ones as long as the last."""


def factorisation_estimate_s(dofs: int) -> float:
    """Rough duration (s) of one sparse factorisation of ``dofs`` unknowns (see above)."""
    n0, t0 = FACTOR_SECONDS_REFERENCE
    return t0 * (dofs / n0) ** 2


class NewtonFailure(RuntimeError):
    """One Newton solve did not converge (the caller cuts the step)."""


@dataclass
class StepReport:
    """One accepted load step.

    Attributes
    ----------
    depth_mm : float
    iterations : int
        Newton iterations of the step.
    residual : float
        Relative residual ``||R_free|| / ||R_constrained||`` at acceptance.
    seconds : float
    """

    depth_mm: float
    iterations: int
    residual: float
    seconds: float


@dataclass
class PathReport:
    """All accepted steps of a load path and the failed attempts (cut steps)."""

    steps: list = field(default_factory=list)
    cuts: int = 0

    @property
    def newton_iterations(self) -> int:
        """Total Newton iterations over the accepted steps."""
        return int(sum(s.iterations for s in self.steps))


def walk(stops_mm, attempt, *, first_step_mm=0.5, min_step_mm=0.01, max_step_mm=1.0,
         on_step=None, report=None, easy_iterations=4):
    """Walk the load from 0 through every stop, cutting failed steps in half.

    Parameters
    ----------
    stops_mm : sequence of float
        Increasing depths (mm, > 0) at which a converged state is required.
    attempt : callable
        ``attempt(depth_mm) -> (iterations, residual)`` solves at that depth from the
        last accepted state, raising :class:`NewtonFailure` (state unchanged) or
        returning after acceptance.
    first_step_mm, min_step_mm, max_step_mm : float
        Step control (mm); a step grows by 1.5 after one that took at most
        ``easy_iterations`` Newton iterations.
    on_step : callable, optional
        ``on_step(report: StepReport, is_stop: bool)`` after every accepted step.
    report : PathReport, optional
        Filled in place.

    Returns
    -------
    PathReport

    Raises
    ------
    NewtonFailure
        With the depth reached when a step below ``min_step_mm`` still fails.
    """
    report = report if report is not None else PathReport()
    depth, step = 0.0, float(first_step_mm)
    for stop in stops_mm:
        while depth < stop - 1e-12:
            target = min(depth + step, stop)
            if stop - target <= 0.25 * step + 1e-9:  # no sliver step before a stop
                target = stop
            start = time.perf_counter()
            try:
                its, res = attempt(target)
            except NewtonFailure as exc:
                report.cuts += 1
                step = 0.5 * (target - depth)
                if step < min_step_mm:
                    raise NewtonFailure(
                        f"Newton failed from {depth:.4g} mm to {target:.4g} mm ({exc}) with a "
                        f"step below {min_step_mm:g} mm; the model reached {depth:.4g} mm"
                    ) from None
                continue
            rep = StepReport(target, its, res, time.perf_counter() - start)
            report.steps.append(rep)
            if on_step is not None:
                on_step(rep, abs(target - stop) < 1e-12)
            step = (target - depth) * (1.5 if its <= easy_iterations else 1.0)
            step = min(step, max_step_mm)
            depth = target
    return report
