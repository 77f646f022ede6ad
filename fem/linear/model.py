"""FEM: linear elasticity of the block under the probe, solved once at unit depth.

Bottom face clamped (or sliding), other faces free, the footprint pushed by a
prescribed normal displacement (frictionless: only ``u_y``; bonded: all
components), symmetry planes of a cut model with zero normal displacement. The
model is linear, so the unit-depth solution scales to any depth or force
(:class:`fem.evaluation.deformation.Deformation`).
"""

from __future__ import annotations

import itertools
import time
import warnings

import dolfinx.fem
import dolfinx.io
import dolfinx.mesh
import numpy as np
import ufl
from mpi4py import MPI
from petsc4py import PETSc

from fem import compat
from fem.evaluation.deformation import RIM_LAYER_MM, Deformation, FemSolverError, UnitSolution
from fem.evaluation.lattice import TensorField, lattice_positions, sample_centroids_mm
from fem.mesh.volume import Volume, check_materials
from fem.solvers import iterative, ksp, mumps_errors
from fem.solvers.load_steps import factorisation_estimate_s
from phantoms import interrupt
from phantoms.errors import SceneError, SceneWarning

ELEMENT_DEGREE = {"P1": 1, "P2": 2, "TH": 2}
LOCKING_NU = 0.45
_prefix_counter = itertools.count()


def strain(u):
    """Symmetric gradient ``eps(u)`` (UFL)."""
    return ufl.sym(ufl.grad(u))


def lame_parameters(youngs_modulus, poisson_ratio):
    """UFL expressions ``(mu, lambda)`` from E (N/mm^2) and nu."""
    mu = youngs_modulus / (2.0 * (1.0 + poisson_ratio))
    lmbda = youngs_modulus * poisson_ratio / ((1.0 + poisson_ratio) * (1.0 - 2.0 * poisson_ratio))
    return mu, lmbda


def displacement_form(u, v, youngs_modulus, poisson_ratio):
    """Bilinear form ``int 2 mu eps(u):eps(v) + lambda div u div v dx`` (P1, P2)."""
    mu, lmbda = lame_parameters(youngs_modulus, poisson_ratio)
    return (2.0 * mu * ufl.inner(strain(u), strain(v)) + lmbda * ufl.div(u) * ufl.div(v)) * ufl.dx


def mixed_form(u, p, v, q, youngs_modulus, poisson_ratio):
    """Taylor-Hood form with pressure ``p = -lambda div u``; valid at nu = 0.5.

    ``int 2 mu eps(u):eps(v) - p div v - q div u - p q / lambda dx``, with
    ``1 / lambda = (1 + nu)(1 - 2 nu) / (E nu)`` (zero at nu = 0.5).
    """
    mu = youngs_modulus / (2.0 * (1.0 + poisson_ratio))
    inv_lambda = (1.0 + poisson_ratio) * (1.0 - 2.0 * poisson_ratio) / (
        youngs_modulus * poisson_ratio
    )
    return (
        2.0 * mu * ufl.inner(strain(u), strain(v))
        - p * ufl.div(v)
        - q * ufl.div(u)
        - inv_lambda * p * q
    ) * ufl.dx


class FEM:
    """The probe-on-block elasticity problem on a :class:`fem.mesh.volume.Volume`.

    Parameters
    ----------
    volume : Volume
    element : str
        ``P1``, ``P2`` or ``TH`` (Taylor-Hood P2-P1, valid at nu = 0.5).
    contact : str
        ``frictionless`` (only the normal displacement prescribed on the footprint)
        or ``bonded`` (all components).
    solver : str
        ``mumps`` (direct Cholesky/LDL^T, factorised once), or ``cg-gamg`` / ``cg-hypre``
        (CG + algebraic multigrid with the rigid-body modes, P1/P2 only,
        :mod:`fem.solvers.iterative`); ``auto`` is decided by the plan before the mesh.
    bottom : str
        ``clamped`` (thesis) or ``sliding`` (only ``u_y = 0``; needs both symmetry
        planes to remove the rigid motions).
    petsc_options : dict, optional
        Extra PETSc options (without prefix) for this solver only.

    Attributes
    ----------
    space : dolfinx.fem.FunctionSpace
    prefix : str
        This solver's PETSc options prefix.
    dofs : int
        Global number of unknowns.
    timings : dict of str to float
        Seconds for ``assemble_s``, ``factor_s``, ``solve_s``, ``gather_s``.
    krylov_iterations : int
        CG iterations of the solve (0 for ``mumps``).
    """

    def __init__(self, volume: Volume, *, element="P2", contact="frictionless", solver="mumps",
                 bottom="clamped", petsc_options=None):
        if element not in ELEMENT_DEGREE:
            raise SceneError(f"unknown element {element!r}; use P1, P2 or TH", "FEM.Element")
        if contact not in ("frictionless", "bonded"):
            raise SceneError(f"unknown contact {contact!r}; use frictionless or bonded",
                             "FEM.Contact")
        if solver not in ("mumps", *iterative.AMG):
            raise SceneError(f"unknown solver {solver!r}; use mumps, cg-gamg or cg-hypre",
                             "FEM.Solver")
        if solver != "mumps" and element == "TH":
            raise SceneError(f"solver {solver} needs a positive definite system: use it with "
                             "P1 or P2, or use mumps for TH", "FEM.Solver")
        if bottom not in ("clamped", "sliding"):
            raise SceneError(f"unknown bottom condition {bottom!r}; use clamped or sliding")
        if bottom == "sliding" and len(volume.symmetry_planes) < 2:
            raise SceneError("a sliding bottom leaves the block free to slide and spin: the "
                             "system is singular; clamp the bottom or use both symmetry planes",
                             "FEM.Bottom")
        check_materials(volume.phantom, incompressible_ok=element == "TH")
        self._warn_locking(volume, element)
        self.volume, self.element, self.contact = volume, element, contact
        self.solver, self.bottom = solver, bottom
        self.comm = volume.mesh.comm
        self.timings = {}
        self.krylov_iterations = 0
        self._user_options = dict(petsc_options or {})
        self.prefix = f"sonofem_fem{next(_prefix_counter)}_"
        start = time.perf_counter()
        self._build_space()
        self._build_bcs()
        self._assemble()
        self.timings["assemble_s"] = time.perf_counter() - start
        self._ksp = None
        self._unit = None

    # -- set-up ---------------------------------------------------------------------------

    @staticmethod
    def _warn_locking(volume, element):
        if element != "P1":
            return
        nus = [nu for _, _, nu in volume.phantom.materials()]
        if max(nus) >= LOCKING_NU:
            warnings.warn(
                f"element P1 locks at nu = {max(nus)} >= {LOCKING_NU}: displacements are too "
                "small and forces too large; use FEM.Element \"P2\" or \"TH\"",
                SceneWarning,
                stacklevel=3,
            )

    def _build_space(self):
        msh = self.volume.mesh
        E, nu = self.volume.youngs_modulus, self.volume.poisson_ratio
        zero = dolfinx.fem.Constant(msh, np.zeros(3, dtype=PETSc.ScalarType))
        if self.element == "TH":
            self.space = compat.taylor_hood_space(msh)
            self.displacement_space = self.space.sub(0)
            u, p = ufl.TrialFunctions(self.space)
            v, q = ufl.TestFunctions(self.space)
            a = mixed_form(u, p, v, q, E, nu)
        else:
            self.space = compat.vector_space(msh, ELEMENT_DEGREE[self.element])
            self.displacement_space = self.space
            u, v = ufl.TrialFunction(self.space), ufl.TestFunction(self.space)
            a = displacement_form(u, v, E, nu)
        self._a_ufl = a
        self._a = dolfinx.fem.form(a)
        self._L = dolfinx.fem.form(ufl.inner(zero, v) * ufl.dx)
        imap = self.space.dofmap.index_map
        self.dofs = int(imap.size_global * self.space.dofmap.index_map_bs)

    def _facets(self, marker):
        msh = self.volume.mesh
        fdim = msh.topology.dim - 1
        msh.topology.create_connectivity(fdim, msh.topology.dim)
        return dolfinx.mesh.locate_entities_boundary(msh, fdim, marker)

    def _component_bc(self, facets, component, value):
        sub = self.displacement_space.sub(component)
        dofs = dolfinx.fem.locate_dofs_topological(sub, self.volume.mesh.topology.dim - 1, facets)
        return dolfinx.fem.dirichletbc(PETSc.ScalarType(value), dofs, sub), dofs

    def _support_bcs(self) -> list:
        """Zero-displacement conditions of the bottom (clamped or sliding) and symmetry planes."""
        vol = self.volume
        bottom = self._facets(lambda x: np.abs(x[1] - vol.bounds_mm[0, 1]) < 1e-9)
        bcs = []
        for c in (range(3) if self.bottom == "clamped" else (1,)):
            bcs.append(self._component_bc(bottom, c, 0.0)[0])
        for axis, plane in vol.symmetry_planes.items():
            facets = self._facets(lambda x, a=axis, c=plane: np.abs(x[a] - c) < 1e-9)
            bcs.append(self._component_bc(facets, axis, 0.0)[0])
        return bcs
    def _build_bcs(self):
        vol = self.volume
        probe = vol.probe
        patch = self._facets(probe.on_footprint)
        n_patch = self.comm.allreduce(len(patch), op=MPI.SUM)
        if n_patch == 0:
            raise SceneError("no mesh facet lies inside the probe footprint", "FEM.Footprint")
        bcs = self._support_bcs()
        bc_push, self._patch_dofs = self._component_bc(patch, 1, -1.0)  # unit depth
        bcs.append(bc_push)
        if self.contact == "bonded":
            for c in (0, 2):
                bcs.append(self._component_bc(patch, c, 0.0)[0])
        self.bcs = bcs

    def _assemble(self):
        petsc = compat.petsc
        self.A = petsc.assemble_matrix(self._a, bcs=self.bcs)
        self.A.assemble()
        if self.element != "TH":
            self.A.setOption(compat.MAT_SPD, True)
        b = petsc.assemble_vector(self._L)
        petsc.apply_lifting(b, [self._a], bcs=[self.bcs])
        b.ghostUpdate(addv=compat.ADD, mode=compat.REVERSE)
        petsc.set_bc(b, self.bcs)
        self.b = b

    def _options(self):
        if self.solver == "mumps":
            opts = dict(ksp.MUMPS_CHOLESKY)
        else:
            opts = iterative.cg_options(self.solver)
        opts.update(self._user_options)
        return opts

    def _rigid_body_modes(self):
        """Near-nullspace of elasticity (3 translations, 3 rotations) for the AMG."""
        return iterative.rigid_body_modes(self.space, self.A, self.volume.bounds_mm.mean(axis=0),
                                          self.comm)

    def _make_ksp(self):
        if self.solver != "mumps":
            self.A.setBlockSize(3)  # nodal coarsening: the 3 components of a node together
            self.A.setNearNullSpace(self._rigid_body_modes())
        solver, self._option_keys = ksp.make_ksp(self.comm, self.A, self.prefix, self._options())
        return solver

    def _clear_options(self):
        """Remove this solver's entries from PETSc's global options database."""
        ksp.clear_options(getattr(self, "_option_keys", ()))
        self._option_keys = []

    # -- solve ----------------------------------------------------------------------------

    def _solve_unit(self) -> UnitSolution:
        start = time.perf_counter()
        if self._ksp is None:
            self._ksp = self._make_ksp()
            try:
                step = "factorisation" if self.solver == "mumps" else "multigrid set-up"
                with interrupt.uninterruptible(  # a Ctrl-C stops after it (said at once)
                        f"the {step} of the {self.dofs:,}-dof {self.element} system",
                        factorisation_estimate_s(self.dofs)):
                    self._ksp.setUp()  # the factorisation, reused by every later solve
            except PETSc.Error as exc:
                raise FemSolverError(self._failure("factorisation failed", exc)) from None
            finally:
                self._clear_options()  # the factor read its options in setUp
        self.timings["factor_s"] = time.perf_counter() - start
        start = time.perf_counter()
        w = dolfinx.fem.Function(self.space)
        x = compat.petsc_vec(w)
        try:
            self._ksp.solve(self.b, x)
        except PETSc.Error as exc:
            raise FemSolverError(self._failure("solve failed", exc)) from None
        w.x.scatter_forward()
        self._check_solution(x)
        self.timings["solve_s"] = time.perf_counter() - start
        start = time.perf_counter()
        stiffness = self._reaction(w)
        field = self._gather(w)
        self.timings["gather_s"] = time.perf_counter() - start
        self._solution = w
        return UnitSolution(
            field=field,
            symmetry_planes=dict(self.volume.symmetry_planes),
            stiffness_n_per_mm=stiffness,
            dofs=self.dofs,
            element=self.element,
            timings={**self.volume.timings, **self.timings},
            writer=self.write_xdmf,
            guard_samples=self._reference_probe().rim_distance_mm(sample_centroids_mm(field))
            > RIM_LAYER_MM,
            point_map=getattr(self.volume, "point_map", None),
            solver=self.solver,
            krylov_iterations=self.krylov_iterations,
        )

    def _reference_probe(self):
        """The probe in the lattice's (reference) frame: the aligned one of a turned probe."""
        return getattr(self.volume, "reference_probe", self.volume.probe)

    def _failure(self, what, exc=None):
        codes = mumps_errors.infog(self._ksp) if self._ksp is not None else None
        if codes is not None:
            oom = mumps_errors.out_of_memory_message(*codes, self.dofs, self.element)
            if oom is not None:
                return oom
        pc = self._ksp.getPC() if self._ksp is not None else None
        detail = f" (PETSc error {exc})" if exc is not None else ""
        if pc is not None:
            try:
                detail += f", PC failed reason {pc.getFailedReason()}"
                factor = pc.getFactorMatrix()
                detail += f", MUMPS INFOG(1) = {factor.getMumpsInfog(1)}"
            except (AttributeError, PETSc.Error):
                pass
        hint = "try FEM.Solver \"mumps\"" if self.solver != "mumps" else (
            "reduce the stiffness contrast or nu")
        return (f"{what}{detail}: the system is singular or too ill-conditioned for solver "
                f"{self.solver!r} with element {self.element}; check that E > 0 everywhere, "
                f"the stiffness contrast and nu, or {hint}")

    def _check_solution(self, x):
        r = self.b.duplicate()
        self.A.mult(x, r)
        r.axpy(-1.0, self.b)
        rel = r.norm() / max(self.b.norm(), 1e-300)
        self.relative_residual = float(rel)
        reason = self._ksp.getConvergedReason()
        if self.solver != "mumps":
            self.krylov_iterations = int(self._ksp.getIterationNumber())
            rtol, _, _, max_it = self._ksp.getTolerances()
            if reason < 0 or not np.isfinite(rel):
                raise FemSolverError(iterative.not_converged_message(
                    f"the {self.element} linear system", self.solver, self.krylov_iterations,
                    max_it, rel, rtol, self.dofs))
        elif reason < 0:
            raise FemSolverError(self._failure(f"solver did not converge (KSP reason {reason})"))
        limit = 1e-8 if self.solver == "mumps" else 1e-6
        if not np.isfinite(rel) or rel > limit:
            raise FemSolverError(self._failure(
                f"relative residual {rel:.3g} exceeds {limit:g}"))

    def _reaction(self, w) -> float:
        """Total push force for unit depth, N/mm (exact residual action, all symmetry parts)."""
        v_r = dolfinx.fem.Function(self.space)
        v_r.x.array[self._patch_dofs] = 1.0
        residual = ufl.action(ufl.action(self._a_ufl, w), v_r)
        local = dolfinx.fem.assemble_scalar(dolfinx.fem.form(residual))
        force = self.comm.allreduce(local, op=MPI.SUM)
        return float(-force * 2 ** len(self.volume.symmetry_planes))

    def _displacement_dofs(self, w):
        """Owned displacement dof coordinates (M, 3) mm and values (M, 3) mm."""
        if self.element == "TH":
            V, dof_map = self.space.sub(0).collapse()
            dof_map = np.asarray(dof_map)
            coords = V.tabulate_dof_coordinates()
            if len(dof_map) != 3 * len(coords):
                raise RuntimeError("unexpected collapse map of the Taylor-Hood displacement")
            values = w.x.array[dof_map].reshape(-1, 3)
        else:
            V = self.space
            coords = V.tabulate_dof_coordinates()
            values = w.x.array.reshape(-1, 3)
        n_owned = V.dofmap.index_map.size_local
        coords = coords[:n_owned]
        point_map = getattr(self.volume, "point_map", None)
        if point_map is not None:  # a turned probe: back onto the aligned lattice
            coords = self._reference_coordinates(V, point_map)[:n_owned]
        return coords, values[:n_owned]

    def _reference_coordinates(self, V, point_map):
        """(M, 3) lattice coordinates of the nodes of ``V`` on a turned mesh, mm.

        Exact for edge nodes too: the vertices' reference coordinates (the map's
        inverse) as a P1 field, interpolated into ``V`` (an edge node gets the mean
        of its ends, the aligned lattice's midpoint), then snapped against roundoff.
        """
        from fem.mesh.turn import snap_to_lattice

        msh = self.volume.mesh
        V1 = compat.vector_space(msh, 1)
        ref1 = dolfinx.fem.Function(V1)
        vertices = V1.tabulate_dof_coordinates()
        ref1.x.array[:] = point_map.to_reference(vertices).ravel()[: ref1.x.array.size]
        ref = dolfinx.fem.Function(V)
        ref.interpolate(ref1)
        lattice = TensorField.lattice_axes(self.volume.axes_mm, ELEMENT_DEGREE[self.element])
        return snap_to_lattice(lattice, ref.x.array.reshape(-1, 3), tol_fraction=1e-3)

    def _gather(self, w) -> TensorField:
        """The unit-depth displacement as a lattice field, identical on every rank."""
        degree = ELEMENT_DEGREE[self.element]
        axes = self.volume.axes_mm
        lattice_axes = TensorField.lattice_axes(axes, degree)
        shape = tuple(len(a) for a in lattice_axes)
        coords, values = self._displacement_dofs(w)
        flat = lattice_positions(lattice_axes, coords)
        parts = self.comm.allgather((flat, values))
        lattice = np.full((int(np.prod(shape)), 3), np.nan)
        for idx, val in parts:
            lattice[idx] = val
        if np.isnan(lattice).any():
            raise RuntimeError("some lattice nodes received no displacement value")
        return TensorField(axes, degree, lattice.reshape(*shape, 3),
                           reflect=getattr(self.volume, "reflect", None))

    def release(self) -> None:
        """Free the matrix and its factorisation (the solution and mesh stay for output)."""
        if self._ksp is not None:
            self._ksp.destroy()
            self._ksp = None
        for vec in ("A", "b"):
            obj = getattr(self, vec, None)
            if obj is not None:
                obj.destroy()
                setattr(self, vec, None)

    def unit_solution(self) -> UnitSolution:
        """The solution at 1 mm depth (solved on first use, then cached)."""
        if self._unit is None:
            if self.A is None:
                raise RuntimeError("this FEM was released before it was solved")
            self._unit = self._solve_unit()
        return self._unit

    def solve(self, depth_mm: float) -> Deformation:
        """Deformation for the probe pushed ``depth_mm`` (mm, >= 0) into the block."""
        check_depth(depth_mm, self.volume.grid.dimension_mm[1])
        return Deformation(self.unit_solution(), float(depth_mm))

    def solve_force(self, force_n: float) -> Deformation:
        """Deformation for a push force of ``force_n`` (N, >= 0) along the probe's axis."""
        if not (np.isfinite(force_n) and force_n >= 0):
            raise SceneError(f"force must be a finite number >= 0 N, got {force_n}", "Force")
        unit = self.unit_solution()
        depth = force_n / unit.stiffness_n_per_mm
        check_depth(depth, self.volume.grid.dimension_mm[1], f"force {force_n} N needs")
        return Deformation(unit, float(depth))

    # -- output ---------------------------------------------------------------------------

    def write_xdmf(self, path, scale: float = 1.0) -> None:
        """Write the mesh, material tags and ``scale`` x unit displacement (P1, mm).

        Collective: every rank must call it. Writes the meshed part of the block
        (a quarter or half when symmetry was used).
        """
        msh = self.volume.mesh
        w = self._solution
        u = w.sub(0).collapse() if self.element == "TH" else w
        V1 = compat.vector_space(msh, 1)
        u1 = dolfinx.fem.Function(V1, name="displacement_mm")
        u1.interpolate(u)
        u1.x.array[:] *= scale
        with dolfinx.io.XDMFFile(self.comm, str(path), "w") as xdmf:
            xdmf.write_mesh(msh)
            compat.write_meshtags(xdmf, self.volume.cell_tags, msh)
            xdmf.write_function(u1)


def check_depth(depth_mm, height_mm, what="depth"):
    """Raise :class:`phantoms.SceneError` unless ``0 <= depth_mm < height_mm``."""
    if not (np.isfinite(depth_mm) and depth_mm >= 0):
        raise SceneError(f"{what} must be a finite number >= 0 mm, got {depth_mm}",
                         "Indentation")
    if depth_mm >= height_mm:
        raise SceneError(
            f"{what} {depth_mm:.4g} mm, which is not less than the block height {height_mm} mm; "
            "use a smaller Indentation or Force", "Indentation")
