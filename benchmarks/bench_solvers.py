"""The linear solvers against mesh size and nu, and the Newton-Krylov tangent (issue 28).

Thesis Table 4.1 homogeneous scene (25 mm cube, 50 kPa, 12 x 1 mm footprint, quarter
model), P2, probe pushed 1 mm. Each configuration runs in a fresh process (one rank,
``OMP_NUM_THREADS=1``): dofs, CG iterations, set-up (factorisation or AMG hierarchy) and
solve seconds, the process's peak RSS, its RSS before the mesh, and the largest
displacement difference from MUMPS on the same mesh. Tables:

1. ``mumps``, ``cg-gamg``, ``cg-hypre`` at nu = 0.49 on ``balanced`` at three (or more)
   refinements (``FEM.Resolution``): iterations against mesh size, time and memory per dof,
   the direct-iterative crossover;
2. nu from 0.3 to 0.4999 on ``balanced``: iterations of both AMGs (and TH with MUMPS, the
   only TH route);
3. the neo-Hookean frame at 1 mm on ``fast``: the factorised Newton against Newton-Krylov.

Writes its section of docs/bench-fem.md ("## Scalable solvers").

    PYTHONPATH=. .venv/bin/python benchmarks/bench_solvers.py [--resolutions 1,0.6,0.4]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from machine_info import cpu_model  # benchmarks/ (the script's own folder)

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "bench-fem.md"
SCENE = ROOT / "examples" / "thesis_homogeneous.json"
HEADING = "## Scalable solvers (issue 28)"
READING = """Reading (the figures above; times are unreliable at load 10-16 on 2 cores, the
iteration counts and memory are not): the CG iterations stay nearly flat with the mesh,
GAMG 226-272 and BoomerAMG 101-121 from 27,531 to 431,325 dofs (16x): both AMGs with the
rigid-body modes scale. They grow with nu: GAMG 78 / 117 / 226 / 649 at nu 0.3 / 0.45 /
0.49 / 0.499, BoomerAMG 38 / 54 / 110 / 319 and 906 at 0.4999, where GAMG stops at its
1,000 with 1e-7: `auto` takes BoomerAMG for P2 with nu >= 0.499
(`fem.plan.NEAR_INCOMPRESSIBLE_SOLVER`), GAMG below (faster per iteration: 0.04-0.76 s against
0.12-3.6 s, BoomerAMG's growing faster than the dofs here, not investigated), and the
answer at nu -> 0.5 is Taylor-Hood with MUMPS (3.9 s at 28,851 dofs; TH has no iterative
route: its saddle point is indefinite; a block preconditioner was not built). Memory:
2.2 kB/dof (GAMG) and 3.0-3.2 kB/dof (BoomerAMG), flat, against MUMPS's 8.8 / 9.8 /
13.1 kB/dof at 27k / 49k / 110k, growing as its dofs^1.32 fit (`fem.solvers.memory`):
MUMPS's factor is the memory limit of one machine, the iterative solvers' memory per
rank is what `mpirun` divides. Time: MUMPS 3.2 / 19.9 / 76.5 s at 27k / 49k / 110k,
CG + GAMG 11.4 / 56.9 / 72.7-83.1 s: the time crossover is near 100k dofs on this
machine, the memory crossover at every size. Newton-Krylov: the same force to 6 digits
and 16 Newton iterations against CHOLMOD's 15, 2x its time at 13,923 dofs: it is for
tangents beyond the direct limit (1,000,000 dofs or the memory)."""
"""What the tables of the documented run say (kept with the tables)."""

WORKER = r"""
import json, resource, sys, time
from dataclasses import replace
import numpy as np
import fem, phantoms
from fem.linear.build import build
scene = phantoms.load_scene(sys.argv[1])
preset, resolution, nu, element, solver, model = sys.argv[2:8]
alone = model == "linear-alone"  # the iterative solve without the MUMPS reference
model = "linear" if alone else model
bg = scene.phantom.background
phantom = replace(scene.phantom, background=replace(bg, poisson_ratio=float(nu)),
                  objects=tuple(replace(o, poisson_ratio=float(nu)) for o in scene.phantom.objects))
settings = replace(scene.fem, preset=preset, resolution=float(resolution), element=element,
                   model=model)
scene = replace(scene, phantom=phantom, fem=settings)
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
points = np.random.default_rng(0).uniform([6, 20, 6], [19, 25, 19], (500, 3))
out = {}
for name in ("mumps", solver) if solver != "mumps" and model == "linear" and not alone else (
        solver,):
    s = replace(scene, fem=replace(settings, solver=name))
    start = time.perf_counter()
    if model == "linear":
        m = build(s)
        unit = m.unit_solution()
        d = m.solve(1.0)
        t = dict(m.timings)
        its = m.krylov_iterations
        m.release()
        newton = 0
    else:
        d = fem.solve(s, depths=1.0)
        t = d.timings
        its = d.krylov_iterations
        newton = d.newton_iterations
    out[name] = dict(dofs=d.dofs, its=its, newton=newton, solver=d.fem_solver,
                     setup=t.get("factor_s", float("nan")), solve=t.get("solve_s", float("nan")),
                     total=time.perf_counter() - start, force=d.reaction_force_n,
                     u=d.displacement_at(points))
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
r = out[solver]
ref = out.get("mumps", r)
diff = float(np.nanmax(np.abs(r["u"] - ref["u"])) / np.nanmax(np.abs(ref["u"])))
print(json.dumps({k: v for k, v in r.items() if k != "u"} | {
    "before_mb": before, "peak_mb": peak, "rel_diff": diff,
    "force_diff": r["force"] / ref["force"] - 1, "separate": len(out) == 1}))
"""


def run(preset, resolution, nu, element, solver, model="linear"):
    """One configuration in a fresh process; its JSON record."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    res = subprocess.run([sys.executable, "-c", WORKER, str(SCENE), preset, str(resolution),
                          str(nu), element, solver, model], capture_output=True, text=True,
                         env=env, cwd=ROOT)
    if res.returncode != 0:
        return {"error": res.stderr.strip().splitlines()[-1][:160]}
    return json.loads(res.stdout.strip().splitlines()[-1])


def load():
    return os.getloadavg()[0]


def size_table(resolutions):
    rows = ["| FEM.Resolution | dofs | solver | CG iterations | set-up s | solve s | "
            "peak RSS MB | (peak - start) / dof kB | rel. diff from mumps | load |",
            "|---|---|---|---|---|---|---|---|---|---|"]
    for res in resolutions:
        for solver in ("mumps", "cg-gamg", "cg-hypre"):
            r = run("balanced", res, 0.49, "P2", solver)
            if "error" in r:
                rows.append(f"| {res:g} | - | {solver} | {r['error']} | | | | | | |")
            else:
                # the worker solved MUMPS first for the iterative rows: their peak includes it
                per = ((r["peak_mb"] - r["before_mb"]) * 1024 / r["dofs"]) if (
                    solver == "mumps") else float("nan")
                rows.append(f"| {res:g} | {r['dofs']:,} | {solver} | {r['its']} | "
                            f"{r['setup']:.2f} | {r['solve']:.2f} | "
                            f"{r['peak_mb']:.0f} | {per:.1f} | {r['rel_diff']:.1e} | "
                            f"{load():.1f} |")
            print(rows[-1], flush=True)
    return rows


def memory_rows(resolutions):
    """Iterative solves alone (their own peak RSS), for the memory model."""
    rows = ["| FEM.Resolution | dofs | solver | CG iterations | set-up s | solve s | "
            "peak RSS MB | start RSS MB | (peak - start) / dof kB | load |",
            "|---|---|---|---|---|---|---|---|---|---|"]
    for res in resolutions:
        for solver in ("cg-gamg", "cg-hypre"):
            r = run("balanced", res, 0.49, "P2", solver, model="linear-alone")
            if "error" in r:
                rows.append(f"| {res:g} | - | {solver} | {r['error']} | | | | | | |")
            else:
                per = (r["peak_mb"] - r["before_mb"]) * 1024 / r["dofs"]
                rows.append(f"| {res:g} | {r['dofs']:,} | {solver} | {r['its']} | "
                            f"{r['setup']:.2f} | {r['solve']:.2f} | {r['peak_mb']:.0f} | "
                            f"{r['before_mb']:.0f} | {per:.2f} | {load():.1f} |")
            print(rows[-1], flush=True)
    return rows


def nu_table(nus):
    rows = ["| nu | element | solver | dofs | CG iterations | set-up s | solve s | "
            "rel. diff from mumps | load |", "|---|---|---|---|---|---|---|---|---|"]
    for nu in nus:
        for element, solver in (("P2", "cg-gamg"), ("P2", "cg-hypre"), ("TH", "mumps")):
            r = run("balanced", 1.0, nu, element, solver)
            if "error" in r:
                rows.append(f"| {nu:g} | {element} | {solver} | | {r['error']} | | | | |")
            else:
                rows.append(f"| {nu:g} | {element} | {solver} | {r['dofs']:,} | {r['its']} | "
                            f"{r['setup']:.2f} | {r['solve']:.2f} | {r['rel_diff']:.1e} | "
                            f"{load():.1f} |")
            print(rows[-1], flush=True)
    return rows


def newton_table():
    rows = ["| FEM.Solver | tangent | dofs | Newton iterations | Krylov iterations | "
            "frame s | force N | load |", "|---|---|---|---|---|---|---|---|"]
    for solver in ("mumps", "cg-gamg", "cg-hypre"):
        r = run("fast", 1.0, 0.49, "P2", solver, model="neo-hookean")
        if "error" in r:
            rows.append(f"| {solver} | {r['error']} | | | | | | |")
        else:
            rows.append(f"| {solver} | {r['solver']} | {r['dofs']:,} | {r['newton']} | "
                        f"{r['its']} | {r['total']:.1f} | {r['force']:.6f} | {load():.1f} |")
        print(rows[-1], flush=True)
    return rows


def write_section(lines):
    text = DOC.read_text() if DOC.exists() else ""
    head, _, rest = text.partition("\n" + HEADING)
    tail = ""
    if rest and "\n## " in rest:
        tail = "\n## " + rest.split("\n## ", 1)[1]
    DOC.write_text(head.rstrip("\n") + "\n\n" + "\n".join([HEADING, *lines]) + "\n" + tail)
    print(f"wrote {DOC} ({HEADING})")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--resolutions", default="1,0.6,0.4",
                        help="FEM.Resolution of the balanced preset, comma-separated")
    parser.add_argument("--memory-resolutions", default="0.4,0.2",
                        help="resolutions of the iterative-only memory rows")
    parser.add_argument("--nus", default="0.3,0.45,0.49,0.499,0.4999")
    parser.add_argument("--no-doc", action="store_true", help="print the tables only")
    args = parser.parse_args()
    start = time.time()
    resolutions = [float(v) for v in args.resolutions.split(",")]
    sizes = size_table(resolutions)
    mem = memory_rows([float(v) for v in args.memory_resolutions.split(",") if v])
    nus = nu_table([float(v) for v in args.nus.split(",")])
    newton = newton_table()
    command = ("PYTHONPATH=. .venv/bin/python benchmarks/bench_solvers.py --resolutions "
               f"{args.resolutions} --memory-resolutions {args.memory_resolutions} --nus "
               f"{args.nus}")
    lines = ["", f"Command: `{command}` ({time.time() - start:.0f} s). Machine: "
             f"{os.cpu_count()} cores, {cpu_model()}; one rank, `OMP_NUM_THREADS=1`; load = the "
             "1-minute load average after the row (other jobs shared the machine).", "",
             "Thesis homogeneous scene, quarter model, P2, nu = 0.49, 1 mm push, `balanced` "
             "preset refined by FEM.Resolution. CG stops at a relative (unpreconditioned) "
             "residual of 1e-10; rel. diff = max |u - u_mumps| / max |u_mumps| at 500 points "
             "under the probe.", "", *sizes, "",
             "The iterative solves alone (a fresh process each, no MUMPS): memory per dof for "
             "`fem.solvers.memory.ITERATIVE_BYTES_PER_DOF`.", "", *mem, "",
             "Against nu (`balanced`, Resolution 1):", "", *nus, "",
             "The neo-Hookean frame (`fast`, 1 mm, rounded 5 mm face): the factorised Newton "
             "(FEM.Solver mumps: CHOLMOD here) against Newton-Krylov (GMRES + the AMG, "
             "rebuilt when stale):", "", *newton, "", *READING.splitlines(), ""]
    if not args.no_doc:
        write_section(lines)


if __name__ == "__main__":
    main()
