"""Tissue objects (sphere, cube, slab) and the phantom they make together.

Overlap rule: where objects overlap, the smallest object (by its volume inside the
grid) containing the point wins; ties go to the object listed later. Points inside
no object take the phantom's background values.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SHAPES = ("Sphere", "Cube", "ThickPlane")


@dataclass(frozen=True)
class GeomObject:
    """One tissue component.

    Attributes
    ----------
    shape : str
        ``Sphere`` (size = radius), ``Cube`` (size = side, centred at position) or
        ``ThickPlane`` (a slab normal to y, top face at ``position[1]``, thickness
        ``size``, unbounded in x and z).
    position_mm : tuple of 3 float
        Centre (sphere, cube) or a point of the top face (slab), mm.
    size_mm : float
        Radius, side or thickness in mm.
    value : float
        Echogenicity weight multiplying the scatterer amplitudes.
    youngs_modulus_kpa : float
        Young's modulus E in kPa.
    poisson_ratio : float
        Poisson ratio nu.
    name : str
        Label for summaries and cell tags.
    """

    shape: str
    position_mm: tuple[float, float, float]
    size_mm: float
    value: float
    youngs_modulus_kpa: float
    poisson_ratio: float
    name: str = ""

    def contains(self, points_mm) -> np.ndarray:
        """(N,) bool: which of the (N, 3) points (mm) lie inside (boundary included)."""
        p = np.asarray(points_mm, float) - np.asarray(self.position_mm)
        if self.shape == "Sphere":
            return np.einsum("ij,ij->i", p, p) <= self.size_mm**2
        if self.shape == "Cube":
            return np.all(np.abs(p) <= self.size_mm / 2, axis=1)
        return (p[:, 1] <= 0) & (p[:, 1] >= -self.size_mm)

    def bounds_mm(self, dimension_mm) -> np.ndarray:
        """(2, 3) lower and upper corners of the object's box clipped to the grid."""
        c = np.asarray(self.position_mm, float)
        hi_grid = np.asarray(dimension_mm, float)
        if self.shape == "ThickPlane":
            lo = np.array([0.0, c[1] - self.size_mm, 0.0])
            hi = np.array([hi_grid[0], c[1], hi_grid[2]])
        else:
            r = self.size_mm if self.shape == "Sphere" else self.size_mm / 2
            lo, hi = c - r, c + r
        return np.array([np.clip(lo, 0, hi_grid), np.clip(hi, 0, hi_grid)])

    def volume_in_grid_mm3(self, dimension_mm) -> float:
        """Volume of the object inside the grid box, mm^3.

        Exact for cubes and slabs; for a sphere crossing the grid boundary it is
        estimated on a 64^3 lattice of its bounding box (only the ordering of
        volumes matters for the overlap rule).
        """
        lo, hi = self.bounds_mm(dimension_mm)
        box = float(np.prod(np.maximum(hi - lo, 0.0)))
        if self.shape != "Sphere" or box == 0.0:
            return box
        full = 4.0 / 3.0 * np.pi * self.size_mm**3
        c, r = np.asarray(self.position_mm, float), self.size_mm
        if np.all(lo <= c - r) and np.all(hi >= c + r):
            return full
        axes = [lo[i] + (np.arange(64) + 0.5) * (hi[i] - lo[i]) / 64 for i in range(3)]
        pts = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        return box * float(self.contains(pts).mean())

    def touches_grid(self, dimension_mm) -> bool:
        """Whether any part of the object lies inside the grid box."""
        lo, hi = self.bounds_mm(dimension_mm)
        return bool(np.all(hi > lo)) and self.volume_in_grid_mm3(dimension_mm) > 0


@dataclass(frozen=True)
class Background:
    """Values of points inside no object: weight, E (kPa) and nu."""

    value: float = 1.0
    youngs_modulus_kpa: float = 50.0
    poisson_ratio: float = 0.49


@dataclass(frozen=True)
class Phantom:
    """A block of tissue made of simple objects, queried point-wise.

    Attributes
    ----------
    objects : tuple of GeomObject
        In scene order.
    dimension_mm : tuple of 3 float
        Grid size (the block spans ``[0, dimension_mm]``), mm.
    background : Background
        Values outside every object.
    """

    objects: tuple[GeomObject, ...]
    dimension_mm: tuple[float, float, float]
    background: Background = Background()

    @property
    def priority_order(self) -> list[int]:
        """Object indices from lowest to highest priority (the last one wins)."""
        vols = [o.volume_in_grid_mm3(self.dimension_mm) for o in self.objects]
        return sorted(range(len(self.objects)), key=lambda i: (-vols[i], i))

    def component(self, points_mm) -> np.ndarray:
        """(N,) int: index into ``objects`` of the winning object, -1 for background.

        Parameters
        ----------
        points_mm : (N, 3) array_like
            World coordinates, mm.
        """
        pts = np.asarray(points_mm, float).reshape(-1, 3)
        out = np.full(len(pts), -1, dtype=np.int64)
        for i in self.priority_order:
            out[self.objects[i].contains(pts)] = i
        return out

    def _lookup(self, points_mm, attr: str) -> np.ndarray:
        table = np.array(
            [getattr(o, attr) for o in self.objects] + [getattr(self.background, attr)]
        )
        return table[self.component(points_mm)]  # index -1 picks the background

    def weight(self, points_mm) -> np.ndarray:
        """(N,) echogenicity weight at (N, 3) points in mm."""
        return self._lookup(points_mm, "value")

    def youngs_modulus_kpa(self, points_mm) -> np.ndarray:
        """(N,) Young's modulus in kPa at (N, 3) points in mm."""
        return self._lookup(points_mm, "youngs_modulus_kpa")

    def poisson_ratio(self, points_mm) -> np.ndarray:
        """(N,) Poisson ratio at (N, 3) points in mm."""
        return self._lookup(points_mm, "poisson_ratio")

    @property
    def is_homogeneous(self) -> bool:
        """True when every component has the same E and nu (one material)."""
        mats = {(o.youngs_modulus_kpa, o.poisson_ratio) for o in self.objects}
        covered = any(
            o.volume_in_grid_mm3(self.dimension_mm) >= np.prod(self.dimension_mm) * (1 - 1e-12)
            for o in self.objects
        )
        if not covered:
            mats.add((self.background.youngs_modulus_kpa, self.background.poisson_ratio))
        return len(mats) == 1
