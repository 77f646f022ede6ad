"""The result of the deformation model: a displacement field you can query fast.

No dolfinx here: a :class:`Deformation` holds the unit-depth solution as nodal
values on the tensor lattice (identical on every MPI rank) and scales it.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from fem.evaluation.gradient import GradientFromDisplacement
from fem.evaluation.lattice import (
    TensorField,
    jacobian_coefficients,
    min_jacobian,
    sample_centroids_mm,
)
from phantoms.errors import SceneError, SceneWarning
from phantoms.stack import user_stacklevel

MIN_JACOBIAN = 0.2
RIM_LAYER_MM = 0.25
"""Cells closer than this to the footprint's rim are left out of the linear-range guard:
at the rim the strain is singular, so their det(I + grad u) falls without bound as the
mesh is refined (0.19 at 2.5 mm on the thesis scene with h_min 0.0625 mm, 0.51 with
0.25 mm), while outside the layer it is mesh independent (0.41-0.51) and still flags
the real inversions (-0.7 to -1.1 at 4.5 mm on every mesh)."""
"""Below this ``min det(I + grad u)`` the linear model is out of range (a warning)."""


class FemSolverError(SceneError):
    """The linear system could not be solved (singular, ill-conditioned, not converged)."""


class LinearRangeWarning(SceneWarning):
    """The deformation is too large for linear elasticity (crushed or inverted elements)."""


@dataclass(eq=False)
class UnitSolution:
    """The displacement for 1 mm of indentation, shared by every scaled Deformation.

    Attributes
    ----------
    field : TensorField
        Displacement (mm per mm of depth) on the meshed part of the block.
    symmetry_planes : dict of int to float
        World axis -> plane coordinate (mm) about which the field is mirrored.
    stiffness_n_per_mm : float
        Push force per mm of depth, N/mm (whole block).
    dofs : int
    element : str
    timings : dict of str to float
    writer : callable or None
        ``writer(path, scale)`` writes XDMF (collective under MPI).
    guard_samples : (S,) ndarray of bool or None
        Which gradient samples the linear-range guard looks at (None: all), see
        :data:`RIM_LAYER_MM`.
    point_map : fem.mesh.turn.TurnMap or None
        World <-> lattice map of a turned probe's mesh (None: the lattice is the world).
    solver : str
        The linear solver (``mumps``, ``cg-gamg``, ``cg-hypre``; the neo-Hookean tangent's
        ``cholmod``, ``mumps``, ``gmres-gamg``, ``gmres-hypre``).
    krylov_iterations : int
        Krylov iterations of the solve (0 for a direct one).
    """

    field: TensorField
    symmetry_planes: dict
    stiffness_n_per_mm: float
    dofs: int
    element: str
    timings: dict
    writer: object = None
    guard_samples: np.ndarray | None = field(default=None, repr=False)
    point_map: object = field(default=None, repr=False)
    solver: str = "mumps"
    krylov_iterations: int = 0
    _jacobian: np.ndarray | None = field(default=None, repr=False)

    def jacobian_coefficients(self) -> np.ndarray:
        """(S', 3) coefficients of ``det(I + d grad u1)`` at the guarded samples (cached)."""
        if self._jacobian is None:
            start = time.perf_counter()
            gradients = self.field.gradient_samples()
            if self.point_map is not None:  # lattice gradients -> world: G dX/dx
                centroids = sample_centroids_mm(self.field)
                gradients = gradients @ self.point_map.inverse_jacobian(centroids)
            coefficients = jacobian_coefficients(gradients)
            if self.guard_samples is not None:
                coefficients = coefficients[self.guard_samples]
            self._jacobian = coefficients
            self.timings["jacobian_s"] = time.perf_counter() - start
        return self._jacobian

    def worst_cell_mm(self, depth_mm: float) -> np.ndarray:
        """(3,) centroid (mm) of the cell with the smallest ``det(I + grad u)`` at a depth."""
        c = self.jacobian_coefficients()
        f = float(depth_mm)
        k = int(np.argmin(1.0 + f * (c[:, 0] + f * (c[:, 1] + f * c[:, 2]))))
        centroids = sample_centroids_mm(self.field)
        if self.guard_samples is not None:
            centroids = centroids[self.guard_samples]
        if self.point_map is not None:
            return self.point_map.to_world(centroids[k : k + 1])[0]
        return centroids[k]

    def mirrored(self, points_mm):
        """Points folded into the meshed part, and the sign flips of each component.

        Returns
        -------
        folded : (N, 3) ndarray, mm
        signs : (N, 3) ndarray of +-1
        """
        p = np.array(points_mm, dtype=float).reshape(-1, 3)
        if self.point_map is not None:
            p = self.point_map.to_reference(p)
        signs = np.ones_like(p)
        for axis, plane in self.symmetry_planes.items():
            offset = p[:, axis] - plane
            np.copysign(1.0, offset, out=signs[:, axis])  # -1 below the plane
            p[:, axis] = plane + np.abs(offset)
        return p, signs


@dataclass(frozen=True, eq=False)
class Deformation(GradientFromDisplacement):
    """Displacement of the block for one probe indentation (linear elasticity).

    Build it with :func:`fem.solve` or :meth:`fem.FEM.solve`; derive other depths with
    :meth:`scaled` (no re-solve). Warns :class:`LinearRangeWarning` when
    ``min_jacobian < 0.2``.

    Attributes
    ----------
    depth_mm : float
        Indentation of the probe along its depth direction (world -y), mm.
    min_jacobian : float
        ``J_min``: min ``det(I + grad u)`` outside the rim layer.
    fem_model : str
        ``"linear"`` (``"neo-hookean"`` for :class:`fem.evaluation.nonlinear.NonlinearDeformation`).
    """

    unit: UnitSolution = field(repr=False)
    depth_mm: float
    min_jacobian: float = field(init=False)
    fem_model = "linear"  # a class attribute: the subclasses' field of the same name

    def __post_init__(self):
        coefficients = self.unit.jacobian_coefficients()
        jac = min_jacobian(coefficients, self.depth_mm)
        object.__setattr__(self, "min_jacobian", jac)
        if jac < MIN_JACOBIAN:
            where = self.unit.worst_cell_mm(self.depth_mm)
            warnings.warn(
                f"min det(I + grad u) = {jac:.3g} < {MIN_JACOBIAN} at {self.depth_mm:.3g} mm "
                f"depth, near {np.round(where, 2).tolist()} mm: elements are crushed or "
                "inverted and the linear model is out of range there; use a smaller "
                "Indentation or Force",
                LinearRangeWarning,
                stacklevel=user_stacklevel(),
            )

    @property
    def reaction_force_n(self) -> float:
        """Force the probe needs for this depth, N (along its depth direction)."""
        return self.unit.stiffness_n_per_mm * self.depth_mm

    @property
    def max_abs_displacement_mm(self) -> np.ndarray:
        """(3,) largest |u_x|, |u_y|, |u_z| over the mesh nodes, mm."""
        values = self.unit.field.values.reshape(-1, 3)
        return np.abs(values).max(axis=0) * abs(self.depth_mm)

    @property
    def dofs(self) -> int:
        """Global number of unknowns of the solve."""
        return self.unit.dofs

    @property
    def element(self) -> str:
        """``P1``, ``P2`` or ``TH``."""
        return self.unit.element

    @property
    def fem_solver(self) -> str:
        """The linear solver of the solve (:attr:`UnitSolution.solver`)."""
        return self.unit.solver

    @property
    def krylov_iterations(self) -> int:
        """Krylov iterations of the solve (0 for a direct one)."""
        return self.unit.krylov_iterations

    @property
    def timings(self) -> dict:
        """Seconds spent in each step (``mesh_s``, ``assemble_s``, ``factor_s``, ...)."""
        return dict(self.unit.timings)

    def displacement_at(self, points_mm) -> np.ndarray:
        """Displacement at reference-configuration points.

        Parameters
        ----------
        points_mm : (N, 3) array_like
            World coordinates in mm (undeformed block).

        Returns
        -------
        (N, 3) ndarray of float
            Displacement in mm; NaN for points outside the block. The same on every
            MPI rank.
        """
        folded, signs = self.unit.mirrored(points_mm)
        u = self.unit.field.evaluate(folded)
        u *= signs
        u *= self.depth_mm
        return u

    def scaled(self, factor: float) -> Deformation:
        """The deformation at ``factor`` times this depth (linear model, no re-solve)."""
        return Deformation(self.unit, self.depth_mm * float(factor))

    def write_xdmf(self, path) -> None:
        """Write displacement (interpolated to P1, mm) and material tags for ParaView.

        Collective under MPI. Only the meshed part of the block is written (a
        quarter or a half when the symmetric model was solved).
        """
        if self.unit.writer is None:
            raise RuntimeError("this Deformation has no mesh to write")
        self.unit.writer(path, self.depth_mm)


@dataclass(frozen=True, eq=False)
class ContactDeformation(Deformation):
    """A :class:`fem.Deformation` of the contact model at one depth (it does not scale).

    Attributes
    ----------
    contact_model : str
        ``"contact"`` (unilateral, frictionless) or ``"prescribed"`` (the face's plane
        imposed on the footprint, both ways).
    contact_width_mm : float
        Lateral extent of the touching patch (top nodes with pressure > 0), mm.
    contact_area_mm2 : float
        Area of the touching part of the top surface (reference configuration), mm^2.
    max_penetration_mm : float
        Largest distance of a top-surface node inside the probe face, mm (0: none).
    pressure_force_n : float
        Integral of the contact pressure along the face axis (the nodal forces), N.
    support_force_n : float
        Reaction of the supports (bottom) along the face axis, N (equals the former
        at equilibrium).
    rounds : int
        Active-set rounds (over all gap updates).
    solves : int
        Back substitutions (a few per round: the nodal springs' multiplier updates).
    factorisations : int
        Numeric MUMPS factorisations of this depth's solve (one per round; for
        ``gap="exact"`` also one per update of the face's normals).
    gap : str
        ``linearised`` or ``exact`` (:class:`ContactFEM`).
    pressure_samples : (M, 4) ndarray
        Top nodes in contact: reference x, y, z (mm) and nodal pressure (N/mm^2).
    """

    fem_model: str = "linear"
    contact_model: str = "contact"
    contact_width_mm: float = 0.0
    contact_area_mm2: float = 0.0
    max_penetration_mm: float = 0.0
    pressure_force_n: float = 0.0
    support_force_n: float = 0.0
    rounds: int = 0
    solves: int = 0
    factorisations: int = 0
    load_steps: int = 1
    gap: str = "exact"
    pressure_samples: np.ndarray | None = None

    def scaled(self, factor: float) -> Deformation:
        """Only ``factor == 1``: a contact solution does not scale with depth."""
        if float(factor) == 1.0:
            return self
        raise ValueError("a contact deformation does not scale with the depth: solve each "
                         "depth (fem.linear.contact.ContactFEM.solve)")


@runtime_checkable
class DeformationResult(Protocol):
    """What every result of :func:`fem.solve` offers, whichever model solved it.

    Implemented by :class:`Deformation` (linear), :class:`ContactDeformation`,
    :class:`fem.evaluation.nonlinear.NonlinearDeformation`, and the real-time results
    :class:`fem.realtime.patch.PatchDeformation` (condensed linear response) and
    :class:`fem.reduced.response.ReducedDeformation` (reduced neo-Hookean response; their
    ``min_jacobian`` is NaN, not computed); the frame writers (:mod:`sonofem.io.frame`) read
    nothing else. ``gradient_at`` is :func:`fem.evaluation.gradient.central_gradient` of
    ``displacement_at`` for every one of them.
    """

    depth_mm: float
    min_jacobian: float
    fem_model: str

    @property
    def reaction_force_n(self) -> float: ...  # noqa: D102

    @property
    def max_abs_displacement_mm(self) -> np.ndarray: ...  # noqa: D102

    def displacement_at(self, points_mm) -> np.ndarray: ...  # noqa: D102

    def gradient_at(self, points_mm, step_mm: float = ...) -> np.ndarray: ...  # noqa: D102

    def scaled(self, factor: float) -> Deformation: ...  # noqa: D102
