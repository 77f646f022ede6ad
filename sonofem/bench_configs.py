"""The configurations ``sonofem bench`` compares and the memory each needs (no solve).

:class:`Config` (mesh resolution x element x solver), :class:`Result` (its cost and error),
the study's grid (:func:`configurations`, :func:`reference_config`) and the memory plan
(:func:`estimated_dofs` from the graded axes alone, :func:`plan_memory`). The engine
(solves, metrics, studies, the Pareto plot) is :mod:`sonofem.bench`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from phantoms import Scene, SceneError

MUMPS, CG_GAMG = "mumps", "cg-gamg"


@dataclass(frozen=True)
class Config:
    """One deformation-model configuration.

    Attributes
    ----------
    preset : str
        Mesh preset (``fast``, ``balanced``, ``accurate``) whose sizes are used.
    element : str
        ``P1``, ``P2`` or ``TH``.
    solver : str
        ``mumps`` or ``cg-gamg``.
    resolution : float
        Factor on the preset's element sizes (``< 1`` is finer).
    symmetry : bool
        Solve on the symmetric part when the scene allows it.
    """

    preset: str
    element: str
    solver: str = MUMPS
    resolution: float = 1.0
    symmetry: bool = True

    @property
    def label(self) -> str:
        """Short name, e.g. ``P2 balanced mumps``."""
        res = "" if self.resolution == 1.0 else f" x{self.resolution:g}"
        sym = "" if self.symmetry else " full"
        return f"{self.element} {self.preset}{res} {self.solver}{sym}"

    def apply(self, scene: Scene) -> Scene:
        """``scene`` with this configuration's FEM settings, linear model (what is compared)."""
        settings = replace(scene.fem, preset=self.preset, element=self.element,
                           solver=self.solver, resolution=self.resolution,
                           symmetry=self.symmetry, model="linear")
        return replace(scene, fem=settings)


@dataclass(frozen=True)
class Result:
    """Cost and error of one configuration against the reference.

    Attributes
    ----------
    config : Config
    dofs : int
    wall_s : float
        Median wall time of ``fem.solve`` (mesh, assembly, factorisation, solve), s.
    peak_mb : float
        Peak resident memory during the solve above the level before it, MB.
    force_n : float
        Reaction force on the probe, N.
    rms_um, max_um : float
        RMS and max of ``|u - u_ref|`` over the zone's scatterers, um.
    ncc : float
        Normalised cross-correlation of the envelope with the reference's (1 = same).
    inclusion_mm : float
        Probe-to-inclusion distance on the image (top edge of the bright region), mm;
        NaN without a bright inclusion.
    inclusion_error_mm : float
        ``inclusion_mm`` minus the reference's, mm.
    """

    config: Config
    dofs: int
    wall_s: float
    peak_mb: float
    force_n: float
    rms_um: float
    max_um: float
    ncc: float
    inclusion_mm: float
    inclusion_error_mm: float


def configurations(quick: bool = False) -> list[Config]:
    """The study's grid: presets x elements x solvers (``cg-gamg`` not with TH).

    ``quick``: the ``fast`` mesh only, P1 and P2 with MUMPS and P2 with CG-GAMG. The
    full grid adds ``accurate`` P2 at 0.75 x its sizes (between it and the reference).
    """
    if quick:
        return [Config("fast", "P1"), Config("fast", "P2"), Config("fast", "P2", CG_GAMG)]
    return [
        *(Config(preset, element, solver)
          for preset in ("fast", "balanced", "accurate")
          for element in ("P1", "P2", "TH")
          for solver in (MUMPS, CG_GAMG)
          if not (element == "TH" and solver == CG_GAMG)),
        Config("accurate", "P2", resolution=0.75),
    ]


def reference_config(quick: bool = False) -> Config:
    """The converged reference: ``accurate`` P2 at half its sizes (quick: ``fast`` x 0.5)."""
    return Config("fast" if quick else "accurate", "P2", resolution=0.5)


MUMPS_MB_AT_27K = 242.0
MUMPS_MB_EXPONENT = 1.32
"""MUMPS's memory for a P2 system, ``242 MB x (dofs / 27,531)^1.32``: fitted to the peak
RSS minus the 150 MB of imports in docs/bench-tradeoff.md (13.9k dofs 96 MB, 27.5k 242 MB,
100k 1417 MB, 134k 1968 MB; the fit gives 1336 MB at 100k). TH needs about 1.2 x."""

MEMORY_BUDGET = 0.7
"""Fraction of the available memory (MemAvailable) a reference or configuration may use."""

REFERENCE_LADDER = (0.5, 0.625, 0.75)
"""Resolutions of the ``accurate`` P2 reference tried, finest first, until one fits."""


def estimated_dofs(scene: Scene, config: Config) -> int:
    """Unknowns of ``config``'s mesh for ``scene``, from the graded axes alone (no mesh).

    The tensor mesh has ``len(axis)`` nodes per axis; P2 adds the mid-edge nodes
    (``2 n - 1`` per axis) and TH a P1 pressure.
    """
    from fem import presets
    from fem.mesh.probe import Probe
    from fem.mesh.symmetry import detect_symmetry
    from fem.mesh.volume import build_axes

    applied = config.apply(scene)
    r = presets.resolve(applied.fem)
    probe = Probe.from_zone(scene.zone, scene.grid, r.footprint_mm)
    symmetry = detect_symmetry(scene, probe) if r.symmetry else (False, False)
    axes = build_axes(scene.grid, scene.phantom, probe, r.sizes, symmetry)
    p1 = int(np.prod([len(a) for a in axes]))
    if r.element == "P1":
        return 3 * p1
    p2 = int(np.prod([2 * len(a) - 1 for a in axes]))
    return 3 * p2 + (p1 if r.element == "TH" else 0)


def estimated_memory_mb(dofs: int, element: str = "P2", solver: str = MUMPS) -> float:
    """Factorisation memory of a ``dofs`` system, MB (:data:`MUMPS_MB_AT_27K`).

    CG-GAMG keeps no factor: about a quarter of MUMPS's at the sizes measured.
    """
    mb = MUMPS_MB_AT_27K * (dofs / 27_531) ** MUMPS_MB_EXPONENT
    mb *= 1.2 if element == "TH" else 1.0
    return mb / 4 if solver == CG_GAMG else mb


def available_memory_mb() -> float:
    """``MemAvailable`` of ``/proc/meminfo``, MB (inf when unknown)."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return float("inf")


def plan_memory(scene: Scene, configs, reference: Config, *, quick: bool = False,
                available_mb: float | None = None):
    """Choose a reference that fits in memory, drop configurations that do not.

    Returns
    -------
    reference : Config
        ``reference`` if it fits, else the finest of :data:`REFERENCE_LADDER` that does.
    configs : list of Config
        Those that fit and are coarser than the reference (fewer dofs).
    notes : list of str
        What was changed and why, for the report.

    Raises
    ------
    SceneError
        When no reference fits: the message gives its dofs, its estimated memory and
        the memory available.
    """
    budget = MEMORY_BUDGET * (available_memory_mb() if available_mb is None else available_mb)
    notes = []
    ladder = [reference] + [Config(reference.preset, reference.element, reference.solver, r)
                            for r in REFERENCE_LADDER if r > reference.resolution
                            and not quick]
    chosen = None
    for cand in ladder:
        dofs = estimated_dofs(scene, cand)
        need = estimated_memory_mb(dofs, cand.element, cand.solver)
        if need <= budget:
            chosen = cand
            break
        notes.append(f"reference {cand.label} skipped: {dofs:,} dofs need ~{need / 1024:.1f} GB, "
                     f"more than {MEMORY_BUDGET:.0%} of the {budget / MEMORY_BUDGET / 1024:.1f} "
                     "GB available")
    if chosen is None:
        raise SceneError(
            f"bench: no reference fits in memory ({'; '.join(notes)}); use --quick, a "
            "smaller block, or a machine with more memory")
    ref_dofs = estimated_dofs(scene, chosen)
    kept = []
    for c in configs:
        dofs = estimated_dofs(scene, c)
        need = estimated_memory_mb(dofs, c.element, c.solver)
        if need > budget:
            notes.append(f"{c.label} skipped: ~{need / 1024:.1f} GB estimated")
        elif dofs >= ref_dofs:
            notes.append(f"{c.label} skipped: not coarser than the reference")
        else:
            kept.append(c)
    return chosen, kept, notes
