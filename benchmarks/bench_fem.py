"""Accuracy against cost of the deformation model on the thesis Table 4.1 homogeneous scene.

Probe pushed 2.5 mm; error = |u - u_ref| at 1040 points filling the acquisition zone
(13 lateral x 5 elevation x 16 depth), against the converged P2 reference in
tests/data/fem_reference_thesis.npz (benchmarks/bench_fem_reference.py). Each
configuration runs in a fresh process (peak memory = its max RSS); the wall time
is the median over repeats of mesh + assembly + factorisation + solve + gather
(JIT already cached). Writes docs/bench-fem.md.

    PYTHONPATH=. .venv/bin/python benchmarks/bench_fem.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from machine_info import cpu_model  # benchmarks/ (the script's own folder)

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "tests" / "data" / "fem_reference_thesis.npz"
DOC = ROOT / "docs" / "bench-fem.md"
SCENE = ROOT / "examples" / "thesis_homogeneous.json"
CONFIGS = [
    (element, preset, True)
    for element in ("P1", "P2", "TH")
    for preset in ("fast", "balanced", "accurate")
] + [("P2", "balanced", False)]

WORKER = r"""
import json, resource, sys, time, warnings
from dataclasses import replace
import numpy as np
import fem, phantoms
element, preset, symmetry, repeats = sys.argv[1], sys.argv[2], sys.argv[3] == "1", int(sys.argv[4])
scene = phantoms.load_scene(sys.argv[5])
scene = replace(scene, fem=replace(scene.fem, element=element, preset=preset, symmetry=symmetry,
                                    model="linear"))  # the linear model is measured
points = np.load(sys.argv[6])["homogeneous_points_mm"]
times = []
with warnings.catch_warnings():
    warnings.simplefilter("ignore")  # P1 locking warning: that is what is measured
    fem.solve(scene, depths=2.5)  # JIT warm-up
    for _ in range(repeats):
        start = time.perf_counter()
        d = fem.solve(scene, depths=2.5)
        times.append(time.perf_counter() - start)
big = np.random.default_rng(0).uniform(0, 25, (1_000_000, 3))
evals = []
for _ in range(5):
    start = time.perf_counter()
    d.displacement_at(big)
    evals.append(time.perf_counter() - start)
start = time.perf_counter()
sweep = [d.scaled(f / 2.5).reaction_force_n for f in np.linspace(0.5, 4.5, 9)]
sweep_s = time.perf_counter() - start
print(json.dumps({
    "dofs": d.dofs, "times": times, "force": d.reaction_force_n,
    "u": d.displacement_at(points).tolist(), "timings": d.timings,
    "maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    "eval_1m_s": float(np.median(evals)), "sweep_s": sweep_s, "min_jacobian": d.min_jacobian,
}))
"""


MPI_WORKER = r"""
import json, sys, time
from dataclasses import replace
from mpi4py import MPI
import numpy as np
import fem, phantoms
scene = phantoms.load_scene(sys.argv[2])
scene = replace(scene, fem=replace(scene.fem, symmetry=sys.argv[1] == "1", model="linear"))
fem.solve(scene, depths=2.5)  # JIT warm-up
times = []
for _ in range(int(sys.argv[3])):
    MPI.COMM_WORLD.Barrier()
    start = time.perf_counter()
    d = fem.solve(scene, depths=2.5)
    times.append(MPI.COMM_WORLD.allreduce(time.perf_counter() - start, op=MPI.MAX))
if MPI.COMM_WORLD.rank == 0:
    print(json.dumps({"dofs": d.dofs, "times": times, "force": d.reaction_force_n}))
"""


def run_mpi(symmetry, repeats):
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1",
               OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    out = subprocess.run(
        ["mpirun", "-n", "2", sys.executable, "-c", MPI_WORKER, "1" if symmetry else "0",
         str(SCENE), str(repeats)],
        capture_output=True, text=True, env=env, check=True, cwd=ROOT,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def machine() -> str:
    import dolfinx

    return (f"{os.cpu_count()} cores (`nproc` = {os.cpu_count()}), {cpu_model()}; Python "
            f"{platform.python_version()}, dolfinx {dolfinx.__version__}")


def run(element, preset, symmetry, repeats):
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    out = subprocess.run(
        [sys.executable, "-c", WORKER, element, preset, "1" if symmetry else "0", str(repeats),
         str(SCENE), str(REFERENCE)],
        capture_output=True, text=True, env=env, check=True, cwd=ROOT,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    ref = np.load(REFERENCE)
    u_ref, f_ref = ref["homogeneous_displacement_mm"], float(ref["homogeneous_force_n"])
    sys.path.insert(0, str(ROOT))
    from fem import presets

    header = ("| element | preset (h_min / h_max / g mm) | model | dofs | wall time s | "
              "peak memory MB | max error um | RMS error um | force N (error) | "
              "1M-point eval s |")
    rows = [header, "|" + "---|" * 10]
    details = []
    print(header, flush=True)
    for element, preset, symmetry in CONFIGS:
        start = time.perf_counter()
        r = run(element, preset, symmetry, args.repeats)
        err = np.linalg.norm(np.asarray(r["u"]) - u_ref, axis=1) * 1e3
        s = presets.PRESETS[preset].sizes
        row = (f"| {element} | {preset} ({s.h_min_mm:g} / {s.h_max_mm:g} / {s.growth:g}) | "
               f"{'quarter' if symmetry else 'full'} | {r['dofs']:,} | "
               f"{np.median(r['times']):.2f} | {r['maxrss_mb']:.0f} | {err.max():.0f} | "
               f"{np.sqrt(np.mean(err**2)):.0f} | {r['force']:.4f} "
               f"({100 * (r['force'] / f_ref - 1):+.1f}%) | {r['eval_1m_s']:.2f} |")
        rows.append(row)
        steps = ", ".join(f"{k[:-2]} {v:.2f}" for k, v in r["timings"].items())
        details.append(f"- {element} {preset} {'quarter' if symmetry else 'full'}: {steps} s; "
                       f"min det(I + grad u) = {r['min_jacobian']:.2f}; depth sweep of 9 "
                       f"depths by `scaled`: {1e3 * r['sweep_s']:.1f} ms")
        print(row, f"  [{time.perf_counter() - start:.0f} s; {details[-1]}]", flush=True)
    mpi_lines = []
    for symmetry in (True, False):
        r = run_mpi(symmetry, args.repeats)
        line = (f"- `mpirun -n 2`, P2 balanced, {'quarter' if symmetry else 'full'} model: "
                f"{r['dofs']:,} dofs, {np.median(r['times']):.2f} s (median of {args.repeats}), "
                f"force {r['force']:.6f} N")
        mpi_lines.append(line)
        print(line, flush=True)
    text = "\n".join([
        "# Benchmark: fem (deformation model)",
        "",
        "Thesis Table 4.1 homogeneous scene (25 mm cube, E = 50 kPa, nu = 0.49, 12 x 1 mm",
        "footprint, frictionless), probe pushed 2.5 mm. Error: |u - u_ref| at 1040 points",
        "filling the acquisition zone, against P2 on the quarter model with h_min 0.2 mm",
        f"({int(ref['homogeneous_dofs']):,} dofs, reference force {f_ref:.4f} N), itself within "
        f"{1e3 * float(ref['homogeneous_convergence_mm']):.0f} um of the next coarser level",
        "(`benchmarks/bench_fem_reference.py`; an independently graded 533k-dof P2 solution",
        "agreed with it within 10 um, RMS 0.6 um). Wall time: median of "
        f"{args.repeats} runs of `fem.solve` (mesh, assembly, MUMPS factorisation, solve,",
        "gather), JIT cached, one process; peak memory: max RSS of that process.",
        "1M-point eval: `Deformation.displacement_at` on 10^6 random points (median of 5).",
        "",
        f"Machine: {machine()}.",
        "",
        "Command: `PYTHONPATH=. .venv/bin/python benchmarks/bench_fem.py"
        f" --repeats {args.repeats}`",
        "",
        *rows,
        "",
        "Under MPI (same scene and timing, 2 ranks on the 2 cores):",
        "",
        *mpi_lines,
        "",
        "Steps of the last timed run (seconds) per configuration:",
        "",
        *details,
        "",
        "Reading the table: P1 locks at nu = 0.49 (force 26-59% too high, 0.14-0.33 mm",
        "errors that refinement cures only slowly); P2 and Taylor-Hood do not. The quarter",
        "model (exact symmetry of the thesis scenes about the probe's planes, detected",
        "automatically) has the same mesh as the full one mirrored, and so the same answer,",
        "at a quarter of the dofs and about an eighth of the time. The default `balanced`",
        "preset is P2 with h_min 0.25 mm at the footprint edges, growth 1.7, h_max 4 mm.",
        "",
    ])
    kept = DOC.read_text().split("\n## ", 1)[1:] if DOC.exists() else []
    if kept:  # the sections other benchmarks write (benchmarks/bench_solvers.py)
        text = text.rstrip("\n") + "\n\n## " + kept[0]
    DOC.write_text(text)
    print(f"wrote {DOC}")


if __name__ == "__main__":
    main()
