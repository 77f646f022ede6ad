"""Turned probes under refinement: does a 30-degree footprint converge (issue 16)?

The thesis homogeneous scene with its probe turned ``--turn`` degrees about world +y
(``Rotation`` = [-90 about z, turn about y]), ``--patch`` prescribed (the sharp face's
footprint imposed) or contact (the rigid face with ``--edge-radius`` mm edges,
:mod:`fem.linear.contact`), linear model, full block (a turned probe has no symmetry planes),
solved at ``--resolution`` factors of the preset's element sizes. For each mesh: dofs,
force at ``--depth`` mm, and the largest difference in displacement (um) at the zone's
scatterers (the scene's own SCUS scatterers, reference positions, outside the rim
layer) against the finest mesh. The issue's criterion: the two finest within 1 % in force and 20 um.

    PYTHONPATH=. .venv/bin/python benchmarks/bench_poses.py --turn 30 \
        --preset fast --resolution 1,0.7,0.5 --depth 2.5 [--patch contact]

``--model neo-hookean`` (issue 26) measures the neo-Hookean model instead: the prescribed
patch's rounded face with ``--edge-radius`` mm edges and its unilateral active set
(:mod:`fem.hyperelastic.model`), one load path from 0 to ``--depth`` per mesh; the table
adds the Newton iterations and load steps and ``min det F`` outside the rim layer.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

import numpy as np
from mpi4py import MPI

ROOT = Path(__file__).resolve().parents[1]


def turned_scene(name: str, turn_deg: float, preset: str, resolution: float,
                 model: str = "linear", **fem_keys):
    """The example scene ``name`` with its probe turned ``turn_deg`` about world +y."""
    import phantoms

    data = json.loads((ROOT / "examples" / f"{name}.json").read_text())
    data["AcquisitionZone"]["Rotation"] = [
        {"Angle": -90, "Axis": {"x": 0, "y": 0, "z": 1}},
        {"Angle": turn_deg, "Axis": {"x": 0, "y": 1, "z": 0}}]
    data.setdefault("FEM", {}).update(Preset=preset, Resolution=resolution, Symmetry=False,
                                      Model=model, **fem_keys)  # the model measured
    data.pop("Force", None)
    return phantoms.parse_scene(data, source=f"{name} turned {turn_deg:g}")


def main(argv=None):
    """Print the refinement table (Markdown)."""
    import fem
    import scatterers
    from benchmarks.machine_info import cpu_model
    from fem.evaluation.deformation import RIM_LAYER_MM
    from fem.mesh.probe import Probe

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="thesis_homogeneous")
    parser.add_argument("--turn", type=float, default=30.0)
    parser.add_argument("--preset", default="fast")
    parser.add_argument("--resolution", default="1,0.7,0.5")
    parser.add_argument("--depth", type=float, default=2.5)
    parser.add_argument("--patch", default="prescribed", choices=("prescribed", "contact"))
    parser.add_argument("--edge-radius", type=float, default=5.0)
    parser.add_argument("--model", default="linear", choices=("linear", "neo-hookean"))
    args = parser.parse_args(argv)
    if args.model == "neo-hookean" and args.patch == "contact":
        parser.error("--model neo-hookean presses the prescribed patch's rounded face "
                     '(FEM.Patch "contact" is the linear model\'s)')
    keys = {"Patch": args.patch}
    if args.patch == "contact" or args.model == "neo-hookean":
        keys["EdgeRadius"] = args.edge_radius
    factors = [float(v) for v in args.resolution.split(",")]
    results = []
    for factor in factors:
        scene = turned_scene(args.scene, args.turn, args.preset, factor, args.model, **keys)
        start = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            d = fem.solve(scene, depths=args.depth, comm=MPI.COMM_SELF)
        results.append((factor, scene, d, time.perf_counter() - start))
        print(f"Resolution {factor:g}: {d.dofs:,} dofs, {d.reaction_force_n:.6g} N, "
              f"{results[-1][3]:.1f} s", flush=True)
    scene = results[-1][1]
    points = scatterers.extract(scene.grid, scene.zone, weight=scene.phantom.weight).positions_mm
    probe = Probe.from_zone(scene.zone, scene.grid, scene.fem.footprint_mm)
    points = points[probe.rim_distance_mm(points) > RIM_LAYER_MM]
    finest = results[-1][2]
    u_ref = finest.displacement_at(points)
    nonlinear = args.model == "neo-hookean"
    print(f"\nScene {args.scene}, probe turned {args.turn:g} deg, model {args.model}, patch "
          f"{args.patch}" + (f" ({args.edge_radius:g} mm edges)" if "EdgeRadius" in keys else "")
          + f", preset {args.preset}, depth "
          f"{args.depth:g} mm, {len(points)} zone scatterers; {cpu_model()}, "
          f"{MPI.COMM_WORLD.size} rank(s)\n")
    extra = " Newton its / steps | min det F |" if nonlinear else ""
    print("| Resolution | dofs | force (N) | force vs finest | max |du| vs finest (um) | "
          "vs next finer (um) | solve (s) |" + extra)
    print("|---|---|---|---|---|---|---|" + ("---|---|" if nonlinear else ""))
    for i, (factor, _, d, seconds) in enumerate(results):
        u = d.displacement_at(points)
        diff = 1e3 * np.nanmax(np.linalg.norm(u - u_ref, axis=1))
        nxt = ""
        if i + 1 < len(results):
            u_next = results[i + 1][2].displacement_at(points)
            nxt = f"{1e3 * np.nanmax(np.linalg.norm(u - u_next, axis=1)):.1f}"
        rel = d.reaction_force_n / finest.reaction_force_n - 1
        row = (f"| {factor:g} | {d.dofs:,} | {d.reaction_force_n:.4f} | {100 * rel:+.2f} % | "
               f"{diff:.1f} | {nxt} | {seconds:.1f} |")
        if nonlinear:
            row += f" {d.newton_iterations} / {d.load_steps} | {d.min_jacobian:.4f} |"
        print(row)


if __name__ == "__main__":
    main()
