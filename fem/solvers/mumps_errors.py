"""MUMPS's error codes (INFOG(1)) as messages that say what went wrong.

Codes from the MUMPS 5 user's guide, section "Error diagnostics". A failed
factorisation shows up in PETSc as ``KSP reason -11`` (the preconditioner failed)
whatever the cause; only INFOG(1) tells an out-of-memory from a singular matrix.
"""

from __future__ import annotations

OUT_OF_MEMORY = {
    -5: "real workspace allocation failed during the analysis",
    -7: "integer workspace allocation failed during the analysis",
    -8: "the integer work array is too small for the factorisation",
    -9: "the real work array is too small for the factorisation",
    -11: "the real work array is too small for the solution",
    -13: "a workspace allocation (ALLOCATE) failed during the factorisation or solve",
    -14: "the integer work array is too small for the solution",
    -17: "the internal send buffer is too small",
    -19: "the working-memory limit ICNTL(23) is too small for the factorisation",
    -20: "the internal reception buffer is too small",
}
"""INFOG(1) codes that mean the factorisation needs more memory than it got."""

MEMORY_LIMIT = {-19}
"""Out-of-memory codes that a larger ICNTL(14) workspace does not cure (the user's limit)."""

SINGULAR = {
    -6: "the matrix is structurally singular",
    -10: "the matrix is numerically singular",
}


def infog(ksp) -> tuple[int, int] | None:
    """(INFOG(1), INFOG(2)) of the MUMPS factor behind ``ksp``, or None when unavailable."""
    try:
        factor = ksp.getPC().getFactorMatrix()
        return int(factor.getMumpsInfog(1)), int(factor.getMumpsInfog(2))
    except Exception:  # no MUMPS factor (another solver) or an older petsc4py
        return None


LINEAR_HINT = ("use a coarser mesh (FEM.Preset \"fast\" or \"balanced\", or FEM.Resolution "
               "> 1), FEM.Solver \"cg-gamg\" (far less memory), or a machine with more memory")
"""What to do about an out-of-memory factorisation of the linear model."""


def out_of_memory_message(code: int, detail: int, dofs: int, element: str,
                          hint: str = LINEAR_HINT) -> str | None:
    """The user's message for an out-of-memory INFOG(1) ``code``, else None."""
    if code not in OUT_OF_MEMORY:
        return None
    size = f"{-detail} million" if detail < 0 else f"{detail:,}"
    return (f"MUMPS ran out of memory factorising the {dofs:,}-dof {element} system "
            f"(INFOG(1) = {code}: {OUT_OF_MEMORY[code]}; INFOG(2) = {size}); this is not a "
            f"problem of the materials: {hint}")
