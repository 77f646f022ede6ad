"""Tissue objects (sphere, cube, slab, labelled volume) and the phantom they make together.

Overlap rule: where objects overlap, the smallest object (by its volume inside the
grid) containing the point wins; ties go to the object listed later. Points inside
no object take the phantom's background values. A labelled volume contains the
points whose label is not 0, and its size is the volume of its non-zero voxels
inside the grid: a Sphere tumour inside a labelled breast wins there, and where
the label is 0 the other objects and the background apply.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from phantoms.volume.voxels import LabelVolume, ScusDicomWeighting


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
    """A block of tissue made of simple objects and labelled volumes, queried point-wise.

    Attributes
    ----------
    objects : tuple of GeomObject or phantoms.volume.voxels.LabelVolume
        In scene order. A labelled volume contains the points whose label is not 0;
        its size for the overlap rule is the volume of its non-zero voxels in the grid.
    dimension_mm : tuple of 3 float
        Grid size (the block spans ``[0, dimension_mm]``), mm.
    background : Background
        Values outside every object.
    intensity : phantoms.volume.voxels.ScusDicomWeighting or None
        SCUS's ``Dicom`` weighting: when set, it alone gives the echogenicity
        weight (0 outside its box) and the objects give only the materials.
    """

    objects: tuple
    dimension_mm: tuple[float, float, float]
    background: Background = Background()
    intensity: ScusDicomWeighting | None = None

    @property
    def volumes(self) -> list[LabelVolume]:
        """The labelled-volume objects, in scene order."""
        return [o for o in self.objects if o.shape == "Volume"]

    @property
    def priority_order(self) -> list[int]:
        """Object indices from lowest to highest priority (the last one wins)."""
        vols = [o.volume_in_grid_mm3(self.dimension_mm) for o in self.objects]
        return sorted(range(len(self.objects)), key=lambda i: (-vols[i], i))

    def _resolve(self, pts):
        out = np.full(len(pts), -1, dtype=np.int64)
        labels = {}
        for i in self.priority_order:
            obj = self.objects[i]
            if obj.shape == "Volume":
                labels[i] = obj.label_at(pts)
                out[labels[i] != 0] = i
            else:
                out[obj.contains(pts)] = i
        return out, labels

    def component(self, points_mm) -> np.ndarray:
        """(N,) int: index into ``objects`` of the winning object, -1 for background.

        Parameters
        ----------
        points_mm : (N, 3) array_like
            World coordinates, mm.
        """
        return self._resolve(np.asarray(points_mm, float).reshape(-1, 3))[0]

    def _lookup(self, points_mm, attr: str) -> np.ndarray:
        pts = np.asarray(points_mm, float).reshape(-1, 3)
        comp, labels = self._resolve(pts)
        table = np.array(
            [0.0 if o.shape == "Volume" else getattr(o, attr) for o in self.objects]
            + [getattr(self.background, attr)]
        )
        out = table[comp]  # index -1 picks the background
        for i, lab in labels.items():
            mask = comp == i
            if mask.all():
                out = self.objects[i].lookup(attr, lab, pts)
            elif mask.any():
                out[mask] = self.objects[i].lookup(attr, lab[mask], pts[mask])
        return out

    def weight(self, points_mm) -> np.ndarray:
        """(N,) echogenicity weight at (N, 3) points in mm."""
        if self.intensity is not None:
            return self.intensity.weight(points_mm)
        return self._lookup(points_mm, "value")

    def youngs_modulus_kpa(self, points_mm) -> np.ndarray:
        """(N,) Young's modulus in kPa at (N, 3) points in mm."""
        return self._lookup(points_mm, "youngs_modulus_kpa")

    def poisson_ratio(self, points_mm) -> np.ndarray:
        """(N,) Poisson ratio at (N, 3) points in mm."""
        return self._lookup(points_mm, "poisson_ratio")

    def materials(self) -> list[tuple[str, float, float]]:
        """Every ``(name, E kPa, nu)`` the phantom uses: objects, labels, background."""
        out = []
        for i, o in enumerate(self.objects):
            if o.shape == "Volume":
                out += [(f"{o.name}.Labels.{m.label} ({m.name})", m.youngs_modulus_kpa,
                         m.poisson_ratio) for m in o.materials]
            else:
                out.append((o.name or f"GeomObj[{i}]", o.youngs_modulus_kpa, o.poisson_ratio))
        out.append(("Background", self.background.youngs_modulus_kpa,
                    self.background.poisson_ratio))
        return out

    def cell_materials(self, vertices_mm, rule: str | None = None):
        """Per-cell E (kPa) and nu of tetrahedra, by the rule stated in :data:`CELL_RULE`.

        Parameters
        ----------
        vertices_mm : (C, 4, 3) array_like
            Vertex coordinates of each tetrahedron, mm.
        rule : str, optional
            With a labelled volume: ``majority`` (default, :data:`CELL_RULE_NAME`),
            ``voigt`` (fraction-weighted mean E and nu) or ``geometric`` (mean log E).

        Returns
        -------
        youngs_modulus_kpa, poisson_ratio : (C,) ndarray
            Without labelled volumes: the values at the cell's midpoint (the mesh's
            rule for primitives, bit-identical). With one: the material covering
            most of the cell's :data:`CELL_SUBSAMPLES` sub-samples.
        """
        rule = rule or CELL_RULE_NAME
        v = np.asarray(vertices_mm, float)
        if not self.volumes:
            mid = v.mean(axis=1)
            return self.youngs_modulus_kpa(mid), self.poisson_ratio(mid)
        lam = _subsample_barycentric()
        out_e = np.empty(len(v))
        out_nu = np.empty(len(v))
        chunk = max(1, 2_000_000 // len(lam))
        for s in range(0, len(v), chunk):
            pts = np.einsum("sk,ckd->csd", lam, v[s:s + chunk]).reshape(-1, 3)
            e = self.youngs_modulus_kpa(pts).reshape(-1, len(lam))
            nu = self.poisson_ratio(pts).reshape(-1, len(lam))
            out_e[s:s + chunk], out_nu[s:s + chunk] = _CELL_RULES[rule](e, nu)
        return out_e, out_nu


def _majority(e, nu):
    """Per row, the (E, nu) pair that occurs most often (ties: the lowest E; rare with 21)."""
    key = e.ravel() + 1j * nu.ravel()  # exact pair, sorted by E then nu (1-D: fast)
    uniq, ids = np.unique(key, return_inverse=True)
    rows = np.repeat(np.arange(len(e)), e.shape[1])
    counts = np.bincount(rows * len(uniq) + np.asarray(ids).ravel(),
                         minlength=len(e) * len(uniq))
    best = uniq[counts.reshape(len(e), len(uniq)).argmax(axis=1)]
    return best.real.copy(), best.imag.copy()


_CELL_RULES = {
    "majority": _majority,
    "voigt": lambda e, nu: (e.mean(axis=1), nu.mean(axis=1)),
    "geometric": lambda e, nu: (np.exp(np.log(e).mean(axis=1)), nu.mean(axis=1)),
}
CELL_RULE_NAME = "majority"

CELL_SUBSAMPLES = 21
"""Sub-samples per tetrahedron for label materials (centroid + level-3 barycentric lattice)."""

CELL_RULE = (
    "with a labelled volume, each FEM cell takes the material (E, nu) found at most of its "
    "21 sub-samples (its centroid and the barycentric points (n + 1/4) / 4, n_i >= 0, "
    "sum n = 3: the centroids of the upright sub-tetrahedra of its 4-fold subdivision), "
    "i.e. the label covering the largest fraction of the cell; the label-volume analogue of "
    "the midpoint rule primitives use"
)


def _subsample_barycentric(level: int = 3) -> np.ndarray:
    """(S, 4) barycentric coordinates ``(n + 1/4) / (level + 1)`` with ``sum n = level``."""
    rows = [(a, b, c, level - a - b - c) for a in range(level + 1) for b in range(level + 1 - a)
            for c in range(level + 1 - a - b)]
    lam = (np.array(rows, float) + 0.25) / (level + 1)
    return np.vstack([np.full((1, 4), 0.25), lam])  # the centroid first: 21, no 2-way ties
