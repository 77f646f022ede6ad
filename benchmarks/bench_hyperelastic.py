"""Linear against neo-Hookean on the thesis scenes: where the linear model stops being accurate.

For each scene the linear model is solved once and the neo-Hookean load path is
walked once through the depths. At every depth: the max and RMS difference (um) of
the displacement of the zone's scatterers (the scene's own SCUS scatterers, reference
positions), the force ratio neo-Hookean / linear, the linear model's compression
``1 - min det(I + grad u)`` outside the rim layer (what ``FEM.Model auto`` looks at,
:mod:`fem.models`), the neo-Hookean ``min det F`` there and the Newton iterations and
wall time of the path. Prints a Markdown table (paste it into docs/bench-hyperelastic.md).

    PYTHONPATH=. .venv/bin/python benchmarks/bench_hyperelastic.py \
        --scene thesis_homogeneous --preset fast --edge-radius 0 --depths 0.5:4.5:0.5

``--against-reference`` instead walks the neo-Hookean path twice, on the model's own
mesh and quadrature (what ``sonofem`` solves) and on a reference (the ``fast`` sizes with
the contact band of :mod:`fem.mesh.contact_band`, quadrature degree 4), and prints their
difference per depth (zone scatterers, force) with each one's Newton iterations,
factorisations, GMRES iterations and time: the accuracy check of the model's mesh.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
from mpi4py import MPI

ROOT = Path(__file__).resolve().parents[1]


def parse_depths(text):
    """``a:b:s`` (b included) or a comma list -> list of float (mm)."""
    if ":" in text:
        a, b, s = (float(v) for v in text.split(":"))
        return [round(a + i * s, 9) for i in range(int(np.floor((b - a) / s + 1e-9)) + 1)]
    return [float(v) for v in text.split(",")]


def run(scene_name, preset, radius, depths, log=print):
    """Rows of the comparison table for one scene (see the module docstring)."""
    import fem
    import phantoms
    import scatterers
    from fem import models

    scene = phantoms.load_scene(ROOT / "examples" / f"{scene_name}.json")
    scene = replace(scene, fem=replace(scene.fem, preset=preset, edge_radius_mm=radius))
    points = scatterers.extract(scene.grid, scene.zone, weight=scene.phantom.weight).positions_mm
    comm = MPI.COMM_SELF
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        linear = fem.solve(scene, depths=1.0, comm=comm, model="linear")
    t_linear = time.perf_counter() - start
    start = time.perf_counter()
    hyper = models.build_hyperelastic(scene, max(depths), comm=comm)
    t_build = time.perf_counter() - start
    rows, reached = [], None
    try:
        frames = hyper.solve_path(depths, progress=log)
    except fem.FemSolverError as exc:
        log(f"stopped: {exc}")
        reached = str(exc)
        frames = []
    t_path = time.perf_counter() - start
    for d, frame in zip(depths, frames, strict=False):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            lin = linear.scaled(d)
        u_l = lin.displacement_at(points)
        u_n = frame.displacement_at(points)
        diff = np.linalg.norm(u_n - u_l, axis=1) * 1e3
        rows.append({
            "scene": scene_name, "preset": preset, "edge_radius_mm": radius, "depth_mm": d,
            "max_um": float(np.nanmax(diff)), "rms_um": float(np.sqrt(np.nanmean(diff ** 2))),
            "force_ratio": frame.reaction_force_n / lin.reaction_force_n,
            "force_nh_n": frame.reaction_force_n, "force_lin_n": lin.reaction_force_n,
            "linear_compression": 1.0 - lin.min_jacobian, "nh_jmin": frame.min_jacobian,
            "newton_iterations": frame.newton_iterations, "load_steps": frame.load_steps,
        })
    steps = [(s.depth_mm, s.iterations, s.residual, s.seconds) for s in hyper.report.steps]
    info = {"dofs": hyper.dofs, "linear_s": t_linear, "build_s": t_build, "path_s": t_path,
            "steps": steps, "cuts": hyper.report.cuts, "stopped": reached,
            "factorisations": hyper.newton.factorisations,
            "gmres": hyper.newton.krylov_iterations,
            "scatterers": len(points)}
    hyper.release()
    return rows, info


def _path(hyper, depths, points, log):
    start = time.perf_counter()
    frames = hyper.solve_path(depths, progress=log)
    info = {"dofs": hyper.dofs, "path_s": time.perf_counter() - start,
            "iterations": hyper.report.newton_iterations, "steps": len(hyper.report.steps),
            "factorisations": hyper.newton.factorisations,
            "gmres": hyper.newton.krylov_iterations, "quadrature": hyper.quadrature_degree}
    u = [f.displacement_at(points) for f in frames]
    forces = [f.reaction_force_n for f in frames]
    hyper.release()
    return u, forces, info


def against_reference(scene_name, preset, radius, depths, log=print):
    """The model's mesh against the reference mesh along the same path (module docstring)."""
    import phantoms
    import scatterers
    from fem import models
    from fem.hyperelastic.model import QUADRATURE_DEGREE, HyperelasticFEM
    from fem.mesh.contact_band import contact_axes
    from fem.mesh.probe_face import contact_margin_mm
    from fem.mesh.volume import Volume

    scene = phantoms.load_scene(ROOT / "examples" / f"{scene_name}.json")
    scene = replace(scene, fem=replace(scene.fem, preset=preset, edge_radius_mm=radius))
    points = scatterers.extract(scene.grid, scene.zone, weight=scene.phantom.weight).positions_mm
    comm = MPI.COMM_SELF
    model = models.build_hyperelastic(scene, max(depths), comm=comm)
    u_m, f_m, info_m = _path(model, depths, points, log)
    vol = model.volume
    sizes = models.presets.fast.sizes
    axes = contact_axes(scene.grid, scene.phantom, vol.probe, sizes, vol.symmetry,
                        contact_margin_mm(max(depths), radius))
    ref_vol = Volume(scene.grid, scene.phantom, vol.probe, sizes, symmetry=vol.symmetry,
                     axes_mm=axes, comm=comm)
    ref = HyperelasticFEM(ref_vol, contact=model.contact, edge_radius_mm=radius,
                          quadrature_degree=QUADRATURE_DEGREE)
    u_r, f_r, info_r = _path(ref, depths, points, log)
    rows = []
    for i, d in enumerate(depths):
        diff = np.linalg.norm(u_m[i] - u_r[i], axis=1) * 1e3
        rows.append({"depth_mm": d, "max_um": float(np.nanmax(diff)),
                     "rms_um": float(np.sqrt(np.nanmean(diff ** 2))),
                     "force_n": f_m[i], "force_ref_n": f_r[i]})
    return rows, info_m, info_r


def reference_table(rows):
    """Markdown table of :func:`against_reference`'s rows."""
    out = ["| depth mm | max diff um | RMS diff um | F model N | F reference N | F ratio |",
           "|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['depth_mm']:g} | {r['max_um']:.1f} | {r['rms_um']:.1f} | "
                   f"{r['force_n']:.4f} | {r['force_ref_n']:.4f} | "
                   f"{r['force_n'] / r['force_ref_n']:.4f} |")
    return "\n".join(out)


def table(rows):
    """Markdown table of the rows."""
    out = ["| scene | R mm | depth mm | max diff um | RMS diff um | F_nh / F_lin | F_nh N | "
           "linear 1 - J_min | nh J_min | Newton its (cum.) |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['scene']} | {r['edge_radius_mm']:g} | {r['depth_mm']:g} | "
                   f"{r['max_um']:.1f} | {r['rms_um']:.1f} | {r['force_ratio']:.3f} | "
                   f"{r['force_nh_n']:.3f} | {r['linear_compression']:.3f} | "
                   f"{r['nh_jmin']:.3f} | {r['newton_iterations']} |")
    return "\n".join(out)


def main():
    """Command line (see the module docstring)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", default="thesis_homogeneous")
    p.add_argument("--preset", default="balanced")
    p.add_argument("--edge-radius", type=float, default=None, help="mm (default: the model's)")
    p.add_argument("--depths", default="0.5:4.5:0.5")
    p.add_argument("--json", default=None, help="also write rows and info to this file")
    p.add_argument("--against-reference", action="store_true",
                   help="the model's mesh against the fast + contact band mesh, degree 4")
    args = p.parse_args()
    from fem.mesh.probe_face import DEFAULT_EDGE_RADIUS_MM

    radius = DEFAULT_EDGE_RADIUS_MM if args.edge_radius is None else args.edge_radius
    if args.against_reference:
        rows, info_m, info_r = against_reference(args.scene, args.preset, radius,
                                                 parse_depths(args.depths))
        print(reference_table(rows))
        for name, info in (("model", info_m), ("reference", info_r)):
            print(f"{name}: {info['dofs']} dofs, quadrature degree {info['quadrature']}, "
                  f"{info['steps']} steps, {info['iterations']} Newton iterations, "
                  f"{info['factorisations']} factorisations, {info['gmres']} GMRES iterations, "
                  f"path {info['path_s']:.1f} s")
        return
    rows, info = run(args.scene, args.preset, radius, parse_depths(args.depths),
                     log=lambda s: print(s, flush=True))
    print(table(rows))
    print(f"dofs {info['dofs']}, linear solve {info['linear_s']:.1f} s, neo-Hookean mesh+forms "
          f"{info['build_s']:.1f} s, path {info['path_s']:.1f} s, {len(info['steps'])} steps, "
          f"{info['cuts']} cut, {info['factorisations']} factorisations, {info['gmres']} GMRES "
          f"iterations, {info['scatterers']} scatterers"
          + (f"; {info['stopped']}" if info["stopped"] else ""))
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": rows, "info": info}, indent=1))


if __name__ == "__main__":
    main()
