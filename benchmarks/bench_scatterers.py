"""Scatterer extraction against SCUS -O3, end to end, numba start-up, tiles (issue 15).

Run from the repository root:

    .venv/bin/python benchmarks/bench_scatterers.py [--repeats 15] [--e2e-repeats 5]
        [--speckle] [--tiles] [--deform]

What is printed (tables in docs/bench-scatterers.md):
- in process, extraction with SCUS's Cube weighting object (SCUS always applies
  its weighting object), dart, 1 mm cells, zone 50 x 2.01 x 60 mm in 100^3 cells
  at 27 and 125 per cell, and the thesis zone: median CPU time and wall time of
  ``--repeats`` calls per backend (NumPy; numba with 1 thread; numba with every
  core, ``SONOFEM_THREADS=all``). CPU time is the single-thread cost and is what
  the shared machine disturbs least; the wall time is also printed.
- numba start-up: a fresh process with an empty cache (compile), and a fresh
  process with the cache filled (import numba + load the kernels).
- end to end: ``sonofem scatterers SCENE -o FILE`` (SPACE and RAW text, ``--e2e-modes``),
  process start to file written, median over ``--e2e-repeats`` runs of wall and CPU
  time (user + sys of the child, GNU time or ``os.wait4``); with ``--scus PATH`` SCUS
  runs on the same scene after each sonofem run and the ratios are paired. sonofem runs
  with bytecode caching on (``PYTHONDONTWRITEBYTECODE`` removed from its environment:
  the warm-up round writes the caches an installed package has).
- a 10^12-cell grid (1 m cube, 0.1 mm cells): time and tracemalloc peak.
- ``--tiles``: dart vs dart-relaxed: minimum toroidal distance of the 27-point
  tile and mean nearest-neighbour distance of the thesis zone's scatterers over 8
  seeds (SCUS: 0.207-0.216 and 0.228 +- 0.007 mm, reference/scus.md).
- ``--speckle``: envelope SNR of B-mode images of a homogeneous zone (imaging's
  convolution model) for dart, dart-relaxed and uniform at 8 / 27 / 64 per cell.
- ``--deform``: the deformation update (displace, deformed_frame) as before.

SCUS's figures (reference/scus.md) were measured by a colleague side by side
with sonofem on this machine class (2-core x86-64, SCUS built with -O3, single
thread, 7 interleaved rounds, in process, extraction only).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # run from anywhere
import scatterers as sc  # noqa: E402
from phantoms import AcquisitionZone, Grid, load_scene  # noqa: E402

SEED = 19011998
SCENES = ROOT / "benchmarks" / "scenes"
#: SCUS -O3, single thread, in process (reference/scus.md): median (min) ms
SCUS_MS = {"27/cell": (11.5, 11.0), "125/cell": (70.8, 48.1), "thesis": (15.3, None)}
SCUS_E2E_S = {"27/cell": 0.30, "125/cell": 1.4}
TARGET_RATIO = 0.7


def scene_case(samples: int):
    scene = load_scene(SCENES / f"scus_speed_{samples}.json")
    return scene.grid, scene.zone, scene.phantom.weight


def thesis_case():
    scene = load_scene(ROOT / "examples" / "scus_sphere.json")
    return scene.grid, scene.zone, scene.phantom.weight


def timed(fn, repeats: int):
    """Median CPU and wall seconds of ``repeats`` calls after one warm-up, and the output."""
    out = fn()
    cpu, wall = [], []
    for _ in range(repeats):
        c0, w0 = time.process_time(), time.perf_counter()
        out = fn()
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - w0)
    return out, float(np.median(cpu)), float(np.median(wall))


def in_process(repeats: int) -> list[str]:
    rows = [
        "| case | scatterers | backend | CPU ms (median) | wall ms (median) | SCUS ms | "
        "CPU / SCUS |",
        "|---|---:|---|---:|---:|---:|---:|",
    ]
    cases = [("27/cell", *scene_case(27)), ("125/cell", *scene_case(125)),
             ("thesis", *thesis_case())]
    for name, grid, zone, weight in cases:
        scus = SCUS_MS[name][0]
        for label, backend, threads in (
            ("numpy", "numpy", "1"),
            ("numba, 1 thread", "numba", "1"),
            ("numba, all cores", "numba", "all"),
        ):
            os.environ["SONOFEM_THREADS"] = threads
            s, cpu, wall = timed(lambda g=grid, z=zone, w=weight, b=backend: sc.extract(
                g, z, w, backend=b), repeats)
            ratio = f"{cpu * 1e3 / scus:.2f}" if threads == "1" else "-"
            rows.append(f"| {name} | {len(s):,} | {label} | {cpu * 1e3:.1f} | {wall * 1e3:.1f} | "
                        f"{scus} | {ratio} |")
        os.environ["SONOFEM_THREADS"] = "1"
    return rows


def in_process_vs_scus(repeats: int, harness: str, rounds: int = 5) -> list[str]:
    """sonofem's extraction (numba, 1 thread; NumPy) and SCUS's, in process, alternately.

    ``harness``: a program linked with SCUS's objects that reads a scene and prints
    ``count cpu_ms_median wall_ms_median cpu_ms_min`` of ``repeats`` calls of SCUS's
    ``AcquisitionZone::acquirePoints`` (docs/bench-scatterers.md, "Building SCUS").
    Each round times SCUS then sonofem; the ratio is the median of the rounds' ratios.
    """
    rows = ["| case | scatterers (sonofem / SCUS) | backend | sonofem CPU ms | SCUS CPU ms | "
            "CPU / SCUS (median of rounds) |", "|---|---|---|---:|---:|---:|"]
    os.environ["SONOFEM_THREADS"] = "1"
    for name, samples in (("27/cell", 27), ("125/cell", 125)):
        scene_path = SCENES / f"scus_speed_{samples}.json"
        grid, zone, weight = scene_case(samples)
        for backend in ("numba", "numpy"):
            ours, theirs = [], []
            for _ in range(rounds):
                out = subprocess.run([harness, str(scene_path), str(repeats)], check=True,
                                     capture_output=True, text=True,
                                     env=dict(os.environ, OMP_NUM_THREADS="1")).stdout.split()
                count, scus_cpu = int(out[0]), float(out[1])
                s, cpu, _ = timed(lambda b=backend, g=grid, z=zone, w=weight: sc.extract(
                    g, z, w, backend=b), repeats)
                ours.append(cpu * 1e3)
                theirs.append(scus_cpu)
            ratio = np.median(np.array(ours) / np.array(theirs))
            rows.append(f"| {name} | {len(s):,} / {count:,} | {backend}, 1 thread | "
                        f"{np.median(ours):.1f} | {np.median(theirs):.1f} | {ratio:.2f} |")
    return rows


_FIRST_CALL = """
import time, os
t0 = time.perf_counter()
import scatterers as sc
from phantoms import load_scene
scene = load_scene({scene!r})
t1 = time.perf_counter()
sc.extract(scene.grid, scene.zone, scene.phantom.weight, backend={backend!r})
t2 = time.perf_counter()
sc.extract(scene.grid, scene.zone, scene.phantom.weight, backend={backend!r})
t3 = time.perf_counter()
print(t1 - t0, t2 - t1, t3 - t2)
"""


def first_call(backend: str, cache_dir: str | None) -> tuple[float, float, float]:
    env = dict(os.environ, SONOFEM_THREADS="1")
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    code = _FIRST_CALL.format(scene=str(SCENES / "scus_speed_27.json"), backend=backend)
    out = subprocess.run([sys.executable, "-c", code], env=env, cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout.split()
    return tuple(float(v) for v in out)


def startup() -> list[str]:
    rows = ["| process | imports + scene (s) | first extract (s) | second extract (s) |",
            "|---|---:|---:|---:|"]
    with tempfile.TemporaryDirectory() as cache:
        for label, backend, cache_dir in (
            ("numpy backend", "numpy", None),
            ("numba, empty cache (compile)", "numba", cache),
            ("numba, cache filled (load)", "numba", cache),
        ):
            a, b, c = first_call(backend, cache_dir)
            rows.append(f"| {label} | {a:.2f} | {b:.3f} | {c:.4f} |")
    return rows


GNU_TIME = Path("/usr/bin/time")


def _run(cmd, env=None) -> tuple[float, float, float]:
    """Wall s, CPU s (user + sys) and peak RSS MiB of one whole process.

    Through GNU time (``/usr/bin/time``, Debian package ``time``) when present: a
    child forked from this (large) Python process would count this process's memory in
    its peak. Without it the peak is ``os.wait4``'s, floored at this process's size.
    """
    env = env or os.environ
    with tempfile.NamedTemporaryFile("r") as report:
        timed_cmd = ([str(GNU_TIME), "-q", "-f", "%e %U %S %M", "-o", report.name, *cmd]
                     if GNU_TIME.exists() else list(cmd))
        w0 = time.perf_counter()
        proc = subprocess.Popen(timed_cmd, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, env=env)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - w0
        if status != 0:
            raise RuntimeError(f"{cmd} failed with status {status}")
        if GNU_TIME.exists():
            e, u, sy, kb = (float(v) for v in report.read().split()[-4:])
            return wall, u + sy, kb / 1024
    return wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024


def end_to_end(repeats: int, scus: str | None = None, modes=("SPACE", "RAW")) -> list[str]:
    """``sonofem scatterers`` from process start to file written, and SCUS alternately.

    With ``scus`` (a SCUS binary), each round runs sonofem then SCUS on the same scene
    (SCUS writes the scene's OutFile, here in a temporary folder); the ratios are taken
    round by round (paired), then their median.
    """
    rows = ["| case | scatterers | sonofem CPU s | sonofem wall s | sonofem peak MiB | "
            "SCUS CPU s | SCUS wall s | SCUS peak MiB | CPU ratio | wall ratio |",
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    exe = Path(sys.executable).with_name("sonofem")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    for mode, (name, samples) in ((m, c) for m in modes
                                  for c in (("27/cell", 27), ("125/cell", 125))):
        with tempfile.TemporaryDirectory() as tmp:
            scene = json.loads((SCENES / f"scus_speed_{samples}.json").read_text())
            scene["OutFile"] = {"Mode": mode, "Name": str(Path(tmp) / "scus.txt")}
            path = Path(tmp) / "scene.json"
            path.write_text(json.dumps(scene))
            out = Path(tmp) / "s.txt"
            ours = [str(exe), "scatterers", str(path), "-o", str(out), "--overwrite"]
            a, b = [], []
            for i in range(repeats + 1):  # the first round warms the caches
                ra = _run(ours, env)
                rb = _run([scus, str(path)], dict(os.environ, OMP_NUM_THREADS="1")) if scus \
                    else None
                if i:
                    a.append(ra)
                    b.append(rb)
            n = sum(1 for _ in open(out)) - (83 if mode != "RAW" else 0)
        med = np.median(np.array(a), axis=0)
        cells = [f"{med[1]:.3f}", f"{med[0]:.3f}", f"{med[2]:.0f}"]
        if scus:
            ref = np.array(b)
            ratio = np.median(np.array(a) / ref, axis=0)
            refm = np.median(ref, axis=0)
            cells += [f"{refm[1]:.3f}", f"{refm[0]:.3f}", f"{refm[2]:.0f}", f"{ratio[1]:.2f}",
                      f"{ratio[0]:.2f}"]
        else:
            scus_s = SCUS_E2E_S[name]
            cells += [f"({scus_s}, reference/scus.md)", "-", "-", f"{med[1] / scus_s:.2f}", "-"]
        rows.append(f"| {name}, {mode} text | {n:,} | " + " | ".join(cells) + " |")
    return rows


def tiles() -> list[str]:
    from scipy.spatial import cKDTree

    rows = ["| sampler | min toroidal distance, 27 points (8 seeds) | mean NN distance, mm "
            "(mean +- std over 8 seeds) |", "|---|---|---|"]
    zone = AcquisitionZone(12.0, 1.0, 15.0, (12.5, 25.0, 12.5))
    for sampler in ("dart", "dart-relaxed"):
        mins, nn = [], []
        for seed in range(1, 9):
            t = np.array(sc.tile(sampler, 27, seed))
            d = np.abs(t[:, None] - t[None])
            d = np.sqrt((np.minimum(d, 1 - d) ** 2).sum(-1))
            np.fill_diagonal(d, np.inf)
            mins.append(d.min())
            grid = Grid((25.0,) * 3, 1.0, 27, sampler, seed, True)
            around = sc.extract(grid, zone.grown((2.0, 2.0, 2.0)))
            dist, _ = cKDTree(around.positions_mm).query(sc.extract(grid, zone).positions_mm, k=2)
            nn.append(dist[:, 1].mean())
        rows.append(f"| {sampler} | {min(mins):.3f}-{max(mins):.3f} (median {np.median(mins):.3f})"
                    f" | {np.mean(nn):.4f} +- {np.std(nn):.4f} |")
    rows.append("| SCUS (reference/scus.md) | 0.207-0.216 | 0.228 +- 0.007 |")
    return rows


def speckle() -> list[str]:
    import dataclasses

    from imaging.bmode import simulate_bmode
    from imaging.metrics import envelope_snr
    from phantoms import ImagingSettings

    rows = ["| MHz | per cell | dart | dart-relaxed | uniform |", "|---:|---:|---:|---:|---:|"]
    zone = AcquisitionZone(20.0, 4.0, 30.0, (20.0, 40.0, 20.0))
    for mhz in (5.0, 7.5):
        settings = dataclasses.replace(ImagingSettings(), centre_frequency_mhz=mhz)
        for n in (8, 27, 64):
            cells = []
            for sampler in ("dart", "dart-relaxed", "uniform"):
                snr = []
                for seed in range(1, 7):
                    s = sc.extract(Grid((40.0,) * 3, 1.0, n, sampler, seed, True), zone)
                    img = simulate_bmode(s.in_probe_frame(zone), s.amplitudes, width_mm=20.0,
                                         depth_mm=30.0, settings=settings)
                    depth, lateral = img.rf_depth_mm[:, None], img.rf_lateral_mm[None, :]
                    keep = (depth > 5) & (depth < 25) & (np.abs(lateral) < 7)
                    snr.append(envelope_snr(img.envelope[keep]))
                cells.append(f"{np.mean(snr):.3f} +- {np.std(snr):.3f}")
            rows.append(f"| {mhz:g} | {n} | " + " | ".join(cells) + " |")
    return rows


def deform(repeats: int) -> list[str]:
    grid = Grid((100.0,) * 3, 1.0, 125, "dart", SEED, True)
    zone = AcquisitionZone(50.0, 2.67, 60.0, (50.0, 100.0, 50.0))
    ref = sc.extract(grid, zone)

    def u(p):
        t = p[:, 1] / 100.0
        out = np.empty_like(p)
        out[:, 0] = 0.9 * (p[:, 0] / 100.0 - 0.5) * t
        out[:, 1] = -4.5 * t * t
        out[:, 2] = 0.9 * (p[:, 2] / 100.0 - 0.5) * t
        return out

    umax = np.array([0.45, 4.5, 0.45])
    rows = ["| case | scatterers | CPU ms | wall ms |", "|---|---:|---:|---:|"]
    s, cpu, wall = timed(lambda: sc.displace(ref, u), repeats)
    rows.append(f"| displace: p + u(p), analytic field | {len(s):,} | {cpu * 1e3:.1f} | "
                f"{wall * 1e3:.1f} |")
    s, cpu, wall = timed(lambda: sc.deformed_frame(grid, zone, u, umax)[0], repeats)
    rows.append(f"| deformed_frame: steps 2-5, 4.5 mm compression | {len(s):,} | "
                f"{cpu * 1e3:.1f} | {wall * 1e3:.1f} |")
    return rows


def tera(repeats: int) -> list[str]:
    import tracemalloc

    grid = Grid((1000.0,) * 3, 0.1, 8, "dart", SEED, True)
    zone = AcquisitionZone(12.0, 1.0, 15.0, (500.0, 1000.0, 500.0))
    rows = ["| backend | scatterers | CPU ms | wall ms | peak MB (tracemalloc) |",
            "|---|---:|---:|---:|---:|"]
    for backend in ("numpy", "numba"):
        s, cpu, wall = timed(lambda b=backend: sc.extract(grid, zone, backend=b), repeats)
        del s
        tracemalloc.start()
        n = len(sc.extract(grid, zone, backend=backend))
        peak = tracemalloc.get_traced_memory()[1] / 1e6
        tracemalloc.stop()
        rows.append(f"| {backend} | {n:,} | {cpu * 1e3:.1f} | {wall * 1e3:.1f} | {peak:.0f} |")
    return rows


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
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--e2e-repeats", type=int, default=5)
    parser.add_argument("--e2e-modes", default="SPACE,RAW",
                        help="text modes of the end-to-end table, comma-separated")
    parser.add_argument("--speckle", action="store_true", help="speckle SNR per tile")
    parser.add_argument("--tiles", action="store_true", help="tile spacing statistics")
    parser.add_argument("--deform", action="store_true", help="deformation update rows")
    parser.add_argument("--scus", metavar="PATH", help="a SCUS binary (built -O3, outside this "
                        "tree: docs/bench-scatterers.md): run side by side, end to end")
    parser.add_argument("--scus-extract", metavar="PATH", help="a program timing SCUS's "
                        "extraction in process (docs/bench-scatterers.md): run alternately")
    parser.add_argument("--only-e2e", action="store_true", help="the end-to-end table only")
    args = parser.parse_args()
    modes = tuple(m.strip().upper() for m in args.e2e_modes.split(",") if m.strip())
    from importlib.metadata import version

    print(f"# machine: nproc={os.cpu_count()}, CPU: {cpu_model()}, numpy {np.__version__}, "
          f"numba {version('numba')}, Python {platform.python_version()}")
    when = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    print(f"# {when}, load average {os.getloadavg()[0]:.1f} at start (shared machine)\n")
    if args.scus_extract:
        print("## in process vs SCUS's extraction, alternately (target: <= 0.7 x SCUS)\n")
        print("\n".join(in_process_vs_scus(args.repeats, args.scus_extract)) + "\n")
    if args.only_e2e and args.e2e_repeats > 0:
        print("## end to end: sonofem scatterers vs SCUS, whole process (target: <= SCUS)\n")
        print("\n".join(end_to_end(args.e2e_repeats, args.scus, modes)) + "\n")
    if args.only_e2e:
        return
    print("## in process, Cube weighting (target: CPU <= 0.7 x SCUS)\n")
    print("\n".join(in_process(args.repeats)) + "\n")
    print("## numba start-up (fresh processes, 27/cell case)\n")
    print("\n".join(startup()) + "\n")
    print("## end to end: sonofem scatterers, text output (target: <= SCUS)\n")
    print("\n".join(end_to_end(args.e2e_repeats, args.scus, modes)) + "\n")
    print("## 10^12-cell grid (1 m cube, 0.1 mm cells), thesis zone, 8/cell (SCUS aborts)\n")
    print("\n".join(tera(max(3, args.repeats // 3))) + "\n")
    if args.tiles:
        print("## dart tiles\n")
        print("\n".join(tiles()) + "\n")
    if args.speckle:
        print("## envelope SNR (imaging convolution model, 20 x 4 x 30 mm zone, 6 seeds)\n")
        print("\n".join(speckle()) + "\n")
    if args.deform:
        print("## deformation update (125/cell, zone 50 x 2.67 x 60 mm)\n")
        print("\n".join(deform(args.repeats)) + "\n")
    print(f"# load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
