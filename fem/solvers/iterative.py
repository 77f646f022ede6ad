"""Scalable solvers of elasticity: CG with algebraic multigrid that knows the rigid motions.

``FEM.Solver`` ``cg-gamg`` (PETSc's smoothed-aggregation GAMG with the six rigid-body
modes as its near-nullspace, ``auto``'s iterative solver) and ``cg-hypre`` (hypre
BoomerAMG, unknown-based systems AMG), for the positive definite P1/P2 systems; the neo-Hookean
Newton steps use the same preconditioners under GMRES (:mod:`fem.solvers.newton`).
The measured iterations and times are in docs/bench-fem.md ("Scalable solvers",
``benchmarks/bench_solvers.py``).
"""

from __future__ import annotations

import numpy as np
from petsc4py import PETSc

KSP_RTOL = 1e-10
"""Relative residual ``||b - A x|| / ||b||`` (unpreconditioned) at which CG stops. The
solution then agrees with the direct one to about ``cond * rtol`` relative: at 1e-8 a
0.1 mm push differed from MUMPS's by 2e-7 mm (2e-6 relative) on a coarse nu = 0.45 block,
at 1e-10 by < 1e-8 mm (tests/test_fem_input.py, tests/test_solvers_scalable.py)."""
KSP_MAX_IT = 3000
"""CG iteration limit: beyond it the solve fails, naming the residual reached. The organ
scene (examples/organ_scale.json, nu 0.49, moduli 5-200 kPa, a graded tensor mesh) took
450-683 iterations with GAMG at 114k-3.5M dofs but more than 1000 at 364k and 915k dofs
(1000 reached 3.1e-10 at 364k: slow, not stalled; docs/organ-scale.md), so 1000 stopped
solves that were converging."""

AMG = {
    "cg-hypre": {
        "pc_type": "hypre", "pc_hypre_type": "boomeramg",
        # 3D elasticity (hypre's advice 0.5-0.7); the organ scene (nu 0.49, 40x contrast,
        # a graded tensor mesh) at 225k dofs: 0.5 195 CG iterations and 48 s CPU per rank,
        # 0.7 85 and 22 s, 0.8 100, 0.9 107 (docs/organ-scale.md, "Tuning the multigrid")
        "pc_hypre_boomeramg_strong_threshold": 0.7,
        # a convergent smoother on any rank count: with hypre's hybrid symmetric
        # Gauss-Seidel (PETSc's default) CG broke down on 4 and 8 ranks after 9-12
        # iterations (organ scene, 114k dofs); l1-scaled SOR/Jacobi took 76 / 79 / 83 / 87
        # iterations on 1 / 2 / 4 / 8 ranks (docs/organ-scale.md, "More than two ranks")
        "pc_hypre_boomeramg_relax_type_all": "l1scaled-SOR/Jacobi",
        "pc_hypre_boomeramg_coarsen_type": "HMIS",
        "pc_hypre_boomeramg_interp_type": "ext+i",
        "pc_hypre_boomeramg_P_max": 4,
        "pc_hypre_boomeramg_agg_nl": 1,
        # the unknown-based systems AMG (PETSc passes the block size 3 as hypre's number of
        # functions); nodal coarsening (nodal_coarsen 6) with the rigid-body modes as
        # interpolation vectors (vec_interp_variant 3) measured 82 -> 175 iterations at
        # nu = 0.49 and a 7x slower set-up (docs/bench-fem.md)
    },
    "cg-gamg": {
        "pc_type": "gamg", "pc_gamg_type": "agg", "pc_gamg_agg_nsmooths": 1,
        "mg_levels_ksp_type": "chebyshev", "mg_levels_pc_type": "jacobi",
        "pc_gamg_coarse_eq_limit": 1000,
    },
}
"""The preconditioner options of each iterative ``FEM.Solver``."""


def cg_options(solver: str, rtol: float = KSP_RTOL) -> dict:
    """PETSc options (without prefix) of CG + the AMG of ``solver`` (a key of :data:`AMG`)."""
    return {"ksp_type": "cg", "ksp_norm_type": "unpreconditioned", "ksp_rtol": rtol,
            "ksp_atol": 0.0, "ksp_max_it": KSP_MAX_IT, **AMG[solver]}


def rigid_body_modes(space, template, centre_mm, comm) -> PETSc.NullSpace:
    """The 6 rigid motions of a 3-component nodal space, orthonormal (a near-nullspace).

    Parameters
    ----------
    space : dolfinx.fem.FunctionSpace
        A blocked (bs = 3) vector space: its owned dof coordinates.
    template : PETSc.Mat or PETSc.Vec
        Gives vectors with the space's parallel layout (``createVecLeft`` or ``duplicate``).
    centre_mm : (3,) array_like
        Origin of the rotations (the block's centre: better conditioned than 0).
    comm : MPI communicator

    Returns
    -------
    PETSc.NullSpace
        Three translations and three rotations about ``centre_mm``, orthonormalised
        (modified Gram-Schmidt over all ranks), as PETSc requires.
    """
    bs = space.dofmap.index_map_bs
    if bs != 3:
        raise ValueError(f"rigid-body modes need a 3-component blocked space, got bs = {bs}")
    n_owned = space.dofmap.index_map.size_local
    x = space.tabulate_dof_coordinates()[:n_owned] - np.asarray(centre_mm, float)
    make = template.createVecLeft if isinstance(template, PETSc.Mat) else template.duplicate
    vecs = [make() for _ in range(6)]
    if vecs[0].getLocalSize() != 3 * n_owned:
        raise ValueError("the template's layout is not the space's owned dofs")
    arrays = [np.zeros((n_owned, 3)) for _ in range(6)]
    for i in range(3):
        arrays[i][:, i] = 1.0
    arrays[3][:, 0], arrays[3][:, 1] = -x[:, 1], x[:, 0]
    arrays[4][:, 1], arrays[4][:, 2] = -x[:, 2], x[:, 1]
    arrays[5][:, 0], arrays[5][:, 2] = x[:, 2], -x[:, 0]
    for vec, arr in zip(vecs, arrays, strict=True):
        vec.array[:] = arr.ravel()
    for i, vi in enumerate(vecs):
        for vj in vecs[:i]:
            vi.axpy(-vi.dot(vj), vj)
        vi.normalize()
    return PETSc.NullSpace().create(vectors=vecs, comm=comm)


def not_converged_message(what: str, solver: str, its: int, max_it: int, relative: float,
                          rtol: float, dofs: int) -> str:
    """One line: ``what`` did not converge with ``solver``, iterations and residual reached."""
    return (f"{what}: {solver} did not converge: {its} iterations (limit {max_it}) reached a "
            f"relative residual of {relative:.3g}, not {rtol:g}, on {dofs:,} dofs; use "
            'FEM.Solver "mumps" if it fits (FEM.Solver "auto" says), or check the stiffness '
            "contrast and the supports")


NEWTON_MAX_IT = 500
"""GMRES iteration limit of a Newton step preconditioned by AMG (the step fails beyond it
and the load stepping cuts the step)."""
NEWTON_RESTART = 50
"""GMRES restart of a Newton step with AMG (50 basis vectors: 0.8 GB at 2M dofs)."""


def newton_options(solver: str) -> dict:
    """PETSc options of a Newton step's tangent solve with the AMG of ``solver``.

    GMRES (the tangent of an iterate away from equilibrium may be indefinite, where CG
    breaks down), right-preconditioned so that its residual is the true one; the AMG is
    rebuilt on the current tangent whenever :class:`fem.solvers.newton.NewtonSolver`
    finds it stale.
    """
    return {"ksp_type": "gmres", "ksp_pc_side": "right", "ksp_max_it": NEWTON_MAX_IT,
            "ksp_gmres_restart": NEWTON_RESTART, **AMG[solver]}


def tangent_name(solver: str) -> str:
    """The Newton step's solver as ``fem_solver`` records it: ``gmres-hypre``, ``gmres-gamg``."""
    return "gmres-" + solver.split("-", 1)[1]
