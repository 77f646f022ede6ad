"""Large deformation: compressible neo-Hookean block under the probe (issue 13).

Total Lagrangian, per cell the linear model's ``E`` (N/mm^2) and ``nu`` as Lame
parameters ``mu``, ``lambda`` of the stored energy

``psi = mu/2 (I1 - 3) - mu ln J + lambda/2 (ln J)^2``,   ``F = I + grad u``,
``I1 = tr(F^T F)``, ``J = det F``,

whose small-strain limit is the linear model. Residual and tangent are the UFL
derivatives of ``int psi dx``; P2 displacement (nu < 0.499). The boundary
conditions are the linear model's (bottom clamped or sliding, symmetry planes,
frictionless or bonded push) with the push given by the rounded probe face
(:mod:`fem.mesh.probe_face`). Newton through SNES (:mod:`fem.solvers.newton`) walks the depth
from 0; every requested depth is a converged load step. A footprint turned about the
surface normal is pressed on the aligned probe's mesh twisted (:mod:`fem.mesh.turn`): the
face acts on the world positions of the top dofs, and the result lives on the aligned
lattice (``point_map``), as the linear model's.
"""

from __future__ import annotations

import time

import dolfinx.fem
import numpy as np
import ufl
from mpi4py import MPI

from fem import compat
from fem.evaluation.deformation import RIM_LAYER_MM, FemSolverError, UnitSolution
from fem.evaluation.lattice import sample_centroids_mm
from fem.evaluation.nonlinear import NonlinearDeformation
from fem.linear.model import FEM, check_depth, lame_parameters
from fem.mesh.probe_face import face_gap_mm, footprint_distance_mm, prescribed_depth_mm
from fem.mesh.volume import Volume
from fem.plan import MAX_NU
from fem.solvers.newton import NewtonFailure, NewtonSolver, PathReport, StepReport, walk
from phantoms.errors import SceneError

CONTACT_TOL_MM = 1e-6
"""A free top point closer than this (mm) to the face is not yet in contact."""

CONTACT_FORCE_RTOL = 1e-6
"""A point in contact leaves the face when its reaction is tensile by more than this
fraction of the largest contact reaction (below it: solver noise of a converged state)."""

INTERMEDIATE_UPDATES = 0
"""With a rounded face an intermediate load step of :meth:`HyperelasticFEM.solve_path`
(not a requested depth) updates its contact set this many times beyond the predicted one
(:meth:`HyperelasticFEM._predict_contact`) and converges with it; the requested depths
iterate the set to its fixed point, so the answer does not depend on it. Thesis scene,
one 4.5 mm frame: 37 Newton iterations and 14 factorisations with 0, 45 and 17 with 1, 51
and 21 iterating every step to the fixed point; the same force to 1e-7
(docs/bench-hyperelastic.md)."""
MAX_CONTACT_ROUNDS = 30
"""Active-set rounds per load step (each adds the points that penetrate the face and
releases those the face pulls)."""

ACTIVE_SET_RTOL = 1e-2
"""Relative residual of the active-set rounds before the contact set stops changing (the
accepted state is then solved to :data:`fem.solvers.newton.RTOL` and the set checked once more).
Thesis scene, one 4.5 mm frame: 51 Newton iterations and 154 GMRES iterations against 59
and 202 with 1e-4, the same force to 1e-7 (docs/bench-hyperelastic.md)."""

ROUNDED_EASY_ITERATIONS = 8
"""With a rounded face a load step grows after one of at most this many Newton iterations
(its active-set rounds included; :func:`fem.solvers.load_steps.walk` uses 4 for plain
Newton steps). Measured on the thesis scene, one 4.5 mm frame: 6 steps and 49 iterations
instead of 8 and 59, the same solution to 3e-12 mm (docs/bench-hyperelastic.md)."""

QUADRATURE_DEGREE = 4
"""Quadrature degree of the energy with the sharp patch (the integrand is not polynomial;
degree 2 fails there at 3.25 mm, docs/bench-hyperelastic.md)."""

ROUNDED_QUADRATURE_DEGREE = 2
"""Quadrature degree with a rounded face (``EdgeRadius > 0``): exact in the linear limit,
measured within 4 um (zone scatterers) and 0.17 % force of degree 4 at 0.5-4.5 mm on the
thesis scene (docs/bench-hyperelastic.md) at half the assembly time."""


def neo_hookean_energy(u, youngs_modulus, poisson_ratio):
    """Stored energy density ``psi(u)`` (N/mm^2 = mJ/mm^3) of the compressible neo-Hookean solid."""
    mu, lmbda = lame_parameters(youngs_modulus, poisson_ratio)
    F = ufl.Identity(3) + ufl.grad(u)
    J = ufl.det(F)
    I1 = ufl.tr(F.T * F)
    return mu / 2 * (I1 - 3) - mu * ufl.ln(J) + lmbda / 2 * ufl.ln(J) ** 2


class HyperelasticFEM(FEM):
    """The probe-on-block problem with the compressible neo-Hookean material.

    Parameters
    ----------
    volume : Volume
    contact : str
        ``frictionless`` (only ``u_y`` prescribed under the face) or ``bonded``.
    bottom : str
        ``clamped`` or ``sliding``.
    edge_radius_mm : float
        Edge radius of the probe face (0: the sharp patch), mm.
    quadrature_degree : int, optional
        Default :data:`ROUNDED_QUADRATURE_DEGREE` with a rounded face, else
        :data:`QUADRATURE_DEGREE`.
    amg : str, optional
        ``"cg-hypre"`` / ``"cg-gamg"``: GMRES + that AMG on the tangent (Newton-Krylov).

    Attributes
    ----------
    report : fem.solvers.newton.PathReport or None
        Steps of the last load path.
    """

    def __init__(self, volume: Volume, *, contact="frictionless", bottom="clamped",
                 edge_radius_mm=0.0, quadrature_degree=None, element="P2", amg=None):
        self.amg = amg
        if element != "P2":
            raise SceneError(f'the neo-Hookean model uses P2 displacement, not {element}; '
                             'remove FEM.Element or set it to "P2"', "FEM.Element")
        _check_nu(volume)
        if not (np.isfinite(edge_radius_mm) and edge_radius_mm >= 0):
            raise SceneError(f"edge radius must be >= 0 mm, got {edge_radius_mm}",
                             "FEM.EdgeRadius")
        self.edge_radius_mm = float(edge_radius_mm)
        if quadrature_degree is None:
            quadrature_degree = (ROUNDED_QUADRATURE_DEGREE if self.edge_radius_mm > 0
                                 else QUADRATURE_DEGREE)
        self.quadrature_degree = int(quadrature_degree)
        self.report = None
        self.predictor = False  # secant predictor: measured slower (overshoots at the rim)
        self.failure_log = None
        self.contact_changes = 0
        self.contact_predictor = True
        super().__init__(volume, element="P2", contact=contact, solver="mumps", bottom=bottom)

    # -- set-up (overrides FEM's linear system) -------------------------------------------

    def _build_space(self):
        msh = self.volume.mesh
        self.space = compat.vector_space(msh, 2)
        self.displacement_space = self.space
        self._u = dolfinx.fem.Function(self.space, name="displacement_mm")
        v, du = ufl.TestFunction(self.space), ufl.TrialFunction(self.space)
        psi = neo_hookean_energy(self._u, self.volume.youngs_modulus, self.volume.poisson_ratio)
        dx = ufl.dx(metadata={"quadrature_degree": self.quadrature_degree})
        self._residual_ufl = ufl.derivative(psi * dx, self._u, v)
        self._tangent_ufl = ufl.derivative(self._residual_ufl, self._u, du)
        self._v_r = dolfinx.fem.Function(self.space)
        self._force_form = dolfinx.fem.form(ufl.action(self._residual_ufl, self._v_r))
        imap = self.space.dofmap.index_map
        self.dofs = int(imap.size_global * self.space.dofmap.index_map_bs)

    def _build_bcs(self):
        vol = self.volume
        probe = vol.probe
        patch = self._facets(probe.on_footprint)
        if self.comm.allreduce(len(patch), op=MPI.SUM) == 0:
            raise SceneError("no mesh facet lies inside the probe footprint", "FEM.Footprint")
        self._static_bcs = self._support_bcs()
        top = self._facets(lambda x: np.abs(x[1] - vol.bounds_mm[1, 1]) < 1e-9)
        fdim = vol.mesh.topology.dim - 1
        self._top = {}
        for c in ((0, 1, 2) if self.contact == "bonded" else (1,)):
            sub = self.displacement_space.sub(c)  # (the mixed model's u part)
            collapsed, _ = sub.collapse()
            pair = dolfinx.fem.locate_dofs_topological((sub, collapsed), fdim, top)
            coords = collapsed.tabulate_dof_coordinates()[np.asarray(pair[1])]
            value = dolfinx.fem.Function(collapsed)
            self._top[c] = (np.asarray(pair[0]), np.asarray(pair[1]), coords, value, sub)
        self._contact_key = None
        self.bcs = list(self._static_bcs)

    factor_solver = None
    """Factorisation of the tangent (None: :data:`fem.solvers.newton.FACTOR_SOLVER`)."""

    def _assemble(self):
        self.newton = NewtonSolver(self._residual_ufl, self._tangent_ufl, self._u,
                                   factor_solver=self.factor_solver,
                                   amg=getattr(self, "amg", None))

    def _face(self, depth_mm: float):
        """Per top y-dof: the face's push and whether it is on the flat part.

        Returns ``(depth - gap)`` (mm; -inf where no face is above) and the footprint mask.
        The gap is the world probe's (turned about the normal: along its own edges) at the
        dofs' world positions (a turned probe's mesh is twisted, :mod:`fem.mesh.turn`).
        """
        coords = self._top[1][2]
        gap = face_gap_mm(footprint_distance_mm(self.volume.probe, coords), self.edge_radius_mm)
        return float(depth_mm) - gap, gap == 0.0

    def _set_push(self, depth_mm: float) -> np.ndarray:
        """Dirichlet conditions for the face pushed ``depth_mm``; returns the y-contact mask.

        In contact: the footprint, and the top points of the rounded face's active set
        (:meth:`_update_contact`); each is pushed to the face, ``u_y = -(depth - gap)``.
        """
        parent, local, coords, value, sub = self._top[1]
        push, flat = self._face(depth_mm)
        contact = flat | self._active
        value.x.array[local] = np.where(contact, -push, 0.0)
        key = contact.tobytes()
        if key != self._contact_key:  # the contact set grew: new conditions
            bcs = list(self._static_bcs)
            for c, (p, loc, xyz, val, s) in self._top.items():
                if c == 1:
                    mask = contact
                else:  # bonded: tangential components held on the flat part only
                    mask = prescribed_depth_mm(self.volume.probe, xyz, depth_mm, 0.0)[0]
                    val.x.array[:] = 0.0
                bcs.append(dolfinx.fem.dirichletbc(val, [p[mask], loc[mask]], s))
            self.bcs = bcs
            self.newton.set_bcs(bcs)
            self._contact_key = key
            self._contact_dofs = parent[contact]
        return contact

    def _contact_forces(self) -> np.ndarray:
        """Per top y-dof (local, ghosts included): the face's push on it, N (> 0 compressive).

        The residual of the current state, assembled without boundary conditions and
        summed over the ranks, at the top y-dofs: at a constrained dof it is minus the
        force the face exerts (the reaction); at a free dof the out-of-balance force (~0).
        """
        petsc = compat.petsc
        if getattr(self, "_r_vec", None) is None:
            self._r_vec = petsc.create_vector(self.newton.residual_form)
        vec = self._r_vec
        with vec.localForm() as local:
            local.set(0.0)
        petsc.assemble_vector(vec, self.newton.residual_form)
        vec.ghostUpdate(addv=compat.ADD, mode=compat.REVERSE)
        vec.ghostUpdate(addv=compat.INSERT, mode=compat.FORWARD)
        with vec.localForm() as local:
            values = local.array_r[self._top[1][0]].copy()
        return -values

    def _update_contact(self, depth_mm: float) -> bool:
        """One primal-dual active-set update of the rounded face's contact; True if it changed.

        Unilateral (Signorini) contact off the flat footprint (which stays in contact):
        a free top point joins when it penetrates the face pushed ``d``, i.e. when
        ``y0 + u_y > y0 - (d - gap)``, ``u_y > -push`` (by more than
        :data:`CONTACT_TOL_MM`); a point in contact leaves when the face pulls it (its
        reaction is tensile by more than :data:`CONTACT_FORCE_RTOL` of the largest).
        Decisions are taken on every rank's ghosts alike (``u`` and the reaction are
        consistent there) and the change is counted over all ranks.
        """
        if self.edge_radius_mm <= 0:
            return False
        parent = self._top[1][0]
        push, flat = self._face(depth_mm)
        u_y = self._u.x.array[parent]
        join = ~(flat | self._active) & (push > 0) & (u_y > -push + CONTACT_TOL_MM)
        force = self._contact_forces()
        held = self._active & ~flat
        local_max = float(np.abs(force[flat | held]).max()) if (flat | held).any() else 0.0
        scale = self.comm.allreduce(local_max, op=MPI.MAX)
        leave = held & (force < -CONTACT_FORCE_RTOL * scale)
        if self.comm.allreduce(int(join.sum() + leave.sum()), op=MPI.SUM) == 0:
            return False
        self._active = (self._active | join) & ~leave
        self.contact_changes += int(join.sum() + leave.sum())
        return True

    def _predict_contact(self, depth_mm: float, predicted: np.ndarray) -> None:
        """Add to the active set the free top points a predicted state ``u`` penetrates.

        ``predicted`` (the secant through the last two states) saves the active-set round
        that would add them; points it adds wrongly are released by :meth:`_update_contact`.
        """
        if self.edge_radius_mm <= 0:
            return
        push, flat = self._face(depth_mm)
        u_y = predicted[self._top[1][0]]
        self._active |= ~flat & (push > 0) & (u_y > -push + CONTACT_TOL_MM)

    def contact_check(self, depth_mm: float) -> tuple[int, float, float]:
        """The Signorini conditions at the current state with the face pushed ``depth_mm``.

        Returns
        -------
        points : int
            Top y-dofs in contact (footprint and rounded part), all ranks.
        min_reaction_n : float
            Smallest contact reaction of the points in contact off the flat footprint
            (those the active set may release), N (< 0: the face pulls; inf if none). On
            the footprint, which stays in contact, P2's vertex reactions may be slightly
            negative under a positive pressure (a uniform pressure loads only the edge
            midpoints of a quadratic triangle), so they are not a contact criterion.
        max_penetration_mm : float
            Largest penetration ``u_y + (d - gap)`` of a free top point into the face, mm
            (-inf when no face is above a free point).
        """
        push, flat = self._face(depth_mm)
        contact = flat | self._active
        force = self._contact_forces()
        u_y = self._u.x.array[self._top[1][0]]
        free = ~contact & np.isfinite(push)
        local_pen = float((u_y[free] + push[free]).max()) if free.any() else -np.inf
        held = self._active & ~flat
        local_min = float(force[held].min()) if held.any() else np.inf
        n_owned = self.space.dofmap.index_map.size_local * self.space.dofmap.index_map_bs
        owned = self._top[1][0] < n_owned
        return (self.comm.allreduce(int((contact & owned).sum()), op=MPI.SUM),
                self.comm.allreduce(local_min, op=MPI.MIN),
                self.comm.allreduce(local_pen, op=MPI.MAX))

    # -- solve ----------------------------------------------------------------------------

    def reaction_n(self) -> float:
        """Push force (N) from the residual at the contact y-dofs, whole block."""
        self._v_r.x.array[:] = 0.0
        self._v_r.x.array[self._contact_dofs] = 1.0
        local = dolfinx.fem.assemble_scalar(self._force_form)
        force = self.comm.allreduce(local, op=MPI.SUM)
        return float(-force * 2 ** len(self.volume.symmetry_planes))

    def attempt_step(self, depth, final=True):
        """Newton at ``depth`` from the last accepted state (secant predictor first).

        ``final``: the contact set is iterated to its fixed point (every requested depth);
        otherwise (an intermediate load step) it is updated :data:`INTERMEDIATE_UPDATES`
        times and the step converged with that set: a later step adds or releases the rest.
        """
        u, history = self._u, self._history
        last_depth, last = history[-1]
        active = self._active.copy()
        secant = None
        if len(history) >= 2:  # secant through the last two states
            d0, x0 = history[-2]
            secant = last + (depth - last_depth) / (last_depth - d0) * (last - x0)
        guesses = [secant] if self.predictor and secant is not None else []
        guesses.append(last)
        error = None
        for guess in guesses:
            self._active = active.copy()
            if self.contact_predictor and secant is not None:
                self._predict_contact(depth, secant)
            self._set_push(depth)
            u.x.array[:] = guess
            try:
                # primal-dual active set: add penetrating points, release pulled ones;
                # the rounds before the set stops changing are solved to ACTIVE_SET_RTOL,
                # the last one to the full rtol (and checked once more)
                # (an intermediate step of a walk: INTERMEDIATE_UPDATES updates)
                # (no update to come: one solve to the full rtol)
                updates = MAX_CONTACT_ROUNDS if final else INTERMEDIATE_UPDATES
                tight = self.edge_radius_mm <= 0 or updates == 0
                its, res = self.newton.solve(None if tight else ACTIVE_SET_RTOL)
                for _ in range(MAX_CONTACT_ROUNDS):
                    if updates > 0 and self._update_contact(depth):
                        updates -= 1
                        self._set_push(depth)
                        tight = updates == 0
                    elif tight or res <= self.newton.rtol:
                        return its, res
                    else:
                        tight = True
                    more, res = self.newton.solve(None if tight else ACTIVE_SET_RTOL)
                    its += more
                raise NewtonFailure(f"contact set still growing after {MAX_CONTACT_ROUNDS} "
                                    "rounds")
            except NewtonFailure as exc:
                self._active = active
                error = exc
                if self.failure_log is not None:
                    self.failure_log(f"neo-Hookean attempt at {depth:.4g} mm failed: {exc}")
        u.x.array[:] = last
        raise error

    def accept_step(self, rep, progress):
        """Keep the state of the converged step ``rep`` (PathReport entry) as the last one."""
        self.newton.restore_factor_solver()
        self._history.append((rep.depth_mm, self._u.x.array.copy()))
        del self._history[:-2]
        if progress is not None:
            progress(f"neo-Hookean step to {rep.depth_mm:.4g} mm: {rep.iterations} Newton "
                     f"iterations, relative residual {rep.residual:.2e}, {rep.seconds:.2f} s")

    def start_path(self):
        """Start a load path at depth 0 (a fresh report, the unloaded state)."""
        self._u.x.array[:] = 0.0
        self._history = [(0.0, self._u.x.array.copy())]
        self.report = PathReport()
        self._contact_key = None
        self._active = np.zeros(len(self._top[1][0]), dtype=bool)

    def _walk(self, stops, on_stop, progress, after=None, settle_stops_only=False, **steps):
        def on_step(rep, is_stop):
            self.accept_step(rep, progress)
            if after is not None:
                after(rep)
            if is_stop:  # the stop's deformation carries the Newton time so far (issue 25)
                self.timings["newton_s"] = time.perf_counter() - start
                on_stop(rep.depth_mm)

        start = time.perf_counter()
        if self.edge_radius_mm > 0:
            steps.setdefault("easy_iterations", ROUNDED_EASY_ITERATIONS)
        attempt = self.attempt_step
        if settle_stops_only and self.edge_radius_mm > 0:
            def attempt(depth):
                return self.attempt_step(depth, final=any(abs(depth - s) < 1e-12 for s in stops))
        try:
            walk(stops, attempt, on_step=on_step, report=self.report, **steps)
        except NewtonFailure as exc:
            raise FemSolverError(f"neo-Hookean model: {exc}; use a smaller Indentation or "
                                 "Force, a larger FEM.EdgeRadius or FEM.Model \"linear\"") from None
        finally:
            self.timings["newton_s"] = time.perf_counter() - start

    def solve_path(self, depths_mm, *, progress=None, first_step_mm=0.5, min_step_mm=0.02,
                   max_step_mm=1.0) -> list[NonlinearDeformation]:
        """Walk the depth from 0 through ``depths_mm``; one deformation per depth.

        Parameters
        ----------
        depths_mm : sequence of float
            Depths (mm, > 0; any order, repeats allowed).
        progress : callable, optional
            ``progress(str)`` gets one line per accepted step.
        first_step_mm, min_step_mm, max_step_mm : float
            Load-step control, mm.

        Returns
        -------
        list of NonlinearDeformation
            In the order of ``depths_mm``.

        Raises
        ------
        fem.FemSolverError
            Naming the depth reached when a step cannot be completed.
        """
        depths = [float(d) for d in depths_mm]
        height = self.volume.grid.dimension_mm[1]
        for d in depths:
            check_depth(d, height)
            if d <= 0:
                raise SceneError("the neo-Hookean load path needs depths > 0 mm", "Indentation")
        results = {}
        self.start_path()
        self._walk(sorted(set(depths)), lambda d: results.__setitem__(d, self.deformation_at(d)),
                   progress, settle_stops_only=True, first_step_mm=first_step_mm,
                   min_step_mm=min_step_mm, max_step_mm=max_step_mm)
        return [results[d] for d in depths]

    def solve(self, depth_mm: float) -> NonlinearDeformation:
        """The deformation at ``depth_mm`` (mm, > 0), walking the load path from 0."""
        return self.solve_path([depth_mm])[0]

    def solve_force(self, force_n: float, *, progress=None, rtol=1e-6):
        """The depth whose reaction equals ``force_n`` (N), found along the load path.

        The force grows monotonically with the depth: the path is walked until the
        force is bracketed, then the depth is refined by secant (regula falsi) steps,
        each a converged load step from the last state, to ``rtol`` relative force.
        """
        if not (np.isfinite(force_n) and force_n > 0):
            raise SceneError(f"force must be a finite number > 0 N, got {force_n}", "Force")
        limit = 0.95 * self.volume.grid.dimension_mm[1]
        self.start_path()
        bracket = []

        class _Bracketed(Exception):
            pass

        forces = [(0.0, 0.0)]

        def after(rep):
            forces.append((rep.depth_mm, self.reaction_n()))
            if forces[-1][1] >= force_n:
                bracket.extend(forces[-2:])
                raise _Bracketed

        try:
            self._walk([limit], lambda d: None, progress, after=after)
        except _Bracketed:
            pass
        if not bracket:
            raise FemSolverError(f"neo-Hookean model: {forces[-1][1]:.4g} N at {limit:g} mm, "
                                 f"less than the Force {force_n} N; use a smaller Force")
        (d0, f0), (d1, f1) = bracket
        for _ in range(30):
            if abs(f1 / force_n - 1.0) <= rtol:
                return self.deformation_at(d1)
            depth = d0 + (force_n - f0) * (d1 - d0) / (f1 - f0)
            try:
                its, res = self.attempt_step(depth)
            except NewtonFailure as exc:
                raise FemSolverError(f"neo-Hookean model: force search failed at {depth:.4g} mm "
                                     f"({exc})") from None
            self.report.steps.append(StepReport(depth, its, res, 0.0))
            self.accept_step(self.report.steps[-1], progress)
            f = self.reaction_n()
            if f < force_n:
                d0, f0 = depth, f
            else:
                d1, f1 = depth, f
            if abs(f / force_n - 1.0) <= rtol:
                return self.deformation_at(depth)
        raise FemSolverError(f"neo-Hookean model: the force search did not reach {force_n} N")

    def deformation_at(self, depth) -> NonlinearDeformation:
        """The current state (converged at ``depth`` mm) as a dolfinx-free deformation."""
        start = time.perf_counter()
        report = self.report
        w = dolfinx.fem.Function(self.space)
        w.x.array[:] = self._u.x.array / depth
        field = self._gather(w)
        force = self.reaction_n()
        saved = self._u.x.array.copy()
        self.timings["gather_s"] = self.timings.get("gather_s", 0.0) + time.perf_counter() - start

        def writer(path, scale, _values=saved):
            out = dolfinx.fem.Function(self.space)
            out.x.array[:] = _values
            self._solution = out
            FEM.write_xdmf(self, path, 1.0)

        unit = UnitSolution(
            field=field,
            symmetry_planes=dict(self.volume.symmetry_planes),
            stiffness_n_per_mm=force / depth,
            dofs=self.dofs,
            element=self.element,
            timings={**self.volume.timings, **self.timings},
            writer=writer,
            # the lattice is the aligned (reference) mesh's: a turned probe's field is
            # queried through the twist (point_map), its rim layer is the reference probe's
            guard_samples=self._reference_probe().rim_distance_mm(sample_centroids_mm(field))
            > RIM_LAYER_MM,
            point_map=getattr(self.volume, "point_map", None),
            solver=self.newton.factor_solver,
            krylov_iterations=self.newton.krylov_iterations,
        )
        return NonlinearDeformation(
            unit, float(depth), newton_iterations=report.newton_iterations,
            load_steps=len(report.steps), edge_radius_mm=self.edge_radius_mm)

    def release(self) -> None:
        """Free the Newton solver's PETSc objects."""
        newton = getattr(self, "newton", None)
        if newton is not None:
            newton.destroy()
            self.newton = None
        if getattr(self, "_r_vec", None) is not None:
            self._r_vec.destroy()
            self._r_vec = None
        self.A = self.b = None
        super().release()


def _check_nu(volume: Volume) -> None:
    """Refuse a material the displacement-only element locks on.

    Every object, label of a labelled ``Volume`` and the background
    (:meth:`phantoms.phantom.Phantom.materials`).
    """
    for name, _, nu in volume.phantom.materials():
        if nu >= MAX_NU:
            raise SceneError(
                f"the neo-Hookean model (P2 displacement) needs nu < {MAX_NU}, got "
                f"{nu}; use the mixed u-p model (FEM.Element \"TH\", chosen "
                "by FEM.Model neo-hookean for nu >= 0.499) or a smaller nu", f"{name}.nu")
