"""Everything ``sonofem run`` would refuse, found before any mesh, solve or scatterer.

``sonofem validate`` and ``sonofem run`` / ``sweep`` call :func:`check` first, so a
scene the FEM cannot push, a footprint off the top face, a depth beyond the block
or a frame too large for memory is reported in a second, not after the solve.
No dolfinx here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from phantoms.errors import SceneError
from phantoms.pose import (
    MAX_TILT_DEG,
    check_footprint_on_face,
    footprint_extent_mm,
    neo_hookean_tilt_message,
    push_pose,
    turn_radii_mm,
    zone_footprint_mm,
)
from phantoms.scene import Scene
from phantoms.summary import zone_volume_in_grid_mm3

MAX_SCATTERERS = 10_000_000
"""Largest scatterer count of one frame accepted without ``--allow-large``: about 2 GB
and, with the dart sampler, close to a minute (the thesis's frames hold 5,000-160,000)."""

BYTES_PER_SCATTERER = 200.0
"""Peak memory per scatterer of a deformed frame, bytes: measured 175 B (peak RSS of
``sonofem run`` at SamplesPerCell 8100 minus that at 27, 1.46 M scatterers, 253 MB)."""

BYTES_PER_KEPT_SCATTERER = 56.0
"""Memory of a finished frame held by a sweep, bytes per scatterer: world and probe
positions (2 x 24 B) and the amplitude (8 B)."""

SCATTERERS_PER_S = {"dart": 0.2e6, "uniform": 1.2e6, "cascaded": 1.2e6, "regular": 1.2e6}
"""Scatterer extraction rate, per second, measured at 1.5-15 M scatterers on the shared
2-core machine (dart's blue-noise tile is the slow part at large SamplesPerCell)."""

BMODE_SCATTERERS_PER_S = 2.0e6
"""B-mode convolution rate, per second (0.69 s for 1.5 M scatterers, same machine)."""


@dataclass(frozen=True)
class SizeEstimate:
    """Expected cost of the scatterer and image stages.

    Attributes
    ----------
    scatterers_per_frame : float
        Expected scatterers in one frame's zone (SamplesPerCell / CellDim^3 x volume).
    frames : int
    memory_bytes : float
        Peak memory estimate, bytes.
    seconds : float
        Wall-time estimate of the scatterer and B-mode stages, s.
    """

    scatterers_per_frame: float
    frames: int
    memory_bytes: float
    seconds: float

    def text(self) -> str:
        """One line: count, memory and time."""
        return (f"~{self.scatterers_per_frame:,.0f} scatterers per frame x {self.frames} "
                f"frame(s): ~{_bytes(self.memory_bytes)} and ~{_seconds(self.seconds)} for "
                "scatterers and B-mode")


def _bytes(n: float) -> str:
    for unit, size in (("GB", 1e9), ("MB", 1e6)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n / 1e3:.3g} kB"


def _seconds(s: float) -> str:
    return f"{s:.2g} s" if s < 120 else f"{s / 60:.3g} min"


def estimate(scene: Scene, frames: int = 1, deform: bool | None = None) -> SizeEstimate:
    """Scatterer count, memory and time of ``frames`` frames of ``scene``.

    The count is the reference zone's (volume inside the block x SamplesPerCell /
    CellDim^3); the augmented zone a deformed frame samples is in the measured
    :data:`BYTES_PER_SCATTERER`.
    """
    del deform  # the same per-scatterer figures hold with and without deformation
    density = scene.grid.samples_per_cell / scene.grid.cell_dim_mm**3
    n = zone_volume_in_grid_mm3(scene) * density
    frames = max(1, int(frames))
    memory = n * BYTES_PER_SCATTERER + (frames - 1) * n * BYTES_PER_KEPT_SCATTERER
    rate = SCATTERERS_PER_S.get(scene.grid.sampler, 1.2e6)
    seconds = frames * n * (1.0 / rate + 1.0 / BMODE_SCATTERERS_PER_S)
    return SizeEstimate(float(n), frames, float(memory), float(seconds))


def check_size(size: SizeEstimate, allow_large: bool = False) -> None:
    """Refuse a frame above :data:`MAX_SCATTERERS` unless ``allow_large``."""
    if size.scatterers_per_frame > MAX_SCATTERERS and not allow_large:
        raise SceneError(
            f"{size.text()}, above the limit of {MAX_SCATTERERS:,} scatterers per frame: "
            "lower SamplesPerCell or the zone, raise CellDim, or pass --allow-large",
            "Grid.SamplesPerCell",
        )


def check_pose_model(scene: Scene) -> None:
    """Raise :class:`SceneError` unless the scene's FEM settings can press its probe pose.

    Both patches take any turn about the normal and tilts up to
    :data:`phantoms.pose.MAX_TILT_DEG`, with the linear model only when the face is tilted
    (the neo-Hookean face of :mod:`fem.mesh.probe_face` is level; it takes any turn).
    ``FEM.Model "auto"`` is never refused here: it keeps the linear model for such a
    scene (:func:`fem.plan.make_plan`, which refuses these combinations too).
    """
    fem = scene.fem
    contact = fem.patch == "contact"
    pose = push_pose(scene.zone, MAX_TILT_DEG)
    if contact and fem.edge_radius_mm is not None and fem.edge_radius_mm <= 0:
        raise SceneError('FEM.Patch "contact" presses a rounded face: FEM.EdgeRadius must be '
                         "> 0 mm (unset: 5 mm); a sharp patch is FEM.Patch \"prescribed\"",
                         "FEM.EdgeRadius")
    if contact and fem.model == "neo-hookean":
        raise SceneError(
            f'FEM.Patch "contact" is solved for FEM.Model "linear" only, not {fem.model!r}; '
            'set FEM.Model "linear" (or "auto") or FEM.Patch "prescribed"', "FEM.Patch")
    if pose.tilt_deg > 0 and fem.model == "neo-hookean":
        raise SceneError(neo_hookean_tilt_message(fem.model, pose), "FEM.Model")


MAX_DEPTH_FRACTION = 0.9
"""Depths at or beyond this fraction of the block height (``Grid.Dimension.y``) are refused
before any mesh: the block is fixed on its bottom face, so the tissue under the probe would
be squeezed to a tenth of its height (issue 25: a 20 mm block pushed 19.5 mm ran Newton for
314 s before failing)."""
DEEP_DEPTH_FRACTION = 0.4
"""Depths beyond this fraction of the block height get a warning from :func:`depth_notes`:
the bottom face's fixed condition shapes the solution there (the thesis pushed 4.5 mm into
25 mm, 18 %)."""


def depth_notes(scene: Scene, depths_mm=None) -> list[str]:
    """One warning line per depth (mm) above :data:`DEEP_DEPTH_FRACTION` of the block height.

    Parameters
    ----------
    scene : Scene
    depths_mm : sequence of float, optional
        Depths to be simulated (default: the scene's Indentation; a Force scene has none).

    Returns
    -------
    list of str
        Empty when every depth is shallow enough (or the scene does not deform).
    """
    if not scene.deforms:
        return []
    height = float(scene.grid.dimension_mm[1])
    depths = [scene.indentation_mm] if depths_mm is None else list(depths_mm)
    deep = [d for d in depths if d is not None and np.isfinite(d)
            and DEEP_DEPTH_FRACTION * height < d < MAX_DEPTH_FRACTION * height]
    if not deep:
        return []
    d = max(deep)
    return [f"depth {d:g} mm is {100 * d / height:.0f} % of the {height:g} mm block height "
            f"(above {100 * DEEP_DEPTH_FRACTION:.0f} %): the fixed bottom face shapes the "
            "deformation and the neo-Hookean solve needs many load steps; a taller "
            "Grid.Dimension.y keeps the tissue's own response (Indentation)"]


def check(scene: Scene, *, deform: bool | None = None, depths_mm=None, frames: int = 1,
          allow_large: bool = False) -> SizeEstimate:
    """Raise :class:`SceneError` for anything the run would refuse later.

    Parameters
    ----------
    scene : Scene
    deform : bool, optional
        Whether the FEM will push the probe (default: the scene has a load).
    depths_mm : sequence of float, optional
        Depths to be simulated (default: the scene's Indentation).
    frames : int
        Number of frames (for the size estimate).
    allow_large : bool
        Accept frames above :data:`MAX_SCATTERERS`.

    Returns
    -------
    SizeEstimate
    """
    deform = scene.deforms if deform is None else deform
    if deform:
        zone, grid = scene.zone, scene.grid
        check_pose_model(scene)
        if scene.fem.footprint_mm is not None:
            size, field = scene.fem.footprint_mm, "FEM.Footprint"
        else:
            size, field = zone_footprint_mm(zone), "AcquisitionZone.Dimension"
        bounds = footprint_extent_mm(zone, size)
        check_footprint_on_face(zone.position_mm, bounds, grid.dimension_mm, field)
        turn = push_pose(zone, MAX_TILT_DEG).turn_deg
        if turn != 0.0:
            turn_radii_mm(zone.position_mm, size, grid.dimension_mm, turn)
        height = float(grid.dimension_mm[1])
        depths = [scene.indentation_mm] if depths_mm is None else list(depths_mm)
        for d in depths:
            if d is not None and not (np.isfinite(d) and 0 <= d < height):
                raise SceneError(
                    f"depth {d:g} mm is not in [0, {height:g}) mm, the block height under the "
                    "probe; use a smaller Indentation or --depths", "Indentation")
            if d is not None and d >= MAX_DEPTH_FRACTION * height:
                raise SceneError(
                    f"depth {d:g} mm is {100 * d / height:.1f} % of the {height:g} mm block "
                    "height: the tissue under the probe cannot be squeezed to nothing (the "
                    "elements between the probe and the fixed bottom face collapse, and no "
                    f"model converges there); sonofem refuses depths >= "
                    f"{100 * MAX_DEPTH_FRACTION:.0f} % ({MAX_DEPTH_FRACTION * height:g} mm): "
                    "use a smaller Indentation or --depths, or a taller Grid.Dimension.y",
                    "Indentation")
    size_estimate = estimate(scene, frames, deform)
    check_size(size_estimate, allow_large)
    return size_estimate
