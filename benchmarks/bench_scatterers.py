"""Scatterer extraction and deformation-update throughput (issue 4).

Run from the repository root:  .venv/bin/python benchmarks/bench_scatterers.py [--repeats 7]

Times are medians over ``--repeats`` runs (single thread, warm caches: the tile is
made once per process, as in SCUS); peak memory is measured in a separate run with
tracemalloc (NumPy allocations included). SCUS figures: reference/scus.md
(2-core x86-64, single thread, -O3).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from anywhere
import scatterers as sc  # noqa: E402
from phantoms import AcquisitionZone, Grid  # noqa: E402

SEED = 19011998


def thesis_case(samples: int = 27):
    return Grid((25.0,) * 3, 1.0, samples, "dart", SEED, True), AcquisitionZone(
        12.0, 1.0, 15.0, (12.5, 25.0, 12.5)
    )


def big_case(samples: int, height_mm: float = 2.01):
    return Grid((100.0,) * 3, 1.0, samples, "dart", SEED, True), AcquisitionZone(
        50.0, height_mm, 60.0, (50.0, 100.0, 50.0)
    )


def tera_case():
    return Grid((1000.0,) * 3, 0.1, 8, "dart", SEED, True), AcquisitionZone(
        12.0, 1.0, 15.0, (500.0, 1000.0, 500.0)
    )


def field(depth_mm: float = 4.5, dims=(100.0, 100.0, 100.0)):
    """Cheap analytic compression field (mm), and its bound per axis."""
    X, Y, Z = dims

    def u(p):
        t = p[:, 1] / Y
        out = np.empty_like(p)
        out[:, 0] = 0.2 * depth_mm * (p[:, 0] / X - 0.5) * t
        out[:, 1] = -depth_mm * t * t
        out[:, 2] = 0.2 * depth_mm * (p[:, 2] / Z - 0.5) * t
        return out

    return u, np.array([0.1, 1.0, 0.1]) * depth_mm


def measure(fn, repeats: int):
    fn()  # warm-up (tile, caches)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    tracemalloc.start()
    fn()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return out, float(np.median(times)), peak / 1e6


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    load = os.getloadavg()[0]
    when = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    print(f"# machine: nproc={os.cpu_count()}, CPU: {cpu_model()}, numpy {np.__version__}")
    print(f"# {when}, load average {load:.1f} (shared machine: timings vary)")
    print(f"# median of {args.repeats} runs; peak = tracemalloc peak of one more run\n")
    rows = []
    cases = [
        ("thesis zone 12x1x15, 25^3 cells, 27/cell", *thesis_case(), "25 (full scan) / 1.1"),
        ("100^3 cells, zone 50x2.01x60, 8/cell", *big_case(8), "8.3"),
        ("100^3 cells, zone 50x2.01x60, 27/cell", *big_case(27), "22.5"),
        ("100^3 cells, zone 50x2.01x60, 64/cell", *big_case(64), "47"),
        ("100^3 cells, zone 50x2.01x60, 125/cell", *big_case(125), "100"),
        ("10^12 cells (1 m, 0.1 mm), thesis zone, 8/cell", *tera_case(), "- (40 TB)"),
    ]
    for name, grid, zone, scus in cases:
        s, t, peak = measure(lambda g=grid, z=zone: sc.extract(g, z), args.repeats)
        rows.append((f"extract: {name}", len(s), t, peak, scus))
    # deformation update of ~1M scatterers: 125/cell, zone 50 x 2.67 x 60 mm
    grid, zone = big_case(125, 2.67)
    ref = sc.extract(grid, zone)
    u, umax = field()
    s, t, peak = measure(lambda: sc.displace(ref, u), args.repeats)
    rows.append(("displace: p + u(p), analytic field", len(s), t, peak, "-"))
    s, t, peak = measure(lambda: sc.deformed_frame(grid, zone, u, umax)[0], args.repeats)
    rows.append(("deformed_frame: steps 2-5, same zone and field", len(s), t, peak, "-"))
    grid, zone = thesis_case()
    u, umax = field(dims=(25.0,) * 3)
    s, t, peak = measure(lambda: sc.deformed_frame(grid, zone, u, umax)[0], args.repeats)
    rows.append(("deformed_frame: thesis zone, 4.5 mm compression", len(s), t, peak, "-"))

    print("| case | scatterers | time (ms) | M scatterers/s | peak (MB) | SCUS (ms) |")
    print("|---|---:|---:|---:|---:|---:|")
    for name, n, t, peak, scus in rows:
        print(f"| {name} | {n:,} | {t * 1e3:.1f} | {n / t / 1e6:.1f} | {peak:.0f} | {scus} |")


if __name__ == "__main__":
    main()
