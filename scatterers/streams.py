"""Per-cell random streams derived from (FixedSeed, cell index), nothing stored.

Every cell owns a counter-based stream: value ``n`` of cell ``c`` is
``splitmix64(key(c) + (n + 1) * GOLDEN)`` with ``key(c) = splitmix64(seed_key +
(c + 1) * GOLDEN)`` and ``seed_key = splitmix64(FixedSeed)``. Any value of any
cell is computed directly from its three integers, in vectorised ``uint64``
arithmetic (wrapping modulo 2^64), so the same scatterer gets the same bits
whichever zone, chunk or process asks for it.

Stream layout of one cell: value 0 picks the cube rotation, value ``s + 1`` gives
the N(0, 1) amplitude of sample ``s`` (Box-Muller on its two 32-bit halves).
"""

from __future__ import annotations

import functools
import os
import time

import numpy as np

MASK64 = (1 << 64) - 1
GOLDEN = 0x9E3779B97F4A7C15
MIX1 = 0xBF58476D1CE4E5B9
MIX2 = 0x94D049BB133111EB
"""splitmix64's two multipliers (Steele, Lea & Flood 2014), shared with the numba kernels."""
N_ROTATIONS = 24


def splitmix64_int(z: int) -> int:
    """Scalar splitmix64 finaliser on a Python int (no NumPy overflow warnings)."""
    z &= MASK64
    z = ((z ^ (z >> 30)) * MIX1) & MASK64
    z = ((z ^ (z >> 27)) * MIX2) & MASK64
    return z ^ (z >> 31)


def splitmix64(z: np.ndarray) -> np.ndarray:
    """Vectorised splitmix64 finaliser.

    Parameters
    ----------
    z : ndarray of uint64
        Input words (not modified).

    Returns
    -------
    ndarray of uint64
        Mixed words, same shape.
    """
    z = z ^ (z >> np.uint64(30))
    z *= np.uint64(MIX1)
    z ^= z >> np.uint64(27)
    z *= np.uint64(MIX2)
    z ^= z >> np.uint64(31)
    return z


@functools.lru_cache(maxsize=1)
def _session_seed() -> int:
    return int.from_bytes(os.urandom(4), "little") ^ (time.time_ns() & 0xFFFFFFFF)


def resolve_seed(fixed_seed: int) -> int:
    """The concrete seed used for ``fixed_seed``.

    ``-1`` (SCUS: time based) is replaced by one seed drawn once per process from
    the OS entropy and the clock, so every frame of a run stays coherent; record it
    (it is returned here) to reproduce the run. Any other integer is used as is.
    """
    return _session_seed() if int(fixed_seed) == -1 else int(fixed_seed)


def seed_key(fixed_seed: int) -> int:
    """64-bit key of a (resolved) seed: ``splitmix64(seed mod 2^64)``."""
    return splitmix64_int(resolve_seed(fixed_seed))


def cell_keys(key: int, cell_index: np.ndarray) -> np.ndarray:
    """(M,) uint64 key of each cell's stream.

    Parameters
    ----------
    key : int
        :func:`seed_key` of the grid's seed.
    cell_index : (M,) ndarray of int64
        Cell indices ``k + j*nz + i*nz*ny`` (>= 0).
    """
    c = np.asarray(cell_index, dtype=np.int64).astype(np.uint64)
    c += np.uint64(1)
    c *= np.uint64(GOLDEN)
    c += np.uint64(key & MASK64)
    return splitmix64(c)


def stream_values(keys: np.ndarray, counter: np.ndarray | int) -> np.ndarray:
    """Value number ``counter`` of the streams ``keys`` (broadcast), uint64."""
    n = np.array(counter, dtype=np.uint64, ndmin=1)  # >= 1-d: no scalar overflow warnings
    n += np.uint64(1)
    n *= np.uint64(GOLDEN)
    return splitmix64(keys + n)


def rotation_indices(keys: np.ndarray) -> np.ndarray:
    """(M,) int index in ``0..23`` of each cell's cube rotation (stream value 0)."""
    hi = stream_values(keys, 0) >> np.uint64(32)
    return ((hi * np.uint64(N_ROTATIONS)) >> np.uint64(32)).astype(np.intp)


def uniform_pairs(keys: np.ndarray, sample_index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Box-Muller inputs ``u1`` in (0, 1) and ``u2`` in [0, 2 pi) of (cell key, sample) pairs.

    From stream value ``s + 1``: ``u1`` from its high 32 bits (never 0, so tails
    reach 6.7 sigma), ``u2 = 2 pi`` times its low 32 bits over 2^32.
    """
    h = stream_values(keys, np.asarray(sample_index, dtype=np.int64) + 1)
    u1 = ((h >> np.uint64(32)).astype(np.float64) + 0.5) * 2.0**-32
    u2 = (h & np.uint64(0xFFFFFFFF)).astype(np.float64) * (2.0 * np.pi * 2.0**-32)
    return u1, u2


def box_muller(u1: np.ndarray, u2: np.ndarray, out: bool = False) -> np.ndarray:
    """(N,) N(0, 1) values ``sqrt(-2 log u1) cos u2`` (NumPy's log and cos, on every backend).

    With ``out=True`` the result overwrites ``u1`` (and ``cos u2`` overwrites ``u2``):
    the same operations, the same bits, no new arrays.
    """
    if not out:
        return np.sqrt(-2.0 * np.log(u1)) * np.cos(u2)
    np.log(u1, out=u1)
    np.multiply(u1, -2.0, out=u1)
    np.sqrt(u1, out=u1)
    np.cos(u2, out=u2)
    np.multiply(u1, u2, out=u1)
    return u1


def normal_amplitudes(keys: np.ndarray, sample_index: np.ndarray) -> np.ndarray:
    """(N,) N(0, 1) values, one per (cell key, sample) pair (stream value ``s + 1``).

    Box-Muller (:func:`box_muller`) on the two 32-bit halves of one 64-bit value
    (:func:`uniform_pairs`).
    """
    return box_muller(*uniform_pairs(keys, sample_index))
