"""The unit-cube tile of each sampler and the 24 rotations of the cube.

One tile of ``samples_per_cell`` points in ``[0, 1)^3`` is made per (sampler,
samples per cell, seed) and reused, rotated or not, in every cell (SCUS section
"How it samples"). The tiles are cached and returned read-only.

Differences from SCUS, by design: ``cascaded`` is scipy's Owen-scrambled Sobol
sequence (not Paulin et al.'s cascaded Sobol) and, with UseRot, picks one of the
same 24 cube rotations as the other samplers (SCUS: one of 7 dimension triples).
``regular`` keeps SCUS's ``floor(S^(1/3))^3`` points and is never rotated.
"""

from __future__ import annotations

import functools
import itertools

import numpy as np
from scipy.stats import qmc

from phantoms.errors import SceneError
from phantoms.scene import SAMPLERS
from scatterers.streams import MASK64, resolve_seed


def _check(sampler: str, samples_per_cell: int) -> None:
    if sampler not in SAMPLERS:
        raise SceneError(
            f"unknown sampler {sampler!r}; use one of {', '.join(SAMPLERS)}", field="Grid.Sampler"
        )
    if int(samples_per_cell) != samples_per_cell or samples_per_cell < 1:
        raise SceneError(
            f"SamplesPerCell must be a whole number >= 1, got {samples_per_cell!r}",
            field="Grid.SamplesPerCell",
        )


def _toroidal_min_distance(candidates: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(M,) distance on the unit 3-torus from each candidate to its nearest point."""
    if len(points) == 0:
        return np.full(len(candidates), np.inf)
    d = np.abs(candidates[:, None, :] - points[None, :, :])
    d = np.minimum(d, 1.0 - d)
    return np.sqrt(np.min(np.einsum("mpk,mpk->mp", d, d), axis=1))


def dart_tile(n_points: int, rng: np.random.Generator, batch: int = 32) -> np.ndarray:
    """Relaxed toroidal dart throwing: exactly ``n_points`` blue-noise points.

    Darts are accepted when they are at least ``r`` from every accepted point on
    the unit torus (so the tile also has blue-noise spacing across cell faces).
    ``r`` starts at the densest-packing radius ``(6 * 0.74 / (pi N))^(1/3)`` and
    shrinks by 2% after each batch of ``batch`` darts without an acceptance.

    Returns
    -------
    (n_points, 3) ndarray of float in [0, 1)
    """
    radius = (6 * 0.74 / (np.pi * n_points)) ** (1 / 3)
    points = np.empty((0, 3))
    while len(points) < n_points:
        cand = rng.random((batch, 3))
        ok = cand[_toroidal_min_distance(cand, points) >= radius]
        accepted = 0
        for c in ok:
            if len(points) == n_points:
                break
            if _toroidal_min_distance(c[None], points[len(points) - accepted :])[0] >= radius:
                points = np.vstack([points, c])
                accepted += 1
        if accepted == 0:
            radius *= 0.98
    return points


def regular_tile(samples_per_cell: int) -> np.ndarray:
    """``floor(S^(1/3))^3`` lattice at the centres of a regular subdivision of the cell."""
    n = int(np.floor(samples_per_cell ** (1 / 3) + 1e-9))
    axis = (np.arange(n) + 0.5) / n
    return np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3)


@functools.lru_cache(maxsize=64)
def _tile(sampler: str, samples_per_cell: int, seed: int) -> np.ndarray:
    entropy = [resolve_seed(seed) & MASK64, SAMPLERS.index(sampler), samples_per_cell]
    rng = np.random.default_rng(np.random.SeedSequence(entropy))
    if sampler == "dart":
        points = dart_tile(samples_per_cell, rng)
    elif sampler == "uniform":
        points = rng.random((samples_per_cell, 3))
    elif sampler == "cascaded":
        m = int(np.ceil(np.log2(samples_per_cell)))
        points = qmc.Sobol(d=3, scramble=True, seed=rng).random_base2(m)[:samples_per_cell]
    else:
        points = regular_tile(samples_per_cell)
    points = np.ascontiguousarray(points, dtype=np.float64)
    points.setflags(write=False)
    return points


def tile(sampler: str, samples_per_cell: int, seed: int) -> np.ndarray:
    """The unit-cube tile reused in every cell.

    Parameters
    ----------
    sampler : str
        ``dart`` (relaxed toroidal dart throwing, blue noise, exactly S points),
        ``uniform`` (independent uniform points), ``cascaded`` (the first S points
        of an Owen-scrambled Sobol sequence, ``scipy.stats.qmc.Sobol``) or
        ``regular`` (``floor(S^(1/3))^3`` lattice: fewer than S points when S is not
        a cube, as in SCUS).
    samples_per_cell : int
        S >= 1.
    seed : int
        Grid FixedSeed (``-1``: the per-process seed of :func:`resolve_seed`).

    Returns
    -------
    (S, 3) ndarray of float, read-only
        Points in the unit cube ``[0, 1)^3`` (cell-relative coordinates).
    """
    _check(sampler, samples_per_cell)
    return _tile(sampler, int(samples_per_cell), int(resolve_seed(seed)))


def cube_rotations() -> tuple[tuple[tuple[int, int, int], tuple[int, int, int]], ...]:
    """The 24 proper rotations of the cube as (permutation, signs) pairs.

    Rotation ``r`` maps a unit-cube point ``t`` to ``t'[a] = t[perm[a]]`` when
    ``signs[a] = +1`` and ``1 - t[perm[a]]`` when ``-1`` (a rotation about the cube
    centre). Index 0 is the identity; the order is fixed (lexicographic over
    permutations, then signs), so rotation indices are stable across versions.
    """
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1, -1), repeat=3):
            m = np.zeros((3, 3))
            m[range(3), perm] = signs
            if np.linalg.det(m) > 0:
                out.append((perm, signs))
    return tuple(out)


@functools.lru_cache(maxsize=64)
def _rotated(sampler: str, samples_per_cell: int, seed: int, use_rot: bool) -> np.ndarray:
    base = _tile(sampler, samples_per_cell, seed)
    if not use_rot or sampler == "regular":
        out = np.broadcast_to(base, (1, *base.shape)).copy()
    else:
        out = np.empty((24, *base.shape))
        for r, (perm, signs) in enumerate(cube_rotations()):
            for a in range(3):
                col = base[:, perm[a]]
                out[r, :, a] = col if signs[a] > 0 else 1.0 - col
    out.setflags(write=False)
    return out


def rotated_tiles(sampler: str, samples_per_cell: int, seed: int, use_rot: bool) -> np.ndarray:
    """(R, S, 3) tile under each cube rotation: R = 24 with UseRot, else 1 (identity).

    ``regular`` is never rotated (R = 1), as in SCUS. Cached, read-only.
    """
    _check(sampler, samples_per_cell)
    return _rotated(sampler, int(samples_per_cell), int(resolve_seed(seed)), bool(use_rot))
