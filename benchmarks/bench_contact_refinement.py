"""Contact-mesh refinement of a turned probe: where the zone differs, a sequence (issue 16).

The scene of ``benchmarks/bench_poses.py`` (thesis homogeneous, probe turned ``--turn``
degrees about world +y, ``FEM.Patch "contact"`` with ``--edge-radius`` mm edges, linear
P2, full block, exact gap) solved on a sequence of contact meshes, one process per mesh
(``--solve``: each mesh's zone displacements go to ``--out``/NAME.npz, so a long sequence
survives a crash and runs can be split), then compared (``--compare``): dofs, force, max
and RMS difference of the displacement at the zone's SCUS scatterers (outside the rim
layer) against the last (finest) mesh and the next finer one, and where the largest
difference sits (depth below the top, lateral and elevation offset from the footprint
centre).

A mesh is ``MESH@RESOLUTION``: ``auto`` (the default contact mesh of ``fast``/``balanced``:
the ``fast`` linear axes scaled by the resolution, no band) or ``band`` (the same axes plus
a band of elements of ``2 h_min`` from the footprint out to the rounded face's reach at
the depth, :mod:`fem.mesh.contact_band`), e.g.

    PYTHONPATH=. .venv/bin/python benchmarks/bench_contact_refinement.py --out out/conv \\
        --solve band@1.4 band@1 band@0.7
    PYTHONPATH=. .venv/bin/python benchmarks/bench_contact_refinement.py --out out/conv \\
        --compare band@1.4 band@1 band@0.7

``--dofs`` prints each mesh's node counts and P2 dofs without solving; ``--turn 0
--symmetry`` solves the aligned probe on the quarter block (a cheaper check of the same
meshes).
"""

from __future__ import annotations

import argparse
import time
import warnings
from pathlib import Path

import numpy as np
from mpi4py import MPI


def parse_mesh(spec: str) -> tuple[str, float]:
    """``"band@0.7"`` -> ``("band", 0.7)``."""
    kind, _, res = spec.partition("@")
    if kind not in ("auto", "band") or not res:
        raise SystemExit(f"mesh {spec!r}: use auto@RESOLUTION or band@RESOLUTION")
    return kind, float(res)


def scene_of(args, resolution: float):
    """The turned thesis scene with the contact patch at ``resolution``."""
    from benchmarks.bench_poses import turned_scene

    return turned_scene(args.scene, args.turn, "fast", resolution, Patch="contact",
                        EdgeRadius=args.edge_radius)


def axes_of(scene, kind: str, depth_mm: float, symmetric: bool = False):
    """(probe, sizes, symmetry, axes) of contact mesh ``kind``, as :func:`fem.linear.contact.build`.

    ``symmetric``: cut the block at the probe's mirror planes where the scene allows
    (an aligned probe only; :func:`fem.mesh.symmetry.detect_symmetry`).
    """
    from fem import presets
    from fem.mesh.contact_band import contact_axes
    from fem.mesh.probe import Probe
    from fem.mesh.probe_face import contact_margin_mm, edge_radius_mm
    from fem.mesh.symmetry import detect_symmetry
    from phantoms.pose import MAX_TILT_DEG

    r = presets.resolve(scene.fem)
    probe = Probe.from_zone(scene.zone, scene.grid, r.footprint_mm, max_tilt_deg=MAX_TILT_DEG)
    symmetry = detect_symmetry(scene, probe) if symmetric else (False, False)
    if symmetric and not any(symmetry):
        raise SystemExit("--symmetry: the scene has no mirror plane (a turned probe has none)")
    margin = contact_margin_mm(depth_mm, edge_radius_mm(scene)) if kind == "band" else 0.0
    axes = contact_axes(scene.grid, scene.phantom, probe.reference(), r.sizes, symmetry, margin)
    return probe, r.sizes, symmetry, axes


def zone_points(scene):
    """(N, 3) zone scatterers outside the rim layer (reference positions, mm)."""
    import scatterers
    from fem.evaluation.deformation import RIM_LAYER_MM
    from fem.mesh.probe import Probe

    points = scatterers.extract(scene.grid, scene.zone, weight=scene.phantom.weight).positions_mm
    probe = Probe.from_zone(scene.zone, scene.grid, scene.fem.footprint_mm)
    return points[probe.rim_distance_mm(points) > RIM_LAYER_MM], probe


def solve_one(args, spec: str) -> None:
    """Solve mesh ``spec`` and write its zone displacements to ``--out``/spec.npz."""
    from fem.linear.contact import ContactFEM
    from fem.mesh.probe_face import edge_radius_mm
    from fem.mesh.volume import Volume

    kind, res = parse_mesh(spec)
    scene = scene_of(args, res)
    start = time.perf_counter()
    probe, sizes, symmetry, axes = axes_of(scene, kind, args.depth, args.symmetry)
    volume = Volume(scene.grid, scene.phantom, probe, sizes, symmetry=symmetry,
                    axes_mm=axes, comm=MPI.COMM_SELF)
    model = ContactFEM(volume, edge_radius_mm=edge_radius_mm(scene), element="P2",
                       patch="contact", gap="exact", contact="frictionless")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        d = model.solve(args.depth)
    seconds = time.perf_counter() - start
    points, _ = zone_points(scene)
    u = d.displacement_at(points)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    np.savez(out / f"{spec}.npz", points=points, u=u, force=d.reaction_force_n, dofs=d.dofs,
             seconds=seconds, factorisations=d.factorisations,
             width=d.contact_width_mm, nodes=[len(a) for a in axes])
    print(f"{spec}: {d.dofs:,} dofs, force {d.reaction_force_n:.5f} N, "
          f"{d.factorisations} factorisations, {seconds:.1f} s", flush=True)
    model.release()


def compare(args, specs) -> None:
    """Print the sequence table (Markdown) against the last mesh of ``specs``."""
    out = Path(args.out)
    runs = [dict(np.load(out / f"{s}.npz")) for s in specs]
    ref = runs[-1]
    scene = scene_of(args, 1.0)
    _, probe = zone_points(scene)
    top = float(scene.grid.dimension_mm[1])
    print(f"Scene {args.scene}, turned {args.turn:g} deg, contact patch ({args.edge_radius:g} mm "
          f"edges, exact gap), {args.depth:g} mm, {len(ref['points'])} zone scatterers; "
          f"reference {specs[-1]}\n")
    print("| mesh | dofs | force (N) | force vs finest | max \\|du\\| vs finest (um) | "
          "RMS (um) | vs next finer: max / RMS (um) | where the max is: depth, lateral, "
          "elevation (mm) | solve (s) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for i, (spec, r) in enumerate(zip(specs, runs, strict=True)):
        diff = 1e3 * np.linalg.norm(r["u"] - ref["u"], axis=1)
        nxt = ""
        if i + 1 < len(runs):
            dn = 1e3 * np.linalg.norm(r["u"] - runs[i + 1]["u"], axis=1)
            nxt = f"{np.nanmax(dn):.1f} / {np.sqrt(np.nanmean(dn ** 2)):.1f}"
        where = ""
        if i + 1 < len(runs):
            k = int(np.nanargmax(diff))
            lat, elev = probe.local_mm(r["points"][k])[0]
            where = f"{top - r['points'][k][1]:.2f}, {lat:+.2f}, {elev:+.2f}"
        rel = float(r["force"]) / float(ref["force"]) - 1
        print(f"| {spec} | {int(r['dofs']):,} | {float(r['force']):.4f} | {100 * rel:+.3f} % | "
              f"{np.nanmax(diff):.1f} | {np.sqrt(np.nanmean(diff ** 2)):.1f} | {nxt} | {where} | "
              f"{float(r['seconds']):.0f} |")
    if len(runs) >= 2:  # where the two finest differ, by depth below the top
        a, b = runs[-2], runs[-1]
        diff = 1e3 * np.linalg.norm(a["u"] - b["u"], axis=1)
        depth = top - a["points"][:, 1]
        edges = [0, 0.5, 1, 2, 4, 8, 16]
        print(f"\n{specs[-2]} vs {specs[-1]} by depth below the top (mm): max / RMS (um)\n")
        print("| depth (mm) | points | max (um) | RMS (um) |")
        print("|---|---|---|---|")
        for lo, hi in zip(edges[:-1], edges[1:], strict=True):
            m = (depth >= lo) & (depth < hi)
            if m.any():
                print(f"| {lo:g}-{hi:g} | {int(m.sum())} | {np.nanmax(diff[m]):.1f} | "
                      f"{np.sqrt(np.nanmean(diff[m] ** 2)):.1f} |")


def main(argv=None):
    """Solve, compare or count the meshes named on the command line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("meshes", nargs="+", help="MESH@RESOLUTION, coarsest first")
    mode = parser.add_mutually_exclusive_group(required=True)
    mode.add_argument("--solve", action="store_true")
    mode.add_argument("--compare", action="store_true")
    mode.add_argument("--dofs", action="store_true")
    parser.add_argument("--out", default="out/contact_refinement")
    parser.add_argument("--scene", default="thesis_homogeneous")
    parser.add_argument("--turn", type=float, default=30.0)
    parser.add_argument("--depth", type=float, default=2.5)
    parser.add_argument("--edge-radius", type=float, default=5.0)
    parser.add_argument("--symmetry", action="store_true",
                        help="quarter/half model where the scene allows (--turn 0 only)")
    args = parser.parse_args(argv)
    if args.compare:
        return compare(args, args.meshes)
    for spec in args.meshes:
        if args.dofs:
            kind, res = parse_mesh(spec)
            _, sizes, _, axes = axes_of(scene_of(args, res), kind, args.depth, args.symmetry)
            n = [len(a) - 1 for a in axes]
            dofs = 3 * int(np.prod([2 * k + 1 for k in n]))
            print(f"{spec}: elements per axis {n}, h_min {sizes.h_min_mm:g} mm, "
                  f"~{dofs:,} P2 dofs")
        else:
            solve_one(args, spec)
    return None


if __name__ == "__main__":
    main()
