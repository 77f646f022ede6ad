"""The offline part of the reduced response: training paths, sampling, validation, cache.

For each training slide ``s_i`` the scene's probe is moved there and
:func:`fem.models.build_hyperelastic` (the full frame's own model and mesh rule) walks
one neo-Hookean load path through every training depth (each a converged load step);
one linear solve at 1 mm gives ``auto``'s shallow frames and its switch depth.
Every snapshot is sampled on the probe-frame lattice (:mod:`fem.reduced.response`).
Validation paths at the midpoints between training slides (through the midpoints
between training depths) are the off-grid poses where the interpolation is worst:
their largest deviation, at random points of the zone's reach, is the bound every
frame records.

After the first training path (which times it and sets the lattice's margins)
:func:`estimate` prints the time, memory and disk the rest will take, and training is
refused above a budget; then one progress line per path.
"""

from __future__ import annotations

import ctypes
import functools
import gc
import hashlib
import json
import sys
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fem.reduced.response import ReducedResponse
from phantoms.errors import SceneError
from phantoms.scene import Scene

FORMAT = "reduced-2"
"""Bumped when the stored arrays change meaning."""

DEFAULT_BUDGET = {"seconds": 600.0, "bytes": 1 << 30}
"""Training is refused when its estimate is above these (time s, memory/disk bytes)."""

VALIDATION_POINTS = 20000
"""Random points of the lattice box where validation paths are compared."""

KERNEL_BYTES = 100e6
"""Resident memory of numba and the compiled snapshot kernels (:mod:`fem.reduced.kernel`),
loaded by the first validation path: 96 MB measured (RSS before and after the first
``blend`` call in a fresh process after the imports, thesis scene, 2026-12-22)."""


@functools.cache
def _malloc_trim():
    try:
        return ctypes.CDLL(None).malloc_trim  # glibc (and musl's no-op); absent on macOS
    except (OSError, AttributeError):
        return None


def free_memory() -> None:
    """Collect garbage and hand the freed heap back to the OS (glibc ``malloc_trim``).

    A released model's MUMPS factor and matrix go back to the C heap, which keeps them
    as free pages (a few tens of MB of it in use): without this each path's solve grew
    the process on top of the last one's leftovers. Thesis scene, ``balanced``: 640 MB
    resident after the first path's linear solve, 1,074 MB at the last validation path;
    with the heap returned after each model the process is back at 120 MB plus the
    snapshots between models and peaks at 739 MB (docs/bench-realtime.md, issue 26).
    """
    gc.collect()
    trim = _malloc_trim()
    if trim is not None:
        trim(0)


def _code_sha256() -> str:
    """sha256 of the fem and phantoms sources: a code change invalidates the cache."""
    root = Path(__file__).resolve().parents[2]
    h = hashlib.sha256()
    for package in ("fem", "phantoms"):
        for path in sorted((root / package).rglob("*.py")):
            h.update(str(path.relative_to(root)).encode())
            h.update(path.read_bytes())
    return h.hexdigest()


def scene_at(scene: Scene, centre_xz_mm) -> Scene:
    """``scene`` with its zone (and probe) moved to footprint centre ``centre_xz_mm``."""
    x, z = centre_xz_mm
    target = np.array([x, scene.grid.dimension_mm[1], z], dtype=float)
    return replace(scene, zone=scene.zone.moved(target - np.asarray(scene.zone.position_mm, float)))


def _lateral_axis(scene: Scene) -> int:
    return int(np.argmax(np.abs(scene.zone.lateral_direction)))


def mirror_plane(scene: Scene) -> bool:
    """Whether the scene is mirror-symmetric about the lateral plane through its footprint.

    Then the response at slide ``+s`` is the mirror image of the one at ``-s``
    (:func:`fem.mesh.symmetry.detect_symmetry`: the block centred on the plane, every
    object symmetric about it), and :func:`train` solves one of the two.
    """
    from fem import presets
    from fem.mesh.probe import Probe
    from fem.mesh.symmetry import detect_symmetry

    probe = Probe.from_zone(scene.zone, scene.grid, presets.resolve(scene.fem).footprint_mm)
    return bool(detect_symmetry(scene, probe)[0 if _lateral_axis(scene) == 0 else 1])


def _mirrored(snapshot: np.ndarray, axis: int) -> np.ndarray:
    """A probe-frame lattice field (n0, n1, n2, 3) mirrored about the lateral plane ``axis``.

    The lattice is symmetric about the footprint centre (:func:`lattice_box`): node ``i``
    maps to ``n - 1 - i`` and the lateral component changes sign.
    """
    out = np.flip(snapshot, axis=axis).copy()
    out[..., axis] *= -1.0
    return out


def training_grid(slides_mm, max_depth_mm: float, depth_step_mm: float):
    """(slides, depths) of the training grid; depths from 0 to the maximum, mm."""
    s = np.unique(np.asarray(slides_mm, float))
    n = max(int(np.ceil(max_depth_mm / depth_step_mm - 1e-9)), 1)
    return s, np.linspace(0.0, float(max_depth_mm), n + 1)


def _check_scene(scene: Scene, max_depth_mm: float) -> None:
    from fem.mesh.probe_face import edge_radius_mm
    from fem.plan import linear_only

    reason = linear_only(scene, kind="path")
    if reason:
        raise SceneError(f"the reduced neo-Hookean response needs a pose the neo-Hookean model "
                         f"can press: {reason}", "AcquisitionZone.Rotation")
    if edge_radius_mm(scene) <= 0:
        raise SceneError("the reduced response trains the rounded face: FEM.EdgeRadius must be "
                         "> 0 mm (unset: 5 mm)", "FEM.EdgeRadius")
    height = float(scene.grid.dimension_mm[1])
    if not (0 < max_depth_mm < 0.95 * height):
        raise SceneError(f"maximum depth must be in (0, {0.95 * height:g}) mm, got "
                         f"{max_depth_mm:g}", "Indentation")


def lattice_box(scene: Scene, max_depth_mm: float, margin_mm, spacing_mm):
    """(origin (3,), step (3,), shape (3,)) of the probe-frame lattice, mm.

    Covers the zone pushed to any depth up to ``max_depth_mm`` and grown by
    ``margin_mm`` = (x, y, z) per world axis (the largest displacement), from the
    footprint centre; y is absolute, clipped to the block.
    """
    zone = scene.zone
    lat = _lateral_axis(scene)
    half = np.zeros(3)
    half[lat] = zone.width_mm / 2
    half[2 - lat] = zone.height_mm / 2
    m = np.asarray(margin_mm, float)
    top = float(scene.grid.dimension_mm[1])
    lo = np.array([-half[0] - m[0], max(top - zone.depth_mm - max_depth_mm - m[1], 0.0),
                   -half[2] - m[2]])
    hi = np.array([half[0] + m[0], top, half[2] + m[2]])
    h = np.asarray(spacing_mm, float) * np.ones(3)
    shape = np.maximum(np.ceil((hi - lo) / h - 1e-9).astype(int) + 1, 2)
    step = (hi - lo) / (shape - 1)
    return lo, step, shape


def lattice_points(origin, step, shape) -> np.ndarray:
    """(n0 n1 n2, 3) lattice offsets, mm, C order."""
    axes = [origin[a] + step[a] * np.arange(shape[a]) for a in range(3)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)


def _sample(deformation, points, centre) -> np.ndarray:
    world = points.copy()
    world[:, 0] += centre[0]
    world[:, 2] += centre[1]
    return deformation.displacement_at(world)


def _path(scene_i, depths, comm, linear=True):
    """Neo-Hookean deformations at ``depths`` (> 0) and the linear 1 mm one, at one pose.

    ``linear=False``: no linear solve (its deformation is None; the validation paths).
    Each model's matrices and factor are released and the heap returned to the OS
    (:func:`free_memory`) before the next model is built, so the process's peak is one
    model's, not the sum of the paths'.
    """
    from fem.linear.build import build
    from fem.models import build_hyperelastic

    unit = None
    if linear:
        model = build(scene_i, comm=comm)
        try:
            unit = model.solve(1.0)
        finally:
            model.release()
            del model
            free_memory()
    hyper = build_hyperelastic(scene_i, float(max(depths)), comm=comm)
    dofs = hyper.dofs
    try:
        nonlinear = hyper.solve_path(list(depths))
    finally:
        hyper.release()
        del hyper
        free_memory()
    return unit, nonlinear, dofs


def model_bytes(scene: Scene, offsets, max_depth_mm: float, *, linear=True,
                ranks: int = 1) -> int:
    """Predicted peak (bytes, over the ranks) of the largest model a path builds at ``offsets``.

    The linear model of the scene's preset (1 mm solve, when ``linear``) and the neo-Hookean
    model of :func:`fem.models.build_hyperelastic`, each at its own mesh's dofs counted
    without a mesh (:func:`fem.plan.linear_dofs`, :func:`fem.models.hyperelastic_mesh`),
    by :func:`fem.solvers.memory.predicted_bytes` (imports, mesh and solver). One model is
    alive at a time (:func:`_path`).
    """
    from fem import plan, presets
    from fem.models import hyperelastic_mesh
    from fem.solvers import memory

    lat = _lateral_axis(scene)
    c0 = np.asarray(scene.zone.position_mm, float)[[0, 2]]
    peak = 0.0
    for s in offsets:
        c = c0.copy()
        c[0 if lat == 0 else 1] += float(s)
        sc = scene_at(scene, (float(c[0]), float(c[1])))
        if linear:
            r = presets.resolve(sc.fem)
            solver = plan.linear_solver(sc, r, ranks=ranks).solver
            peak = max(peak, memory.predicted_bytes(plan.linear_dofs(sc, r), r.element, solver,
                                                    ranks))
        m = hyperelastic_mesh(sc, float(max_depth_mm))
        solver = plan.tangent_solver(m["dofs"], m["element"], m["resolved"].solver, ranks).solver
        peak = max(peak, memory.predicted_bytes(m["dofs"], m["element"], solver, ranks))
    return int(peak)


def _switch_depth(scene: Scene, unit, max_depth_mm: float) -> float:
    """Depth (mm) from which ``FEM.Model`` makes the full frame neo-Hookean at this pose."""
    from fem.evaluation.lattice import min_jacobian
    from fem.plan import requested_model
    from phantoms.scene import AUTO_MAX_COMPRESSION

    name = requested_model(scene)
    if name == "neo-hookean":
        return 0.0
    if name == "linear":
        return float("inf")
    coeffs = unit.unit.jacobian_coefficients()

    def out(d):
        return 1.0 - min_jacobian(coeffs, d) > AUTO_MAX_COMPRESSION

    if not out(max_depth_mm):
        return float("inf")
    lo, hi = 0.0, float(max_depth_mm)
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if out(mid) else (mid, hi)
    return hi


def description(scene: Scene, slides, depths, spacing_mm, validate: bool) -> dict:
    """What a reduced response depends on (for the cache key)."""
    import dolfinx

    text = json.dumps(asdict(scene), default=str, sort_keys=True)
    return {"kind": FORMAT, "scene": hashlib.sha256(text.encode()).hexdigest(),
            "slides": np.asarray(slides, float), "depths": np.asarray(depths, float),
            "spacing": np.asarray(spacing_mm, float), "validate": bool(validate),
            "code": _code_sha256(), "dolfinx": dolfinx.__version__}


def estimate(scene: Scene, slides, depths, spacing_mm, margin_mm, validate=True, *,
             dofs: int, seconds_per_path: float, mirrored: int = 0,
             training_model_bytes: float | None = None,
             validation_model_bytes: float | None = None, ranks: int = 1) -> dict:
    """Expected cost of :func:`train`: seconds, peak bytes, disk bytes, paths, lattice.

    ``seconds_per_path``: the first training path's measured time (the costliest kind:
    off the mirror plane), so the estimate follows the machine's load. ``mirrored``:
    slides taken as mirror images (no path; as many validation paths fewer, about).
    ``training_model_bytes`` / ``validation_model_bytes``: the largest model's predicted
    peak over the training / validation paths (:func:`model_bytes`; default: the old
    rough ``4000 x dofs`` and no imports).

    The peak is the larger of the two phases (one model alive at a time, its heap
    returned before the next, :func:`_path`): training, the largest model plus the
    snapshot arrays and one float64 lattice sample; validation, the largest neo-Hookean
    model plus the arrays and :data:`KERNEL_BYTES` (numba and the snapshot kernels, which
    the validation loads), per rank for everything but the models (every rank holds the
    arrays).
    """
    origin, step, shape = lattice_box(scene, depths[-1], margin_mm, spacing_mm)
    n = int(np.prod(shape))
    paths = len(slides) - mirrored
    if validate:
        paths += max(len(slides) - 1 - mirrored, 0)
    snap = n * 3 * 4
    disk = snap * (len(slides) * len(depths) + len(slides))
    seconds = paths * float(seconds_per_path)
    fallback = 4000 * dofs
    arrays = ranks * (disk + 3 * n * 8 * 2)  # the stored arrays and one float64 sample
    train_peak = (fallback if training_model_bytes is None else training_model_bytes) + arrays
    peak = train_peak
    if validate and len(slides) > 1:
        val = fallback if validation_model_bytes is None else validation_model_bytes
        peak = max(peak, val + arrays + ranks * KERNEL_BYTES)
    return {"seconds": seconds, "peak_bytes": int(peak), "disk_bytes": int(disk),
            "paths": paths, "lattice": tuple(int(v) for v in shape), "dofs": dofs}


def train(scene: Scene, slides_mm, max_depth_mm: float, *, depth_step_mm=0.5,
          spacing_mm=0.25, order=("cubic", "cubic"), validate=True, progress=None,
          comm=MPI.COMM_SELF, budget=None, mirror=None) -> ReducedResponse:
    """Train the reduced response of ``scene`` over slides x depths.

    Parameters
    ----------
    scene : Scene
        Aligned, level probe with a rounded face; its zone position is slide 0.
    slides_mm : sequence of float
        Training slide offsets along the probe's lateral axis, mm (increasing grid).
    max_depth_mm : float
        Deepest frame, mm.
    depth_step_mm : float
        Training depth spacing, mm.
    spacing_mm : float or (3,) float
        Lattice spacing of the snapshots, mm.
    order : (str, str)
        Interpolation along (slide, depth): ``"linear"`` or ``"cubic"``.
    validate : bool
        Solve the validation paths and record the error bound.
    progress : callable, optional
        One line per stage (default: stderr).
    comm : MPI communicator
        The solves run on it (every rank gets the same response).
    budget : dict, optional
        ``seconds`` and ``bytes`` (default :data:`DEFAULT_BUDGET`): refused above.
    mirror : bool, optional
        Take the slide ``+s`` as the mirror image of ``-s`` (and validate one side) when the
        scene is symmetric about the lateral plane (:func:`mirror_plane`); default: when it
        is. False: solve every slide.

    Returns
    -------
    ReducedResponse

    Raises
    ------
    phantoms.SceneError
        A pose the neo-Hookean model cannot press, a depth beyond the block, or an
        estimate above the budget.
    """
    say = progress or (lambda text: print(f"sonofem: {text}", file=sys.stderr, flush=True))
    start = time.perf_counter()
    _check_scene(scene, float(max_depth_mm))
    slides, depths = training_grid(slides_mm, float(max_depth_mm), float(depth_step_mm))
    lat = _lateral_axis(scene)
    c0 = np.asarray(scene.zone.position_mm, float)[[0, 2]]

    def centre(s):
        c = c0.copy()
        c[0 if lat == 0 else 1] += s
        return (float(c[0]), float(c[1]))

    mirror = mirror_plane(scene) if mirror is None else bool(mirror)
    source = {}  # slide index -> the index of its mirror image, solved instead
    if mirror:
        for i, s in enumerate(slides):
            j = np.flatnonzero(np.abs(slides + s) <= 1e-9)
            if s > 1e-9 and j.size:
                source[i] = int(j[0])
    # the first training path (the slide farthest from the zone's position: no lateral
    # mirror plane, the costliest) gives the lattice margins and times the estimate
    first = int(np.argmax(np.abs(slides)))
    scene_f = scene_at(scene, centre(slides[first]))
    t_first = time.perf_counter()
    unit_f, path_f, dofs = _path(scene_f, depths[1:], comm)
    t_first = time.perf_counter() - t_first
    h = float(np.max(spacing_mm))
    probe_box = lattice_points(*lattice_box(scene, depths[-1], [depths[-1]] * 3, 4 * h))
    umax = np.nanmax(np.abs(_sample(path_f[-1], probe_box, centre(slides[first]))), axis=0)
    margin = 1.2 * umax + 2 * h
    solved = [s for i, s in enumerate(slides) if i not in source]
    mids = 0.5 * (slides[1:] + slides[:-1])
    if source:
        mids = _one_side(mids)
    est = estimate(scene, slides, depths, spacing_mm, margin, validate, dofs=dofs,
                   seconds_per_path=t_first, mirrored=len(source),
                   training_model_bytes=model_bytes(scene, solved, depths[-1], ranks=comm.size),
                   validation_model_bytes=model_bytes(scene, mids, depths[-1], linear=False,
                                                      ranks=comm.size)
                   if validate and len(mids) else 0,
                   ranks=comm.size)
    budget = {**DEFAULT_BUDGET, **(budget or {})}
    if source:
        say(f"reduced response: the scene is mirror-symmetric about the probe's lateral plane: "
            f"{len(source)} of the {len(slides)} slides are the mirror images of others")
    say(f"reduced response: {len(slides)} slides x {len(depths) - 1} depths, "
        f"{est['paths']} load paths of {est['dofs']:,} dofs (the first took {t_first:.1f} s), "
        f"lattice {'x'.join(map(str, est['lattice']))}: estimated {est['seconds']:.0f} s, "
        f"{est['peak_bytes'] / 1e6:.0f} MB peak memory, {est['disk_bytes'] / 1e6:.0f} MB on disk")
    size = max(est["peak_bytes"], est["disk_bytes"])
    if est["seconds"] > budget["seconds"] or size > budget["bytes"]:
        raise SceneError(
            f"the reduced response would take about {est['seconds']:.0f} s and "
            f"{size / 1e6:.0f} MB, above the budget of "
            f"{budget['seconds']:.0f} s and {budget['bytes'] / 1e6:.0f} MB; use fewer slides, "
            "a larger depth step or a coarser lattice spacing", "--path")
    origin, step, shape = lattice_box(scene, depths[-1], margin, spacing_mm)
    points = lattice_points(origin, step, shape)
    S, D = len(slides), len(depths)
    nonlinear = np.zeros((*shape, S * D, 3), np.float32)  # snapshot axis inside (kernel)
    linear_unit = np.zeros((*shape, S, 3), np.float32)
    force = np.zeros((S, D))
    stiffness = np.zeros(S)
    switch = np.zeros(S)
    for i, s in enumerate(slides):
        t0 = time.perf_counter()
        c = centre(s)
        if i in source:  # the mirror image of a slide already solved (sorted: -s first)
            k = source[i]
            axis = 0 if lat == 0 else 2
            linear_unit[..., i, :] = _mirrored(linear_unit[..., k, :], axis)
            for j in range(1, D):
                nonlinear[..., i * D + j, :] = _mirrored(nonlinear[..., k * D + j, :], axis)
            stiffness[i], switch[i], force[i] = stiffness[k], switch[k], force[k]
            say(f"reduced response: training path {i + 1}/{S} (slide {s:+.3g} mm): the mirror "
                f"image of slide {slides[k]:+.3g} mm")
            continue
        if i == first:
            unit, path = unit_f, path_f
            unit_f = path_f = None
            t0 -= t_first
        else:
            unit, path, _ = _path(scene_at(scene, c), depths[1:], comm)
        linear_unit[..., i, :] = _sample(unit, points, c).reshape(*shape, 3)
        stiffness[i] = unit.reaction_force_n
        switch[i] = _switch_depth(scene, unit, depths[-1])
        for j, d in enumerate(path, start=1):
            nonlinear[..., i * D + j, :] = _sample(d, points, c).reshape(*shape, 3)
            force[i, j] = d.reaction_force_n
        unit = path = None  # the path's models go before the next one's are built
        say(f"reduced response: training path {i + 1}/{S} (slide {s:+.3g} mm): "
            f"{time.perf_counter() - t0:.1f} s")
    with np.errstate(invalid="ignore"):
        max_abs = np.nan_to_num(np.nanmax(np.abs(nonlinear.reshape(-1, S * D, 3)), axis=0))
        max_lin = np.nan_to_num(np.nanmax(np.abs(linear_unit.reshape(-1, S, 3)), axis=0))
    if np.any(max_abs > margin + 1e-9):
        raise SceneError(f"a training snapshot moves {max_abs.max(axis=0).round(3).tolist()} mm, "
                         f"beyond the lattice margin {margin.round(3).tolist()} mm",
                         "--path")
    response = ReducedResponse(
        slides_mm=slides, depths_mm=depths, centre_xz_mm=tuple(c0.tolist()), lateral_axis=lat,
        origin_mm=origin, step_mm=step, nonlinear=nonlinear, linear_unit=linear_unit,
        force_n=force, stiffness_n_per_mm=stiffness, switch_depth_mm=switch,
        max_abs_mm=max_abs, max_abs_linear_mm=max_lin, order=tuple(order))
    response.timings["train_s"] = time.perf_counter() - start
    if validate and S > 1:
        t0 = time.perf_counter()
        err_u, err_f = validation_errors(scene, response, comm=comm, say=say,
                                         one_side=bool(source))
        response.error_bound_mm, response.force_error_rel = err_u, err_f
        response.timings["validate_s"] = time.perf_counter() - t0
    response.timings["total_s"] = time.perf_counter() - start
    return response


def _one_side(mids) -> np.ndarray:
    """The midpoints to validate on a mirrored response: ``+m`` dropped when ``-m`` is there."""
    mids = np.asarray(mids, float)
    return np.array([m for m in mids if m <= 1e-9 or not np.any(np.abs(mids + m) <= 1e-9)])


def validation_poses(response: ReducedResponse):
    """(slides, depths) of the validation paths: midpoints of the training grid, mm."""
    s, d = response.slides_mm, response.depths_mm
    return 0.5 * (s[1:] + s[:-1]), 0.5 * (d[1:] + d[:-1])


def validation_errors(scene: Scene, response: ReducedResponse, *, comm=MPI.COMM_SELF,
                      say=None, rng_seed=0, one_side=False):
    """Largest displacement (mm) and relative force error at the validation poses.

    Displacements are compared at :data:`VALIDATION_POINTS` random points of the
    lattice box (those in the block), against full solves of the same model and mesh
    rule at the midpoint slides and depths. ``one_side``: the response is mirrored about
    slide 0 (:func:`mirror_plane`), so a midpoint ``+m`` whose mirror ``-m`` is validated
    is skipped (its errors are the mirror image of those at ``-m``).
    """
    rng = np.random.default_rng(rng_seed)
    shape = np.array(response.nonlinear.shape[:3])
    lo = response.origin_mm
    hi = lo + response.step_mm * (shape - 1)
    pts = lo + (hi - lo) * rng.random((VALIDATION_POINTS, 3))
    mids, depths = validation_poses(response)
    if one_side:
        mids = _one_side(mids)
    err_u = err_f = 0.0
    for k, s in enumerate(mids):
        t0 = time.perf_counter()
        c = response.centre_of(s)
        _, path, _ = _path(scene_at(scene, c), depths, comm, linear=False)  # no linear frame
        for d, full in zip(depths, path, strict=True):
            if d < float(np.interp(s, response.slides_mm, response.switch_depth_mm)):
                continue  # auto's linear frames: not the reduced neo-Hookean part
            red = response.deformation(c, d)
            u_full = _sample(full, pts, c)
            u_red = _sample(red, pts, c)
            ok = np.isfinite(u_full).all(1) & np.isfinite(u_red).all(1)
            err_u = max(err_u, float(np.abs(u_red[ok] - u_full[ok]).max()))
            err_f = max(err_f, abs(red.reaction_force_n / full.reaction_force_n - 1.0))
        path = full = None
        if say is not None:
            say(f"reduced response: validation path {k + 1}/{len(mids)} (slide {s:+.3g} mm): "
                f"{time.perf_counter() - t0:.1f} s, max error so far {1e3 * err_u:.1f} um, "
                f"force {100 * err_f:.2f} %")
    return err_u, err_f
