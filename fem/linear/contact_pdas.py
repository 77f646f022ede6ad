"""Linearised Signorini contact of the linear block: a primal-dual active set on K.

The solver of :class:`fem.linear.contact.ContactFEM` (``FEM.Patch "contact"``, issue 16). The
linear model's stiffness ``K`` (supports and symmetry planes imposed) never changes; only
the set of top nodes touching the face does. At a top node ``i`` the constraint is
linearised along the face axis ``n``: the rounded face's surface, measured along ``n``
at the node's reference position, is ``s_i`` ahead of it, and

``u_i . n >= s_i``,  ``lambda_i >= 0``,  ``lambda_i (u_i . n - s_i) = 0``,

with ``lambda_i`` the node's contact force along ``n`` (N). Each round of the primal-dual
active set (Hintermueller, Ito & Kunisch 2002) solves ``K u = sum_A lambda_i n`` with
``u . n = s`` on the active set ``A``, then adds the penetrating nodes and releases those
pulling (``lambda < 0``); it stops when ``A`` repeats. The equality ``u . n = s`` is imposed
by a stiff nodal spring ``k n n^T`` on the active nodes plus multiplier updates (augmented
Lagrangian with a fixed set): every round is one numeric MUMPS Cholesky factorisation
of ``K + sum_A k n n^T`` (same sparsity pattern as ``K``: the symbolic analysis is kept)
and a few back substitutions, until ``|u . n - s| <= tol`` on ``A``.

A bilateral set (``FEM.Patch "prescribed"`` with a tilted face: the footprint held on
the face plane) is the same solve with ``A`` fixed and no sign condition.
"""

from __future__ import annotations

import dolfinx.fem
import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from fem import compat
from fem.evaluation.deformation import FemSolverError
from fem.solvers import mumps_errors
from fem.solvers.ksp import MUMPS_CHOLESKY, clear_options, make_ksp

SPRING_FACTOR = 1e5
"""Nodal spring ``k = SPRING_FACTOR * E_max * h_min`` (N/mm) holding an active node on
the face: about 1e4-1e5 times the node's own stiffness, so each back substitution with
the updated multipliers cuts the constraint error by about as much (2-3 suffice for
1e-9 mm) while the factorisation stays well conditioned."""

MAX_ROUNDS = 40
"""Active-set rounds before the solve gives up."""

MAX_INNER = 12
"""Back substitutions (multiplier updates) per round before the solve gives up."""


class ActiveSetSolver:
    """Factorisations of ``K + sum_A k n n^T`` for changing active sets ``A``.

    Parameters
    ----------
    stiffness : petsc4py.PETSc.Mat
        ``K`` with the support conditions imposed (unit diagonal on their rows); kept.
    space : dolfinx.fem.FunctionSpace
        The vector space of ``K`` (block size 3).
    top_blocks : (T,) ndarray of int
        Local node (block) indices of the top-surface nodes, owned and ghost.
    fixed : (T, 3) ndarray of bool
        Components of those nodes held by a support condition (a symmetry plane).
    normal : (3,) or (T, 3) array_like
        The constrained direction ``n`` (unit, world, into the tissue): the face axis,
        or per node (:meth:`set_normals`).
    spring_n_per_mm : float
        ``k``, N/mm.
    prefix : str
        PETSc options prefix of the factorisation.
    bonded : bool
        Active nodes are also held across ``n`` (``u = s n``: ``FEM.Contact "bonded"``):
        springs ``k I`` instead of ``k n n^T``; a node is released when its force along
        ``n`` pulls.
    """

    def __init__(self, stiffness, space, top_blocks, fixed, normal, spring_n_per_mm, prefix,
                 bonded=False):
        self.K = stiffness
        self.space = space
        self.comm = space.mesh.comm
        imap = space.dofmap.index_map
        self.n_owned = int(imap.size_local)
        self.first = int(imap.local_range[0])
        self.blocks = np.asarray(top_blocks, dtype=np.int64)
        self.owned = self.blocks < self.n_owned
        self._free = ~np.asarray(fixed, bool)
        self.bonded = bool(bonded)
        self.set_normals(normal)  # also: no factorisation in hand
        self.k = float(spring_n_per_mm)
        self.A = stiffness.duplicate(copy=True)
        self.A.setOption(compat.MAT_SPD, True)
        self.u = dolfinx.fem.Function(space)
        self._x = self.A.createVecRight()
        self._b = self.A.createVecLeft()
        self.prefix = prefix
        self._ksp = None
        self._keys = []
        self.factorisations = 0
        self.solves = 0

    def set_normals(self, normals) -> None:
        """The constrained direction at each top node, (3,) or (T, 3) unit vectors."""
        n = np.broadcast_to(np.asarray(normals, float), self._free.shape)
        self.nodal_n = self._free * n  # fixed components (symmetry planes) removed
        self._factored = None

    # -- linear algebra -------------------------------------------------------------------

    def _factor(self, active):
        """Numeric factorisation of ``K + sum_{active} k n n^T`` (owned rows only)."""
        if self._factored is not None and not self._changed(active, self._factored):
            return  # the same set: the factorisation in hand
        self.K.copy(self.A, structure=compat.MAT_SAME_NONZERO_PATTERN)
        idx = np.flatnonzero(active & self.owned)
        for i in idx:
            g = 3 * (self.first + int(self.blocks[i])) + np.arange(3, dtype=np.int32)
            m = self.nodal_n[i]
            block = np.diag(self._free[i].astype(float)) if self.bonded else np.outer(m, m)
            self.A.setValues(g, g, self.k * block, addv=compat.ADD_VALUES)
        self.A.assemble()
        if self._ksp is None:
            self._ksp, self._keys = make_ksp(self.comm, self.A, self.prefix, MUMPS_CHOLESKY)
        else:
            self._ksp.setOperators(self.A)
        try:
            self._ksp.setUp()
        except PETSc.Error as exc:
            raise FemSolverError(f"contact model: MUMPS factorisation failed ({exc})") from None
        finally:
            clear_options(self._keys)
        self._factored = active.copy()
        self.factorisations += 1

    def _solve(self, active, target):
        """``u`` for springs pulling the active nodes towards (T, 3) ``target`` (mm).

        Frictionless: only ``target . n`` counts (the springs act along ``n``).
        """
        self._b.zeroEntries()
        idx = np.flatnonzero(active & self.owned)
        rows = (3 * (self.first + self.blocks[idx, None]) + np.arange(3)).ravel()
        values = (self.k * target[idx] * self._free[idx]).ravel()
        self._b.setValues(rows.astype(np.int32), values, addv=compat.ADD_VALUES)
        self._b.assemble()
        self._ksp.solve(self._b, self._x)
        if self._ksp.getConvergedReason() < 0:
            codes = mumps_errors.infog(self._ksp)  # a factorisation that failed: why
            oom = codes and mumps_errors.out_of_memory_message(*codes, self.A.getSize()[0], "P2")
            raise FemSolverError(oom or "contact model: the MUMPS solve failed (KSP reason "
                                 f"{self._ksp.getConvergedReason()}, INFOG(1..2) {codes})")
        self.u.x.array[: 3 * self.n_owned] = self._x.array_r
        self.u.x.scatter_forward()
        self.solves += 1
        return self.normal_displacement()

    def normal_displacement(self) -> np.ndarray:
        """(T,) ``u . n`` at the top nodes (free components), mm."""
        u = self.u.x.array.reshape(-1, 3)[self.blocks]
        return np.einsum("ij,ij->i", u, self.nodal_n)

    def _allmax(self, values) -> float:
        local = float(np.max(values[self.owned], initial=0.0))
        return self.comm.allreduce(local, op=MPI.MAX)

    def _changed(self, a, b) -> bool:
        return bool(self.comm.allreduce(int(np.any((a != b) & self.owned)), op=MPI.MAX))

    def solve_set(self, active, s, lam, tol_mm):
        """Equilibrium with ``u . n = s`` on ``active``: ``(u . n, lambda)`` at the top nodes.

        ``lam`` (T,) is the starting multiplier (N), updated in place on ``active``.
        """
        self._factor(active)
        m = self.nodal_n
        if self.bonded:  # vector multipliers: the normal part from ``lam``, no tangential
            vector = np.where(active[:, None], lam[:, None] * m, 0.0)
        for _ in range(MAX_INNER):
            if self.bonded:
                un = self._solve(active, s[:, None] * m + vector / self.k)
                u = self.u.x.array.reshape(-1, 3)[self.blocks]
                error = np.where(active[:, None], (s[:, None] * m - u) * self._free, 0.0)
                vector += self.k * error
                lam[:] = np.where(active, np.einsum("ij,ij->i", vector, m), 0.0)
                residual = np.linalg.norm(error, axis=1)
            else:
                target = s + np.where(active, lam, 0.0) / self.k
                un = self._solve(active, target[:, None] * m)
                residual = np.where(active, s - un, 0.0)
                lam[:] = np.where(active, lam + self.k * residual, 0.0)
            if self._allmax(np.abs(residual)) <= tol_mm:
                return un, lam
        raise FemSolverError(f"contact model: the active nodes stay {self._allmax(residual):.3g} "
                             f"mm off the face after {MAX_INNER} multiplier updates")

    def solve(self, s, candidate, active, lam, *, tol_mm, bilateral=False, penetration=None):
        """The primal-dual active set from ``active``.

        Parameters
        ----------
        s : (T,) ndarray
            Where the face is along ``n`` ahead of each top node, mm.
        candidate : (T,) ndarray of bool
            Nodes the face can reach (others never touch).
        active : (T,) ndarray of bool
            Starting set.
        lam : (T,) ndarray
            Starting multipliers, N.
        tol_mm : float
            Penetration allowed at a node, mm.
        bilateral : bool
            Keep ``active`` fixed, no sign condition (the footprint held on a plane).
        penetration : callable, optional
            ``(T, 3) u -> (T,)`` depth of each top node inside the face (mm, exact):
            a free node deeper than ``tol_mm`` also joins the set and stays in it for
            this solve (``bonded``: the free nodes slide across the axis, which ``s``
            does not see; releasing them again made the set cycle).

        Returns
        -------
        un, lam : (T,) ndarray
            ``u . n`` (mm) and contact force along ``n`` (N) of each top node.
        active : (T,) ndarray of bool
        rounds : int
        """
        active = np.asarray(active, bool) & candidate
        lam = np.where(active, lam, 0.0)
        stuck = np.zeros_like(active)
        for rounds in range(1, MAX_ROUNDS + 1):
            un, lam = self.solve_set(active, s, lam, 1e-3 * tol_mm)
            if bilateral:
                return un, lam, active, rounds
            entering = un < s - tol_mm
            if penetration is not None:
                inside = penetration(self.u.x.array.reshape(-1, 3)[self.blocks]) > tol_mm
                stuck |= inside & ~active & candidate
                entering |= inside
            new = candidate & (np.where(active, lam > 0.0, entering) | stuck)
            if not self._changed(new, active):
                return un, lam, active, rounds
            active = new
            lam = np.where(active, lam, 0.0)
        raise FemSolverError(f"contact model: the contact set did not settle in {MAX_ROUNDS} "
                             "active-set rounds")

    def destroy(self) -> None:
        """Free the factorisation and the work matrix."""
        if self._ksp is not None:
            self._ksp.destroy()
            self._ksp = None
        for name in ("A", "_x", "_b"):
            obj = getattr(self, name, None)
            if obj is not None:
                obj.destroy()
                setattr(self, name, None)


def stiffness_matrix(form, bcs):
    """``K`` of a bilinear ``form`` with the support conditions ``bcs`` imposed (assembled)."""
    K = compat.petsc.assemble_matrix(dolfinx.fem.form(form), bcs=bcs)
    K.assemble()
    return K
