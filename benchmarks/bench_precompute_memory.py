"""Benchmark: peak memory of ``sonofem sweep --path`` against the precompute's estimate (issue 25).

The condensed linear probe response (:mod:`fem.realtime`) factorises the bottom-clamped
stiffness and keeps ``G`` (top dofs squared) and ``Z`` (region values x top dofs) in
float64: at ``accurate`` on the combination matrix's 10 x 6 x 10 mm block it ran a 24 GB
machine out of memory. Each configuration runs the whole command in a fresh process
(an empty probe-response cache) and records the process's peak resident memory
(``ru_maxrss``), the resident memory just before and after the factorisation and MUMPS's
own figure (INFOG(22), MB effectively used by the factorisation), next to
:func:`fem.realtime.memory.precompute_estimate`'s prediction (``--fit`` prints the
least-squares fit of its constants from the same rows instead).

    .venv/bin/python benchmarks/bench_precompute_memory.py
    .venv/bin/python benchmarks/bench_precompute_memory.py --only fast-aligned balanced-turned
    .venv/bin/python benchmarks/bench_precompute_memory.py --fit

The configurations are the matrix block's scene (a 4 x 1 mm face, 1 mm deep, three
positions 0.5 mm apart) at each preset and ``FEM.Resolution``, aligned (a half model) and
turned 30 degrees (no mirror plane, a twisted path mesh), and the thesis scene's 21
positions at ``fast`` and ``balanced``. A configuration whose prediction is above
``--max-gb`` (default 6) is listed with its prediction only.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

BLOCK_PATH = "-0.5:0.5:0.5"
THESIS_PATH = "-5:5:0.5"

CONFIGS = {  # name -> (scene, preset, resolution, pose, path, depth mm)
    "fast-aligned": ("block", "fast", 1.0, "aligned", BLOCK_PATH, 1.0),
    "fast-turned": ("block", "fast", 1.0, "turned", BLOCK_PATH, 1.0),
    "balanced-aligned": ("block", "balanced", 1.0, "aligned", BLOCK_PATH, 1.0),
    "balanced-turned": ("block", "balanced", 1.0, "turned", BLOCK_PATH, 1.0),
    "accurate-r2.5-aligned": ("block", "accurate", 2.5, "aligned", BLOCK_PATH, 1.0),
    "balanced-r0.6-turned": ("block", "balanced", 0.6, "turned", BLOCK_PATH, 1.0),
    "accurate-r2-aligned": ("block", "accurate", 2.0, "aligned", BLOCK_PATH, 1.0),
    "accurate-r2-turned": ("block", "accurate", 2.0, "turned", BLOCK_PATH, 1.0),
    "accurate-r1.5-aligned": ("block", "accurate", 1.5, "aligned", BLOCK_PATH, 1.0),
    "accurate-aligned": ("block", "accurate", 1.0, "aligned", BLOCK_PATH, 1.0),
    "accurate-turned": ("block", "accurate", 1.0, "turned", BLOCK_PATH, 1.0),
    "thesis-fast": ("thesis", "fast", 1.0, "aligned", THESIS_PATH, 2.5),
    "thesis-balanced": ("thesis", "balanced", 1.0, "aligned", THESIS_PATH, 2.5),
}

BASE = [{"Angle": -90, "Axis": {"x": 0, "y": 0, "z": 1}}]
TURN = {"Angle": 30, "Axis": {"x": 0, "y": 1, "z": 0}}


def block_scene(preset: str, resolution: float, pose: str) -> dict:
    """The combination matrix's block (tests/combination_matrix.py, primitives source)."""
    background = {"Value": 1, "E": 50, "nu": 0.45}
    return {
        "Grid": {"Dimension": {"x": 10, "y": 6, "z": 10}, "CellDim": 1, "SamplesPerCell": 4,
                 "Sampler": "dart", "FixedSeed": 5, "UseRot": True,
                 "WeightingObject": {"Type": "Phantom", "Background": background, "GeomObj": [
                     {"Type": "Sphere", "Name": "ball", "Position": {"x": 5, "y": 3, "z": 5},
                      "Size": 1.5, "Value": 5, "E": 150, "nu": 0.45}]}},
        "AcquisitionZone": {"Dimension": {"Width": 4, "Height": 1, "Depth": 4},
                            "Position": {"x": 5, "y": 6, "z": 5},
                            "Rotation": BASE + ([TURN] if pose == "turned" else [])},
        "FEM": {"Footprint": {"Width": 4, "Height": 1}, "Preset": preset,
                "Resolution": resolution, "Model": "linear", "Patch": "prescribed"},
        "Imaging": {"Pixels": {"Lateral": 40, "Axial": 40}},
        "Indentation": 1.0,
        "OutFile": {"Mode": "SPACE", "Name": "scatterers.txt"},
    }


def scene_file(name: str, folder: Path) -> Path:
    kind, preset, resolution, pose, _, _ = CONFIGS[name]
    if kind == "block":
        data = block_scene(preset, resolution, pose)
    else:
        data = json.loads((ROOT / "examples" / "thesis_homogeneous.json").read_text())
        data.setdefault("FEM", {}).update({"Preset": preset, "Model": "linear"})
    path = folder / f"{name}.json"
    path.write_text(json.dumps(data))
    return path


CHILD = r"""
import json, resource, sys, time
import h5py  # before dolfinx: the two must share one HDF5
from fem.realtime import precompute
from sonofem import cli

def rss_gb():
    for line in open("/proc/self/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024 / 1e9
info = {}
original = precompute._factorise
def factorise(A):
    info["rss_before_factor_gb"] = rss_gb()
    ksp = original(A)
    info["rss_after_factor_gb"] = rss_gb()
    info["infog22_mb"] = int(ksp.getPC().getFactorMatrix().getMumpsInfog(22))
    info["dofs"] = A.getSize()[0]
    return ksp
precompute._factorise = factorise
start = time.perf_counter()
status = cli.main(sys.argv[1:])
info["seconds"] = time.perf_counter() - start
info["status"] = status
info["peak_gb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 / 1e9
print("RESULT " + json.dumps(info))
"""


def predicted(scene_path: Path, path: str, depth: float) -> dict:
    import phantoms
    from fem.realtime.memory import precompute_estimate
    from sonofem import realtime

    scene = phantoms.load_scene(scene_path)
    positions = realtime.parse_path(path)
    return precompute_estimate(scene, realtime.footprint_centres(scene, positions), depth)


def measure(name: str, folder: Path) -> dict:
    scene = scene_file(name, folder)
    _, _, _, _, path, depth = CONFIGS[name]
    env = dict(os.environ, SONOFEM_CACHE_DIR=str(folder / f"cache-{name}"))
    argv = [sys.executable, "-c", CHILD, "sweep", str(scene), "-o", str(folder / f"out-{name}"),
            f"--path={path}", "--depths", f"{depth:g}", "--quiet"]
    out = subprocess.run(argv, capture_output=True, text=True, cwd=ROOT, env=env)
    lines = [ln for ln in out.stdout.splitlines() if ln.startswith("RESULT ")]
    if out.returncode != 0 or not lines:
        raise RuntimeError(f"{name}: exit {out.returncode}\n{out.stderr[-2000:]}")
    return json.loads(lines[-1][len("RESULT "):])


def fit(rows) -> None:
    """Least squares of the constants of fem.realtime.memory from the measured rows."""
    rows = [r for r in rows if "peak_gb" in r]
    dofs = np.array([r["dofs"] for r in rows], float)
    factor = np.array([r["infog22_mb"] / 1e3 for r in rows])
    p, log_a = np.polyfit(np.log(dofs / 1e5), np.log(factor), 1)
    print(f"factor (INFOG(22)) = {np.exp(log_a):.4g} GB x (dofs / 1e5)^{p:.4g}")
    arrays = np.array([r["arrays_gb"] for r in rows])
    peak = np.array([r["peak_gb"] for r in rows])
    a = np.stack([np.ones_like(peak), factor, arrays], 1)
    coef, *_ = np.linalg.lstsq(a, peak, rcond=None)
    print(f"peak = {coef[0]:.4g} GB + {coef[1]:.4g} x factor + {coef[2]:.4g} x (G + Z)")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="*", default=None, choices=sorted(CONFIGS))
    parser.add_argument("--max-gb", type=float, default=6.0,
                        help="run only the configurations predicted below this (GB)")
    parser.add_argument("--fit", action="store_true", help="print the fit of the constants")
    args = parser.parse_args(argv)
    from benchmarks.machine_info import cpu_model

    print(f"# {cpu_model()}, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f} at start")
    print("| configuration | dofs | top dofs | G + Z (GB) | factor, INFOG(22) (GB) | "
          "factor, RSS step (GB) | peak RSS (GB) | predicted (GB) | time (s) |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    rows = []
    with tempfile.TemporaryDirectory(prefix="sonofem_memory_") as tmp:
        folder = Path(tmp)
        for name in args.only or CONFIGS:
            scene = scene_file(name, folder)
            est = predicted(scene, CONFIGS[name][4], CONFIGS[name][5])
            row = {"name": name, "arrays_gb": est["arrays_bytes"] / 1e9, **est}
            if est["peak_bytes"] / 1e9 <= args.max_gb:
                row.update(measure(name, folder))
            rows.append(row)
            got = (f"{row['infog22_mb'] / 1e3:.2f} | "
                   f"{row['rss_after_factor_gb'] - row['rss_before_factor_gb']:.2f} | "
                   f"{row['peak_gb']:.2f}" if "peak_gb" in row else "not run | not run | not run")
            print(f"| {name} | {est['dofs']:,} | {est['top_dofs']:,} | {row['arrays_gb']:.3f} | "
                  f"{got} | {est['peak_bytes'] / 1e9:.2f} | "
                  f"{row.get('seconds', float('nan')):.1f} |", flush=True)
    print(f"# load {os.getloadavg()[0]:.1f} at the end")
    if args.fit:
        fit(rows)


if __name__ == "__main__":
    main()
