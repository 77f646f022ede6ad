"""Nearly and fully incompressible neo-Hookean block: mixed u-p, Taylor-Hood P2-P1 (issue 13).

The displacement-only model (:mod:`fem.hyperelastic.model`) locks as ``nu -> 0.5``. Here
the pressure ``p`` (N/mm^2) is a second unknown, P1 beside the P2 displacement, in
the perturbed-Lagrangian energy

``psi(u, p) = mu/2 (I1 - 3) - mu ln J + p ln J - p^2 / (2 lambda)``,

with ``1 / lambda = (1 + nu)(1 - 2 nu) / (E nu)`` (0 at nu = 0.5, where ``p`` is
the Lagrange multiplier of ``J = 1``). Stationarity in ``p`` gives
``p = lambda ln J``, which put back gives the displacement model's
``lambda/2 (ln J)^2``: for ``nu < 0.5`` both models have the same continuum
solution (the same closed forms) and differ only by discretisation. At nu = 0.5 it
is the incompressible neo-Hookean solid ``mu/2 (I1 - 3)``, ``J = 1``.

Residual and tangent are UFL derivatives of ``int psi dx`` on the mixed space (a
symmetric saddle-point tangent, MUMPS LDL^T). Boundary conditions, contact, load
stepping, force control and evaluation are those of
:class:`fem.hyperelastic.model.HyperelasticFEM`.
"""

from __future__ import annotations

import dolfinx.fem
import numpy as np
import ufl
from mpi4py import MPI

from fem import compat
from fem.hyperelastic.model import QUADRATURE_DEGREE, HyperelasticFEM
from fem.linear.model import FEM
from fem.mesh.volume import Volume
from phantoms.errors import SceneError


def mixed_neo_hookean_energy(u, p, youngs_modulus, poisson_ratio):
    """Energy density ``psi(u, p)`` (N/mm^2) of the mixed neo-Hookean solid (module docstring).

    Parameters
    ----------
    u : UFL vector expression
        Displacement, mm.
    p : UFL scalar expression
        Pressure-like multiplier (``lambda ln J`` at stationarity), N/mm^2.
    youngs_modulus : UFL expression
        E, N/mm^2.
    poisson_ratio : UFL expression
        nu in (0, 0.5].
    """
    mu = youngs_modulus / (2.0 * (1.0 + poisson_ratio))
    inv_lambda = (1.0 + poisson_ratio) * (1.0 - 2.0 * poisson_ratio) / (
        youngs_modulus * poisson_ratio)
    F = ufl.Identity(3) + ufl.grad(u)
    ln_j = ufl.ln(ufl.det(F))
    I1 = ufl.tr(F.T * F)
    return mu / 2 * (I1 - 3) - mu * ln_j + p * ln_j - inv_lambda / 2 * p ** 2


class MixedHyperelasticFEM(HyperelasticFEM):
    """:class:`HyperelasticFEM` with Taylor-Hood P2-P1 unknowns, nu in (0, 0.5].

    Parameters
    ----------
    volume : Volume
    contact : str
        ``frictionless`` or ``bonded``.
    bottom : str
        ``clamped`` or ``sliding``.
    edge_radius_mm : float
        Edge radius of the probe face (0: the sharp patch), mm.
    quadrature_degree : int
        Of the energy; 4 (:data:`fem.hyperelastic.model.QUADRATURE_DEGREE`) also with a rounded
        face (the displacement model lowers it there; not measured for the mixed form).

    Notes
    -----
    ``element`` is ``"TH"``; the deformations it returns are ``fem_model ==
    "neo-hookean"`` like the displacement model's.
    """

    factor_solver = "mumps"
    """The Taylor-Hood tangent is a saddle point (indefinite): MUMPS's LDL^T with pivoting."""

    def __init__(self, volume: Volume, *, contact="frictionless", bottom="clamped",
                 edge_radius_mm=0.0, quadrature_degree=QUADRATURE_DEGREE, element="TH"):
        if element != "TH":
            raise SceneError(f'the mixed neo-Hookean model uses Taylor-Hood P2-P1, not {element}; '
                             'remove FEM.Element or set it to "TH"', "FEM.Element")
        if not (np.isfinite(edge_radius_mm) and edge_radius_mm >= 0):
            raise SceneError(f"edge radius must be >= 0 mm, got {edge_radius_mm}",
                             "FEM.EdgeRadius")
        # the attributes HyperelasticFEM.__init__ sets, then the linear model's set-up with
        # element TH (its material check accepts nu = 0.5, rejects nu > 0.5 in one line)
        self.edge_radius_mm = float(edge_radius_mm)
        self.quadrature_degree = int(quadrature_degree)
        self.report = None
        self.predictor = False
        self.failure_log = None
        self.contact_changes = 0
        self.contact_predictor = True
        FEM.__init__(self, volume, element="TH", contact=contact, solver="mumps", bottom=bottom)

    def _build_space(self):
        msh = self.volume.mesh
        self.space = compat.taylor_hood_space(msh)
        self.displacement_space = self.space.sub(0)
        self._u = dolfinx.fem.Function(self.space, name="displacement_pressure")
        u, p = ufl.split(self._u)
        v = ufl.TestFunction(self.space)
        dw = ufl.TrialFunction(self.space)
        psi = mixed_neo_hookean_energy(u, p, self.volume.youngs_modulus,
                                       self.volume.poisson_ratio)
        dx = ufl.dx(metadata={"quadrature_degree": self.quadrature_degree})
        self._residual_ufl = ufl.derivative(psi * dx, self._u, v)
        self._tangent_ufl = ufl.derivative(self._residual_ufl, self._u, dw)
        self._v_r = dolfinx.fem.Function(self.space)
        self._force_form = dolfinx.fem.form(ufl.action(self._residual_ufl, self._v_r))
        imap = self.space.dofmap.index_map
        self.dofs = int(imap.size_global * self.space.dofmap.index_map_bs)

    def mean_log_jacobian(self) -> float:
        """``int ln J dx / int 1 dx`` over the meshed block at the current state.

        The pressure equation tested with ``q = 1`` (in P1) says ``int (ln J - p / lambda) dx
        = 0``: at nu = 0.5 this mean is 0 to the solver's tolerance, although ``J`` varies
        from point to point (the constraint holds weakly).
        """
        u, _ = ufl.split(self._u)
        dx = ufl.dx(metadata={"quadrature_degree": self.quadrature_degree})
        ln_j = ufl.ln(ufl.det(ufl.Identity(3) + ufl.grad(u)))
        one = dolfinx.fem.Constant(self.volume.mesh, 1.0)
        parts = [dolfinx.fem.assemble_scalar(dolfinx.fem.form(f * dx)) for f in (ln_j, one)]
        total, volume = (self.comm.allreduce(v, op=MPI.SUM) for v in parts)
        return float(total / volume)

    def pressure_range(self) -> tuple[float, float]:
        """(min, max) of the current pressure dofs ``p`` (N/mm^2), over all ranks."""
        _, dofs = self.space.sub(1).collapse()
        values = self._u.x.array[np.asarray(dofs)]
        lo = self.comm.allreduce(float(values.min()) if len(values) else np.inf, op=MPI.MIN)
        hi = self.comm.allreduce(float(values.max()) if len(values) else -np.inf, op=MPI.MAX)
        return lo, hi
