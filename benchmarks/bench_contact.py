"""Contact against the prescribed face on a thesis scene: force, patch width and time.

``FEM.Patch "contact"`` (:mod:`fem.linear.contact`, rigid face with ``--edge-radius`` mm edges)
against ``"prescribed"`` (the linear model's footprint) on one scene and preset:

1. the level probe at ``--depths``: force and contact width of both, one contact mesh
   (warm starts from the previous depth), and the time of one contact frame against one
   prescribed frame at ``--time-depth`` (each a full ``fem.solve``, median of ``--repeat``);
2. the probe rocked (tilted about its elevation axis) and turned (about the surface
   normal) by 0, 15 and 30 degrees at ``--pose-depth`` mm (contact), with the force and
   width; the prescribed face takes turns but no tilt.

``--time-only``: only the time table (wall and CPU seconds, factorisation counts; the
scene's linear model for both patches). ``--gap-table``: the default linearised gap
against the exact gap on one mesh (level at ``--depths``, rocked ``--rock`` degrees at
``--pose-depth``). ``--mesh-table``: the preset's contact mesh against banded meshes.
Prints Markdown tables (docs/bench-poses.md).

    PYTHONPATH=. .venv/bin/python benchmarks/bench_contact.py --preset balanced \\
        --time-only --time-depth 1.0 --repeat 3
    PYTHONPATH=. .venv/bin/python benchmarks/bench_contact.py --preset balanced \\
        --gap-table --depths 0.5,1.5,2.5 --rock 10 --pose-depth 1.0
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
import warnings
from pathlib import Path

from mpi4py import MPI

ROOT = Path(__file__).resolve().parents[1]
BASE = {"Angle": -90, "Axis": {"x": 0, "y": 0, "z": 1}}


def scene_with(name, preset, radius, rotation=None, patch="contact", **fem_keys):
    """The example scene with its FEM settings and probe pose replaced (linear model)."""
    import phantoms

    data = json.loads((ROOT / "examples" / f"{name}.json").read_text())
    data.setdefault("FEM", {}).update(Preset=preset, EdgeRadius=radius, Patch=patch,
                                      **{"Model": "linear", **fem_keys})
    if rotation is not None:
        data["AcquisitionZone"]["Rotation"] = rotation
    data.pop("Force", None)
    return phantoms.parse_scene(data, source=name)


def block_with(rotation, patch, radius, resolution):
    """A 16 x 8 x 16 mm homogeneous block (E 10 kPa, nu 0.3) under a 6 x 2 mm face."""
    import phantoms

    data = {
        "Grid": {"Dimension": {"x": 16, "y": 8, "z": 16}, "CellDim": 1, "SamplesPerCell": 1,
                 "WeightingObject": {"Type": "Phantom", "GeomObj": [],
                                     "Background": {"Value": 1, "E": 10, "nu": 0.3}}},
        "AcquisitionZone": {"Dimension": {"Width": 6, "Height": 1, "Depth": 4},
                            "Position": {"x": 8, "y": 8, "z": 8}, "Rotation": rotation},
        "FEM": {"Preset": "fast", "Footprint": {"Width": 6, "Height": 2}, "Patch": patch,
                "EdgeRadius": radius, "Resolution": resolution, "Model": "linear"},
    }
    return phantoms.parse_scene(data, source="block")


def block_table(depth, comm):
    """Both patches on the small block, rocked and turned 0 / 15 / 30 degrees."""
    import fem

    print(f"Small block (16 x 8 x 16 mm, 6 x 2 mm face, 1 mm edges, Resolution 2) at {depth:g} "
          "mm past first touch\n")
    print("| pose | degrees | contact force (N) | contact width (mm) | prescribed force (N) | "
          "contact s | prescribed s |")
    print("|---|---|---|---|---|---|---|")
    for kind, axis in (("rock", {"x": 1, "y": 0, "z": 0}), ("turn", {"x": 0, "y": 1, "z": 0})):
        for deg in (0.0, 15.0, 30.0):
            rotation = [BASE, {"Angle": deg, "Axis": axis}]
            out = []
            for patch in ("contact", "prescribed"):
                start = time.perf_counter()
                d = fem.solve(block_with(rotation, patch, 1.0, 2.0), depths=depth, comm=comm)
                out.append((d, time.perf_counter() - start))
            (c, tc), (p, tp) = out
            print(f"| {kind} | {deg:g} | {c.reaction_force_n:.5f} | {c.contact_width_mm:.2f} | "
                  f"{p.reaction_force_n:.5f} | {tc:.1f} | {tp:.1f} |", flush=True)


def timed(fn, repeat):
    """(median wall seconds, median CPU seconds, last result) of ``repeat`` calls."""
    walls, cpus, out = [], [], None
    for _ in range(repeat):
        start, cpu = time.perf_counter(), time.process_time()
        out = fn()
        walls.append(time.perf_counter() - start)
        cpus.append(time.process_time() - cpu)
    return statistics.median(walls), statistics.median(cpus), out


def mesh_table(args, depths, comm):
    """The contact mesh of ``--preset`` (``auto``) against banded fast and balanced meshes.

    Force, width and the zone's scatterer displacements against the finest (the last),
    linearised gap, level probe.
    """
    import numpy as np

    import scatterers
    from fem.linear import contact

    meshes = [(args.preset, "auto"), ("fast", "band"), ("balanced", "band")]
    print("Contact meshes (level probe, linearised gap): the preset's mesh (auto) against "
          "banded meshes; differences against the last\n")
    print("| depth (mm) | mesh | dofs | force (N) | dF vs last | max \\|du\\| zone vs last (um) "
          "| width (mm) | area (mm^2) | factorisations | s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for d in depths:
        out = []
        for preset, mesh in meshes:
            s = scene_with(args.scene, preset, args.edge_radius)
            start = time.perf_counter()
            model = contact.build(s, d, comm=comm, mesh=mesh)
            try:
                out.append((preset, mesh, model.solve(d), time.perf_counter() - start))
            finally:
                model.release()
        points = scatterers.extract(s.grid, s.zone, weight=s.phantom.weight).positions_mm
        ref = out[-1][2]
        u_ref = ref.displacement_at(points)
        for preset, mesh, f, seconds in out:
            du = 1e3 * np.nanmax(np.linalg.norm(f.displacement_at(points) - u_ref, axis=1))
            print(f"| {d:g} | {preset} {mesh} | {f.dofs:,} | {f.reaction_force_n:.4f} | "
                  f"{f.reaction_force_n / ref.reaction_force_n - 1:+.2%} | {du:.1f} | "
                  f"{f.contact_width_mm:.2f} | {f.contact_area_mm2:.1f} | {f.factorisations} | "
                  f"{seconds:.1f} |", flush=True)


def gap_table(args, level, depths, comm):
    """The linearised gap (default) against the exact gap on one mesh: force, zone, patch.

    Level probe at ``depths`` and the probe rocked ``--rock`` degrees at ``--pose-depth``.
    """
    import numpy as np

    import scatterers
    from fem.linear import contact

    rocked = scene_with(args.scene, args.preset, args.edge_radius,
                        [BASE, {"Angle": args.rock, "Axis": {"x": 1, "y": 0, "z": 0}}])
    print("Linearised gap (default) against the exact gap, same mesh\n")
    print("| pose | depth (mm) | dofs | force lin. (N) | force exact (N) | dF | max \\|du\\| "
          "zone (um) | width lin. / exact (mm) | area lin. / exact (mm^2) | max penetration "
          "lin. (mm) | factorisations lin. / exact | s lin. / exact |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    cases = [("level", level, d) for d in depths]
    if args.rock:
        cases.append((f"rock {args.rock:g}", rocked, args.pose_depth))
    for name, s, d in cases:
        points = scatterers.extract(s.grid, s.zone, weight=s.phantom.weight).positions_mm
        out = []
        for gap in ("linearised", "exact"):
            start = time.perf_counter()
            model = contact.build(s, d, comm=comm, gap=gap)
            try:
                frame = model.solve(d)
            finally:
                model.release()
            out.append((frame, time.perf_counter() - start))
        (lin, t_lin), (ex, t_ex) = out
        du = 1e3 * np.nanmax(np.linalg.norm(lin.displacement_at(points)
                                             - ex.displacement_at(points), axis=1))
        print(f"| {name} | {d:g} | {lin.dofs:,} | {lin.reaction_force_n:.4f} | "
              f"{ex.reaction_force_n:.4f} | {lin.reaction_force_n / ex.reaction_force_n - 1:+.2%} "
              f"| {du:.1f} | {lin.contact_width_mm:.2f} / {ex.contact_width_mm:.2f} | "
              f"{lin.contact_area_mm2:.1f} / {ex.contact_area_mm2:.1f} | "
              f"{lin.max_penetration_mm:.1e} | {lin.factorisations} / {ex.factorisations} | "
              f"{t_lin:.1f} / {t_ex:.1f} |", flush=True)

def main(argv=None):
    """Print the tables."""
    from benchmarks.machine_info import cpu_model

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="thesis_homogeneous")
    parser.add_argument("--preset", default="fast")
    parser.add_argument("--edge-radius", type=float, default=5.0)
    parser.add_argument("--depths", default="0.5,1.5,2.5,3.5,4.5")
    parser.add_argument("--time-depth", type=float, default=2.5)
    parser.add_argument("--pose-depth", type=float, default=2.5)
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--skip-poses", action="store_true")
    parser.add_argument("--skip-depths", action="store_true")
    parser.add_argument("--block-poses", type=float, default=None,
                        help="only the small-block pose table at this depth (mm)")
    parser.add_argument("--gap-table", action="store_true",
                        help="only the linearised-against-exact gap table (--depths, --rock)")
    parser.add_argument("--rock", type=float, default=10.0)
    parser.add_argument("--time-only", action="store_true", help="only the time table")
    parser.add_argument("--mesh-table", action="store_true",
                        help="only the mesh table (the preset's contact mesh against banded)")
    args = parser.parse_args(argv)
    comm = MPI.COMM_SELF
    depths = [float(v) for v in args.depths.split(",")]
    warnings.simplefilter("ignore")
    print(f"Scene {args.scene}, preset {args.preset}, edge radius {args.edge_radius:g} mm; "
          f"{cpu_model()}, 1 rank (machine shared with other sessions)\n")
    if args.block_poses is not None:
        block_table(args.block_poses, comm)
        return
    level = scene_with(args.scene, args.preset, args.edge_radius)
    if args.gap_table:
        gap_table(args, level, depths, comm)
        return
    if args.mesh_table:
        mesh_table(args, depths, comm)
        return
    if args.time_only:
        time_table(args, level, comm)
        return
    if not args.skip_depths:
        depth_table(args, level, depths, comm)
    time_table(args, level, comm)
    if not args.skip_poses:
        pose_table(args, comm)


def depth_table(args, level, depths, comm):
    """The level probe through the depths on one contact mesh."""
    import fem
    from fem.linear import contact

    model = contact.build(level, max(depths), comm=comm)
    prescribed = fem.solve(scene_with(args.scene, args.preset, args.edge_radius,
                                      patch="prescribed"), depth_mm=1.0, comm=comm)
    print(f"Level probe, contact mesh {model.dofs:,} dofs\n")
    print("| depth (mm) | contact force (N) | prescribed force (N) | contact width (mm) | "
          "area (mm^2) | max penetration (mm) | |pressure - support| / force | rounds | "
          "factorisations | s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    try:
        for d in depths:
            start = time.perf_counter()
            c = model.solve(d)
            seconds = time.perf_counter() - start
            balance = abs(c.pressure_force_n - c.support_force_n) / c.pressure_force_n
            print(f"| {d:g} | {c.reaction_force_n:.4f} | {prescribed.reaction_force_n * d:.4f} | "
                  f"{c.contact_width_mm:.2f} | {c.contact_area_mm2:.1f} | "
                  f"{c.max_penetration_mm:.1e} | {balance:.1e} | {c.rounds} | "
                  f"{c.factorisations} | {seconds:.1f} |", flush=True)
    finally:
        model.release()


def time_table(args, level, comm):
    """One frame's FEM, contact against prescribed."""
    import fem

    prescribed = scene_with(args.scene, args.preset, args.edge_radius, patch="prescribed")
    fem.solve(prescribed, depths=args.time_depth, comm=comm)  # forms compiled, caches warm
    fem.solve(level, depths=args.time_depth, comm=comm)
    t_c, c_c, c = timed(lambda: fem.solve(level, depths=args.time_depth, comm=comm),
                        args.repeat)
    t_p, c_p, p = timed(lambda: fem.solve(prescribed, depths=args.time_depth, comm=comm),
                        args.repeat)
    print(f"\nOne frame's FEM at {args.time_depth:g} mm, preset {args.preset} (fem.solve: mesh, "
          f"assembly, solve; median of {args.repeat}, warm form cache)\n")
    print("| patch | dofs | factorisations | rounds | wall (s) | CPU (s) | force (N) | "
          "width (mm) |")
    print("|---|---|---|---|---|---|---|---|")
    print(f"| contact | {c.dofs:,} | {c.factorisations} | {c.rounds} | {t_c:.2f} | "
          f"{c_c:.2f} | {c.reaction_force_n:.4f} | {c.contact_width_mm:.2f} |")
    print(f"| prescribed | {p.dofs:,} | 1 | | {t_p:.2f} | {c_p:.2f} | "
          f"{p.reaction_force_n:.4f} | |")
    print(f"\nratio contact / prescribed: wall {t_c / t_p:.1f}x, CPU {c_c / c_p:.1f}x\n")


def pose_table(args, comm):
    """Rocked and turned probes (contact)."""
    import fem

    print(f"Poses at {args.pose_depth:g} mm past first touch (contact)\n")
    print("| pose | degrees | force (N) | width (mm) | max penetration (mm) | s |")
    print("|---|---|---|---|---|---|")
    for kind, axis in (("rock", {"x": 1, "y": 0, "z": 0}), ("turn", {"x": 0, "y": 1, "z": 0})):
        for deg in (0.0, 15.0, 30.0):
            rotation = [BASE, {"Angle": deg, "Axis": axis}]
            s = scene_with(args.scene, args.preset, args.edge_radius, rotation)
            start = time.perf_counter()
            c = fem.solve(s, depths=args.pose_depth, comm=comm)
            print(f"| {kind} | {deg:g} | {c.reaction_force_n:.4f} | {c.contact_width_mm:.2f} | "
                  f"{c.max_penetration_mm:.1e} | {time.perf_counter() - start:.1f} |",
                  flush=True)


if __name__ == "__main__":
    main()
