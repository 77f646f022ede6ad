"""The precomputed neo-Hookean real-time response (issue 26, :mod:`fem.reduced`).

One small fast scene (tests/test_auto_model.py's: a 10 x 6 x 10 mm block, 50 kPa,
nu 0.45, a 4 x 1 mm footprint with the default 5 mm rounded face, ``fast``), trained
over slides -1, 0, 1 mm x depths 0 .. 1.5 mm every 0.25 mm, lattice 0.25 mm, with its
two validation paths (slides -0.5 and 0.5 mm). Its ``auto`` switch depth is about
0.40 mm (the linear compression reaches fem.models.AUTO_MAX_COMPRESSION there; measured
0.399-0.403 mm across the slides), so frames below it are linear and above it
neo-Hookean, as the full default frame's.
"""

import numpy as np
import pytest

import phantoms as ph
from fem.reduced import cache as reduced_cache
from fem.reduced.response import stencil
from fem.reduced.train import scene_at, train
from phantoms import SceneError
from sonofem import pipeline, realtime, realtime_reduced
from tests.test_auto_model import small

SLIDES_MM = (-1.0, 0.0, 1.0)
MAX_DEPTH_MM = 1.5
GOAL_MM, GOAL_FORCE = 0.050, 0.01  # issue 26's goal: 50 um (max scatterer position), 1 % force


def small_scene():
    return ph.parse_scene(small(1.0))


@pytest.fixture(scope="module")
def response():
    return train(small_scene(), SLIDES_MM, MAX_DEPTH_MM, depth_step_mm=0.25, spacing_mm=0.25,
                 validate=True, progress=lambda text: None)


def full_default_frame(scene, centre, depth):
    return pipeline.simulate(scene_at(scene, centre), depth_mm=depth)


def test_stencil_is_exact_for_cubics():
    # analytic: 4-point Lagrange interpolation reproduces any cubic; 2-point any line
    nodes = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 2.5])
    for x in (0.1, 0.74, 1.3, 2.41):
        idx, w = stencil(nodes, x, "cubic")
        assert w.sum() == pytest.approx(1.0, abs=1e-14)
        assert w @ (nodes[idx] ** 3 - 2 * nodes[idx]) == pytest.approx(x ** 3 - 2 * x, abs=1e-12)
        idx, w = stencil(nodes, x, "linear")
        assert len(idx) == 2 and w @ (3 * nodes[idx] + 1) == pytest.approx(3 * x + 1, abs=1e-13)
    idx, w = stencil(nodes, 1.5, "cubic")
    assert w[idx == 3] == 1.0 and np.count_nonzero(w) == 1  # on a node: that snapshot alone


def test_kernel_is_exact_for_linear_fields():
    # analytic: trilinear interpolation reproduces an affine field; NaN off the lattice
    from fem.reduced.response import _kernel

    blend = _kernel().blend  # numba's import, its DeprecationWarning silenced there

    rng = np.random.default_rng(0)
    origin, step, shape = np.array([-1.0, 0.0, -2.0]), np.array([0.25, 0.5, 0.2]), (9, 7, 21)
    axes = [origin[a] + step[a] * np.arange(shape[a]) for a in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1)
    A = rng.normal(size=(3, 3))
    values = np.stack([grid @ A.T, 2 * grid @ A.T + 1.0], axis=3).astype(np.float32)
    pts = origin + (step * (np.array(shape) - 1)) * rng.random((200, 3))
    pts[0] = [10.0, 0.0, 0.0]
    out = np.empty_like(pts)
    blend(values, origin, 1 / step, pts, np.array([0, 1]), np.array([0.25, 0.5]), out)
    expect = 0.25 * pts @ A.T + 0.5 * (2 * pts @ A.T + 1.0)
    assert np.isnan(out[0]).all()
    np.testing.assert_allclose(out[1:], expect[1:], atol=2e-5)  # float32 snapshots


@pytest.mark.parametrize("seed", [0])
def test_off_grid_frames_match_the_full_default_frame(response, seed):
    # 5 random off-grid poses plus one below auto's switch depth: the reduced frame against
    # pipeline.simulate with FEM.Model auto at the same pose. Goal: issue 26 (50 um, 1 %,
    # the same scatterers within 1 %). Measured on this scene: 2-9 um, <= 0.4 % force,
    # 0-0.5 % of the scatterers differing (benchmarks/bench_reduced.py on the thesis scene
    # is in docs/bench-realtime.md).
    scene = small_scene()
    rng = np.random.default_rng(seed)
    poses = [(float(rng.uniform(-1, 1)), float(rng.uniform(0.45, MAX_DEPTH_MM)))
             for _ in range(5)] + [(0.3, 0.2)]
    for s, d in poses:
        assert not np.isclose(np.asarray(SLIDES_MM), s).any()  # off the training grid
        centre = response.centre_of(s)
        frame = realtime.frame_at(scene, response, centre, d)  # dispatches on the response
        full = full_default_frame(scene, centre, d)
        assert frame.deformation.fem_model == getattr(full.deformation, "fem_model", "linear")
        assert frame.deformation.kind.endswith("reduced")
        r = realtime_reduced.compare_frames(frame, full)
        assert r["max_position_mm"] <= GOAL_MM, (s, d, r)
        assert r["force_rel"] <= GOAL_FORCE, (s, d, r)
        assert r["differing_fraction"] <= 0.01, (s, d, r)
        assert r["common"] > 400
        # the recorded bound (validated at the midpoints between training nodes, over the
        # lattice box) holds at these poses too: the indicator is checked against full solves
        assert frame.deformation.error_bound_mm == response.error_bound_mm
        assert r["max_position_mm"] <= response.error_bound_mm, (s, d, r)
        assert r["force_rel"] <= max(response.force_error_rel, 1e-3), (s, d, r)
    assert 0 < response.error_bound_mm <= GOAL_MM
    assert 0 < response.force_error_rel <= GOAL_FORCE


def small_inclusion_scene():
    """The small scene with a 10x stiffer 2 mm cube 1.5 mm under the face (as the thesis
    inclusion scene's 500 against 50 kPa, examples/thesis_inclusion.json)."""
    data = small(1.0)
    data["Grid"]["WeightingObject"]["GeomObj"] = [
        {"Type": "Cube", "Name": "inclusion", "Position": {"x": 5, "y": 3.5, "z": 5},
         "Size": 2, "Value": 10, "E": 500, "nu": 0.45}]
    return ph.parse_scene(data)


@pytest.mark.filterwarnings("ignore:inclusion .* is not resolved by the mesh")
def test_off_grid_frames_match_the_full_default_frame_with_a_stiff_inclusion():
    # issue 26's verification on an inclusion scene, small: the stiff cube's edges move
    # through the probe-frame lattice as the probe slides, so the slide step sets the error.
    # Measured 2026-12-22 on these 6 poses (throw-away script, the module's training and
    # pipeline.simulate as here): slides every 1 mm (the homogeneous test's grid) miss the
    # goal, 12-66 um, <= 0.21 % force, <= 1.48 % of the scatterers differing, validated bound
    # 74.5 um / 1.23 % (the bound flags it); every 0.5 mm (this test): 12.8-22.7 um,
    # <= 0.22 % force, <= 0.84 % differing, bound 49.7 um / 1.12 %. Asserted: the goal
    # (50 um, 1 % force: 2.2x and 4.5x the measured margin); differing <= 2 % (about 470
    # scatterers in this zone, so one scatterer is 0.2 %: 0.84 % is 4 of them); the
    # recorded bound holds at every pose. benchmarks/bench_reduced.py --scene
    # examples/thesis_inclusion.json: docs/bench-realtime.md "Inclusion and breast scenes".
    scene = small_inclusion_scene()
    slides = (-1.0, -0.5, 0.0, 0.5, 1.0)
    response = train(scene, slides, MAX_DEPTH_MM, depth_step_mm=0.25, spacing_mm=0.25,
                     validate=True, progress=lambda text: None)
    assert 0 < response.error_bound_mm <= 0.06 and 0 < response.force_error_rel <= 0.015
    rng = np.random.default_rng(0)
    poses = [(float(rng.uniform(-1, 1)), float(rng.uniform(0.45, MAX_DEPTH_MM)))
             for _ in range(5)] + [(0.3, 0.2)]
    worst = 0.0
    for s, d in poses:
        assert not np.isclose(np.asarray(slides), s).any()
        centre = response.centre_of(s)
        frame = realtime.frame_at(scene, response, centre, d)
        full = full_default_frame(scene, centre, d)
        assert frame.deformation.fem_model == getattr(full.deformation, "fem_model", "linear")
        r = realtime_reduced.compare_frames(frame, full)
        assert r["max_position_mm"] <= GOAL_MM, (s, d, r)
        assert r["force_rel"] <= GOAL_FORCE, (s, d, r)
        assert r["differing_fraction"] <= 0.02, (s, d, r)
        assert r["common"] > 400
        assert r["max_position_mm"] <= response.error_bound_mm, (s, d, r)
        assert r["force_rel"] <= max(response.force_error_rel, 1e-3), (s, d, r)
        worst = max(worst, r["max_position_mm"])
    assert worst > 0.005  # the inclusion is felt: not a homogeneous scene's few um


def test_frames_at_training_poses_are_the_training_solves(response):
    # at a training node the interpolation is that snapshot alone: the full frame to the
    # lattice's trilinear interpolation (0.25 mm spacing; measured 2-5 um on this scene)
    scene = small_scene()
    centre = response.centre_of(1.0)
    frame = realtime.frame_at(scene, response, centre, 1.0)
    full = full_default_frame(scene, centre, 1.0)
    # the same model and mesh, another load path (stops 0.25 .. 1.5 mm vs 1 mm): equal to
    # the Newton and contact-set tolerances
    assert frame.force_n == pytest.approx(full.force_n, rel=1e-3)
    assert realtime_reduced.compare_frames(frame, full)["max_position_mm"] < 0.02


def test_frame_scatterers_are_those_of_deformed_frame(response):
    # the reduced frame's own steps 2-5 (the field only where a scatterer can land, on the
    # response's region scatterers) against scatterers.deformed_frame (every scatterer of
    # the zone grown by the global bound, generated per frame) with the same field: the
    # same scatterers, positions to round-off (the stencil is summed per lattice node
    # first), amplitudes equal; neo-Hookean poses and one below auto's switch depth
    import scatterers

    scene = small_scene()
    for s, d in ((-0.73, 1.31), (0.18, 0.9), (0.95, 1.5), (0.3, 0.2)):
        centre = response.centre_of(s)
        zone = realtime.zone_at(scene, centre)
        dfm = response.deformation(centre, d)
        ours, zone_ours = realtime_reduced.deformed_scatterers(scene, zone, dfm)
        ref, zone_ref = scatterers.deformed_frame(scene.grid, zone, dfm.displacement_at,
                                                  dfm.max_abs_displacement_mm,
                                                  weight=scene.phantom.weight)
        np.testing.assert_array_equal(zone_ours.position_mm, zone_ref.position_mm)
        a, b = np.lexsort(ours.identity.T), np.lexsort(ref.identity.T)
        assert len(ours) == len(ref) > 400
        np.testing.assert_array_equal(ours.identity[a], ref.identity[b])
        np.testing.assert_allclose(ours.positions_mm[a], ref.positions_mm[b], rtol=0, atol=1e-12)
        np.testing.assert_array_equal(ours.amplitudes[a], ref.amplitudes[b])


def test_mirrored_slides_are_the_trained_ones(response):
    # the small scene is symmetric about the footprint's lateral plane: the module's
    # response took slide +1 mm as the mirror image of -1 mm; trained on its own it is the
    # same to float32 (measured 0.0 mm: the mesh rule is mirror-symmetric)
    from fem.reduced.train import mirror_plane

    scene = small_scene()
    assert mirror_plane(scene)
    alone = train(scene, [1.0], MAX_DEPTH_MM, depth_step_mm=0.25, spacing_mm=0.25,
                  validate=False, progress=lambda text: None)
    D = len(response.depths_mm)
    assert alone.nonlinear.shape[:3] == response.nonlinear.shape[:3]
    np.testing.assert_allclose(alone.nonlinear[..., 1:, :], response.nonlinear[..., 2 * D + 1:, :],
                               rtol=0, atol=1e-5)
    np.testing.assert_allclose(alone.linear_unit[..., 0, :], response.linear_unit[..., 2, :],
                               rtol=0, atol=1e-6)
    np.testing.assert_allclose(alone.force_n[0], response.force_n[2], rtol=1e-9)


def test_poses_outside_the_envelope_are_refused(response):
    scene = small_scene()
    with pytest.raises(SceneError, match=r"slide 1.5 mm is outside the -1 \.\. 1 mm"):
        realtime.frame_at(scene, response, response.centre_of(1.5), 1.0)
    with pytest.raises(SceneError, match=r"depth 1.6 mm is outside the 0 \.\. 1.5 mm"):
        realtime.frame_at(scene, response, response.centre_of(0.0), 1.6)
    c = np.array(response.centre_of(0.0))
    c[1 if response.lateral_axis == 0 else 0] += 0.5  # across the slide line
    with pytest.raises(SceneError, match="lateral axis only"):
        realtime.frame_at(scene, response, tuple(c), 1.0)


def test_depth_zero_is_the_reference_frame(response):
    scene = small_scene()
    frame = realtime.frame_at(scene, response, response.centre_of(0.4), 0.0)
    ref = pipeline.simulate(scene_at(scene, response.centre_of(0.4)), deform=False, depth_mm=0.0)
    assert frame.force_n == 0.0
    np.testing.assert_array_equal(frame.scatterers.positions_mm, ref.scatterers.positions_mm)


def test_auto_rule_picks_the_response():
    # linear compression of this scene: 0.0085 at 0.05 mm, 0.207 at 1 mm
    # (tests/test_auto_model.py), either side of fem.models.AUTO_MAX_COMPRESSION 0.07
    scene = small_scene()
    assert not realtime_reduced.wants_nonlinear(scene, 0.05)
    assert realtime_reduced.wants_nonlinear(scene, 1.0)
    linear = ph.parse_scene(small(1.0, Model="linear"))
    assert not realtime_reduced.wants_nonlinear(linear, 1.0)


def test_cache_round_trip_and_damaged_entries_are_trained_again(tmp_path):
    scene = small_scene()
    lines = []
    kwargs = dict(depth_step_mm=0.5, spacing_mm=0.5, validate=False, cache_dir=tmp_path,
                  progress=lines.append)
    first = reduced_cache.reduced_response(scene, [0.0], 1.0, **kwargs)
    (path,) = tmp_path.glob("reduced_response_*.h5")
    again = reduced_cache.reduced_response(scene, [0.0], 1.0, **kwargs)
    assert "cache_read_s" in again.timings and not any("training path" in t for t in lines[3:])
    np.testing.assert_array_equal(again.nonlinear, first.nonlinear)
    np.testing.assert_array_equal(again.force_n, first.force_n)
    # truncated: a miss, trained again and rewritten (never read)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 3])
    lines.clear()
    rebuilt = reduced_cache.reduced_response(scene, [0.0], 1.0, **kwargs)
    assert any("unreadable or foreign" in t for t in lines)
    assert any("training path 1/1" in t for t in lines)
    assert "cache_read_s" not in rebuilt.timings
    np.testing.assert_allclose(rebuilt.nonlinear, first.nonlinear, atol=1e-6)
    assert reduced_cache.load_entry(path, first.key) is not None  # rewritten whole
    # a foreign file under the name (another key inside): not read
    other = reduced_cache.reduced_response(ph.parse_scene(small(1.0, Model="neo-hookean")),
                                           [0.0], 1.0, **kwargs)
    (other_path,) = [p for p in tmp_path.glob("reduced_response_*.h5") if p != path]
    path.write_bytes(other_path.read_bytes())
    assert reduced_cache.load_entry(path, first.key) is None
    # a changed scene is a new key
    assert other.key != first.key


def test_training_is_refused_where_the_neo_hookean_model_cannot_press():
    turned = ph.parse_scene(small(1.0, rotation=[{"Angle": -90, "Axis": {"x": 0, "y": 0, "z": 1}},
                                                 {"Angle": 30, "Axis": {"x": 0, "y": 1, "z": 0}}]))
    with pytest.raises(SceneError, match="neo-Hookean model"):
        train(turned, [0.0], 1.0)
    with pytest.raises(SceneError, match="maximum depth"):
        train(small_scene(), [0.0], 5.9)
    with pytest.raises(SceneError, match="above the budget"):
        train(small_scene(), [0.0], 1.0, budget={"bytes": 1000}, progress=lambda t: None)


def _cli(*args, cache):
    import os
    import subprocess
    import sys

    from tests.conftest import ROOT

    env = {**os.environ, "SONOFEM_CACHE_DIR": str(cache)}
    return subprocess.run([sys.executable, "-m", "sonofem.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=ROOT, env=env)


@pytest.mark.parametrize("model", ["neo-hookean", None])
def test_cli_path_with_the_neo_hookean_model_uses_the_reduced_response(tmp_path, model):
    # FEM.Model neo-hookean, or auto (no key) at 1 mm, where the linear solution compresses
    # 0.207 > 0.07 (tests/test_auto_model.py): sweep --path trains the reduced response
    # (one slide here: a training node, so the frame is that training solve), says so in
    # one line, and frame.h5 says so
    import json

    import h5py

    scene = tmp_path / "small.json"
    scene.write_text(json.dumps(small(1.0, **({"Model": model} if model else {}))))
    res = _cli("sweep", scene, "--path", "0", "--depths", "1", "-o", tmp_path / "out",
               cache=tmp_path / "cache")
    assert res.returncode == 0, res.stderr
    lines = [t for t in res.stderr.splitlines() if "FEM.Model" in t]
    assert len(lines) == 1 and "--path uses the precomputed neo-Hookean response" in lines[0]
    if model is None:
        assert "linear solution at 1 mm is out of its range" in lines[0]
    assert "training path 1/1" in res.stderr
    with h5py.File(tmp_path / "out" / "frame_000.h5") as h5:
        assert h5.attrs["fem_model"] == "neo-hookean"
        assert h5.attrs["response_kind"] == "neo-hookean, reduced"
        force = float(h5.attrs["force_N"])
    # the same solve as the full frame at this pose (the 0.566 N of tests/test_auto_model.py's
    # neo-Hookean 1 mm frame; equal here to the Newton tolerance of another load path)
    full = pipeline.simulate(ph.parse_scene(small(1.0, Model="neo-hookean")), depth_mm=1.0)
    assert force == pytest.approx(full.force_n, rel=1e-3)
    assert len(list((tmp_path / "cache").glob("reduced_response_*.h5"))) == 1


def test_cli_path_under_auto_in_the_linear_range_keeps_the_linear_response(tmp_path):
    # auto at 0.05 mm: the linear compression 0.0085 stays under 0.07 (tests/test_auto_model.py),
    # so the exact linear probe response, said in one line, nothing trained
    import json

    import h5py

    scene = tmp_path / "small.json"
    scene.write_text(json.dumps(small(0.05)))
    res = _cli("sweep", scene, "--path", "0", "--depths", "0.05", "-o", tmp_path / "out",
               cache=tmp_path / "cache")
    assert res.returncode == 0, res.stderr
    lines = [t for t in res.stderr.splitlines() if "FEM.Model" in t]
    assert lines == ["sonofem: FEM.Model auto: the linear solution at 0.05 mm stays in its "
                     "range at the scene's position: --path uses the exact linear probe "
                     "response"], res.stderr
    with h5py.File(tmp_path / "out" / "frame_000.h5") as h5:
        assert h5.attrs["fem_model"] == "linear"
    assert not list((tmp_path / "cache").glob("reduced_response_*.h5"))


def test_cli_path_of_centres_is_refused_for_the_reduced_response(tmp_path):
    import json

    scene = tmp_path / "small.json"
    scene.write_text(json.dumps(small(1.0, Model="neo-hookean")))
    res = _cli("sweep", scene, "--path", "5 5; 5 6", "--depths", "1", "-o", tmp_path / "out",
               cache=tmp_path / "cache")
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert "lateral offsets" in res.stderr and "--path" in res.stderr
    assert not (tmp_path / "out").exists()


def _rss_bytes(key="VmRSS"):
    from pathlib import Path

    status = Path("/proc/self/status")
    if not status.is_file():
        pytest.skip("no /proc/self/status")
    for line in status.read_text().splitlines():
        if line.startswith(key + ":"):
            return int(line.split()[1]) * 1024
    pytest.skip(f"no {key} in /proc/self/status")


def test_free_memory_returns_a_fragmented_heap_to_the_os():
    # what a released model leaves (issue 26): freed C-heap blocks that the allocator keeps
    # as free pages because live blocks sit between them: 10,000 blocks of 20 kB (200 MB,
    # resident), each followed by a small live block, then the big ones freed. glibc keeps
    # them after free() (measured: RSS +201 MB); free_memory() hands back all but 25 MB
    import ctypes

    from fem.reduced import train as training

    if training._malloc_trim() is None:
        pytest.skip("no malloc_trim in this C library")
    libc = ctypes.CDLL(None)
    libc.malloc.restype = ctypes.c_void_p
    libc.malloc.argtypes = [ctypes.c_size_t]
    libc.free.argtypes = [ctypes.c_void_p]
    libc.memset.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_size_t]
    size, count = 20_000, 10_000
    training.free_memory()
    start = _rss_bytes()
    big, pins = [], []
    for _ in range(count):
        p = libc.malloc(size)
        libc.memset(p, 1, size)
        big.append(p)
        pins.append(libc.malloc(64))
    try:
        assert _rss_bytes() - start >= 0.9 * size * count  # resident
        for p in big:
            libc.free(p)
        training.free_memory()
        left = _rss_bytes() - start
    finally:
        for p in pins:
            libc.free(p)
    assert left <= 60e6, f"{left / 1e6:.0f} MB of the 200 MB freed still resident"


def test_training_estimate_bounds_its_measured_peak(tmp_path):
    # the printed peak memory of train() against the peak resident memory (VmHWM) of a fresh
    # process training this module's response (3 slides, validation: 2 more paths). Measured
    # 2026-12-22 (Debian 12, dolfinx 0.5.2): 272 MB estimated, 243 MB peak (imports about
    # 100 MB, numba and the snapshot kernels 96 MB, the models a few MB here); the estimate
    # before issue 26's fix counted only the arrays and 4 kB a dof: 17 MB
    import re
    import subprocess
    import sys

    from tests.conftest import ROOT

    _rss_bytes("VmHWM")  # skips without /proc
    script = (
        "import phantoms as ph\n"
        "from fem.reduced.train import train\n"
        "from tests.test_auto_model import small\n"
        "lines = []\n"
        f"train(ph.parse_scene(small(1.0)), {SLIDES_MM!r}, {MAX_DEPTH_MM!r}, depth_step_mm=0.25,"
        " spacing_mm=0.25, validate=True, progress=lines.append)\n"
        "print(*[t for t in lines if 'estimated' in t])\n"
        "print([t for t in open('/proc/self/status') if t.startswith('VmHWM:')][0])\n")
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         cwd=ROOT, check=True).stdout
    estimated = float(re.search(r"(\d+) MB peak memory", out).group(1)) * 1e6
    measured = int(re.search(r"VmHWM:\s+(\d+) kB", out).group(1)) * 1024
    assert 0.9 * measured <= estimated <= 1.5 * measured, (estimated, measured)
