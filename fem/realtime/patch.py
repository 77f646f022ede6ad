"""A footprint's response at one depth: :class:`UnitPatch` (1 mm) and :class:`PatchDeformation`.

:class:`fem.realtime.response.ProbeResponse` solves the small patch system of a footprint
once (:meth:`~fem.realtime.response.ProbeResponse.unit_patch`) and returns it as a
:class:`UnitPatch`; :class:`PatchDeformation` scales it to a depth and has the
:class:`fem.Deformation` interface the pipeline uses (``displacement_at``,
``max_abs_displacement_mm``, ``reaction_force_n``, ``depth_mm``, ``scaled``).
:class:`SlabField` is the lateral slab of the response's lattice that a unit patch holds.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fem.evaluation.gradient import GradientFromDisplacement
from fem.evaluation.lattice import TensorField


@dataclass(frozen=True, eq=False)
class UnitPatch:
    """The response to one footprint pushed 1 mm (before scaling to a depth).

    Attributes
    ----------
    centre_mm : (3,) tuple of float
        Footprint centre, world mm (y = top face).
    forces_n : (s,) ndarray
        Nodal forces on the patch's top dofs for 1 mm, N (the Lagrange multipliers).
    patch : slice or ndarray of int
        The patch's columns among the response's top dofs.
    field : TensorField or fem.realtime.points.BoxField
        Displacement per mm of depth (mm/mm) on the lateral slab of the region, or
        (with a point table) superposed on demand on the boxes of queried points.
    stiffness_n_per_mm : float
        Push force per mm of depth, N/mm.
    max_abs_unit_mm : (3,) ndarray
        Largest |u_x|, |u_y|, |u_z| per mm of depth on the slab's lattice nodes (or at
        the point table's points of the slab).
    element : str
    dofs : int
    symmetry_planes : dict of int to float
        World axis -> plane (mm) of the cut model; the field is mirrored about it.
    timings : dict of str to float
        ``patch_solve_s`` (Cholesky of ``G_SS``), ``superpose_s`` (``Z[:, S] f``, or
        ``H[rows, S] f`` at a point table's points).
    points : fem.realtime.points.PointValues or None
        The displacement at the point table's points of the zone's lateral range, when
        built with one (then ``field`` superposes only the boxes of other points).
    point_map : fem.mesh.turn.TurnMap or None
        For a turned probe: world points are mapped onto the aligned lattice the
        field lives on (its values are world displacement components).
    """

    centre_mm: tuple
    forces_n: np.ndarray
    patch: object
    field: TensorField
    stiffness_n_per_mm: float
    max_abs_unit_mm: np.ndarray
    element: str
    dofs: int
    symmetry_planes: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    points: object = None
    point_map: object = None


@dataclass(frozen=True, eq=False)
class PatchDeformation(GradientFromDisplacement):
    """The block's displacement for one footprint at one depth (condensed model).

    Attributes
    ----------
    unit : UnitPatch
    depth_mm : float
        Indentation along world -y, mm.
    """

    unit: UnitPatch
    depth_mm: float
    fem_model = "linear"  # class attributes: the result protocol's (fem.DeformationResult)
    min_jacobian = float("nan")  # not computed by the condensed response

    @property
    def reaction_force_n(self) -> float:
        """Force the probe needs for this depth, N."""
        return self.unit.stiffness_n_per_mm * self.depth_mm

    @property
    def max_abs_displacement_mm(self) -> np.ndarray:
        """(3,) bound on |u_x|, |u_y|, |u_z| where the zone can reach, mm.

        The maximum on the zone's lateral slab (lattice nodes, or the point table's
        points) plus 10 %.
        """
        return 1.1 * self.unit.max_abs_unit_mm * abs(self.depth_mm)

    @property
    def element(self) -> str:
        """``P1`` or ``P2``."""
        return self.unit.element

    @property
    def dofs(self) -> int:
        """Unknowns of the underlying full model."""
        return self.unit.dofs

    @property
    def timings(self) -> dict:
        """Seconds of the patch solve and the superposition."""
        return dict(self.unit.timings)

    def displacement_at(self, points_mm) -> np.ndarray:
        """Displacement at reference points.

        Parameters
        ----------
        points_mm : (N, 3) array_like
            World coordinates in mm.

        Returns
        -------
        (N, 3) ndarray of float
            Displacement in mm; NaN outside the block.

        Raises
        ------
        ValueError
            For a point inside the block but outside the precomputed region (the
            field there is unknown, never guessed).
        """
        p = np.asarray(points_mm, float).reshape(-1, 3)
        if self.unit.points is None:
            u = self._lattice_values(p)
        else:  # the point table's points, then the lattice for the others
            found, u = self.unit.points.lookup(p)
            if not found.all():
                u[~found] = self._lattice_values(p[~found])
        u *= self.depth_mm
        return u

    def _lattice_values(self, p):
        """(N, 3) unit-depth field at world points ``p`` from the lattice (mirrored)."""
        folded, signs = p.copy(), None
        if self.unit.point_map is not None:  # a turned probe: onto the aligned lattice
            folded = self.unit.point_map.to_reference(p)
        for axis, plane in self.unit.symmetry_planes.items():  # mirror into the cut model
            below = folded[:, axis] < plane
            folded[below, axis] = 2.0 * plane - folded[below, axis]
            signs = np.ones_like(p) if signs is None else signs
            signs[below, axis] = -1.0
        u = self.unit.field.evaluate(folded)
        if signs is not None:
            u *= signs
        missing = np.isnan(u[:, 0])
        if missing.any():
            lo = np.array([a[0] for a in self.unit.field.axes_mm]) - 1e-9
            hi = np.array([a[-1] for a in self.unit.field.axes_mm]) + 1e-9
            bad = missing & (p >= 0).all(1) & (p <= self.block_mm).all(1)
            if bad.any():
                raise ValueError(
                    f"{int(bad.sum())} points, e.g. {p[bad][0].tolist()} mm, lie in the block "
                    f"but outside the precomputed region {lo.tolist()}-{hi.tolist()} mm"
                    f"{'' if self.unit.point_map is None else ' (aligned path mesh)'} at "
                    f"{self.depth_mm:g} mm depth; precompute the ProbeResponse with a larger "
                    "max_depth_mm"
                )
        return u

    @property
    def block_mm(self) -> np.ndarray:
        """(3,) upper corner of the block, mm (the lower one is the origin)."""
        return self.unit.field.block_mm

    def scaled(self, factor: float) -> PatchDeformation:
        """The same footprint at ``factor`` times this depth (no new solve)."""
        return PatchDeformation(self.unit, self.depth_mm * float(factor))


class SlabField(TensorField):
    """A TensorField on part of the block that remembers the whole block's size."""

    def __init__(self, axes_mm, degree, values, block_mm, reflect=None):
        super().__init__(axes_mm, degree, values, reflect=reflect)
        self.block_mm = np.asarray(block_mm, float)
