"""Tissue from image volumes: labelled volumes (GeomObj ``Volume``) and SCUS's ``Dicom`` weighting.

Arrays are held once, read-only, in their stored small dtype (uint8/uint16 labels);
queries never copy them. ``copy.deepcopy`` (and so ``dataclasses.asdict`` of a
scene) returns the same :class:`VoxelArray`, which prints as a one-line summary.

Point queries are vectorised: labels by nearest voxel, intensities trilinearly,
with the numba kernels of :mod:`phantoms.volume.kernels` for large queries and
:func:`scipy.ndimage.map_coordinates` otherwise (or without numba;
``SONOFEM_VOLUME_BACKEND=scipy|numba`` forces one). They are plain callables on
(N, 3) mm arrays, so the scatterer weighting (:mod:`scatterers`) calls them like
any other weight function.
"""

from __future__ import annotations

import functools
import os
import warnings
from dataclasses import dataclass, field

import numpy as np

NUMBA_MIN_POINTS = 50_000
"""Queries of at least this many points use the numba kernels (when numba is installed)."""


@functools.lru_cache(maxsize=1)
def _numba_kernels():
    if os.environ.get("SONOFEM_VOLUME_BACKEND", "auto").lower() == "scipy":
        return None
    try:
        with warnings.catch_warnings():  # numba 0.56's import: importlib.resources noise
            warnings.simplefilter("ignore", DeprecationWarning)
            from phantoms.volume import kernels as volume_kernels
    except ImportError:  # numba missing: SciPy does it
        return None
    return volume_kernels


def _kernels_for(n_points: int):
    forced = os.environ.get("SONOFEM_VOLUME_BACKEND", "auto").lower() == "numba"
    return _numba_kernels() if forced or n_points >= NUMBA_MIN_POINTS else None


class VoxelArray:
    """A read-only 3D array placed in the grid by a voxel-centre affine.

    Parameters
    ----------
    data : (nx, ny, nz) ndarray
        Voxel values (kept as given, made read-only, never copied).
    affine : (4, 4) array_like
        Voxel index ``(i, j, k)`` (voxel centre) -> grid coordinates in mm.
    path : str
        Where it came from (for messages and provenance).
    """

    def __init__(self, data: np.ndarray, affine, path: str = ""):
        data = np.asarray(data)
        if data.flags.writeable:
            data.setflags(write=False)
        self.data = data
        self.affine = np.asarray(affine, float).reshape(4, 4)
        inv = np.linalg.inv(self.affine)
        self._rot, self._shift = inv[:3, :3].copy(), inv[:3, 3].copy()
        self.path = str(path)

    def __deepcopy__(self, memo):
        return self  # immutable: shared, never duplicated

    def __repr__(self):
        return (f"VoxelArray({self.path or '<array>'}, shape {self.data.shape}, "
                f"{self.data.dtype}, spacing {np.round(self.spacing_mm, 6).tolist()} mm)")

    __str__ = __repr__

    @property
    def shape(self) -> tuple[int, int, int]:
        """Voxels along the three array axes."""
        return tuple(int(n) for n in self.data.shape)

    @property
    def spacing_mm(self) -> np.ndarray:
        """(3,) voxel size along each array axis, mm."""
        return np.linalg.norm(self.affine[:3, :3], axis=0)

    @property
    def voxel_volume_mm3(self) -> float:
        """Volume of one voxel, mm^3."""
        return float(abs(np.linalg.det(self.affine[:3, :3])))

    def indices(self, points_mm) -> np.ndarray:
        """(3, N) continuous voxel indices (centres on integers) of (N, 3) points in mm."""
        p = np.asarray(points_mm, float).reshape(-1, 3)
        return self._rot @ p.T + self._shift[:, None]

    def nearest(self, points_mm) -> np.ndarray:
        """(N,) value of the voxel containing each point (0 outside the volume's box)."""
        p = np.ascontiguousarray(points_mm, dtype=np.float64).reshape(-1, 3)
        kernels = _kernels_for(len(p))
        if kernels is not None:
            out = np.empty(len(p), self.data.dtype)
            kernels.nearest(self.data, self._rot, self._shift, p, out)
            return out
        from scipy import ndimage  # lazy: scipy.ndimage costs ~0.15 s at every CLI start

        return ndimage.map_coordinates(self.data, self.indices(p), order=0,
                                       mode="grid-constant", cval=0, prefilter=False,
                                       output=self.data.dtype)

    def trilinear(self, points_mm, edge: str = "clamp") -> np.ndarray:
        """(N,) float64 trilinear value between samples on integer indices.

        ``edge``: ``clamp`` (edge values extend outward) or ``zero`` (samples past
        the array read 0, SCUS's rule).
        """
        p = np.ascontiguousarray(points_mm, dtype=np.float64).reshape(-1, 3)
        kernels = _kernels_for(len(p))
        if kernels is not None:
            out = np.empty(len(p))
            kernels.trilinear(self.data, self._rot, self._shift, p, edge == "clamp", out)
            return out
        mode = "nearest" if edge == "clamp" else "grid-constant"
        from scipy import ndimage  # lazy, see nearest()

        return ndimage.map_coordinates(self.data, self.indices(p), order=1, mode=mode,
                                       cval=0.0, prefilter=False, output=np.float64)

    def box_mm(self) -> np.ndarray:
        """(2, 3) axis-aligned lower and upper corners of the voxels' outer faces, mm."""
        n = np.asarray(self.shape, float)
        corners = np.array([[a, b, c] for a in (-0.5, n[0] - 0.5) for b in (-0.5, n[1] - 0.5)
                            for c in (-0.5, n[2] - 0.5)])
        world = corners @ self.affine[:3, :3].T + self.affine[:3, 3]
        return np.array([world.min(axis=0), world.max(axis=0)])

    def is_mirror_symmetric(self, axis: int, plane_mm: float, tol_mm: float = 1e-9) -> bool:
        """Whether the volume equals its mirror image about the plane ``x_axis = plane_mm``.

        True only for an axis-aligned affine whose box is centred on the plane and
        whose values are symmetric along the array axis mapped onto ``axis``.
        """
        a = self.affine[:3, :3]
        col = np.flatnonzero(np.abs(a[axis]) > 0)
        if len(col) != 1 or np.count_nonzero(np.abs(a[:, col[0]]) > 0) != 1:
            return False
        lo, hi = self.box_mm()
        if abs(lo[axis] + hi[axis] - 2 * plane_mm) > tol_mm:
            return False
        return bool(np.array_equal(self.data, np.flip(self.data, axis=int(col[0]))))


def placement_affine(shape, spacing_mm, position_mm=None, affine=None) -> np.ndarray:
    """The voxel-centre affine of a volume from its file and the scene's overrides.

    Parameters
    ----------
    shape : (3,) int
        Voxels along the array axes.
    spacing_mm : (3,) float or None
        Voxel size (scene ``Spacing``, or the DICOM's); replaces the file's
        (the array axes then run along x, y, z).
    position_mm : (3,) float or None
        Scene ``Position``: where the centre of the volume's box goes, mm.
    affine : (4, 4) array or None
        The file's voxel-centre affine (NIfTI, HDF5 attribute ``affine``).

    Returns
    -------
    (4, 4) ndarray
        Without any of them: 1 mm voxels with the box's lower corner at the origin.
    """
    shape = np.asarray(shape, float)
    if affine is not None and spacing_mm is None:
        out = np.asarray(affine, float).copy()
    else:
        s = np.ones(3) if spacing_mm is None else np.asarray(spacing_mm, float)
        out = np.eye(4)
        out[:3, :3] = np.diag(s)
        out[:3, 3] = 0.5 * s  # voxel (0, 0, 0) spans [0, s]
        if affine is not None:  # keep the file's origin (voxel 0 centre), new spacing
            out[:3, 3] = np.asarray(affine, float)[:3, 3]
    if position_mm is not None:
        centre = out[:3, :3] @ (0.5 * (shape - 1)) + out[:3, 3]
        out[:3, 3] += np.asarray(position_mm, float) - centre
    return out


@dataclass(frozen=True)
class LabelMaterial:
    """Echogenicity and material of one label of a labelled volume.

    Attributes
    ----------
    label : int
        Label number (>= 1) in the volume.
    name : str
    value : float
        Echogenicity weight (multiplied by the ``Echogenicity`` volume if any).
    youngs_modulus_kpa : float
        E in kPa.
    poisson_ratio : float
        nu.
    """

    label: int
    name: str
    value: float
    youngs_modulus_kpa: float
    poisson_ratio: float


@dataclass(frozen=True, eq=False)
class LabelVolume:
    """A labelled volume: a scene object whose material varies with the voxel's label.

    Label 0 is outside the object (the other objects and the background apply
    there). Labels are looked up at the nearest voxel; the weight is the label's
    ``Value`` times, if given, the ``Echogenicity`` volume (trilinear) times
    ``echogenicity_scale``.

    Attributes
    ----------
    labels : VoxelArray
        Integer labels (uint8 or uint16).
    materials : tuple of LabelMaterial
        One per label present (label 0 excluded).
    name : str
    echogenicity : VoxelArray or None
        Continuous map multiplying the label's Value.
    echogenicity_scale : float
        Factor on the echogenicity values (e.g. 1/255 for an 8-bit image).
    dimension_mm : (3,) float
        The grid the object lives in (for volumes inside it), mm.
    """

    labels: VoxelArray
    materials: tuple[LabelMaterial, ...]
    name: str = "volume"
    echogenicity: VoxelArray | None = None
    echogenicity_scale: float = 1.0
    dimension_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    _stats: dict | None = field(default=None, repr=False, compare=False)
    shape: str = field(default="Volume", init=False)
    _lut: dict = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self):
        if self._stats is None:
            object.__setattr__(self, "_stats", _label_stats(self.labels, self.dimension_mm))
        top = max([m.label for m in self.materials] + list(self._stats["counts"]), default=0)
        lut = {k: np.zeros(top + 1) for k in ("value", "youngs_modulus_kpa", "poisson_ratio")}
        for m in self.materials:
            for k in lut:
                lut[k][m.label] = getattr(m, k)
        object.__setattr__(self, "_lut", lut)

    def with_materials(self, materials, name: str, echogenicity=None,
                       echogenicity_scale: float = 1.0) -> LabelVolume:
        """The same labels (and their statistics, not recomputed) with materials and a name."""
        out = LabelVolume(self.labels, tuple(materials), name, echogenicity, echogenicity_scale,
                          self.dimension_mm, _stats=self._stats)
        return out

    # -- what the phantom needs ------------------------------------------------------------

    def label_at(self, points_mm) -> np.ndarray:
        """(N,) label of the voxel nearest each (N, 3) point in mm (0 outside)."""
        return self.labels.nearest(points_mm)

    def contains(self, points_mm) -> np.ndarray:
        """(N,) bool: points whose label is not 0."""
        return self.label_at(points_mm) != 0

    def lookup(self, attr: str, labels, points_mm=None) -> np.ndarray:
        """(N,) ``value``, ``youngs_modulus_kpa`` or ``poisson_ratio`` for the (N,) labels.

        ``points_mm`` ((N, 3) mm) is needed for ``value`` with an echogenicity volume.
        """
        out = self._lut[attr][labels]
        if attr == "value" and self.echogenicity is not None:
            out = out * (self.echogenicity.trilinear(points_mm) * self.echogenicity_scale)
        return out

    @property
    def value(self) -> float:
        """Largest label Value (for code that asks an object for one echogenicity)."""
        return max((m.value for m in self.materials), default=0.0)

    @property
    def position_mm(self) -> tuple[float, float, float]:
        """Centre of the volume's box, mm."""
        return tuple(float(v) for v in self.labels.box_mm().mean(axis=0))

    @property
    def size_mm(self) -> float:
        """Smallest voxel size, mm."""
        return float(self.labels.spacing_mm.min())

    @property
    def voxel_counts(self) -> dict[int, int]:
        """Label -> number of voxels (label 0 included)."""
        return dict(self._stats["counts"])

    def label_boxes_mm(self) -> dict[int, np.ndarray]:
        """Label -> (2, 3) box of its voxels clipped to the grid, mm (labels inside the grid)."""
        return {k: v.copy() for k, v in self._stats["boxes"].items()}

    def bounds_mm(self, dimension_mm) -> np.ndarray:
        """(2, 3) box of the non-zero voxels clipped to the grid, mm."""
        boxes = list(self._stats["boxes"].values())
        hi_grid = np.asarray(dimension_mm, float)
        if not boxes:
            return np.zeros((2, 3))
        lo = np.min([b[0] for b in boxes], axis=0)
        hi = np.max([b[1] for b in boxes], axis=0)
        return np.array([np.clip(lo, 0, hi_grid), np.clip(hi, 0, hi_grid)])

    def volume_in_grid_mm3(self, dimension_mm=None) -> float:
        """Volume of the non-zero voxels whose centre lies in the grid, mm^3 (overlap rule)."""
        return self._stats["inside_mm3"]

    def touches_grid(self, dimension_mm=None) -> bool:
        """Whether any non-zero voxel lies in the grid."""
        return self._stats["inside_mm3"] > 0

    def coverage(self, dimension_mm, samples: int = 24) -> float:
        """Fraction of the grid box inside the volume's box (midpoint lattice estimate)."""
        t = (np.arange(samples) + 0.5) / samples
        dim = np.asarray(dimension_mm, float)
        pts = np.stack(np.meshgrid(*(t * d for d in dim), indexing="ij"), -1).reshape(-1, 3)
        inside = np.all((self.labels.indices(pts) > -0.5)
                        & (self.labels.indices(pts) < np.asarray(self.labels.shape)[:, None] - 0.5),
                        axis=0)
        return float(inside.mean())

    def is_mirror_symmetric(self, axis: int, plane_mm: float) -> bool:
        """Labels (and echogenicity) mirror-symmetric about ``x_axis = plane_mm``."""
        ok = self.labels.is_mirror_symmetric(axis, plane_mm)
        if ok and self.echogenicity is not None:
            ok = self.echogenicity.is_mirror_symmetric(axis, plane_mm)
        return ok


def label_presence(data: np.ndarray):
    """Voxel counts and, per array axis, which labels occur in each index plane.

    One pass over the array in slabs along axis 0 (no full-size temporary).

    Returns
    -------
    counts : (L,) int64
        Voxels per label value 0..L-1.
    presence : list of 3 (n_axis, L) bool
        ``presence[a][i, k]``: label k occurs in the plane ``index_a = i``.
    """
    if not data.flags.c_contiguous and data.flags.f_contiguous:  # NIfTI: walk memory order
        counts, presence = label_presence(data.T)
        return counts, presence[::-1]
    n0, n1, n2 = data.shape
    top = int(data.max(initial=0)) + 1
    counts = np.zeros(top, np.int64)
    p0 = np.zeros((n0, top), bool)
    p1 = np.zeros((n1, top), bool)
    p2 = np.zeros((n2, top), bool)
    rows = np.arange(n1, dtype=np.int64)[:, None] * top
    cols = np.arange(n2, dtype=np.int64)[None, :] * top
    for i in range(n0):
        s = data[i].astype(np.int64)
        c = np.bincount(s.ravel(), minlength=top)
        counts += c
        p0[i] = c > 0
        p1 |= np.bincount((rows + s).ravel(), minlength=n1 * top).reshape(n1, top) > 0
        p2 |= np.bincount((cols + s).ravel(), minlength=n2 * top).reshape(n2, top) > 0
    return counts, [p0, p1, p2]


def _label_stats(labels: VoxelArray, dimension_mm) -> dict:
    """Voxel counts, per-label boxes (clipped to the grid) and the volume inside the grid."""
    data = labels.data
    counts, presence = label_presence(data)
    present = [int(k) for k in np.flatnonzero(counts)]
    dim = np.asarray(dimension_mm, float)
    boxes = {}
    for k in present:
        if k == 0:
            continue
        idx = [np.flatnonzero(presence[ax][:, k]) for ax in range(3)]
        lo_i = np.array([i[0] for i in idx], float) - 0.5
        hi_i = np.array([i[-1] for i in idx], float) + 0.5
        corners = np.array([[a, b, c] for a in (lo_i[0], hi_i[0]) for b in (lo_i[1], hi_i[1])
                            for c in (lo_i[2], hi_i[2])])
        world = corners @ labels.affine[:3, :3].T + labels.affine[:3, 3]
        lo, hi = np.clip(world.min(0), 0, dim), np.clip(world.max(0), 0, dim)
        if np.all(hi > lo):
            boxes[k] = np.array([lo, hi])
    inside = 0.0
    if boxes:  # non-zero voxels whose centre lies in the grid (index box of the grid)
        corners = np.array([[a, b, c] for a in (0, dim[0]) for b in (0, dim[1])
                            for c in (0, dim[2])])
        ijk = labels.indices(corners)
        top = np.asarray(data.shape) - 1
        lo_i = np.clip(np.ceil(ijk.min(1) - 1e-9), 0, top).astype(int)
        hi_i = np.clip(np.floor(ijk.max(1) + 1e-9), -1, top).astype(int)
        sub = data[lo_i[0]:hi_i[0] + 1, lo_i[1]:hi_i[1] + 1, lo_i[2]:hi_i[2] + 1]
        inside = float(np.count_nonzero(sub)) * labels.voxel_volume_mm3
    return {"counts": {int(k): int(counts[k]) for k in present}, "boxes": boxes,
            "inside_mm3": inside}


@dataclass(frozen=True, eq=False)
class ScusDicomWeighting:
    r"""SCUS's ``Dicom`` weighting object: 8-bit slices stacked along y, trilinear.

    The covered box is ``x in [0, Rows b]``, ``y in [0, SliceThickness n]``,
    ``z in [0, Columns a]`` (PixelSpacing ``a\b``). Inside it the continuous
    indices are ``x / b``, ``y / SliceThickness``, ``z / a`` with voxel corners on
    integer indices (sample ``[i, j, k]`` sits at ``(i b, j t, k a)``); the weight
    interpolates trilinearly between the floor and ceiling indices, an index past
    the last row, slice or column reading 0. Outside the box the weight is 0.

    Attributes
    ----------
    data : VoxelArray
        (Rows, n_slices, Columns) uint8 after the per-slice min-max window; its
        affine puts sample ``[i, j, k]`` at ``(i b, j t, k a)`` mm.
    files : tuple of str
        The slice files, in stacking order.
    """

    data: VoxelArray
    files: tuple[str, ...] = ()

    @property
    def box_mm(self) -> np.ndarray:
        """(2, 3) covered box ``[0, n * spacing]`` per axis, mm."""
        return np.array([np.zeros(3), np.asarray(self.data.shape) * self.data.spacing_mm])

    def weight(self, points_mm) -> np.ndarray:
        """(N,) SCUS weight (0..255) at (N, 3) world points in mm."""
        p = np.asarray(points_mm, float).reshape(-1, 3)
        lo, hi = self.box_mm
        w = self.data.trilinear(p, edge="zero")
        outside = np.any((p < lo) | (p > hi), axis=1)
        w[outside] = 0.0
        return w
