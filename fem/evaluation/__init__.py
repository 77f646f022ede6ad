"""Results that need no dolfinx: fields on the Kuhn lattice and the Deformation.

- ``deformation``: Deformation: the displacement field, queried without dolfinx; FemSolverError,
  LinearRangeWarning
- ``lattice``: P1/P2 fields on the Kuhn-split tensor lattice (pure NumPy)
- ``nonlinear``: NonlinearDeformation, the neo-Hookean model's result at one depth
"""
