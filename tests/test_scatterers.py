"""Tests of scatterers/: sampling, exact extraction, coherence, reproducibility, memory."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
import tracemalloc
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy import stats
from scipy.stats import qmc

import scatterers as sc
from phantoms import AcquisitionZone, Grid
from scatterers.streams import cell_keys, rotation_indices, seed_key

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(__file__).parent / "data"
SEED = 19011998
SAMPLERS = ("dart", "uniform", "cascaded", "regular", "dart-relaxed")


def thesis_grid(**kw) -> Grid:
    return replace(Grid((25.0, 25.0, 25.0), 1.0, 27, "dart", SEED, True), **kw)


def thesis_zone() -> AcquisitionZone:
    return AcquisitionZone(12.0, 1.0, 15.0, (12.5, 25.0, 12.5), -90.0, (0.0, 0.0, 1.0))


def identities(s: sc.Scatterers) -> np.ndarray:
    return s.cell_index * 1000 + s.sample_index


def sort_by_identity(s: sc.Scatterers) -> sc.Scatterers:
    return s.select(np.argsort(identities(s), kind="stable"))


def brute_force(grid: Grid, zone: AcquisitionZone) -> sc.Scatterers:
    """Every cell of the grid generated, then filtered point by point."""
    nx, ny, nz = sc.cells_per_axis(grid)
    ijk = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"), -1)
    every = sc.cell_scatterers(grid, ijk.reshape(-1, 3))
    return every.select(zone.contains(every.positions_mm))


def tilted(zone: AcquisitionZone, degrees: float, world_axis) -> AcquisitionZone:
    """The zone rotated by ``degrees`` about ``world_axis`` through its probe position."""
    from scipy.spatial.transform import Rotation

    turn = Rotation.from_rotvec(np.deg2rad(degrees) * np.asarray(world_axis, float))
    rotvec = (turn * Rotation.from_matrix(zone.rotation)).as_rotvec()
    angle = np.linalg.norm(rotvec)
    axis = tuple(float(v) for v in rotvec / angle)
    return replace(zone, angle_deg=float(np.rad2deg(angle)), axis=axis)


def random_rotation(rng) -> tuple[float, tuple[float, float, float]]:
    axis = rng.normal(size=3)
    return float(rng.uniform(-180, 180)), tuple(float(v) for v in axis / np.linalg.norm(axis))


# --- the cell grid -----------------------------------------------------------------


@pytest.mark.parametrize("sampler", SAMPLERS)
def test_every_cell_holds_samples_per_cell(sampler):
    # Definition of the model: each cell holds the tile (S points, regular: 3^3 = 27),
    # all inside the cell's closed box.
    grid = Grid((4.0, 3.0, 5.0), 0.5, 27, sampler, SEED, True)
    shape = sc.cells_per_axis(grid)
    whole = AcquisitionZone(5.0, 4.0, 3.0, (2.0, 3.0, 2.5), -90.0, (0, 0, 1))  # = the block
    s = sc.extract(grid, whole)
    counts = np.bincount(s.cell_index, minlength=int(np.prod(shape)))
    assert counts.min() == 27 and counts.max() == 27
    assert len(s) == 27 * 8 * 6 * 10
    nz, ny = shape[2], shape[1]
    ijk = np.stack([s.cell_index // (nz * ny), (s.cell_index // nz) % ny, s.cell_index % nz], 1)
    rel = s.positions_mm / 0.5 - ijk
    assert rel.min() >= 0.0 and rel.max() <= 1.0
    assert len(np.unique(identities(s))) == len(s)  # no scatterer twice


def test_thesis_zone_counts_match_volume_times_density():
    # Thesis zone: 12 x 1 x 15 mm = 180 mm^3 at 27 / mm^3 -> 4860 expected. Its lateral
    # faces cut 2 x 15 cells in half (world z = 6.5 and 18.5): those 30 boundary cells
    # bound |N - 4860| by 30 * 27; with 24 random rotations each half cell holds
    # 13.5 +- ~1, so the total is 4860 +- ~6 (we allow 30 = 5 sigma).
    s = sc.extract(thesis_grid(), thesis_zone())
    assert abs(len(s) - 4860) <= 30 * 27
    assert abs(len(s) - 4860) <= 30
    counts = sc.cell_counts(s.in_probe_frame(thesis_zone()), thesis_zone(), bins="full")
    # Thesis Table 4.7, reference: 27.0 +- 0.0 in the full cells, 13.5 +- 0.96 at the border.
    assert counts.counts.shape == (13, 15)
    assert counts.mean == 27.0 and counts.std == 0.0
    border = sc.cell_counts(s.in_probe_frame(thesis_zone()), thesis_zone(), bins="partial")
    assert abs(border.mean - 13.5) < 1.0
    assert 0.3 < border.std < 2.0
    assert border.total == len(s)


def test_regular_is_never_rotated():
    # SCUS: regular lattice cells are not rotated even with UseRot; 30 -> floor(30^(1/3))^3 = 27.
    grid = Grid((3.0, 3.0, 3.0), 1.0, 30, "regular", SEED, True)
    s = sc.extract(grid, AcquisitionZone(3, 3, 3, (1.5, 3.0, 1.5)))
    assert len(s) == 27 * 27
    frac = np.round((s.positions_mm % 1.0) * 3, 9)  # SCUS's lattice at m / 3 = 0, 1/3, 2/3
    np.testing.assert_array_equal(np.unique(frac), [0.0, 1.0, 2.0])
    assert np.all(s.sample_index < 27)


def test_rotations_are_uniform_over_24():
    # 10^4 cells, each rotation expected 1/24: counts within 5 sigma of the binomial mean;
    # and the 24 matrices are distinct proper rotations (group of the cube, order 24).
    keys = cell_keys(seed_key(SEED), np.arange(10_000))
    counts = np.bincount(rotation_indices(keys), minlength=24)
    mean, sigma = 10_000 / 24, np.sqrt(10_000 / 24 * (1 - 1 / 24))
    assert np.all(np.abs(counts - mean) < 5 * sigma)
    mats = set()
    for perm, signs in sc.cube_rotations():
        m = np.zeros((3, 3), int)
        m[range(3), perm] = signs
        assert round(np.linalg.det(m)) == 1
        mats.add(m.tobytes())
    assert len(mats) == 24 and sc.cube_rotations()[0] == ((0, 1, 2), (1, 1, 1))


def test_amplitudes_are_standard_normal_times_weight():
    # N(0, 1): Kolmogorov-Smirnov distance below the 1e-3 critical value 1.95 / sqrt(N).
    grid = Grid((10.0, 10.0, 10.0), 0.5, 27, "dart", SEED, True)
    zone = AcquisitionZone(10, 10, 10, (5.0, 10.0, 5.0))
    plain = sc.extract(grid, zone)
    d = stats.kstest(plain.amplitudes, "norm").statistic
    assert d < 1.95 / np.sqrt(len(plain))
    # weight 10 where x < 5 (e.g. phantoms' Cube objects weigh 10): exactly 10 x the draw.
    weighted = sc.extract(grid, zone, weight=lambda p: np.where(p[:, 0] < 5.0, 10.0, 1.0))
    np.testing.assert_array_equal(weighted.positions_mm, plain.positions_mm)
    w = np.where(plain.positions_mm[:, 0] < 5.0, 10.0, 1.0)
    np.testing.assert_array_equal(weighted.amplitudes, plain.amplitudes * w)


# --- samplers ----------------------------------------------------------------------


def expected_uniform_cd2(n: int, d: int = 3) -> float:
    # E[CD^2] of n i.i.d. uniform points (Hickernell's centred L2 discrepancy, which
    # scipy.stats.qmc.discrepancy returns squared): ((5/4)^d - (13/12)^d) / n (analytic).
    return ((5 / 4) ** d - (13 / 12) ** d) / n


def lattice_l2star2(n_side: int, d: int = 3) -> float:
    # Warnock's formula for the squared L2-star discrepancy; SCUS's lattice (0, 1/n, ...,
    # (n-1)/n on each axis) is a product set, so both sums factor over the axes (analytic).
    a = np.arange(n_side) / n_side
    s1 = np.sum(1 - a**2)
    s2 = np.sum(1 - np.maximum.outer(a, a))
    n = n_side**d
    return 3.0**-d - 2.0 ** (1 - d) / n * s1**d + s2**d / n**2


@pytest.mark.parametrize("dart", ["dart", "dart-relaxed"])
@pytest.mark.parametrize("n", [27, 64, 125])
def test_sampler_discrepancy_ordering(n, dart):
    cd = {s: qmc.discrepancy(np.array(sc.tile(s, n, SEED))) for s in (dart, "uniform", "cascaded")}
    uniform_mean = expected_uniform_cd2(n)
    # blue noise (dart) well below i.i.d. uniform; scrambled Sobol below dart.
    assert cd[dart] < 0.75 * uniform_mean
    assert cd["cascaded"] < cd[dart]
    # the uniform tile is one i.i.d. draw: within a factor 3 of its expectation.
    assert uniform_mean / 3 < cd["uniform"] < 3 * uniform_mean
    # regular: its discrepancy is the lattice's closed form (it is NOT below uniform for
    # n >= 27 in 3-D: a lattice's discrepancy decays as n^(-1/3), i.i.d. points as n^(-1/2)).
    side = round(n ** (1 / 3))
    regular = np.array(sc.tile("regular", n, SEED))
    l2star = qmc.discrepancy(regular, method="L2-star")  # scipy returns the root here
    assert l2star == pytest.approx(np.sqrt(lattice_l2star2(side)), rel=1e-9)


def min_toroidal_distance(points: np.ndarray) -> float:
    d = np.abs(points[:, None] - points[None])
    d = np.sqrt((np.minimum(d, 1 - d) ** 2).sum(-1))
    np.fill_diagonal(d, np.inf)
    return float(d.min())


def test_relaxed_dart_tile_is_well_spread_on_the_torus():
    # Relaxed dart throwing keeps a minimum toroidal distance close to the densest
    # packing radius (6 * 0.74 / (pi n))^(1/3) ~ 0.373 for n = 27 (we accept > 0.25).
    pts = np.array(sc.tile("dart-relaxed", 27, SEED))
    assert len(pts) == 27 and min_toroidal_distance(pts) > 0.25
    assert pts.min() >= 0.0 and pts.max() < 1.0


def test_dart_tile_has_scus_spacing():
    # reference/scus.md: SCUS's dart radius is (0.7405 / (pi N))^(1/3) = 0.206 at N = 27,
    # never relaxed at 27 points, and the smallest toroidal distance of its tiles is
    # 0.207-0.216. Ours: >= the radius by construction, median of 8 seeds in SCUS's range,
    # none beyond 0.24 (over 300 seeds 0.206-0.238, 90% below 0.216).
    radius = (0.7405 / (np.pi * 27)) ** (1 / 3)
    assert sc.tiles.scus_dart_radius(27) == pytest.approx(radius, rel=1e-15)
    assert radius == pytest.approx(0.206, abs=5e-4)
    mins = [min_toroidal_distance(np.array(sc.tile("dart", 27, seed))) for seed in range(1, 9)]
    assert min(mins) >= radius and max(mins) < 0.24
    assert 0.207 <= np.median(mins) <= 0.216
    for n in (8, 125, 1000):  # never relaxed: the radius holds at any N
        pts = np.array(sc.tile("dart", n, SEED))
        assert len(pts) == n and min_toroidal_distance(pts) >= sc.tiles.scus_dart_radius(n)


def mean_nn_distance(sampler: str, seed: int) -> float:
    """Mean nearest-neighbour distance (mm) of the thesis zone's scatterers, their
    neighbours taken among all the block's scatterers (no truncation at the zone faces)."""
    from scipy.spatial import cKDTree

    grid = thesis_grid(sampler=sampler, fixed_seed=seed)
    zone = thesis_zone()
    around = sc.extract(grid, zone.grown((2.0, 2.0, 2.0)))
    dist, _ = cKDTree(around.positions_mm).query(sc.extract(grid, zone).positions_mm, k=2)
    return float(dist[:, 1].mean())


def test_dart_nearest_neighbour_distance_matches_scus():
    # reference/scus.md and issue 15: over 8 seeds, thesis zone, 1 mm cells, 27/cell,
    # SCUS 0.228 +- 0.007 mm; sonofem's earlier tile (now dart-relaxed) 0.252 +- 0.005.
    # The mean over our 8 seeds must fall in SCUS's band and its spread be comparable;
    # dart-relaxed must stay outside it (measured here: 0.2270 +- 0.0079, 0.2525 +- 0.0049).
    dart = [mean_nn_distance("dart", seed) for seed in range(1, 9)]
    assert 0.228 - 0.007 <= np.mean(dart) <= 0.228 + 0.007
    assert 0.003 <= np.std(dart) <= 0.012
    relaxed = [mean_nn_distance("dart-relaxed", seed) for seed in range(1, 9)]
    assert np.mean(relaxed) == pytest.approx(0.252, abs=0.005)


# --- extraction: exactness and coherence --------------------------------------------


@pytest.mark.parametrize("cell_mm", [0.25, 0.5, 1.0, 2.0])
@pytest.mark.parametrize(("sampler", "use_rot"), [("dart", True), ("cascaded", False)])
def test_extraction_equals_brute_force(cell_mm, sampler, use_rot):
    # Random rotated zones (some crossing the block's faces) against a scan of every
    # cell: same scatterers, bit-identical. SCUS's 0.7 mm lattice mapping misses up to
    # 64% at 0.5 mm cells (reference/scus.md); here 0 must be missed.
    rng = np.random.default_rng(int(cell_mm * 100))
    grid = Grid((8.0, 8.0, 8.0), cell_mm, 8, sampler, SEED, use_rot)
    everything = brute_force(grid, AcquisitionZone(8, 8, 8, (4.0, 8.0, 4.0)))
    non_empty = 0
    for _ in range(8):
        angle, axis = random_rotation(rng)
        zone = AcquisitionZone(
            float(rng.uniform(0.3, 6)),
            float(rng.uniform(0.2, 3)),
            float(rng.uniform(0.5, 7)),
            tuple(float(v) for v in rng.uniform(0.5, 7.5, 3)),
            angle,
            axis,
        )
        got = sort_by_identity(sc.extract(grid, zone))
        want = sort_by_identity(everything.select(zone.contains(everything.positions_mm)))
        non_empty += len(want) > 0
        np.testing.assert_array_equal(identities(got), identities(want))
        np.testing.assert_array_equal(got.positions_mm, want.positions_mm)
        np.testing.assert_array_equal(got.amplitudes, want.amplitudes)
    assert non_empty >= 6  # the comparison is not vacuous (thin zones may hold none)


def test_scatterers_on_the_zone_faces_are_decided_like_zone_contains():
    # SCUS's regular 2^3 lattice at 0 / 0.5 of each cell and zones whose six faces pass
    # through lattice planes: boundary points are decided exactly as zone.contains does.
    grid = Grid((6.0, 6.0, 6.0), 1.0, 8, "regular", SEED, True)
    # Angle 0: the rotation is exactly the identity, so every face point is kept (closed
    # box): 5 (x: 1..3) x 7 (y: 2..5) x 6 (z: 1..3.5) = 210 (analytic).
    exact = AcquisitionZone(2.5, 3.0, 2.0, (1.0, 3.5, 2.25), 0.0, (0.0, 0.0, 1.0))
    assert len(sc.extract(grid, exact)) == 210
    # Angle -90: cos(90 deg) = 6e-17 in the rotation matrix would tip face points out;
    # zone.face_epsilon_mm keeps them, as SCUS keeps them: 8 (y: 2..5.5) x 5 (x: 1..3) x
    # 6 (z: 1..3.5) = 240 (analytic), and extraction agrees with zone.contains point for point.
    turned = AcquisitionZone(2.5, 2.0, 3.5, (2.0, 5.5, 2.25))
    assert len(sc.extract(grid, turned)) == 240
    for zone in (exact, turned):
        got = sort_by_identity(sc.extract(grid, zone))
        want = sort_by_identity(brute_force(grid, zone))
        np.testing.assert_array_equal(identities(got), identities(want))


def test_fast_zone_contains_equals_zone_contains():
    # Random points, plus points placed on the faces and corners (the tolerance band).
    rng = np.random.default_rng(7)
    for _ in range(5):
        angle, axis = random_rotation(rng)
        zone = AcquisitionZone(4.0, 1.0, 6.0, tuple(rng.uniform(2, 8, 3)), angle, axis)
        local = rng.uniform(-1, 1, (20_000, 3)) * [4.0, 1.0, 4.0] + [0.0, 0.0, 3.0]
        local[:5000, 0] = rng.choice([-2.0, 2.0], 5000)  # on the lateral faces
        local[5000:8000, 2] = rng.choice([0.0, 6.0], 3000)  # on the face and the far end
        local[8000:9000] = rng.choice([-1.0, 1.0], (1000, 3)) * [2.0, 0.5, 3.0] + [0, 0, 3.0]
        points = zone.probe_to_world(local)
        fast = sc.zone_contains(zone, points)
        np.testing.assert_array_equal(fast, zone.contains(points))
        assert 0 < fast.sum() < len(points)


def test_intersecting_cells_are_exactly_the_touching_cells():
    # Separating-axis test vs a direct check: a cell touches the zone iff the convex hull
    # test by linear programming finds a common point (scipy.optimize.linprog).
    from scipy.optimize import linprog

    grid = Grid((6.0, 6.0, 6.0), 1.0, 1, "uniform", SEED, True)
    zone = AcquisitionZone(3.0, 0.5, 4.0, (3.1, 5.2, 2.9), 33.0, (0.3, 0.9, -0.4))
    shape = sc.cells_per_axis(grid)
    found = {tuple(c) for b in sc.intersecting_cells(zone, shape, grid.cell_dim_mm) for c in b}
    rot, half, centre = zone.rotation, zone.half_extents_mm, zone.centre_mm
    assert 0 < len(found) < 6**3
    for i, j, k in np.ndindex(*shape):
        # find p in the cell with |R^T (p - c)| <= half: feasibility LP in p.
        a_ub = np.vstack([rot.T, -rot.T])
        b_ub = np.concatenate([half + rot.T @ centre, half - rot.T @ centre])
        res = linprog(
            np.zeros(3), A_ub=a_ub, b_ub=b_ub, bounds=[(i, i + 1), (j, j + 1), (k, k + 1)]
        )
        assert ((i, j, k) in found) == (res.status == 0), (i, j, k)


@pytest.mark.parametrize(
    "moved",
    [
        lambda z: z.moved(0.6 * z.lateral_direction),  # probe slid 0.6 mm (SCUS check)
        lambda z: replace(z, angle_deg=z.angle_deg + 5.0),  # tilted 5 degrees in plane
        lambda z: tilted(z, 5.0, (1.0, 0.0, 0.0)),  # tilted 5 degrees out of plane
        lambda z: tilted(z, 5.0, (0.0, 1.0, 0.0)),  # turned 5 degrees about its axis
    ],
)
def test_overlapping_zones_give_bit_identical_scatterers(moved):
    # Coherence: a scatterer inside both zones has identical bits in both extractions,
    # and the overlap is exactly the scatterers of one zone that the other contains.
    grid = thesis_grid(cell_dim_mm=0.5)
    a = thesis_zone()
    b = moved(a)
    sa, sb = sc.extract(grid, a), sc.extract(grid, b)
    ia, ib = identities(sa), identities(sb)
    common, pa, pb = np.intersect1d(ia, ib, return_indices=True)
    assert len(common) > 1000
    np.testing.assert_array_equal(sa.positions_mm[pa], sb.positions_mm[pb])
    np.testing.assert_array_equal(sa.amplitudes[pa], sb.amplitudes[pb])
    assert len(common) == int(b.contains(sa.positions_mm).sum())


def test_zone_partly_outside_is_clipped_to_the_block():
    # A zone sticking out of the top face: only scatterers of the block, none missed.
    grid = Grid((10.0, 10.0, 10.0), 1.0, 8, "dart", SEED, True)
    zone = AcquisitionZone(4.0, 2.0, 6.0, (5.0, 12.0, 5.0))  # depth 0..2 mm above the block
    s = sc.extract(grid, zone)
    want = brute_force(grid, zone)
    assert len(s) == len(want) and s.positions_mm[:, 1].max() <= 10.0
    # 4 x 2 x 4 mm inside: 32 mm^3 of whole cells at 8 per cell = 256 exactly.
    assert len(s) == 256


# --- reproducibility ---------------------------------------------------------------

_DIGEST = """
import hashlib, numpy as np, scatterers as sc
from phantoms import AcquisitionZone, Grid
s = sc.extract(Grid((25.0, 25.0, 25.0), 1.0, 27, "dart", {seed}, True),
               AcquisitionZone(12.0, 1.0, 15.0, (12.5, 25.0, 12.5)))
print(hashlib.sha256(s.positions_mm.tobytes() + s.amplitudes.tobytes()
                     + s.cell_index.tobytes()).hexdigest())
"""


def digest(s: sc.Scatterers) -> str:
    data = s.positions_mm.tobytes() + s.amplitudes.tobytes() + s.cell_index.tobytes()
    return hashlib.sha256(data).hexdigest()


def test_same_seed_same_scatterers_across_processes():
    # A fresh interpreter (empty caches, new tile) must produce the same bytes.
    here = digest(sc.extract(thesis_grid(), thesis_zone()))
    out = subprocess.run(
        [sys.executable, "-c", _DIGEST.format(seed=SEED)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    )
    assert out.stdout.strip() == here


def test_different_seed_different_scatterers():
    a = sc.extract(thesis_grid(), thesis_zone())
    b = sc.extract(thesis_grid(fixed_seed=SEED + 1), thesis_zone())
    assert not np.array_equal(
        np.array(sc.tile("dart", 27, SEED)), np.array(sc.tile("dart", 27, SEED + 1))
    )
    n = min(len(a), len(b))
    # independent N(0, 1) draws: correlation ~ N(0, 1/sqrt(n)); |r| < 0.1 is > 6 sigma.
    assert abs(np.corrcoef(a.amplitudes[:n], b.amplitudes[:n])[0, 1]) < 0.1
    assert not np.array_equal(a.positions_mm[:n], b.positions_mm[:n])


REGRESSION_FILES = {
    "dart": "scatterers_thesis_zone.json",
    # the former "dart" tile, unchanged since before issue 15 (file not regenerated)
    "dart-relaxed": "scatterers_thesis_zone_dart_relaxed.json",
}


@pytest.mark.parametrize("sampler", list(REGRESSION_FILES))
def test_matches_regression_file(sampler):
    # tests/data/scatterers_thesis_zone*.json pin the stream definitions (tile, rotation,
    # amplitude) across versions. Regenerate (only on a deliberate change) with:
    #   .venv/bin/python -m tests.test_scatterers   (see write_regression_file below)
    ref = json.loads((DATA / REGRESSION_FILES[sampler]).read_text())
    s = sc.extract(thesis_grid(sampler=sampler), thesis_zone())
    assert len(s) == ref["count"]
    first = np.argsort(identities(s))[: len(ref["cell_index"])]
    np.testing.assert_array_equal(s.cell_index[first], ref["cell_index"])
    np.testing.assert_array_equal(s.sample_index[first], ref["sample_index"])
    np.testing.assert_allclose(s.positions_mm[first], ref["positions_mm"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(s.amplitudes[first], ref["amplitudes"], rtol=1e-12, atol=1e-12)
    assert float(np.sum(s.amplitudes)) == pytest.approx(ref["amplitude_sum"], abs=1e-9)


def test_time_based_seed_is_fixed_within_a_process():
    # FixedSeed = -1: one seed per process, so two frames of a run are coherent.
    a = sc.extract(thesis_grid(fixed_seed=-1), thesis_zone())
    b = sc.extract(thesis_grid(fixed_seed=-1), thesis_zone())
    assert sc.resolve_seed(-1) == sc.resolve_seed(-1) != -1
    np.testing.assert_array_equal(a.amplitudes, b.amplitudes)


# --- memory ------------------------------------------------------------------------


def peak_mb(grid: Grid, zone: AcquisitionZone) -> tuple[float, int]:
    sc.rotated_tiles(grid.sampler, grid.samples_per_cell, grid.fixed_seed, grid.use_rot)
    tracemalloc.start()
    try:
        s = sc.extract(grid, zone)
        return tracemalloc.get_traced_memory()[1] / 1e6, len(s)
    finally:
        tracemalloc.stop()


def test_terascale_grid_uses_the_memory_of_the_zone():
    # 1 m cube at 0.1 mm cells = 10^12 cells (SCUS: ~40 bytes per cell = 40 TB). The
    # thesis zone at 8 per cell holds 12 x 1 x 15 mm^3 x 8000 / mm^3 = 1.44 M scatterers
    # (~63 MB of output). Peak must stay under 200 MB and equal, within 5%, the peak of
    # the same zone on a 25 mm grid (memory depends on the zone, not on the grid).
    big = Grid((1000.0, 1000.0, 1000.0), 0.1, 8, "dart", SEED, True)
    assert big.n_cells == 10**12
    zone_big = AcquisitionZone(12.0, 1.0, 15.0, (500.0, 1000.0, 500.0))
    peak_big, n_big = peak_mb(big, zone_big)
    small = replace(big, dimension_mm=(25.0, 25.0, 25.0))
    peak_small, n_small = peak_mb(small, AcquisitionZone(12.0, 1.0, 15.0, (12.5, 25.0, 12.5)))
    assert n_big == n_small == 1_440_000  # the zone's faces fall on cell faces
    assert peak_big < 200.0
    assert peak_big == pytest.approx(peak_small, rel=0.05)


def write_regression_file() -> None:
    """Regenerate tests/data/scatterers_thesis_zone*.json (only on a deliberate change)."""
    for sampler, name in REGRESSION_FILES.items():
        write_one_regression_file(sampler, DATA / name)


def write_one_regression_file(sampler: str, path: Path) -> None:
    """The thesis zone's count, amplitude sum and first 40 scatterers to ``path``."""
    s = sc.extract(thesis_grid(sampler=sampler), thesis_zone())
    first = np.argsort(identities(s))[:40]
    out = {
        "command": ".venv/bin/python -m tests.test_scatterers",
        "count": len(s),
        "amplitude_sum": float(np.sum(s.amplitudes)),
        "cell_index": s.cell_index[first].tolist(),
        "sample_index": s.sample_index[first].tolist(),
        "positions_mm": s.positions_mm[first].tolist(),
        "amplitudes": s.amplitudes[first].tolist(),
    }
    path.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {path}: {len(s)} scatterers ({sampler})")


if __name__ == "__main__":
    write_regression_file()


def test_celldim_message_of_the_api_suggests_exact_divisors():
    # issue 12: 0.7 mm on 40 x 30 x 40 mm suggested 0.7018 (not a divisor of 30); every
    # suggestion must now divide every dimension (checked with scatterers' own rule)
    import re

    from phantoms import SceneError, load_scene
    from scatterers.cells import cells_per_axis

    grid = replace(load_scene(ROOT / "examples" / "thesis_homogeneous.json").grid,
                   dimension_mm=(40.0, 30.0, 40.0), cell_dim_mm=0.7)
    with pytest.raises(SceneError) as err:
        cells_per_axis(grid)
    tail = str(err.value).split("Dimension:")[-1]
    suggested = [float(v) for v in re.findall(r"\d+\.?\d*", tail)]
    assert len(suggested) >= 2
    for cell in suggested:
        assert min(cells_per_axis(replace(grid, cell_dim_mm=cell))) >= 1
