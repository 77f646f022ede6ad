"""The unit-cube tile of each sampler and the 24 rotations of the cube.

One tile of ``samples_per_cell`` points in ``[0, 1)^3`` is made per (sampler,
samples per cell, seed) and reused, rotated or not, in every cell (SCUS section
"How it samples"). The tiles are cached and returned read-only.

``dart`` is SCUS's tile (reference/scus.md): toroidal dart throwing from the
radius ``(0.7405 / (pi N))^(1/3)`` (0.206 at N = 27), relaxed only when darts
keep failing (at 27 points it never is). ``dart-relaxed`` is sonofem's earlier,
better-spread tile: it starts from the densest-packing radius
``(6 * 0.74 / (pi N))^(1/3)`` (0.373 at N = 27) and shrinks it until N points fit;
it is bit-identical to what ``dart`` gave before issue 15.

Differences from SCUS, by design: ``cascaded`` is scipy's Owen-scrambled Sobol
sequence (not Paulin et al.'s cascaded Sobol) and, with UseRot, picks one of the
same 24 cube rotations as the other samplers (SCUS: one of 7 dimension triples).
``regular`` is SCUS's lattice (``floor(S^(1/3))^3`` points at 0, 1/n, ..., (n-1)/n
of each cell, :func:`regular_tile`) and is never rotated.
"""

from __future__ import annotations

import functools
import itertools

import numpy as np

from phantoms.errors import SceneError
from phantoms.scene import SAMPLERS
from scatterers.streams import MASK64, resolve_seed


def check_sampling(sampler: str, samples_per_cell: int) -> None:
    """Refuse an unknown ``Grid.Sampler`` or a ``SamplesPerCell`` not a whole number >= 1."""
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


#: Dart radius of SCUS's tile: ``(SCUS_DART_PACKING / (pi N))^(1/3)`` (reference/scus.md).
SCUS_DART_PACKING = 0.7405
#: Consecutive rejected darts after which ``dart`` shrinks its radius by 1%.
SCUS_DART_PATIENCE = 1000
#: Random entropy tag of each sampler's tile stream. ``dart-relaxed`` keeps the tag
#: the former ``dart`` had (0), so its tiles are bit-identical to the old ones.
_STREAM_TAG = {"dart-relaxed": 0, "uniform": 1, "cascaded": 2, "regular": 3, "dart": 4}


def scus_dart_radius(n_points: int) -> float:
    """Initial dart radius of SCUS's tile on the unit torus: ``(0.7405 / (pi N))^(1/3)``."""
    return (SCUS_DART_PACKING / (np.pi * n_points)) ** (1 / 3)


def dart_tile(n_points: int, rng: np.random.Generator, batch: int = 64) -> np.ndarray:
    """SCUS's toroidal dart throwing: exactly ``n_points`` points, radius relaxed only if needed.

    A dart (uniform in the unit cube) is kept when its distance on the unit torus to
    every kept point is at least ``r = scus_dart_radius(n_points)`` (0.206 at 27
    points); after :data:`SCUS_DART_PATIENCE` consecutive rejections ``r`` shrinks
    by 1%. The excluded volume at ``N`` points is at most ``N (4/3) pi r^3 = 0.99``
    of the torus, so darts keep landing and ``r`` is in practice never relaxed.
    Darts are drawn ``batch`` at a time and tried in order.

    Returns
    -------
    (n_points, 3) ndarray of float in [0, 1)
    """
    radius2 = scus_dart_radius(n_points) ** 2
    points = np.empty((n_points, 3))
    count = failures = 0
    while count < n_points:
        for c in rng.random((batch, 3)):
            d = np.abs(points[:count] - c)
            d = np.minimum(d, 1.0 - d)
            if count == 0 or np.min(np.einsum("pk,pk->p", d, d)) >= radius2:
                points[count] = c
                count += 1
                failures = 0
                if count == n_points:
                    break
            else:
                failures += 1
                if failures >= SCUS_DART_PATIENCE:
                    radius2 *= 0.99**2
                    failures = 0
    return points


def relaxed_dart_tile(n_points: int, rng: np.random.Generator, batch: int = 32) -> np.ndarray:
    """Relaxed toroidal dart throwing from the densest-packing radius (``dart-relaxed``).

    Darts are accepted when they are at least ``r`` from every accepted point on
    the unit torus (so the tile also has blue-noise spacing across cell faces).
    ``r`` starts at the densest-packing radius ``(6 * 0.74 / (pi N))^(1/3)`` and
    shrinks by 2% after each batch of ``batch`` darts without an acceptance: a
    better-spread tile than SCUS's (minimum toroidal distance ~0.3 at 27 points).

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
    """SCUS's lattice: ``n^3`` points at ``0, 1/n, ..., (n-1)/n`` of the cell, x fastest.

    ``n = int((S + 0.0001)^(1/3))`` and coordinate ``c / n`` computed as
    ``c * (1 / n)``, as SCUS computes them (so ``S = 27`` puts the points at 0, 1/3
    and 2/3 of each cell edge, on the cell's lower faces included); point ``i`` is
    ``(i % n, (i // n) % n, i // n^2) / n``, SCUS's order. Fewer than S points when S
    is not a cube.
    """
    n = int((samples_per_cell + 0.0001) ** (1.0 / 3.0))
    i = np.arange(n**3)
    counts = np.stack([i % n, (i // n) % n, i // (n * n)], axis=1)
    return counts * (1.0 / n)


@functools.lru_cache(maxsize=64)
def _tile(sampler: str, samples_per_cell: int, seed: int) -> np.ndarray:
    entropy = [resolve_seed(seed) & MASK64, _STREAM_TAG[sampler], samples_per_cell]
    rng = np.random.default_rng(np.random.SeedSequence(entropy))
    if sampler == "dart":
        points = dart_tile(samples_per_cell, rng)
    elif sampler == "dart-relaxed":
        points = relaxed_dart_tile(samples_per_cell, rng)
    elif sampler == "uniform":
        points = rng.random((samples_per_cell, 3))
    elif sampler == "cascaded":
        from scipy.stats import qmc  # scipy.stats costs ~0.3 s to import: only when needed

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
        ``dart`` (SCUS's toroidal dart throwing, blue noise, exactly S points),
        ``dart-relaxed`` (dart throwing from the densest-packing radius, better spread),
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
    check_sampling(sampler, samples_per_cell)
    return _tile(sampler, int(samples_per_cell), int(resolve_seed(seed)))


def cube_rotations() -> tuple[tuple[tuple[int, int, int], tuple[int, int, int]], ...]:
    """The 24 proper rotations of the cube as (permutation, signs) pairs.

    Rotation ``r`` maps a unit-cube point ``t`` to ``t'[a] = t[perm[a]]`` when
    ``signs[a] = +1`` and ``1 - t[perm[a]]`` when ``-1`` (a rotation about the cube
    centre). Index 0 is the identity; the order is fixed (lexicographic over
    permutations, then signs), so rotation indices are stable across versions.
    """
    return _CUBE_ROTATIONS


def _proper_signed_permutations():
    # det of the signed permutation matrix: the permutation's parity times the signs
    out = []
    for perm in itertools.permutations(range(3)):
        inversions = sum(perm[i] > perm[j] for i in range(3) for j in range(i + 1, 3))
        for signs in itertools.product((1, -1), repeat=3):
            if (-1) ** inversions * signs[0] * signs[1] * signs[2] > 0:
                out.append((perm, signs))
    return tuple(out)


_CUBE_ROTATIONS = _proper_signed_permutations()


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
    check_sampling(sampler, samples_per_cell)
    return _rotated(sampler, int(samples_per_cell), int(resolve_seed(seed)), bool(use_rot))
