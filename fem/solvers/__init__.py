"""Newton through PETSc SNES with load stepping, Anderson mixing, MUMPS error diagnostics.

- ``anderson``: Anderson's mixing of a fixed-point iteration (the contact model's gap updates)
- ``ksp``: the linear solvers' PETSc KSP set up in one place (options under a prefix)
- ``mumps_errors``: MUMPS error codes as messages
- ``newton``: Newton through PETSc SNES, load stepping with step cutting
"""
