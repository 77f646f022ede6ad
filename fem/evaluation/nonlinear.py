"""The neo-Hookean model's result at one converged depth (dolfinx-free).

:class:`NonlinearDeformation` is what :class:`fem.hyperelastic.model.HyperelasticFEM`
returns: a :class:`fem.evaluation.deformation.Deformation` that does not scale with the
depth, with the load path's counts. No dolfinx here.
"""

from __future__ import annotations

from dataclasses import dataclass

from fem.evaluation.deformation import Deformation
from fem.evaluation.lattice import min_jacobian


@dataclass(frozen=True, eq=False)
class NonlinearDeformation(Deformation):
    """A :class:`fem.Deformation` of the neo-Hookean model at one converged depth.

    ``displacement_at``, ``reaction_force_n`` and ``max_abs_displacement_mm`` are
    those of the nonlinear solution (the unit field holds ``u / depth``);
    ``min_jacobian`` is ``min det F`` outside the rim layer. It does not scale.

    Attributes
    ----------
    fem_model : str
        ``"neo-hookean"``.
    newton_iterations : int
        Newton iterations of the load path up to this depth.
    load_steps : int
        Accepted load steps up to this depth.
    edge_radius_mm : float
        Edge radius of the probe face, mm.
    """

    fem_model: str = "neo-hookean"
    newton_iterations: int = 0
    load_steps: int = 0
    edge_radius_mm: float = 0.0

    def __post_init__(self):
        jac = min_jacobian(self.unit.jacobian_coefficients(), self.depth_mm)
        object.__setattr__(self, "min_jacobian", jac)

    def scaled(self, factor: float) -> Deformation:
        """Only ``factor == 1``: a nonlinear solution does not scale with depth."""
        if float(factor) == 1.0:
            return self
        raise ValueError("a neo-Hookean deformation does not scale with the depth: solve the "
                         "load path at every depth "
                         "(fem.hyperelastic.model.HyperelasticFEM.solve_path)")
