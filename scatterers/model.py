"""The :class:`Scatterers` container: positions, amplitudes and identities."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from phantoms.zone import AcquisitionZone


def _frozen(a, dtype, ndim_shape) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=dtype)
    if a.ndim != len(ndim_shape) or any(
        s is not None and s != n for s, n in zip(ndim_shape, a.shape, strict=True)
    ):
        raise ValueError(f"expected an array of shape {ndim_shape}, got {a.shape}")
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Scatterers:
    """A set of point scatterers (immutable, read-only arrays).

    Attributes
    ----------
    positions_mm : (N, 3) ndarray of float64
        World coordinates x, y, z in mm (reference or deformed configuration).
    amplitudes : (N,) ndarray of float64
        N(0, 1) draw of the scatterer times the echogenicity weight at its
        reference position (dimensionless).
    cell_index : (N,) ndarray of int64
        Index ``k + j*nz + i*nz*ny`` of the grid cell the scatterer was born in;
        -1 when unknown (read back from a text file).
    sample_index : (N,) ndarray of int32
        Index of the scatterer in its cell's tile (0..S-1); -1 when unknown.
        ``(cell_index, sample_index)`` identifies a scatterer across frames.
    """

    positions_mm: np.ndarray
    amplitudes: np.ndarray
    cell_index: np.ndarray
    sample_index: np.ndarray

    def __post_init__(self):
        pos = _frozen(self.positions_mm, np.float64, (None, 3))
        n = len(pos)
        object.__setattr__(self, "positions_mm", pos)
        object.__setattr__(self, "amplitudes", _frozen(self.amplitudes, np.float64, (n,)))
        object.__setattr__(self, "cell_index", _frozen(self.cell_index, np.int64, (n,)))
        object.__setattr__(self, "sample_index", _frozen(self.sample_index, np.int32, (n,)))

    @classmethod
    def empty(cls) -> Scatterers:
        """No scatterers."""
        return cls(np.empty((0, 3)), np.empty(0), np.empty(0, np.int64), np.empty(0, np.int32))

    def __len__(self) -> int:
        return len(self.amplitudes)

    def in_probe_frame(self, zone: AcquisitionZone) -> np.ndarray:
        """(N, 3) positions as (lateral, elevation, depth) in mm in ``zone``'s probe frame."""
        return zone.world_to_probe(self.positions_mm)

    def select(self, mask) -> Scatterers:
        """The scatterers picked by ``mask`` ((N,) bool, or integer indices)."""
        return Scatterers(
            self.positions_mm[mask],
            self.amplitudes[mask],
            self.cell_index[mask],
            self.sample_index[mask],
        )

    def with_positions(self, positions_mm) -> Scatterers:
        """Same scatterers (amplitudes, identities) at new (N, 3) world positions in mm."""
        return Scatterers(positions_mm, self.amplitudes, self.cell_index, self.sample_index)

    @property
    def identity(self) -> np.ndarray:
        """(N, 2) int64 ``(cell_index, sample_index)`` rows, for matching across frames."""
        return np.stack([self.cell_index, self.sample_index.astype(np.int64)], axis=1)
