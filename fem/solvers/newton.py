"""Newton's method through PETSc SNES, and load stepping with automatic step cutting.

:class:`NewtonSolver` drives ``snes_type newtonls`` (full steps; a backtracking line
search when a failed solve is retried) on a UFL residual and its tangent, with a sparse
Cholesky factorisation for every linear step (:data:`FACTOR_SOLVER`: SuiteSparse's
CHOLMOD in a serial run, MUMPS's LDL^T under MPI or when CHOLMOD finds the tangent
indefinite), under its own PETSc options prefix. Dirichlet values are lifted in the first
iteration of each step, so a step may start from any predictor. A step converges when

``||R_free|| <= rtol * ||R_constrained||``

(out-of-balance force on the free dofs relative to the reaction on the constrained
ones, both in N), checked again after SNES returns.

Linear steps (``krylov=True``, the default): GMRES on the current tangent, right-
preconditioned by the factorisation of an older tangent kept in a separate matrix
``P``, as FGMRES (with a fixed preconditioner the same iterates, but the preconditioned
basis is kept, so the solution costs no extra back-solve: breast 4.5 mm frame, 252
instead of 288 back-solves) and solved only as far as the Newton step needs
(:data:`KRYLOV_RTOL_MAX`); ``P`` is refactorised only when the Dirichlet set changed by
more than :data:`KRYLOV_KEEP_CHANGES` dofs, or the last GMRES solve
took more than :data:`KRYLOV_REFACTOR_ITS` iterations, so the factorisation carries over
iterations, active-set rounds and load steps (measured: 20 instead of 56 factorisations
and 68 instead of 135 iterations on the thesis path, docs/bench-hyperelastic.md). With
``krylov=False``: a direct solve, the tangent and its factorisation kept while an iteration
cuts the residual by :data:`REUSE_CONTRACTION`. Either way a solve that fails is redone as
plain Newton (a new factorisation every iteration) from its start.

The load stepping (:func:`walk`, :class:`NewtonFailure`, the step reports) is in
:mod:`fem.solvers.load_steps` and re-exported here. A Ctrl-C is honoured at the next
callback (GMRES and SNES call Python every iteration); a factorisation, one C call, is
announced to :mod:`phantoms.interrupt` so the interrupt says at once that it stops after it.
"""

from __future__ import annotations

import itertools

import dolfinx.fem
import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from fem import compat
from fem.evaluation.deformation import FemSolverError
from fem.solvers import iterative, mumps_errors
from fem.solvers.load_steps import (  # noqa: F401
    NewtonFailure,
    PathReport,
    StepReport,
    factorisation_estimate_s,
    walk,
)
from phantoms import interrupt

_prefix_counter = itertools.count()
KRYLOV_RTOL = 1e-4
"""Tightest relative (unpreconditioned) residual of a GMRES solve of the Krylov mode."""
KRYLOV_RTOL_MAX = 1e-2
"""Loosest relative residual of a GMRES solve. Each Newton iteration solves its linear
step only as far as the acceptance test needs (an inexact Newton method):
``eta = KRYLOV_GOAL_FRACTION * goal / ||F||`` clipped to [:data:`KRYLOV_RTOL`,
:data:`KRYLOV_RTOL_MAX`], with ``goal`` the out-of-balance force (N) that accepts the solve
and ``||F||`` the current one: far from the goal a linear step is solved to 1e-2, near it
just far enough for the next residual to pass. Eisenstat and Walker's forcing terms
(``-snes_ksp_ew``) follow the convergence rate instead: measured on the breast 4.5 mm
frame, 93 Newton iterations and 9 load steps against 36 and 5
(docs/bench-hyperelastic.md)."""
KRYLOV_GOAL_FRACTION = 0.3
"""See :data:`KRYLOV_RTOL_MAX`: the linear residual aimed at, as a fraction of the goal."""
KRYLOV_REFACTOR_ITS = 12
"""Krylov mode: the preconditioner is refactorised from the current tangent after a
GMRES solve that took more iterations than this (or failed)."""
KRYLOV_KEEP_CHANGES = 3
"""Krylov mode: the preconditioner is kept when at most this many dofs (all ranks) changed
between the old and the new Dirichlet set (an active-set round adding or releasing a few
points: GMRES absorbs a change of rank <= 3 in a few iterations, cheaper than a new
factorisation); beyond it ``P`` is refactorised."""
KRYLOV_MAX_ITS = 40
"""Krylov mode: GMRES iteration limit (an unconverged direction still goes to the line
search; the next iteration refactorises)."""
REUSE_CONTRACTION = 0.1
"""With ``reuse_factor``, the tangent is refactorised unless the last iteration cut the
residual by at least this factor (then the old factorisation is reused)."""
REUSE_MAX_ITERATIONS = 40
"""Iteration limit of a solve that reuses factorisations (its iterations are cheap)."""
RTOL = 1e-8
"""Accepted relative residual of a load step (issue 13)."""
LINE_SEARCH = "basic"
"""SNES line search of a solve: full Newton steps. The retry of a failed solve (plain
Newton, see :meth:`NewtonSolver.solve`) backtracks (``"bt"``). Measured on the breast
scene's 4.5 mm frame: backtracking cut the steps of the last load step's contact rounds to
lambda = 0.15-0.45 for three to four iterations each, full steps converged there in 12
iterations against 17, the same state (force 0.7249 N); the thesis sweep took the full
step everywhere either way (docs/bench-hyperelastic.md)."""
FACTOR_SOLVER = "auto"
"""The factorisation of the tangent: ``"auto"`` (CHOLMOD in a serial run when PETSc has it,
else MUMPS), ``"cholmod"`` or ``"mumps"``. Measured on the breast scene's 4.5 mm
neo-Hookean frame (33,075 dofs, the same 15 factorisations and 355 back-solves): CHOLMOD
0.61 s per factorisation and 19 ms per back-solve against MUMPS's 0.82 s and 32 ms, the
frame 27.8 s against 35.0 s (docs/bench-hyperelastic.md). CHOLMOD is serial and needs a
positive definite tangent (LL^T): under MPI MUMPS is used, and a solve whose CHOLMOD
factorisation fails (an indefinite tangent) is redone with MUMPS's LDL^T with pivoting,
which the solver keeps until :meth:`NewtonSolver.restore_factor_solver` (the hyperelastic
model calls it after each accepted load step)."""
WORKSPACE_PERCENT = 80
"""MUMPS ICNTL(14): extra workspace (percent over the analysis estimate) to start with."""
MAX_WORKSPACE_PERCENT = 1280
"""ICNTL(14) is doubled after an out-of-memory factorisation up to this value. The
tangent is symmetric indefinite in general (LDL^T with pivoting), and under MPI delayed
pivots depend on the partition: about 1 run in 25 of the 2-rank test ran out at 80 %
(INFOG(1) = -9), for every step size, as the CI run of stop 19 did."""


class NewtonSolver:
    """Newton-SNES for ``R(u; v) = 0`` with Dirichlet conditions that change per step.

    Parameters
    ----------
    residual, tangent : ufl.Form
        Residual ``R(u; v)`` and its Gateaux derivative in ``u``.
    u : dolfinx.fem.Function
        The unknown (updated in place).
    max_iterations : int
    rtol : float
        See the module docstring.
    petsc_options : dict, optional
        Extra or replacing SNES/KSP/PC options (without prefix).
    krylov : bool
        GMRES preconditioned by a kept factorisation (see the module docstring).
    factor_solver : str, optional
        ``"auto"``, ``"cholmod"`` or ``"mumps"`` (:data:`FACTOR_SOLVER`); ``"cholmod"``
        falls back to MUMPS under MPI or without CHOLMOD.
    amg : str, optional
        ``"cg-hypre"`` or ``"cg-gamg"``: Newton-Krylov, no factorisation: GMRES on the
        tangent preconditioned by that AMG with the rigid-body near-nullspace
        (:func:`fem.solvers.iterative.newton_options`), rebuilt when stale as ``P`` is.

    Attributes
    ----------
    factorisations : int
        Tangents factorised so far (Krylov mode: copies into ``P``).
    krylov_iterations : int
        GMRES iterations so far (Krylov mode).
    factor_solver : str
        ``"cholmod"`` or ``"mumps"``: the factorisation in use.
    """

    def __init__(self, residual, tangent, u, *, max_iterations=25, rtol=RTOL,
                 petsc_options=None, krylov=True, factor_solver=None, amg=None):
        petsc = compat.petsc
        self.u = u
        self.comm = u.function_space.mesh.comm
        self._R = dolfinx.fem.form(residual)
        self._J = dolfinx.fem.form(tangent)
        self.bcs = []
        self.constrained = np.zeros(0, dtype=np.int32)  # owned constrained dofs (local)
        self.b = petsc.create_vector(self._R)
        # Krylov mode: the tangent GMRES multiplies by is assembled into a block matrix (one
        # 3 x 3 block per node pair: 3.2x faster to assemble than AIJ, measured on a 46,875-dof
        # P2 tangent, 0.137 against 0.433 s) and converted into the AIJ matrix ``P`` that is
        # factorised (CHOLMOD reads AIJ; the conversion into the kept pattern took 8 ms on an
        # unfactorised matrix, 40 ms per refactorisation inside the breast frame's solve)
        krylov = bool(krylov) or bool(amg)
        blocked = krylov and u.function_space.dofmap.index_map_bs > 1
        self.A = petsc.create_matrix(self._J, "baij") if blocked else petsc.create_matrix(self._J)
        self.x = compat.petsc_vec(u).copy()
        self.rtol = float(rtol)
        self.max_iterations = int(max_iterations)
        self.reuse_factor = True  # measured 2.2x faster on the thesis path (bench-hyperelastic)
        self.krylov = bool(krylov)
        self.P = petsc.create_matrix(self._J) if self.krylov else self.A
        self._p_valid = False  # Krylov mode: P holds a tangent of the run's Dirichlet sets
        self._changes = 0  # Krylov mode: dofs whose Dirichlet condition changed since P
        self._p_filled = False
        self.factorisations = 0
        self.krylov_iterations = 0
        self._factored = False
        self._norms = []
        self.prefix = f"sonofem_newton{next(_prefix_counter)}_"
        self._reaction_norm = 0.0
        self.workspace_grown = 0  # out-of-memory factorisations redone with more workspace
        self.amg = amg
        self.factor_solver = (iterative.tangent_name(amg) if amg else
                              _factor_solver(factor_solver or FACTOR_SOLVER, self.comm))
        self._chosen_solver = self.factor_solver
        self._factor_failed = False  # the last solve failed in a CHOLMOD factorisation
        self._factor_timer = interrupt.Timer()
        space = u.function_space
        self.dofs = int(space.dofmap.index_map.size_global * space.dofmap.index_map_bs)
        opts = {
            "snes_type": "newtonls",
            "snes_linesearch_type": LINE_SEARCH,
            "snes_max_it": int(max_iterations),
            "snes_divergence_tolerance": -1,
            "ksp_type": "preonly",
            "pc_type": "cholesky",
            "pc_factor_mat_solver_type": self.factor_solver,
            "mat_mumps_icntl_14": WORKSPACE_PERCENT,  # read if MUMPS takes over
            "mat_cholmod_print": 0,  # silent: an indefinite tangent is handled here
        }
        if self.krylov:
            opts.update({"ksp_type": "fgmres", "ksp_pc_side": "right", "ksp_rtol": KRYLOV_RTOL,
                         "ksp_atol": 0.0, "ksp_max_it": KRYLOV_MAX_ITS,
                         "ksp_gmres_restart": KRYLOV_MAX_ITS,
                         "snes_max_linear_solve_fail": 1000})
        if amg:  # the AMG keeps no factor: P is its matrix, with the rigid-body modes
            for key in ("pc_factor_mat_solver_type", "mat_mumps_icntl_14", "mat_cholmod_print"):
                opts.pop(key)
            opts.update(iterative.newton_options(amg))
            centre = space.mesh.geometry.x[:, :3].mean(axis=0)  # (this rank's: any origin)
            centre = self.comm.allreduce(centre, op=MPI.SUM) / self.comm.size
            self.P.setNearNullSpace(iterative.rigid_body_modes(space, self.P, centre, self.comm))
        opts.update(petsc_options or {})
        options = PETSc.Options()
        for key, value in opts.items():
            options[self.prefix + key] = value
        snes = PETSc.SNES().create(self.comm)
        snes.setOptionsPrefix(self.prefix)
        snes.setFunction(self._residual, self.b)
        snes.setJacobian(self._tangent, self.A, self.P)
        snes.setConvergenceTest(self._converged)
        # Python callbacks at every GMRES iteration: a Ctrl-C is honoured there (the
        # factorisation inside PCSetUp cannot be cut: announced by _announce_factor)
        snes.getKSP().setMonitor(self._ksp_monitor)
        snes.setFromOptions()
        snes.getKSP().setFromOptions()
        snes.getKSP().getPC().setFromOptions()
        # kept until destroy(): MUMPS reads its ICNTLs when the factor is made, at the
        # first solve (deleted here, ICNTL(14) stayed at MUMPS's default 20 %)
        self._option_keys = [self.prefix + key for key in opts]
        self.snes = snes

    # -- callbacks ------------------------------------------------------------------------

    def _set_state(self, x):
        x.ghostUpdate(addv=compat.INSERT, mode=compat.FORWARD)
        x.copy(compat.petsc_vec(self.u))
        self.u.x.scatter_forward()

    def _announce_factor(self) -> None:
        """A Ctrl-C from now until the next callback stops after this factorisation."""
        step = "multigrid set-up" if self.amg else "factorisation"
        self._factor_timer.begin(f"the {step} of the {self.dofs:,}-dof neo-Hookean "
                                 f"tangent ({self.factor_solver})",
                                 factorisation_estimate_s(self.dofs))

    def _ksp_monitor(self, ksp, its, rnorm):
        self._factor_timer.end()  # PCSetUp (the factorisation) precedes iteration 0

    def _residual(self, snes, x, b):
        self._factor_timer.end()
        petsc = compat.petsc
        self._set_state(x)
        with b.localForm() as local:
            local.set(0.0)
        petsc.assemble_vector(b, self._R)
        # positional: the scale is `scale` in dolfinx 0.5.2 and `alpha` in 0.9.0
        petsc.apply_lifting(b, [self._J], [self.bcs], [x], -1.0)
        b.ghostUpdate(addv=compat.ADD, mode=compat.REVERSE)
        reaction = b.array_r[self.constrained]
        self._reaction_norm = float(np.sqrt(self.comm.allreduce(float(reaction @ reaction),
                                                                op=MPI.SUM)))
        petsc.set_bc(b, self.bcs, x, -1.0)

    def _tangent(self, snes, x, A, P):
        if self.krylov:
            return self._krylov_tangent(snes, x, A, P)
        norms = self._norms
        if (self.reuse_factor and self._factored and len(norms) >= 2
                and norms[-1] < REUSE_CONTRACTION * norms[-2]):
            return  # converging fast: keep the matrix, so the factorisation is reused
        self._factored = True
        self._set_state(x)
        A.zeroEntries()
        compat.petsc.assemble_matrix(A, self._J, bcs=self.bcs)
        A.assemble()
        self.factorisations += 1
        self._announce_factor()

    def _krylov_tangent(self, snes, x, A, P):
        """Krylov mode: the current tangent in ``A``; ``P`` (factorised) only when stale.

        ``P`` is refactorised when the Dirichlet set changed since its factorisation, in
        plain-Newton mode, or when the last GMRES solve needed more than
        :data:`KRYLOV_REFACTOR_ITS` iterations or failed.
        """
        self._set_state(x)
        A.zeroEntries()
        compat.petsc.assemble_matrix(A, self._J, bcs=self.bcs)
        A.assemble()
        ksp = snes.getKSP()
        its = ksp.getIterationNumber()
        if self._norms:  # inexact Newton: see KRYLOV_RTOL_MAX (the norms are global)
            eta = KRYLOV_GOAL_FRACTION * self._goal() / max(self._norms[-1], 1e-300)
            ksp.setTolerances(rtol=min(KRYLOV_RTOL_MAX, max(KRYLOV_RTOL, eta)))
        if self._solve_started:
            self.krylov_iterations += its
        stale = (not self._p_valid or not self.reuse_factor
                 or (self._solve_started and (its > KRYLOV_REFACTOR_ITS
                                              or ksp.getConvergedReason() < 0)))
        # collective: the Dirichlet set may change on some ranks only (set_bcs), and
        # every rank must refactorise together (MUMPS INFO(1) = -3 otherwise)
        flags = self.comm.allreduce(np.array([int(stale), self._changes]), op=MPI.SUM)
        stale = bool(flags[0] > 0 or flags[1] > KRYLOV_KEEP_CHANGES)
        self._solve_started = True
        if stale:
            self._changes = 0
            if self._p_filled:
                if A.getType() == P.getType():
                    A.copy(P, structure=compat.MAT_SAME_NONZERO_PATTERN)
                else:  # BAIJ -> AIJ, values into P's own pattern (same object, kept factor)
                    A.convert(P.getType(), P)
            else:  # first time: assembled (an unfilled matrix has no pattern to copy into)
                compat.petsc.assemble_matrix(P, self._J, bcs=self.bcs)
                P.assemble()
                self._p_filled = True
            self._p_valid = True
            self.factorisations += 1
            self._announce_factor()

    def _goal(self) -> float:
        """Out-of-balance force (N, all free dofs) at which SNES stops.

        A tenth of the accepted ``rtol`` times the reaction, so the check after SNES passes.
        """
        return self.rtol * 0.1 * max(self._reaction_norm, 1e-300)

    def _converged(self, snes, its, norms):
        fnorm = norms[2]
        self._norms.append(fnorm)
        if not np.isfinite(fnorm):
            return compat.SNES_DIVERGED_FNORM_NAN
        if its > 0 and fnorm <= self._goal():
            return compat.SNES_CONVERGED_FNORM_ABS
        if its >= snes.getTolerances()[3]:
            return compat.SNES_DIVERGED_MAX_IT
        return None

    # -- use ------------------------------------------------------------------------------

    @property
    def residual_form(self):
        """The compiled residual form (dolfinx), to assemble it without boundary conditions."""
        return self._R

    def set_bcs(self, bcs) -> None:
        """Dirichlet conditions of the next solve (their values may change in place)."""
        self.bcs = list(bcs)
        n_owned = self.u.function_space.dofmap.index_map.size_local
        bs = self.u.function_space.dofmap.index_map_bs
        dofs = [np.asarray(bc.dof_indices()[0]) for bc in self.bcs]
        dofs = np.unique(np.concatenate(dofs)) if dofs else np.zeros(0, np.int32)
        constrained = dofs[dofs < n_owned * bs].astype(np.int32)
        # the preconditioner has the old Dirichlet set: refactorised at the next tangent
        # unless only a few dofs changed over all ranks (not counted here: this rank
        # alone may be changing its conditions; the decision is collective there)
        self._changes += int(len(np.setxor1d(constrained, self.constrained)))
        self.constrained = constrained

    def relative_residual(self) -> float:
        """``||R_free|| / ||R_constrained||`` at the current ``u`` (assembled afresh)."""
        u_vec = compat.petsc_vec(self.u)
        b = self.b.duplicate()
        self._residual(self.snes, u_vec, b)
        norm = b.norm()
        b.destroy()
        return float(norm / max(self._reaction_norm, 1e-300))

    def solve(self, rtol=None) -> tuple[int, float]:
        """Newton from the current ``u``; returns (iterations, relative residual).

        With ``reuse_factor`` a failed solve is retried once from the same start with a
        new factorisation every iteration (plain Newton); the iterations of both count.

        Parameters
        ----------
        rtol : float, optional
            Relative residual to reach in this solve instead of ``self.rtol`` (a looser
            one for an intermediate active-set round).

        Raises
        ------
        NewtonFailure
            When SNES diverges, a linear step fails or the residual test fails.
        """
        saved_rtol = self.rtol
        if rtol is not None:
            self.rtol = float(rtol)
        start = compat.petsc_vec(self.u).copy()
        try:
            try:
                return self._solve_with_workspace(self.reuse_factor, start)
            except NewtonFailure:
                if not self.reuse_factor:
                    raise
            spent = self.snes.getIterationNumber()
            self._p_valid = False  # plain Newton: a new factorisation every iteration
            self._restore(start)
            self._set_line_search("bt")
            try:
                its, rel = self._solve_with_workspace(False, start)
            finally:
                self._set_line_search(LINE_SEARCH)
            return its + spent, rel
        finally:
            start.destroy()
            self.rtol = saved_rtol

    def _set_line_search(self, kind: str) -> None:
        """SNES line search ``kind`` from now on (petsc4py has no SNESLineSearch object)."""
        key = self.prefix + "snes_linesearch_type"
        options = PETSc.Options()
        if options.getString(key, None) != kind:
            options[key] = kind
            self.snes.setFromOptions()

    def _restore(self, start) -> None:
        start.copy(compat.petsc_vec(self.u))
        self.u.x.scatter_forward()

    def _solve_with_workspace(self, reuse: bool, start) -> tuple[int, float]:
        """:meth:`_solve_once`, redone from ``start`` with more MUMPS workspace.

        ICNTL(14) doubles while the factorisation runs out of memory (INFOG(1) -8, -9).
        """
        while True:
            try:
                return self._solve_once(reuse)
            except NewtonFailure:
                if not (self._leave_cholmod() or self._grow_workspace()):
                    self._check_out_of_memory()
                    raise
                self._p_valid = False  # refactorise with the new workspace
                self._restore(start)

    def _check_out_of_memory(self) -> None:
        """Raise :class:`FemSolverError` if the last MUMPS factorisation ran out of memory.

        Called when more workspace cannot help: a smaller load step needs the same factor,
        so the load stepping would only repeat it (issue 25: it was reported as "SNES
        reason -6 after 0 iterations").
        """
        codes = mumps_errors.infog(self.snes.getKSP()) if self.factor_solver == "mumps" else None
        if codes is None:
            return
        space = self.u.function_space
        dofs = int(space.dofmap.index_map.size_global * space.dofmap.index_map_bs)
        message = mumps_errors.out_of_memory_message(
            *codes, dofs, "neo-Hookean tangent",
            hint="use a coarser mesh (FEM.Preset \"fast\" or \"balanced\", or FEM.Resolution "
                 "> 1), FEM.Model \"linear\", or a machine with more memory")
        if message is not None:
            raise FemSolverError(message)

    def workspace_percent(self) -> int | None:
        """MUMPS ICNTL(14) of the factor in use (None before the first factorisation)."""
        try:
            return int(self.snes.getKSP().getPC().getFactorMatrix().getMumpsIcntl(14))
        except Exception:  # not factored yet, or not MUMPS
            return None

    def _leave_cholmod(self) -> bool:
        """After a failed CHOLMOD factorisation: MUMPS (until :meth:`restore_factor_solver`).

        Returns False if the last failure was not that.
        """
        if self.factor_solver != "cholmod" or not self._factor_failed:
            return False
        self._factor_failed = False
        self._use_factor_solver("mumps")
        return True

    def restore_factor_solver(self) -> None:
        """The factorisation chosen at construction again (after a MUMPS fallback).

        Called after an accepted load step: the tangent that was not positive definite
        belonged to an iterate of that step, while the tangent of a converged state (a
        stable equilibrium) is positive definite. Measured on the breast 4.5 mm frame on a
        5 % coarser mesh (26,775 dofs): one failure at 2.25 mm otherwise leaves the last
        three steps to MUMPS (docs/bench-hyperelastic.md).
        """
        if self.factor_solver != self._chosen_solver:
            self._use_factor_solver(self._chosen_solver)
            self._p_valid = False

    def _use_factor_solver(self, name: str) -> None:
        self.factor_solver = name
        PETSc.Options()[self.prefix + "pc_factor_mat_solver_type"] = name
        pc = self.snes.getKSP().getPC()
        pc.reset()
        pc.setType("cholesky")
        pc.setFactorSolverType(name)
        pc.setFromOptions()

    def _grow_workspace(self) -> bool:
        """Double ICNTL(14) after an out-of-memory factorisation; False if not that."""
        ksp = self.snes.getKSP()
        codes = mumps_errors.infog(ksp)  # of the last factorisation
        percent = self.workspace_percent()
        if (codes is None or codes[0] not in mumps_errors.OUT_OF_MEMORY or percent is None
                or percent >= MAX_WORKSPACE_PERCENT
                or codes[0] in mumps_errors.MEMORY_LIMIT):  # more workspace cannot help
            return False
        ksp.getPC().getFactorMatrix().setMumpsIcntl(14, min(2 * max(percent, 10),
                                                            MAX_WORKSPACE_PERCENT))
        self.workspace_grown += 1
        return True

    def _solve_once(self, reuse: bool) -> tuple[int, float]:
        u_vec = compat.petsc_vec(self.u)
        u_vec.copy(self.x)
        self._factored = False
        self._solve_started = False
        self._norms = []
        saved, self.reuse_factor = self.reuse_factor, reuse
        self.snes.setTolerances(max_it=REUSE_MAX_ITERATIONS if reuse else self.max_iterations)
        self._factor_failed = False
        try:
            self.snes.solve(None, self.x)
            self._factor_timer.end()
        except PETSc.Error as exc:
            self._factor_timer.end()
            if interrupt.requested():  # Ctrl-C in a callback (petsc4py 3.22: a PETSc.Error)
                raise KeyboardInterrupt from None
            # CHOLMOD raises on a tangent that is not positive definite (PETSc error 81)
            self._factor_failed = self.factor_solver == "cholmod"
            raise NewtonFailure(f"PETSc error {exc}") from None
        finally:
            self.reuse_factor = saved
        reason = self.snes.getConvergedReason()
        its = self.snes.getIterationNumber()
        self._set_state(self.x)
        if reason <= 0:
            # any CHOLMOD failure hands over to MUMPS: a tangent that is not positive definite
            # (the PC failed), or a factorisation that never produced a step (0 iterations:
            # issue 25, CHOLMOD error -3 "problem too large" on a 1.9M-dof tangent)
            self._factor_failed = (self.factor_solver == "cholmod" and (
                its == 0 or self.snes.getKSP().getConvergedReason()
                == compat.KSP_DIVERGED_PC_FAILED))
            raise NewtonFailure(f"SNES reason {reason} after {its} iterations"
                                + self._linear_failure(reason))
        rel = self.relative_residual()
        if not (np.isfinite(rel) and rel <= self.rtol):
            raise NewtonFailure(f"relative residual {rel:.3g} > {self.rtol:g}")
        return int(its), rel

    def _linear_failure(self, reason) -> str:
        """What the linear solver said when SNES stopped on it (reason -3), else ''."""
        ksp = self.snes.getKSP()
        if (reason != compat.SNES_DIVERGED_LINEAR_SOLVE
                and ksp.getConvergedReason() != compat.KSP_DIVERGED_PC_FAILED):
            return ""
        text = f", KSP reason {ksp.getConvergedReason()}"
        codes = mumps_errors.infog(ksp)
        if codes is not None:
            text += f", MUMPS INFOG(1) = {codes[0]}, INFOG(2) = {codes[1]}"
        return text

    def destroy(self) -> None:
        """Free the PETSc objects."""
        for obj in {id(o): o for o in (self.snes, self.A, self.P, self.b, self.x)}.values():
            obj.destroy()
        options = PETSc.Options()
        for key in self._option_keys:
            options.delValue(key)
        self._option_keys = []


def _factor_solver(name: str, comm) -> str:
    """``"cholmod"`` or ``"mumps"`` for the requested ``name`` (see :data:`FACTOR_SOLVER`)."""
    if name not in ("auto", "cholmod", "mumps"):
        raise ValueError(f"factor_solver must be 'auto', 'cholmod' or 'mumps', not {name!r}")
    if name == "mumps" or comm.size > 1 or not compat.has_cholmod():
        return "mumps"
    return "cholmod"
