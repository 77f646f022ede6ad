"""Frozen dataclasses describing one simulation scene.

Units are fixed here, once, for the whole project:

* lengths and positions in **mm**, grid coordinates spanning ``[0, Dimension]``
  on each axis, ``y`` vertical, the top face at ``y = Dimension.y``;
* forces in **N**;
* Young's modulus ``E`` in **kPa** (the solver works in mm, N and
  N/mm^2 = MPa: ``1 kPa = 1e-3 N/mm^2``; see :func:`kpa_to_n_per_mm2`);
* frequencies in **MHz**, speed of sound in **m/s**, dynamic range in **dB**.

Nothing in this module parses JSON (see :mod:`phantoms.load`) or imports dolfinx.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from phantoms.phantom import Phantom
from phantoms.zone import AcquisitionZone

SAMPLERS = ("dart", "uniform", "cascaded", "regular", "dart-relaxed")
ELEMENTS = ("P1", "P2", "TH")
PRESETS = ("fast", "balanced", "accurate")
CONTACTS = ("frictionless", "bonded")
PATCHES = ("prescribed", "contact")
"""``FEM.Patch``: the footprint's displacement imposed (fast, scales with depth) or
unilateral frictionless contact against the rigid rounded face (:mod:`fem.linear.contact`)."""
SOLVERS = ("auto", "mumps", "cg-gamg", "cg-hypre")
"""``FEM.Solver``: ``auto`` (default: the direct ``mumps`` while its predicted memory fits
well inside the machine's, else ``cg-gamg``, :mod:`fem.solvers.memory`), the direct
``mumps``, or CG with algebraic multigrid, ``cg-gamg`` (PETSc GAMG with the rigid-body
near-nullspace) or ``cg-hypre`` (hypre BoomerAMG); TH takes ``mumps`` only."""
MODELS = ("auto", "linear", "neo-hookean")
DEFAULT_MODEL = "auto"
"""``FEM.Model`` when the scene has none: linear while its compression outside the rim
layer, ``1 - min det(I + grad u)``, is at most 0.07, else neo-Hookean (issue 13's rule,
measured in docs/bench-hyperelastic.md; :mod:`fem.models`). Where the neo-Hookean model
cannot press the scene (a tilted probe, ``FEM.Patch "contact"``; a turned probe's real-time
sliding, ``--path``) ``auto`` keeps the linear model and says why (:func:`fem.plan.linear_only`)."""
AUTO_MAX_COMPRESSION = 0.07
"""``auto``'s threshold on the linear ``1 - min det(I + grad u)`` outside the rim layer (its
measurement: :data:`fem.models.AUTO_MAX_COMPRESSION`, docs/bench-hyperelastic.md)."""
OUT_MODES = ("RAW", "PROJECTED", "SPACE", "NPZ", "HDF5")


def kpa_to_n_per_mm2(youngs_modulus_kpa):
    """Convert kPa (scene unit) to N/mm^2 (solver unit): ``1 kPa = 1e-3 N/mm^2``."""
    return np.asarray(youngs_modulus_kpa, dtype=float) * 1e-3


@dataclass(frozen=True)
class Grid:
    """The scatterer cell grid (SCUS ``Grid``).

    Attributes
    ----------
    dimension_mm : tuple of 3 float
        Block size along x, y, z in mm; the block spans ``[0, dimension_mm[i]]``.
    cell_dim_mm : float
        Edge of one cubic cell in mm.
    samples_per_cell : int
        Scatterers per cell (>= 1).
    sampler : str
        One of ``dart`` (SCUS's tile), ``uniform``, ``cascaded``, ``regular``,
        ``dart-relaxed`` (better-spread dart tile).
    fixed_seed : int
        Seed of every per-cell random stream; ``-1`` means time based.
    use_rot : bool
        Whether each cell applies one of the 24 cube rotations to the tile.
    """

    dimension_mm: tuple[float, float, float]
    cell_dim_mm: float
    samples_per_cell: int
    sampler: str = "dart"
    fixed_seed: int = 19011998
    use_rot: bool = True

    @property
    def cells_per_axis(self) -> tuple[int, int, int]:
        """Number of cells along x, y, z (``round(Dimension / CellDim)``)."""
        return tuple(int(round(d / self.cell_dim_mm)) for d in self.dimension_mm)

    @property
    def n_cells(self) -> int:
        """Total number of cells in the grid."""
        nx, ny, nz = self.cells_per_axis
        return nx * ny * nz


@dataclass(frozen=True)
class FemSettings:
    """Deformation-model settings (scene key ``FEM``; every field optional).

    ``None`` means "let the preset decide" (see :mod:`fem.presets`).

    Attributes
    ----------
    preset : str
        ``fast``, ``balanced`` (default) or ``accurate``.
    element : str or None
        ``P1``, ``P2`` or ``TH`` (Taylor-Hood P2-P1, valid at nu = 0.5).
    contact : str
        ``frictionless`` (prescribed normal displacement, default) or ``bonded``.
    solver : str or None
        ``auto`` (the preset's default), ``mumps`` (direct), ``cg-gamg`` or ``cg-hypre``
        (iterative, :data:`SOLVERS`).
    resolution : float or None
        Scale factor on the preset's element sizes (0.5 = twice as fine).
    footprint_mm : tuple of 2 float or None
        Probe footprint (lateral width, elevation height) in mm. Unset in the scene,
        :func:`phantoms.load_scene` fills in a linear array's face
        (:func:`phantoms.pose.default_footprint_mm`: the zone's Width x 5 mm, bounded
        to the top face); ``None`` means the zone's Width x Height.
    footprint_default : bool
        Whether ``footprint_mm`` is that default rather than the scene's.
    patch : str
        ``prescribed`` (default: the footprint pushed by an imposed displacement, a
        fixed patch) or ``contact`` (unilateral frictionless contact with the rigid
        rounded face, the patch is solved; linear model, :mod:`fem.linear.contact`).
    symmetry : bool
        Solve on the symmetric part of the block when that is exact.
    model : str
        ``auto`` (default, :data:`DEFAULT_MODEL`: linear unless out of its range, then
        neo-Hookean, :mod:`fem.models`), ``linear`` or ``neo-hookean`` (large
        deformation, :mod:`fem.hyperelastic.model`).
    edge_radius_mm : float or None
        Edge radius of the probe face for the neo-Hookean model, mm (0: sharp
        patch); ``None`` = :data:`fem.mesh.probe_face.DEFAULT_EDGE_RADIUS_MM`.
    """

    preset: str = "balanced"
    element: str | None = None
    contact: str = "frictionless"
    solver: str | None = None
    resolution: float | None = None
    footprint_mm: tuple[float, float] | None = None
    symmetry: bool = True
    model: str = DEFAULT_MODEL
    edge_radius_mm: float | None = None
    footprint_default: bool = False
    patch: str = "prescribed"


@dataclass(frozen=True)
class ImagingSettings:
    """Point-spread function and display settings (scene key ``Imaging``).

    Attributes
    ----------
    centre_frequency_mhz : float
        Transmit centre frequency f0 in MHz.
    bandwidth : float
        Fractional -6 dB bandwidth, in (0, 2).
    speed_of_sound_m_s : float
        c in m/s.
    lateral_fwhm_mm, elevation_fwhm_mm : float or None
        Beam widths (FWHM) in mm; ``None`` derives them from the F-numbers.
    f_number_lateral, f_number_elevation : float
        F-numbers used when the widths are not given (FWHM ~ lambda * F#).
    dynamic_range_db : float
        Log-compression range in dB (> 0).
    pixels_lateral, pixels_axial : int
        Display image size in pixels (thesis: 120 x 150 for 12 x 15 mm).
    attenuation_db_cm_mhz : float
        Attenuation in dB/(cm MHz); 0 disables it.
    tgc : bool, float, str or tuple of (float, float)
        Time-gain compensation, applied to the envelope (:mod:`imaging.tgc`):
        ``False`` none; ``True`` undo the modelled attenuation exactly; a number:
        a slope in dB/cm of depth; ``"auto"``: per-depth normalisation of the
        mean envelope (scanners' auto-gain); a tuple of ``(depth_mm, gain_db)``
        points, interpolated linearly (constant beyond the ends).
    probe : str or None
        MUST probe name (``Imaging.Probe``, :mod:`phantoms.probes`); it set the
        frequency, bandwidth and the array fields below. ``None``: the fixed-width
        PSF of ``lateral_fwhm_mm``/``f_number_lateral`` (no array).
    elements : int or None
        Number of array elements (with ``pitch_mm``: the aperture).
    pitch_mm, element_width_mm, element_height_mm, elevation_focus_mm : float or None
        Array geometry in mm: element pitch and width, element height (elevation
        aperture) and elevation-lens focal depth.
    transmit_focus_mm : float, tuple of float, or None
        Transmit focal depth in mm, in (0, 200]; ``None``: mid-zone. A tuple of
        increasing depths: focal zones, stitched at the midpoints between foci.
    f_number_transmit : float
        Transmit F-number: transmit aperture ``focus / F#`` (limited by the array).
    f_number_receive : float
        Dynamic-receive F-number: receive aperture ``depth / F#`` (limited by the array).
    model : str
        ``"convolution"`` (fast, depth-dependent Gaussian PSF) or ``"simus"``
        (pymust SIMUS RF + delay-and-sum).
    transmits : str or int
        ``"focused"`` (one focused transmit per scan line) or ``n`` >= 1 steered
        plane waves compounded (angles evenly in ``+-plane_wave_angle_deg``).
    plane_wave_angle_deg : float
        Largest plane-wave steering angle, degrees (``n`` > 1 only).
    line_pitch_mm : float or None
        SIMUS focused scan: distance between scan lines, mm; ``None``: the image's
        lateral pixel step (``width / pixels_lateral``).
    columns_per_line : int
        SIMUS focused scan: RF columns beamformed per transmit (lateral RF step
        ``line_pitch_mm / columns_per_line``).
    """

    centre_frequency_mhz: float = 7.5
    bandwidth: float = 0.7
    speed_of_sound_m_s: float = 1540.0
    lateral_fwhm_mm: float | None = None
    elevation_fwhm_mm: float | None = None
    f_number_lateral: float = 2.0
    f_number_elevation: float = 4.0
    dynamic_range_db: float = 50.0
    pixels_lateral: int = 120
    pixels_axial: int = 150
    attenuation_db_cm_mhz: float = 0.0
    tgc: bool | float | str | tuple[tuple[float, float], ...] = False
    probe: str | None = None
    elements: int | None = None
    pitch_mm: float | None = None
    element_width_mm: float | None = None
    element_height_mm: float | None = None
    elevation_focus_mm: float | None = None
    transmit_focus_mm: float | tuple[float, ...] | None = None
    f_number_transmit: float = 2.0
    f_number_receive: float = 1.5
    model: str = "convolution"
    transmits: str | int = "focused"
    plane_wave_angle_deg: float = 10.0
    line_pitch_mm: float | None = None
    columns_per_line: int = 1


@dataclass(frozen=True)
class OutFile:
    """SCUS ``OutFile``: how ``sonofem scatterers`` writes its result."""

    mode: str = "SPACE"
    name: str = "scatterers.txt"


@dataclass(frozen=True)
class Scene:
    """One complete simulation scene, as read from JSON by :func:`phantoms.load_scene`.

    Attributes
    ----------
    grid : Grid
    zone : AcquisitionZone
        The acquisition zone in the reference (undeformed) configuration.
    phantom : Phantom
        Echogenicity and material of every point of the block.
    force_n : float or None
        Probe force in N (push along the probe's depth direction).
    indentation_mm : float or None
        Probe indentation depth in mm (alternative to ``force_n``).
    fem : FemSettings
    imaging : ImagingSettings
    outfile : OutFile
    source : str
        Where the scene came from (a path, or ``"<dict>"``).
    """

    grid: Grid
    zone: AcquisitionZone
    phantom: Phantom
    force_n: float | None = None
    indentation_mm: float | None = None
    fem: FemSettings = field(default_factory=FemSettings)
    imaging: ImagingSettings = field(default_factory=ImagingSettings)
    outfile: OutFile = field(default_factory=OutFile)
    source: str = "<dict>"

    @property
    def deforms(self) -> bool:
        """True when the scene asks for a deformation (a non-zero force or depth)."""
        return bool(self.force_n) or bool(self.indentation_mm)
