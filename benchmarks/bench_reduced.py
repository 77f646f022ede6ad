"""Benchmark: real-time frames of the default (neo-Hookean) model, reduced response (issue 26).

Trains :mod:`fem.reduced` on a scene (one neo-Hookean load path per training slide,
every training depth on it), then, at random off-grid poses (slide, depth), compares
frames of two routes against the full default frame at the same pose
(``sonofem.pipeline.simulate`` with the scene's ``FEM.Model``, default ``"auto"``):

- **route 2, kept** (:mod:`fem.reduced.response`): tensor-product Lagrange
  interpolation of the probe-frame snapshots over (slide, depth) (cubic x cubic by
  default), trilinear on the lattice;
- **route 1, POD** (here only): the snapshots' proper orthogonal decomposition (SVD,
  modes kept until the discarded energy is below ``--pod-tol``), coefficients interpolated
  over (slide, depth) by ``scipy.interpolate.RBFInterpolator`` (thin-plate spline), the
  same trilinear kernel on the modes.

Errors: largest distance between the deformed positions of the scatterers both frames
hold, relative force difference, scatterers in one frame only. Then the online frame
(median over ``--frames`` poses): interpolation weights, field at the scatterers, the rest
of the scatterer update (steps 2-5), B-mode.

    .venv/bin/python benchmarks/bench_reduced.py --preset balanced --poses 5
    .venv/bin/python benchmarks/bench_reduced.py --scene examples/thesis_inclusion.json
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import h5py  # noqa: F401  (before dolfinx: the two must share one HDF5)
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import phantoms  # noqa: E402
from fem.reduced.cache import reduced_response  # noqa: E402
from fem.reduced.train import _code_sha256, scene_at  # noqa: E402
from sonofem import pipeline, realtime_reduced  # noqa: E402


def _range(text):
    a, b, step = (float(v) for v in text.split(":"))
    return np.arange(a, b + 1e-9, step)


class PodRoute:
    """Route 1: POD modes of the snapshots, RBF-interpolated coefficients."""

    def __init__(self, response, tol):
        from scipy.interpolate import RBFInterpolator

        start = time.perf_counter()
        n = response.nonlinear.shape[3]
        X = np.moveaxis(response.nonlinear, 3, 0).reshape(n, -1).astype(np.float64)
        X = np.nan_to_num(X)
        gram = X @ X.T
        lam, vec = np.linalg.eigh(gram)
        lam, vec = lam[::-1], vec[:, ::-1]
        energy = np.cumsum(lam) / lam.sum()
        k = int(np.searchsorted(energy, 1.0 - tol) + 1)
        modes = (vec[:, :k].T @ X) / np.sqrt(np.maximum(lam[:k], 1e-300))[:, None]
        coeffs = X @ modes.T  # (S D, k)
        s, d = np.meshgrid(response.slides_mm, response.depths_mm, indexing="ij")
        params = np.stack([s.ravel(), d.ravel()], 1)
        self.k = k
        lattice = response.nonlinear.shape[:3]
        self.modes = np.ascontiguousarray(np.moveaxis(modes.reshape(k, *lattice, 3), 0, 3),
                                          dtype=np.float32)
        self.q = RBFInterpolator(params, coeffs, kernel="thin_plate_spline")
        self.f = RBFInterpolator(params, response.force_n.reshape(-1, 1),
                                 kernel="thin_plate_spline")
        self.response = response
        self.seconds = time.perf_counter() - start

    def deformation(self, centre, depth):
        base = self.response.deformation(centre, depth)
        s = self.response.offset_of(centre)
        q = self.q(np.array([[s, depth]]))[0]
        force = float(self.f([[s, depth]])[0, 0])
        return replace(base, kind="neo-hookean, POD", reaction_force_n=force,
                       _snaps=np.arange(self.k, dtype=np.int64), _weights=np.ascontiguousarray(q),
                       _values=self.modes)


class _Timed:
    """A callable with its time summed (the field at the scatterers)."""

    def __init__(self, function):
        self.function, self.seconds = function, 0.0

    def __call__(self, *args):
        start = time.perf_counter()
        out = self.function(*args)
        self.seconds += time.perf_counter() - start
        return out


def timed_frame(scene, response, centre, depth, route=None):
    """(parts in s, scatterers kept) of one frame, and its steps 2-5 the way before.

    Parts: interpolation weights, the field (at the scatterers that can land,
    ``ReducedDeformation.landing``), the rest of steps 2-5
    (``sonofem.realtime_reduced.deformed_scatterers``), B-mode; then, paired, the field
    and the rest through ``scatterers.deformed_frame`` (the field at every scatterer of
    the zone grown by the global bound on ``|u|``, generated per frame).
    """
    import imaging
    import scatterers
    from sonofem.realtime import zone_at

    start = time.perf_counter()
    zone = zone_at(scene, centre)
    dfm = (route or response).deformation(centre, depth)
    t_w = time.perf_counter() - start
    field = _Timed(dfm.landing)
    timed = replace(dfm)
    object.__setattr__(timed, "landing", field)
    start = time.perf_counter()
    scat, zone_def = realtime_reduced.deformed_scatterers(scene, zone, timed)
    probe = scat.in_probe_frame(zone_def)
    t_s = time.perf_counter() - start
    start = time.perf_counter()
    imaging.simulate_bmode(probe, scat.amplitudes, width_mm=zone.width_mm, depth_mm=zone.depth_mm,
                           settings=scene.imaging)
    t_b = time.perf_counter() - start
    before = _Timed(dfm.displacement_at)
    start = time.perf_counter()
    old, old_zone = scatterers.deformed_frame(scene.grid, zone, before, dfm.max_abs_displacement_mm,
                                              weight=scene.phantom.weight)
    old.in_probe_frame(old_zone)
    t_old = time.perf_counter() - start
    if len(old) != len(scat):
        raise AssertionError(f"steps 2-5 differ: {len(scat)} scatterers against {len(old)}")
    return (t_w, field.seconds, t_s - field.seconds, t_b, before.seconds,
            t_old - before.seconds), len(scat)


def full_frame(scene, centre, depth):
    sc = scene_at(scene, centre)
    start = time.perf_counter()
    frame = pipeline.simulate(sc, depth_mm=depth)
    return frame, time.perf_counter() - start


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default=str(ROOT / "examples" / "thesis_homogeneous.json"))
    ap.add_argument("--preset", default="balanced")
    ap.add_argument("--slides", default="-5:5:1", help="training slides START:STOP:STEP, mm")
    ap.add_argument("--max-depth", type=float, default=4.5)
    ap.add_argument("--depth-step", type=float, default=0.5)
    ap.add_argument("--spacing", type=float, default=0.2, help="lattice spacing, mm")
    ap.add_argument("--order", default="cubic,cubic")
    ap.add_argument("--validate", action="store_true", help="also solve the validation paths")
    ap.add_argument("--poses", type=int, default=5)
    ap.add_argument("--frames", type=int, default=41)
    ap.add_argument("--pod-tol", type=float, default=1e-10)
    ap.add_argument("--seed", type=int, default=26)
    ap.add_argument("--budget-s", type=float, default=3600.0,
                    help="training time budget, s (the module's default is 600 s)")
    ap.add_argument("--budget-gb", type=float, default=None,
                    help="training memory/disk budget, GB (default: the module's 1 GiB); "
                         "above it training is refused")
    ap.add_argument("--cache-dir", default=None,
                    help="keep the trained response in this folder (default: a temporary one; "
                         "a second run with the same settings and code reads it)")
    args = ap.parse_args(argv)

    scene = phantoms.load_scene(args.scene)
    scene = replace(scene, fem=replace(scene.fem, preset=args.preset))
    slides = _range(args.slides)
    print(f"# {Path(args.scene).name}, preset {args.preset}, slides {args.slides} mm, depths "
          f"0:{args.max_depth}:{args.depth_step} mm, lattice {args.spacing} mm, order {args.order}")
    print(f"# {platform.node()} {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f}, "
          f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = args.cache_dir or tmp
        budget = {"seconds": args.budget_s,
                  **({"bytes": args.budget_gb * 1e9} if args.budget_gb else {})}
        code = _code_sha256()
        start, cpu = time.perf_counter(), time.process_time()
        response = reduced_response(scene, slides, args.max_depth, depth_step_mm=args.depth_step,
                                    spacing_mm=args.spacing, order=tuple(args.order.split(",")),
                                    validate=args.validate, cache_dir=tmp,
                                    budget=budget)
        train_s, train_cpu = time.perf_counter() - start, time.process_time() - cpu
        disk = response.timings.get("cache_bytes", 0)
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # the precompute's
        warm_s, hit = float("nan"), code == _code_sha256()
        if hit:  # else fem/ or phantoms/ changed meanwhile (the cache key): no second training
            start = time.perf_counter()
            warm = reduced_response(scene, slides, args.max_depth, depth_step_mm=args.depth_step,
                                    spacing_mm=args.spacing, order=tuple(args.order.split(",")),
                                    validate=args.validate, cache_dir=tmp, budget=budget)
            warm_s = time.perf_counter() - start
            hit = "cache_read_s" in warm.timings
    print(f"precompute: {train_s:.1f} s wall, {train_cpu:.1f} s CPU "
          f"(validation {response.timings.get('validate_s', 0):.1f} s wall), "
          f"peak memory {peak / 1e6:.0f} MB (process max RSS), cache file {disk / 1e6:.0f} MB, " +
          (f"warm read {warm_s:.2f} s; " if hit else
           "no warm read (fem/ or phantoms/ changed during the training: another key); ") +
          f"validated bound {1e3 * response.error_bound_mm:.1f} um / "
          f"{100 * response.force_error_rel:.2f} %")
    pod = PodRoute(response, args.pod_tol)
    print(f"route 1: {pod.k} POD modes of {response.nonlinear.shape[3]} snapshots "
          f"({pod.seconds:.1f} s, {pod.modes.nbytes / 1e6:.0f} MB)")

    rng = np.random.default_rng(args.seed)
    s_lo, s_hi = response.slides_mm[0], response.slides_mm[-1]
    finite = np.isfinite(response.switch_depth_mm)
    switch = float(np.max(response.switch_depth_mm[finite], initial=0))
    rows = []
    print("\n| slide mm | depth mm | full frame s | route | max position um | force % | "
          "scatterers differing % |\n|---:|---:|---:|---|---:|---:|---:|")
    for _ in range(args.poses):
        s = float(rng.uniform(s_lo, s_hi))
        d = float(rng.uniform(max(switch, 0.25 * args.max_depth), args.max_depth))
        centre = response.centre_of(s)
        full, t_full = full_frame(scene, centre, d)
        for name, route in (("2 snapshots", None), ("1 POD", pod)):
            frame = realtime_reduced.frame_at(scene, response, centre, d) if route is None else \
                _frame_with(scene, route, centre, d)
            r = realtime_reduced.compare_frames(frame, full)
            rows.append((name, r))
            print(f"| {s:+.3f} | {d:.3f} | {t_full:.1f} | {name} | "
                  f"{1e3 * r['max_position_mm']:.1f} | "
                  f"{100 * r['force_rel']:.3f} | {100 * r['differing_fraction']:.2f} |", flush=True)
    for name in ("2 snapshots", "1 POD") if rows else ():
        rs = [r for n, r in rows if n == name]
        print(f"route {name}: max over poses {1e3 * max(r['max_position_mm'] for r in rs):.1f} um, "
              f"{100 * max(r['force_rel'] for r in rs):.3f} % force, "
              f"{100 * max(r['differing_fraction'] for r in rs):.2f} % scatterers differing")

    print("\n| online frame, median ms | weights | field at scatterers | rest of steps 2-5 | "
          "B-mode | total | scatterers | before: field | before: rest of steps 2-5 | "
          "before: total |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    poses = [(float(rng.uniform(s_lo, s_hi)), float(rng.uniform(switch, args.max_depth)))
             for _ in range(args.frames)]
    shallow = []
    if finite.all() and switch > 0:
        shallow = [(s, 0.9 * float(np.interp(s, response.slides_mm, response.switch_depth_mm)))
                   for s, _ in poses]
    for name, route, pp in (("neo-Hookean, route 2", None, poses),
                            ("neo-Hookean, route 1 POD", pod, poses),
                            ("linear (auto below switch)", None, shallow)):
        if not pp:
            continue
        timed_frame(scene, response, response.centre_of(pp[0][0]), pp[0][1], route)  # warm-up
        parts, counts = [], []
        for s, d in pp:
            p, n = timed_frame(scene, response, response.centre_of(s), d, route)
            parts.append(p)
            counts.append(n)
        a = np.array(parts)
        med = 1e3 * np.median(a, axis=0)
        tot = 1e3 * np.median(a[:, :4].sum(1))
        old = 1e3 * np.median(a[:, [0, 3, 4, 5]].sum(1))
        print(f"| {name} | {med[0]:.2f} | {med[1]:.2f} | {med[2]:.2f} | {med[3]:.2f} | {tot:.1f} | "
              f"{int(np.median(counts))} | {med[4]:.2f} | {med[5]:.2f} | {old:.1f} |")
    print(f"# load at the end {os.getloadavg()[0]:.1f}")


def _frame_with(scene, route, centre, depth):
    """A frame from the POD route (route 1): the module's frame with its deformation swapped."""
    class _R:
        def deformation(self, c, d):
            return route.deformation(c, d)
    return realtime_reduced.frame_at(scene, _R(), centre, depth)


if __name__ == "__main__":
    main()
