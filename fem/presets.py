"""Accuracy/cost presets of the deformation model.

Each preset fixes the element and the graded mesh: element size ``h_min_mm``
under the probe footprint, growing by ``growth`` per element up to ``h_max_mm``.
The measured cost and error of each are in ``docs/bench-fem.md``
(``benchmarks/bench_fem.py``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from phantoms.errors import SceneError
from phantoms.scene import CONTACTS, ELEMENTS, SOLVERS, FemSettings


@dataclass(frozen=True)
class MeshSizes:
    """Element sizes of the graded tensor mesh.

    Attributes
    ----------
    h_min_mm : float
        Element size at the probe footprint (and the finest anywhere), mm.
    h_max_mm : float
        Largest element size, mm.
    growth : float
        Size ratio between neighbouring elements away from the footprint (> 1).
    depth_growth : float or None
        Growth along the depth (y) axis, default ``growth``.
    """

    h_min_mm: float
    h_max_mm: float
    growth: float
    depth_growth: float | None = None

    def scaled(self, resolution: float) -> MeshSizes:
        """Sizes multiplied by ``resolution`` (0.5 = twice as fine)."""
        return replace(
            self, h_min_mm=self.h_min_mm * resolution, h_max_mm=self.h_max_mm * resolution
        )


@dataclass(frozen=True)
class Preset:
    """A named choice of element, mesh sizes and solver.

    Attributes
    ----------
    name : str
    element : str
        ``P1``, ``P2`` or ``TH``.
    sizes : MeshSizes
    solver : str
        ``auto`` (decided by :func:`fem.plan.make_plan` from the predicted memory,
        :func:`fem.solvers.memory.choose_solver`), ``mumps``, ``cg-hypre`` or ``cg-gamg``.
    """

    name: str
    element: str
    sizes: MeshSizes
    solver: str = "auto"


# Figures: thesis Table 4.1 scenes at 2.5 mm, quarter model, max scatterer-displacement
# error in the zone against a 374k-dof P2 reference (docs/bench-tradeoff.md).
fast = Preset("fast", "P2", MeshSizes(h_min_mm=0.5, h_max_mm=5.0, growth=1.8))
"""Coarse P2, the fastest locking-free choice: ~0.4 s, ~90 um."""

balanced = Preset("balanced", "P2", MeshSizes(h_min_mm=0.25, h_max_mm=4.0, growth=1.7))
"""Default: locking-free P2, ~1 s, 44 um (target 50 um)."""

accurate = Preset("accurate", "P2", MeshSizes(h_min_mm=0.0625, h_max_mm=3.0, growth=1.4))
"""Fine P2: ~18 s, ~2.3 GB, 7.3 um (target 10 um; the error is largest at the footprint's
rim, where the strain is singular and the error falls only about linearly with h_min)."""

PRESETS = {p.name: p for p in (fast, balanced, accurate)}


@dataclass(frozen=True)
class Resolved:
    """FEM settings with every ``None`` filled in.

    Attributes
    ----------
    element : str
    sizes : MeshSizes
    solver : str
    contact : str
    symmetry : bool
    footprint_mm : tuple of 2 float or None
    """

    element: str
    sizes: MeshSizes
    solver: str
    contact: str
    symmetry: bool
    footprint_mm: tuple[float, float] | None


def resolve(settings: FemSettings | None) -> Resolved:
    """Fill the unset fields of ``settings`` from its preset and check every value.

    Raises
    ------
    phantoms.SceneError
        For an unknown preset, element, contact, solver or a bad resolution.
    """
    s = settings or FemSettings()
    if s.preset not in PRESETS:
        raise SceneError(f"unknown preset {s.preset!r}; use one of {sorted(PRESETS)}", "FEM.Preset")
    preset = PRESETS[s.preset]
    element = s.element or preset.element
    solver = s.solver or preset.solver
    for value, allowed, name in (
        (element, ELEMENTS, "Element"),
        (solver, SOLVERS, "Solver"),
        (s.contact, CONTACTS, "Contact"),
    ):
        if value not in allowed:
            raise SceneError(f"unknown value {value!r}; use one of {list(allowed)}", f"FEM.{name}")
    sizes = preset.sizes
    if s.resolution is not None:
        if not s.resolution > 0:
            raise SceneError(
                f"resolution must be > 0 (a factor on the element sizes), got {s.resolution}",
                "FEM.Resolution",
            )
        sizes = sizes.scaled(float(s.resolution))
    return Resolved(element, sizes, solver, s.contact, bool(s.symmetry), s.footprint_mm)
