"""Benchmark: B-mode simulation time against the number of scatterers and the image size.

Run from the repository root:

    .venv/bin/python benchmarks/bench_imaging.py [--repeats 15]

Prints a Markdown table: median (and min) wall time of ``imaging.simulate_bmode``
over the repeats, after one warm-up call, for 5k, 160k and 750k scatterers
uniform in the zone (elevation +-0.5 mm, N(0, 1) amplitudes), at the thesis
size (12 x 15 mm, 120 x 150 px) and at 4x that size (24 x 30 mm, 240 x 300 px:
4x the area and 4x the pixels). Target (issue 5): 160k scatterers in <= 50 ms.
``--probe L11-5v`` times the depth-dependent beam of that probe instead (issue 14,
transmit focus at mid-zone; same target), after a first call that compiles the
numba kernel (or loads it from its cache).

``--scanner`` (issue 30; implies ``--probe L11-5v`` unless given) times, alternated
call by call on the same 160k scatterers at the thesis size, the single focus at
mid-zone without TGC and ``TGC "auto"`` with two focal zones (5 and 10 mm), and
prints both medians (wall; and the process's CPU time, less sensitive to a shared
machine's load) and their ratio. Target: <= 60 ms with TGC and two zones.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from machine_info import cpu_model  # benchmarks/ (the script's own folder)

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import imaging  # noqa: E402
from phantoms.probes import settings_for_probe  # noqa: E402
from phantoms.scene import ImagingSettings  # noqa: E402

SIZES = {  # name: (width_mm, depth_mm, pixels_lateral, pixels_axial)
    "thesis 12x15 mm, 120x150 px": (12.0, 15.0, 120, 150),
    "4x 24x30 mm, 240x300 px": (24.0, 30.0, 240, 300),
}
COUNTS = (5_000, 160_000, 750_000)


def time_one(width, depth, settings, n, repeats, rng):
    positions = np.column_stack([
        rng.uniform(-width / 2, width / 2, n),
        rng.uniform(-0.5, 0.5, n),
        rng.uniform(0.0, depth, n),
    ])
    amplitudes = rng.standard_normal(n)
    image = imaging.simulate_bmode(positions, amplitudes, width_mm=width, depth_mm=depth,
                                   settings=settings)  # warm-up
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        imaging.simulate_bmode(positions, amplitudes, width_mm=width, depth_mm=depth,
                               settings=settings)
        times.append(time.perf_counter() - start)
    return image, times


def scanner(probe, repeats, rng):
    """Single focus, no TGC against TGC "auto" + two focal zones, alternated (ms)."""
    width, depth, nx, nz = SIZES["thesis 12x15 mm, 120x150 px"]
    n = 160_000
    positions = np.column_stack([rng.uniform(-width / 2, width / 2, n),
                                 rng.uniform(-0.5, 0.5, n), rng.uniform(0.0, depth, n)])
    amplitudes = rng.standard_normal(n)
    base = settings_for_probe(probe, ImagingSettings(pixels_lateral=nx, pixels_axial=nz))
    cases = {"single focus (mid-zone), no TGC": base,
             'TGC "auto", focal zones 5 + 10 mm': settings_for_probe(
                 probe, base, tgc="auto", transmit_focus_mm=(5.0, 10.0))}
    times = {k: [] for k in cases}
    cpu = {k: [] for k in cases}
    for s in cases.values():  # warm-up: beam tables, numba kernel
        imaging.simulate_bmode(positions, amplitudes, width_mm=width, depth_mm=depth, settings=s)
    for _ in range(repeats):
        for name, s in cases.items():
            start, start_cpu = time.perf_counter(), time.process_time()
            imaging.simulate_bmode(positions, amplitudes, width_mm=width, depth_mm=depth,
                                   settings=s)
            times[name].append(time.perf_counter() - start)
            cpu[name].append(time.process_time() - start_cpu)
    print(f"| {probe}, thesis 12x15 mm, 160,000 scatterers | median ms | min ms | "
          "median CPU ms |")
    print("|---|---:|---:|---:|")
    medians = []
    for name, t in times.items():
        medians.append(statistics.median(t))
        print(f"| {name} | {medians[-1] * 1e3:.1f} | {min(t) * 1e3:.1f} | "
              f"{statistics.median(cpu[name]) * 1e3:.1f} |")
    ratios = [b / a for a, b in zip(*times.values(), strict=True)]
    print(f"\nratio (zones + TGC / single), median of paired calls: "
          f"{statistics.median(ratios):.3f}")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--probe", default=None, help="e.g. L11-5v: the depth-dependent beam")
    parser.add_argument("--scanner", action="store_true",
                        help='TGC "auto" + two focal zones against a single focus (issue 30)')
    args = parser.parse_args(argv)
    rng = np.random.default_rng(0)
    if args.scanner:
        print(f"machine: {os.cpu_count()} CPUs, {cpu_model()}; numpy {np.__version__}, "
              f"python {platform.python_version()}; repeats {args.repeats}; load average "
              f"{os.getloadavg()[0]:.1f}")
        print()
        scanner(args.probe or "L11-5v", args.repeats, rng)
        return
    print(f"machine: {os.cpu_count()} CPUs, {cpu_model()}; numpy {np.__version__}, "
          f"python {platform.python_version()}; repeats {args.repeats}; "
          f"PSF: {args.probe or 'default (fixed Gaussian)'}")
    print()
    print("| image | RF grid (depth x lateral) | scatterers | median ms | min ms |"
          " Mscatterers/s |")
    print("|---|---|---:|---:|---:|---:|")
    for name, (width, depth, nx, nz) in SIZES.items():
        settings = ImagingSettings(pixels_lateral=nx, pixels_axial=nz)
        if args.probe:
            settings = settings_for_probe(args.probe, settings)
        for n in COUNTS:
            image, times = time_one(width, depth, settings, n, args.repeats, rng)
            median = statistics.median(times)
            grid = "x".join(str(s) for s in image.rf.shape)
            print(f"| {name} | {grid} | {n:,} | {median * 1e3:.1f} | {min(times) * 1e3:.1f} |"
                  f" {n / median / 1e6:.1f} |", flush=True)


if __name__ == "__main__":
    main()
