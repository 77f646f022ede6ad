"""Thesis scenes at 0, 15 and 30 degrees of rotation and rocking: force, patch and B-mode.

Issue 16's "measure and record": for each pose of the probe on a thesis scene
(``--scene``, default Table 4.1's homogeneous scene) the depth sweep ``--depths`` through
:func:`sonofem.pipeline.sweep` (one contact mesh per pose, depths in order, warm
starts: what ``sonofem sweep`` runs), with ``FEM.Patch "contact"`` (rigid face, edges
rounded by ``--edge-radius`` mm, unilateral frictionless contact):

- *turn* by 0 / 15 / 30 degrees about the surface normal (``Rotation`` = [-90 about z,
  turn about y]; a turned probe is meshed in full with a twisted mesh);
- *rock* by 15 / 30 degrees about the elevation axis (``Rotation`` = [-90 about z,
  rock about x]; the depth is the face's travel along its own axis past first touch).

Per pose and depth it prints the force (N), the contact width (lateral extent of the
touching patch, mm), area (mm^2) and largest penetration (mm), and for the turns the
prescribed face's force (the linear model, its own mesh); it writes one B-mode montage
per pose (``--out``/pose_<kind>_<deg>.png: depth 0 and every depth) and one grid of all
poses (``--grid``, rows = poses), and the force- and width-depth curves (``--plot``;
``--replot TABLE`` redraws them from a saved table). Which contact solver ran: the
commit of fem/linear/contact.py and whether the working tree changes it (printed).

    PYTHONPATH=. .venv/bin/python benchmarks/bench_pose_table.py --preset fast \\
        --depths 0.5,1.5,2.5 --grid docs/bench-pose-table.png
"""

from __future__ import annotations

import argparse
import json
import subprocess
import time
import warnings
from pathlib import Path

from mpi4py import MPI

ROOT = Path(__file__).resolve().parents[1]
BASE = {"Angle": -90, "Axis": {"x": 0, "y": 0, "z": 1}}
AXES = {"turn": {"x": 0, "y": 1, "z": 0}, "rock": {"x": 1, "y": 0, "z": 0}}
POSES = (("turn", 0.0), ("turn", 15.0), ("turn", 30.0), ("rock", 15.0), ("rock", 30.0))


def pose_scene(name, kind, degrees, *, preset, resolution=None, radius=5.0,
               patch="contact"):
    """The example scene ``name`` with its probe turned or rocked ``degrees``."""
    import phantoms

    data = json.loads((ROOT / "examples" / f"{name}.json").read_text())
    data["AcquisitionZone"]["Rotation"] = [BASE, {"Angle": degrees, "Axis": AXES[kind]}]
    fem_keys = {"Preset": preset, "EdgeRadius": radius, "Patch": patch, "Model": "linear"}
    if resolution is not None:
        fem_keys["Resolution"] = resolution
    data.setdefault("FEM", {}).update(fem_keys)
    data.pop("Force", None)
    return phantoms.parse_scene(data, source=f"{name} {kind} {degrees:g}")


def solver_version() -> str:
    """``fem/linear/contact.py`` at commit X (+ uncommitted changes): which contact solver ran."""
    def git(*args):
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True,
                              check=False)

    commit = git("log", "-1", "--format=%h %ad", "--date=format:%H:%M", "--",
                 "fem/linear/contact.py").stdout.strip() or "unknown"
    dirty = git("diff", "--quiet", "--", "fem/linear/contact.py").returncode != 0
    return f"fem/linear/contact.py at {commit}" + (" + uncommitted changes" if dirty else "")


def run_pose(scene, depths, comm):
    """(frames, seconds) of the sweep 0 + ``depths`` for one pose."""
    from sonofem import pipeline

    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        frames = pipeline.sweep(scene, [0.0, *depths], comm=comm)
    return frames, time.perf_counter() - start


def prescribed_stiffness(args, kind, degrees, comm):
    """Force per mm of the prescribed face (linear, scales with depth), N/mm; None for a rock."""
    import fem

    if kind != "turn":
        return None  # a rocked prescribed face is bilateral (it pulls): not comparable
    scene = pose_scene(args.scene, kind, degrees, preset=args.preset,
                       resolution=args.resolution, radius=args.edge_radius,
                       patch="prescribed")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fem.solve(scene, depths=1.0, comm=comm).reaction_force_n


def read_table(path):
    """Records (kind, deg, depth mm, force N, width mm) from this script's printed table."""
    out = []
    for line in Path(path).read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) >= 7 and cells[0] in AXES:
            out.append((cells[0], float(cells[1]), float(cells[3]), float(cells[4]),
                        float(cells[6])))
    return out


def plot_curves(records, path, title=""):
    """Force-depth and width-depth curves, one line per pose (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6))
    poses = sorted({(r[0], r[1]) for r in records}, key=lambda p: (p[0] != "turn", p[1]))
    for kind, deg in poses:
        pts = sorted((r[2], r[3], r[4]) for r in records if (r[0], r[1]) == (kind, deg))
        depth = [0.0] + [p[0] for p in pts]
        style = "-o" if kind == "turn" else "--s"
        axes[0].plot(depth, [0.0] + [p[1] for p in pts], style, ms=4, label=f"{kind} {deg:g}")
        axes[1].plot(depth[1:], [p[2] for p in pts], style, ms=4, label=f"{kind} {deg:g}")
    axes[0].set(xlabel="depth (mm)", ylabel="force (N)", title=title)
    axes[1].set(xlabel="depth (mm)", ylabel="contact width (mm)")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv=None):
    """Print the pose table (Markdown) and write the montages."""
    from benchmarks.machine_info import cpu_model
    from phantoms.pose import MAX_TILT_DEG, push_pose
    from sonofem.io.frame import write_frame_grid, write_montage

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="thesis_homogeneous")
    parser.add_argument("--preset", default="fast")
    parser.add_argument("--resolution", type=float, default=None)
    parser.add_argument("--edge-radius", type=float, default=5.0)
    parser.add_argument("--depths", default="0.5,1.5,2.5")
    parser.add_argument("--poses", default=None,
                        help="e.g. turn:0,turn:15,rock:30 (default: turn 0/15/30, rock 15/30)")
    parser.add_argument("--out", default="pose_table_out", help="folder for the montages")
    parser.add_argument("--grid", default=None, help="PNG of every pose's sweep (rows)")
    parser.add_argument("--plot", default=None, help="PNG of the force- and width-depth curves")
    parser.add_argument("--replot", default=None,
                        help="only redraw --plot from a saved table (this script's output)")
    args = parser.parse_args(argv)
    if args.replot:
        plot_curves(read_table(args.replot), args.plot or "pose_curves.png", args.scene)
        return
    comm = MPI.COMM_SELF
    depths = [float(v) for v in args.depths.split(",")]
    poses = POSES if args.poses is None else [
        (p.split(":")[0], float(p.split(":")[1])) for p in args.poses.split(",")]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f"Scene {args.scene}, preset {args.preset}"
          + (f", Resolution {args.resolution:g}" if args.resolution else "")
          + f", FEM.Patch contact, edge radius {args.edge_radius:g} mm; {solver_version()}; "
          f"{cpu_model()}, 1 rank (machine shared with other sessions)\n")
    print("| pose | deg | rock / turn (validate) | depth (mm) | force (N) | prescribed (N) | "
          "width (mm) | area (mm^2) | max penetration (mm) | dofs | sweep s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    rows, records = [], []
    for kind, deg in poses:
        scene = pose_scene(args.scene, kind, deg, preset=args.preset,
                           resolution=args.resolution, radius=args.edge_radius)
        pose = push_pose(scene.zone, MAX_TILT_DEG)
        k_presc = prescribed_stiffness(args, kind, deg, comm)
        frames, seconds = run_pose(scene, depths, comm)
        for fr in frames[1:]:
            d = fr.deformation
            presc = "" if k_presc is None else f"{k_presc * fr.depth_mm:.4f}"
            print(f"| {kind} | {deg:g} | {pose.rock_deg:+.0f} / {pose.turn_deg:+.0f} | "
                  f"{fr.depth_mm:g} | {fr.force_n:.4f} | {presc} | {d.contact_width_mm:.2f} | "
                  f"{d.contact_area_mm2:.1f} | {d.max_penetration_mm:.1e} | {d.dofs:,} | "
                  f"{seconds:.0f} |", flush=True)
            records.append((kind, deg, fr.depth_mm, fr.force_n, d.contact_width_mm))
        write_montage(frames, out / f"pose_{kind}_{deg:g}.png")
        rows.append((f"{kind} {deg:g} deg", frames))
    if args.plot:
        plot_curves(records, args.plot, args.scene)
    if args.grid:
        write_frame_grid(rows, args.grid)
        print(f"\nB-mode grid (rows: poses; columns: depth 0, {args.depths} mm): {args.grid}")


if __name__ == "__main__":
    main()
