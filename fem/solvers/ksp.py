"""The linear solvers' PETSc KSP, set up in one place.

PETSc reads a solver's options from its global options database when the KSP is
configured (``setFromOptions``) and, for a factorisation, again in ``setUp``.
:func:`make_ksp` writes them under the solver's own prefix and configures the KSP;
:func:`clear_options` removes them once the factor has read them, so that no other solver
sees them. Used by the linear model (:class:`fem.linear.model.FEM`), the contact model's
active-set solver (:mod:`fem.linear.contact_pdas`) and the condensed probe response
(:mod:`fem.realtime.precompute`); Newton's SNES sets its own (:mod:`fem.solvers.newton`).
"""

from __future__ import annotations

from petsc4py import PETSc

MUMPS_CHOLESKY = {"ksp_type": "preonly", "pc_type": "cholesky",
                  "pc_factor_mat_solver_type": "mumps", "mat_mumps_icntl_14": 80}
"""A direct solve: MUMPS's Cholesky (LDL^T) factorisation, 80 % extra workspace (ICNTL(14))."""


def make_ksp(comm, A, prefix: str, options: dict):
    """A KSP on the matrix ``A`` configured from ``options`` (written under ``prefix``).

    Parameters
    ----------
    comm : MPI communicator
    A : PETSc.Mat
        The operator (and preconditioner matrix).
    prefix : str
        The solver's options prefix (unique per solver).
    options : dict
        PETSc option names without the prefix -> values.

    Returns
    -------
    (PETSc.KSP, list of str)
        The KSP, not yet set up, and the option keys to pass to :func:`clear_options`
        after ``ksp.setUp()``.
    """
    database = PETSc.Options()
    for key, value in options.items():
        database[prefix + key] = value
    ksp = PETSc.KSP().create(comm)
    ksp.setOptionsPrefix(prefix)
    ksp.setOperators(A)
    ksp.setFromOptions()
    return ksp, [prefix + key for key in options]


def clear_options(keys) -> None:
    """Remove the option ``keys`` (from :func:`make_ksp`) from PETSc's global database."""
    database = PETSc.Options()
    for key in keys:
        database.delValue(key)
