"""Linear and Newton solvers: direct and iterative, memory model, load stepping, Anderson.

- ``anderson``: Anderson's mixing of a fixed-point iteration (the contact model's gap updates)
- ``iterative``: CG/GMRES + algebraic multigrid (hypre, GAMG) with the rigid-body modes
- ``ksp``: the linear solvers' PETSc KSP set up in one place (options under a prefix)
- ``limits``: the largest system a direct factorisation takes
- ``memory``: predicted solver memory, ``FEM.Solver "auto"``'s choice
- ``mumps_errors``: MUMPS error codes as messages
- ``newton``: Newton through PETSc SNES, load stepping with step cutting
"""
