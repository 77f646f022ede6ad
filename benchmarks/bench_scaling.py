"""Issue 28: the organ-scale scene under MPI: iterations, time and memory per dof, scaling.

Three entry points:

``python benchmarks/bench_scaling.py case SCENE [--resolution R] [--solver S] [--depth D]``
    One linear solve of ``SCENE`` (run it under ``mpirun -n N``): every rank builds its slab
    of the mesh, the system is solved at depth ``D`` and rank 0 prints one ``RESULT {json}``
    line: dofs, ranks, the time of each step (mesh, assembly, preconditioner set-up or
    factorisation, solve), Krylov iterations, each rank's peak resident memory, the reaction
    force and the displacement at fixed points (:data:`PROBE_POINTS_MM`).

``python benchmarks/bench_scaling.py tables [--scene SCENE] [--ranks 2] ...``
    Runs the cases one at a time (``mpirun -n k ... case``, a subprocess each, so each peak
    memory is its own) and prints the tables of docs/organ-scale.md: iterations vs mesh
    size, time and memory per dof, direct vs iterative, strong and weak scaling 1 -> 2 ranks,
    the extrapolation to 64 ranks, and the accuracy (iterative vs direct, convergence of
    force and displacement under refinement). Results are also written as JSON (``--json``).

``python benchmarks/bench_scaling.py tune [--resolution 32] [--ladder 64,32,16,4] ...``
    The preconditioner variants of :data:`VARIANTS` (GAMG and BoomerAMG settings) on one
    mesh, then the chosen variant against mesh size: docs/organ-scale.md, "Tuning the
    multigrid".

The resolutions are ``FEM.Resolution`` factors on the scene's preset (``accurate``:
``h_min`` 0.0625 mm x R at the footprint's edges).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SCENE = ROOT / "examples" / "organ_scale.json"
PROBE_POINTS_MM = np.array([
    [50.0, 55.0, 50.0],   # under the face's centre, 5 mm deep (fat)
    [50.0, 45.0, 50.0],   # 15 mm deep (glandular)
    [53.0, 38.0, 46.0],   # the tumour's centre
    [48.0, 30.0, 62.0],   # the fibroadenoma's centre
    [50.0, 20.0, 50.0],   # 40 mm deep
])
"""World points (mm) where the displacement is compared across meshes and solvers."""
TOLERANCES = (1e-4, 1e-6, 1e-8, 1e-10)
"""Relative residuals ``||b - A x|| / ||b||`` whose iteration counts a case records."""
MPIRUN_ENV = {"OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
              "OMPI_MCA_rmaps_base_oversubscribe": "1", "OMPI_MCA_btl_tcp_if_include": "lo"}


# -- one case (inside mpirun) ---------------------------------------------------------------

def _scene(path, resolution, solver):
    import phantoms as ph

    scene = ph.load_scene(path)
    return replace(scene, fem=replace(scene.fem, resolution=resolution, solver=solver,
                                      model="linear"))


def _monitor(history, comm, start):
    """A KSP monitor recording the residual; with ``--progress`` rank 0 prints every 10th."""
    every = int(os.environ.get("SONOFEM_BENCH_PROGRESS", "0"))

    def monitor(_ksp, it, rnorm):
        history.append(float(rnorm))
        if every and comm.rank == 0 and it % every == 0:
            rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
            print(f"progress: iteration {it}, residual {rnorm / history[0]:.2e}, "
                  f"{time.perf_counter() - start:.0f} s, rank 0 peak {rss:.2f} GiB, "
                  f"load {os.getloadavg()[0]:.1f}", file=sys.stderr, flush=True)
    return monitor


def run_case(path, resolution, solver, depth_mm, options=None) -> dict | None:
    """One linear solve on ``MPI.COMM_WORLD``; the result dict on rank 0, None elsewhere.

    ``options``: extra PETSc options (a dict, no prefix) for this solve. An iterative
    solve records its residual history: the iterations each of :data:`TOLERANCES` takes.
    """
    from mpi4py import MPI

    from fem import presets
    from fem.linear.model import FEM
    from fem.mesh.probe import Probe
    from fem.mesh.symmetry import detect_symmetry
    from fem.mesh.volume import Volume

    comm = MPI.COMM_WORLD
    scene = _scene(path, resolution, solver)
    r = presets.resolve(scene.fem)
    probe = Probe.from_zone(scene.zone, scene.grid, r.footprint_mm)
    symmetry = detect_symmetry(scene, probe) if r.symmetry else (False, False)
    comm.Barrier()
    start = time.perf_counter()
    volume = Volume(scene.grid, scene.phantom, probe, r.sizes, symmetry=symmetry, comm=comm)
    comm.Barrier()
    mesh_s = time.perf_counter() - start
    rss_mesh = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # GiB
    model = FEM(volume, element=r.element, contact=r.contact, solver=solver,
                petsc_options=options)
    start = time.perf_counter()
    history, setup_s = [], None
    if solver != "mumps":  # set up here to watch the residual (the model reuses the KSP)
        model._ksp = model._make_ksp()
        model._ksp.setMonitor(_monitor(history, comm, start))
        model._ksp.setUp()
        model._clear_options()
        setup_s = time.perf_counter() - start
    deformation = model.solve(depth_mm)
    total_s = time.perf_counter() - start + model.timings.get("assemble_s", 0.0) + mesh_s
    setup_s = model.timings.get("factor_s") if setup_s is None else setup_s
    to_tol = {f"{tol:g}": next((i for i, h in enumerate(history) if h <= tol * history[0]),
                               None) for tol in TOLERANCES} if history else None
    u = deformation.displacement_at(PROBE_POINTS_MM)
    usage = resource.getrusage(resource.RUSAGE_SELF)
    peaks = comm.gather(usage.ru_maxrss / 2**20, root=0)
    cpu = comm.gather(usage.ru_utime + usage.ru_stime, root=0)  # s: the load-free measure
    mesh_peaks = comm.gather(rss_mesh, root=0)
    cells = volume.mesh.topology.index_map(3).size_global
    if comm.rank != 0:
        return None
    t = model.timings
    return {
        "scene": str(path), "resolution": resolution, "solver": solver, "ranks": comm.size,
        "h_min_mm": r.sizes.h_min_mm, "dofs": model.dofs, "cells": cells,
        "symmetry": list(symmetry), "depth_mm": depth_mm,
        "mesh_s": mesh_s, "assemble_s": t.get("assemble_s"), "setup_s": setup_s,
        "solve_s": t.get("solve_s"), "gather_s": t.get("gather_s"), "total_s": total_s,
        "iterations": getattr(model, "krylov_iterations", None), "iterations_to": to_tol,
        "options": options or {},
        "residual": getattr(model, "relative_residual", None),
        "peak_gib": peaks, "mesh_peak_gib": mesh_peaks, "cpu_s": cpu,
        "force_n": float(deformation.reaction_force_n), "u_mm": u.tolist(),
        "load": os.getloadavg()[0],
    }


# -- the driver (outside mpirun) --------------------------------------------------------------

_DONE = {}
"""(resolution, solver, ranks, depth) -> result already in the ``--json`` file (not re-run)."""


def launch(scene, resolution, solver, ranks, depth_mm=5.0, log=None, options=None) -> dict:
    """Run one case under ``mpirun -n ranks`` (1: plain python) and return its result.

    A case already recorded in the ``--json`` file is taken from it (a run resumes).
    ``options``: extra PETSc options of the solve (a dict, no prefix).
    """
    key = (float(resolution), solver, int(ranks), float(depth_mm),
           json.dumps(options or {}, sort_keys=True))
    if key in _DONE:
        return _DONE[key]
    python = sys.executable
    cmd = [python, str(Path(__file__).resolve()), "case", str(scene), "--resolution",
           str(resolution), "--solver", solver, "--depth", str(depth_mm),
           "--options", json.dumps(options or {})]
    if ranks > 1:
        cmd = ["mpirun", "-n", str(ranks), *cmd]
    start = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, **MPIRUN_ENV},
                          check=False)
    wall = time.perf_counter() - start
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    if proc.returncode != 0 or not lines:
        tail = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
        result = {"resolution": resolution, "solver": solver, "ranks": ranks,
                  "failed": f"exit {proc.returncode}: {tail}"}
    else:
        result = json.loads(lines[-1][len("RESULT "):])
    result["wall_s"] = wall
    if "failed" not in result:
        _DONE[key] = result
    if log is not None:
        print(json.dumps(result), file=log, flush=True)
    return result


def estimated_dofs(scene, resolution) -> int:
    """P2 unknowns of the scene's mesh at ``resolution`` (the node axes alone, no mesh)."""
    from fem import presets
    from fem.mesh.probe import Probe
    from fem.mesh.symmetry import detect_symmetry
    from fem.mesh.volume import build_axes
    from fem.solvers.limits import tensor_mesh_dofs

    s = _scene(scene, resolution, "cg-gamg")
    r = presets.resolve(s.fem)
    probe = Probe.from_zone(s.zone, s.grid, r.footprint_mm)
    sym = detect_symmetry(s, probe) if r.symmetry else (False, False)
    return tensor_mesh_dofs(build_axes(s.grid, s.phantom, probe, r.sizes, sym), r.element)


def resolution_for(scene, dofs, lo=1.0, hi=64.0) -> float:
    """The ``FEM.Resolution`` whose mesh has about ``dofs`` unknowns (bisection, 1 %)."""
    for _ in range(40):
        mid = math.sqrt(lo * hi)
        if estimated_dofs(scene, mid) > dofs:
            lo = mid
        else:
            hi = mid
        if hi / lo < 1.01:
            break
    return round(math.sqrt(lo * hi), 3)


def _fmt(x, spec=".1f"):
    return "-" if x is None else format(x, spec)


def _row(cells):
    return "| " + " | ".join(str(c) for c in cells) + " |"


def _table(header, rows):
    out = [_row(header), _row(["---"] * len(header))]
    out += [_row(r) for r in rows]
    return "\n".join(out)


def _ok(results):
    return [r for r in results if "failed" not in r]


def refinement_table(results) -> str:
    """Iterations, time and memory per dof at each refinement (one solver, one rank count)."""
    rows = []
    for r in results:
        if "failed" in r:
            rows.append([r["solver"], r["ranks"], r["resolution"], "-", "-", "-", "-", "-", "-",
                         r["failed"][:60]])
            continue
        solve = r["setup_s"] + r["solve_s"]
        mem = sum(r["peak_gib"])
        rows.append([r["solver"], r["ranks"], r["resolution"], f"{r['h_min_mm']:.3g}",
                     f"{r['dofs']:,}", _fmt(r["iterations"], "d"), f"{r['setup_s']:.1f}",
                     f"{r['solve_s']:.1f}", f"{1e6 * solve / r['dofs']:.1f}",
                     f"{mem:.2f} ({2**30 * mem / r['dofs'] / 1024:.2f} KiB/dof)"])
    return _table(["solver", "ranks", "FEM.Resolution", "h_min mm", "dofs", "iterations",
                   "set-up s", "solve s", "us/dof (set-up + solve)",
                   "peak GiB all ranks (per dof)"], rows)


def strong_table(one, two) -> str:
    """The same mesh on 1 and 2 ranks."""
    rows = []
    for r in (one, two):
        if "failed" in r:
            rows.append([r["ranks"], "-", "-", "-", "-", "-", "-", r["failed"][:60]])
            continue
        rows.append([r["ranks"], f"{r['dofs']:,}", f"{r['mesh_s']:.1f}",
                     f"{r['assemble_s']:.1f}", f"{r['setup_s']:.1f}", f"{r['solve_s']:.1f}",
                     f"{r['total_s']:.1f}", " / ".join(f"{g:.2f}" for g in r["peak_gib"])])
    table = _table(["ranks", "dofs", "mesh s", "assembly s", "set-up s", "solve s", "total s",
                    "peak GiB per rank"], rows)
    if "failed" not in one and "failed" not in two:
        speedup = one["total_s"] / two["total_s"]
        table += f"\n\nspeed-up 1 -> 2 ranks: {speedup:.2f} (parallel efficiency {speedup / 2:.0%})"
    return table


def weak_table(one, two) -> str:
    """About the same dofs per rank on 1 and 2 ranks."""
    rows = []
    for r in (one, two):
        if "failed" in r:
            rows.append([r["ranks"], r["resolution"], "-", "-", "-", "-", r["failed"][:60]])
            continue
        rows.append([r["ranks"], r["resolution"], f"{r['dofs']:,}",
                     f"{r['dofs'] / r['ranks']:,.0f}", _fmt(r["iterations"], "d"),
                     f"{r['total_s']:.1f}", f"{max(r['peak_gib']):.2f}"])
    table = _table(["ranks", "FEM.Resolution", "dofs", "dofs per rank", "iterations", "total s",
                    "peak GiB (largest rank)"], rows)
    if "failed" not in one and "failed" not in two:
        table += f"\n\nweak-scaling efficiency (time 1 rank / time 2 ranks): " \
                 f"{one['total_s'] / two['total_s']:.0%}"
    return table


def extrapolation(refine, strong, weak, target_dofs, ranks=64) -> str:
    """Time and memory of ``target_dofs`` on ``ranks`` ranks from the measured laws.

    Assumptions (stated in the output): the time per iteration is proportional to the dofs
    per rank (measured at the finest successful mesh of the ladder), each doubling of the
    ranks costs the parallel efficiency measured 1 -> 2 ranks on one mesh (strong
    scaling: communication, not the iteration count), and the iterations grow as the
    ladder's fitted power of the dofs. The weak-scaling run mixes a finer mesh's extra
    iterations into its efficiency, so it is printed, not used.
    """
    ok = [r for r in _ok(refine) if r["ranks"] == refine[0]["ranks"]]
    if len(ok) < 2 or any("failed" in r for r in (*strong, *weak)):
        return "(not enough successful runs to extrapolate)"
    n = np.array([r["dofs"] for r in ok], float)
    its = np.array([r["iterations"] or 1 for r in ok], float)
    mem = np.array([sum(r["peak_gib"]) for r in ok], float)
    it_exp = np.polyfit(np.log(n), np.log(its), 1)[0]
    mem_fit = np.polyfit(n, mem, 1)  # GiB = a * dofs + b (b: per-process fixed cost)
    strong_eff = strong[0]["total_s"] / (2.0 * strong[1]["total_s"])
    weak_eff = weak[0]["total_s"] / weak[1]["total_s"]
    base = max(ok, key=lambda r: r["dofs"])
    per_rank = target_dofs / ranks
    per_it = base["total_s"] / max(base["iterations"] or 1, 1)  # s per iteration
    its_target = (base["iterations"] or 1) * (target_dofs / base["dofs"]) ** it_exp
    doublings = math.log2(ranks / base["ranks"])
    t_target = per_it * (per_rank * base["ranks"] / base["dofs"]) * its_target \
        / strong_eff ** doublings
    gib_rank = mem_fit[0] * per_rank + mem_fit[1] / base["ranks"]
    return "\n".join([
        f"measured: iterations ~ dofs^{it_exp:.2f} over {len(ok)} meshes, "
        f"{per_it:.3f} s per iteration at {base['dofs']:,} dofs on {base['ranks']} ranks, "
        f"memory {1024 * mem_fit[0] * 1e6:.0f} MiB per million dofs + {mem_fit[1]:.2f} GiB "
        f"fixed; parallel efficiency 1 -> 2 ranks {strong_eff:.0%} (strong), weak-scaling "
        f"time ratio {weak_eff:.0%} (a finer mesh: more iterations)",
        f"{target_dofs:,} dofs on {ranks} ranks ({per_rank:,.0f} dofs per rank): about "
        f"{its_target:,.0f} iterations, {t_target:,.0f} s per linear solve (efficiency "
        f"{strong_eff:.0%} per doubling over {doublings:.0f} doublings: "
        f"{strong_eff ** doublings:.0%}), {gib_rank:.2f} GiB per rank",
    ])


def accuracy_table(pairs) -> str:
    """Iterative vs direct on the same mesh: force and displacement differences."""
    rows = []
    for it, direct in pairs:
        if "failed" in it or "failed" in direct:
            rows.append([it.get("resolution"), "-", "-", "-", (it.get("failed") or
                                                                direct.get("failed"))[:60]])
            continue
        u_it, u_d = np.array(it["u_mm"]), np.array(direct["u_mm"])
        du = np.nanmax(np.abs(u_it - u_d)) / np.nanmax(np.abs(u_d))
        df = abs(it["force_n"] / direct["force_n"] - 1.0)
        rows.append([it["resolution"], f"{it['dofs']:,}", f"{df:.1e}", f"{du:.1e}",
                     f"{it['solver']} {it['iterations']} its vs {direct['solver']}"])
    return _table(["FEM.Resolution", "dofs", "force rel. diff", "u rel. diff (max of points)",
                   "solvers"], rows)


def convergence_table(results) -> str:
    """Force and displacement at the fixed points as the mesh is refined."""
    ok = sorted(_ok(results), key=lambda r: r["dofs"])
    if not ok:
        return "(no successful runs)"
    finest = ok[-1]
    u_f = np.array(finest["u_mm"])
    rows = []
    for r in ok:
        u = np.array(r["u_mm"])
        rows.append([r["resolution"], f"{r['h_min_mm']:.3g}", f"{r['dofs']:,}",
                     f"{r['force_n']:.5f}", f"{abs(r['force_n'] / finest['force_n'] - 1):.2%}",
                     " ".join(f"{v:.4f}" for v in u[:, 1]),
                     f"{1000 * np.nanmax(np.abs(u - u_f)):.1f}"])
    return _table(["FEM.Resolution", "h_min mm", "dofs", "force N", "vs finest",
                   "u_y mm at the 5 points", "max |u - u_finest| um"], rows)


def _key(r) -> tuple:
    """The ``_DONE`` key of a recorded result."""
    return (float(r["resolution"]), r["solver"], int(r["ranks"]), float(r["depth_mm"]),
            json.dumps(r.get("options") or {}, sort_keys=True))


VARIANTS = {
    "gamg": ("cg-gamg", {}),
    "gamg, 4 smoothing steps": ("cg-gamg", {"mg_levels_ksp_max_it": 4}),
    "gamg, square graph off": ("cg-gamg", {"pc_gamg_square_graph": 0}),
    "boomeramg 0.5": ("cg-hypre", {"pc_hypre_boomeramg_strong_threshold": 0.5}),
    "boomeramg 0.7": ("cg-hypre", {"pc_hypre_boomeramg_strong_threshold": 0.7}),
    "boomeramg 0.8": ("cg-hypre", {"pc_hypre_boomeramg_strong_threshold": 0.8}),
    "boomeramg 0.9": ("cg-hypre", {"pc_hypre_boomeramg_strong_threshold": 0.9}),
    "boomeramg 0.7, agg_nl 0": ("cg-hypre", {"pc_hypre_boomeramg_strong_threshold": 0.7,
                                             "pc_hypre_boomeramg_agg_nl": 0}),
    "boomeramg 0.7, P_max 2": ("cg-hypre", {"pc_hypre_boomeramg_strong_threshold": 0.7,
                                            "pc_hypre_boomeramg_P_max": 2}),
}
"""``tune``'s preconditioner variants: name -> (FEM.Solver, PETSc options over its AMG)."""


def tune_table(results) -> str:
    """One row per variant: iterations, times, CPU per rank (the load-free measure), memory."""
    rows = []
    for name, r in results:
        if "failed" in r:
            rows.append([name, "-", "-", "-", "-", "-", "-", r["failed"][:60]])
            continue
        rows.append([name, f"{r['dofs']:,}", _fmt(r["iterations"], "d"), f"{r['setup_s']:.1f}",
                     f"{r['solve_s']:.1f}", " / ".join(f"{c:.0f}" for c in r["cpu_s"]),
                     " / ".join(f"{g:.2f}" for g in r["peak_gib"]), f"{r['load']:.1f}"])
    return _table(["variant", "dofs", "CG iterations", "set-up s", "solve s",
                   "CPU s per rank (whole case)", "peak GiB per rank", "load"], rows)


def main_tune(args) -> int:
    """The preconditioner variants of :data:`VARIANTS` on one mesh, then the chosen one's ladder."""
    _resume(args.json)
    log = open(args.json, "a") if args.json else None  # noqa: SIM115 - closed below
    scene = Path(args.scene)
    names = list(VARIANTS) if args.variants == "all" else args.variants.split(";")
    print(f"scene {scene}, FEM.Resolution {args.resolution}, {args.ranks} ranks, depth "
          f"{args.depth} mm, load {os.getloadavg()[0]:.1f}")
    results = [(n, launch(scene, args.resolution, VARIANTS[n][0], args.ranks, args.depth, log,
                          VARIANTS[n][1])) for n in names]
    print("\n## Preconditioner variants, one mesh\n")
    print(tune_table(results))
    if args.ladder:
        solver, options = VARIANTS[args.ladder_variant]
        ladder = [(f"{args.ladder_variant} at {x:g}",
                   launch(scene, x, solver, args.ranks, args.depth, log, options))
                  for x in (float(v) for v in args.ladder.split(","))]
        print(f"\n## {args.ladder_variant} against mesh size\n")
        print(tune_table(ladder))
    if log:
        log.close()
    return 0


def _resume(path) -> None:
    """Take the results already in the ``--json`` file (they are not run again)."""
    if path and Path(path).exists():
        for line in Path(path).read_text().splitlines():
            r = json.loads(line)
            if "failed" not in r:
                _DONE[_key(r)] = r


def main_tables(args) -> int:
    _resume(args.json)
    log = open(args.json, "a") if args.json else None  # noqa: SIM115 - closed below
    scene, solver = Path(args.scene), args.solver
    print(f"scene {scene}, solver {solver}, depth {args.depth} mm, load {os.getloadavg()[0]:.1f}")
    refs = [float(x) for x in args.resolutions.split(",")]
    refine = [launch(scene, x, solver, args.ranks, args.depth, log) for x in refs]
    print("\n## Iterations, time and memory per dof vs mesh size\n")
    print(refinement_table(refine))
    direct = [launch(scene, x, "mumps", args.ranks, args.depth, log) for x in refs[:args.direct]]
    print("\n## Direct (MUMPS) on the same meshes: time and memory\n")
    print(refinement_table(direct))
    print("\n## Accuracy: iterative vs direct, same mesh\n")
    print(accuracy_table(list(zip(refine, direct, strict=False))))
    print("\n## Convergence of force and displacement under refinement\n")
    print(convergence_table(refine))
    strong_res = float(args.strong)
    one = launch(scene, strong_res, solver, 1, args.depth, log)
    two = next((r for r in refine if r["resolution"] == strong_res and args.ranks == 2),
               None) or launch(scene, strong_res, solver, 2, args.depth, log)
    print("\n## Strong scaling 1 -> 2 ranks (same mesh)\n")
    print(strong_table(one, two))
    target = 2 * one.get("dofs", estimated_dofs(scene, strong_res))
    near = [r for r in _ok(refine) if abs(r["dofs"] / target - 1.0) < 0.2]
    weak_res = near[0]["resolution"] if near else resolution_for(scene, target)
    weak_two = launch(scene, weak_res, solver, 2, args.depth, log)
    print("\n## Weak scaling 1 -> 2 ranks (about the same dofs per rank)\n")
    print(weak_table(one, weak_two))
    print("\n## Extrapolation to 64 ranks\n")
    print(extrapolation(refine, (one, two), (one, weak_two), args.target_dofs))
    if log:
        log.close()
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    case = sub.add_parser("case", help="one solve (run under mpirun)")
    case.add_argument("scene")
    case.add_argument("--resolution", type=float, default=1.0)
    case.add_argument("--solver", default="cg-hypre")
    case.add_argument("--depth", type=float, default=5.0)
    case.add_argument("--options", default="{}", help="extra PETSc options, a JSON object")
    case.add_argument("--progress", type=int, default=0, metavar="N",
                      help="print the residual and peak memory every N iterations (stderr)")
    tables = sub.add_parser("tables", help="run the cases one at a time, print the tables")
    tables.add_argument("--scene", default=str(SCENE))
    tables.add_argument("--solver", default="cg-hypre")
    tables.add_argument("--ranks", type=int, default=2)
    tables.add_argument("--resolutions", default="64,32,16",
                        help="FEM.Resolution of the refinement ladder, coarse to fine")
    tables.add_argument("--direct", type=int, default=2,
                        help="how many of the coarsest meshes MUMPS also solves")
    tables.add_argument("--strong", default="64",
                        help="the resolution of the strong-scaling run")
    tables.add_argument("--depth", type=float, default=5.0)
    tables.add_argument("--target-dofs", type=int, default=100_000_000)
    tables.add_argument("--json", help="append every result as one JSON line to this file")
    tune = sub.add_parser("tune", help="compare the AMG variants (VARIANTS) on one mesh")
    tune.add_argument("--scene", default=str(SCENE))
    tune.add_argument("--resolution", type=float, default=32.0)
    tune.add_argument("--ranks", type=int, default=2)
    tune.add_argument("--depth", type=float, default=5.0)
    tune.add_argument("--variants", default="all", help="names of VARIANTS, ';'-separated")
    tune.add_argument("--ladder", default="", help="FEM.Resolution values for the chosen variant")
    tune.add_argument("--ladder-variant", default="boomeramg 0.7")
    tune.add_argument("--json", help="append every result as one JSON line to this file")
    args = parser.parse_args(argv)
    if args.command == "tune":
        return main_tune(args)
    if args.command == "case":
        if args.progress:
            os.environ["SONOFEM_BENCH_PROGRESS"] = str(args.progress)
        result = run_case(args.scene, args.resolution, args.solver, args.depth,
                          json.loads(args.options))
        if result is not None:
            print("RESULT " + json.dumps(result), flush=True)
        return 0
    return main_tables(args)


if __name__ == "__main__":
    sys.exit(main())
