"""Rigid flat punch on a (nearly) half-space block: FEM against the half-space BEM (issue 16).

A rigid frictionless ``--length`` x ``--width`` mm rectangle (default 4 x 2 mm)
pressed into a homogeneous block (E 10 kPa, nu 0.3, ``H`` deep, ``2H`` x ``2H``
wide, bottom clamped, sides free) by the linear model's prescribed footprint
(``FEM.Patch "prescribed"``, frictionless: only ``u_y`` imposed, so the small-depth
limit is exact: the model is linear). Three tables:

1. the half-space reference (:mod:`benchmarks.halfspace_punch`): graded-panel
   collocation, Richardson-extrapolated; the same code on a disc against Sneddon's
   exact ``2 E a / (1 - nu^2)``; Gazetas' fitted formula;
2. the FEM stiffness for each block size ``--sizes`` (H, mm) and mesh ``--resolution``
   (``--h-min``, P2, quarter model);
3. the extrapolation: per block, to ``h -> 0`` (Richardson over the three finest
   meshes, observed order), then to ``H -> inf`` by a least-squares line in ``1 / H``
   (a clamped bottom and free sides at distance ~H change the stiffness by
   ``O(a / H)``), and by a quadratic in ``1 / H`` (the ``(a / H)^2`` term shows on the
   10 mm block); the results against the BEM.

The FEM meshes refine only ``h_min`` (at the footprint's edges, where the pressure is
singular) by ``sqrt(2)`` per step, with ``h_max`` 4 mm and growth 1.5 fixed.

    PYTHONPATH=. .venv/bin/python benchmarks/bench_punch.py \\
        --sizes 10,20,40,80 --h-min 0.25,0.1768,0.125
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np
from mpi4py import MPI

E_KPA, NU = 10.0, 0.3


def block_scene(height_mm, length_mm=4.0, width_mm=2.0, preset="balanced", resolution=1.0):
    """A ``2H x H x 2H`` mm block (E 10 kPa, nu 0.3) under a level ``length x width`` face.

    The face's long side (``FEM.Footprint.Width``) along world x, centred on the top.
    """
    import phantoms

    side = 2.0 * height_mm
    data = {
        "Grid": {"Dimension": {"x": side, "y": height_mm, "z": side}, "CellDim": 1,
                 "SamplesPerCell": 1,
                 "WeightingObject": {"Type": "Phantom", "GeomObj": [],
                                     "Background": {"Value": 1, "E": E_KPA, "nu": NU}}},
        "AcquisitionZone": {"Dimension": {"Width": length_mm, "Height": 1, "Depth": 2},
                            "Position": {"x": side / 2, "y": height_mm, "z": side / 2},
                            "Rotation": {"Angle": -90, "Axis": {"x": 0, "y": 0, "z": 1}}},
        "FEM": {"Preset": preset, "Footprint": {"Width": length_mm, "Height": width_mm},
                "Resolution": resolution, "Model": "linear"},
    }
    return phantoms.parse_scene(data, source=f"punch block H {height_mm:g} mm")


def fem_stiffness(height_mm, h_min_mm, *, h_max_mm=4.0, growth=1.5, length_mm=4.0,
                  width_mm=2.0, comm=MPI.COMM_SELF):
    """(stiffness N/mm, dofs, seconds) of the prescribed punch on one block and mesh.

    P2, quarter model, the graded tensor mesh of :func:`fem.mesh.axes.build_axes` with
    ``h_min_mm`` at the footprint's edges growing by ``growth`` up to ``h_max_mm``
    (only ``h_min`` is refined: the far field is smooth).
    """
    from fem import FEM, MeshSizes, Probe, Volume, detect_symmetry

    start = time.perf_counter()
    scene = block_scene(height_mm, length_mm, width_mm)
    sizes = MeshSizes(h_min_mm=h_min_mm, h_max_mm=h_max_mm, growth=growth)
    probe = Probe.from_zone(scene.zone, scene.grid, scene.fem.footprint_mm)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        volume = Volume(scene.grid, scene.phantom, probe, sizes,
                        symmetry=detect_symmetry(scene, probe), comm=comm)
        model = FEM(volume, element="P2")
        try:
            k = model.unit_solution().stiffness_n_per_mm
        finally:
            model.release()
    return float(k), int(model.dofs), time.perf_counter() - start


def halfspace_reference(length_mm, width_mm, levels=(8, 16, 32, 64)):
    """BEM stiffness sequence and its Richardson limit for the rectangle.

    Returns
    -------
    dict
        ``values`` (N/mm per level), ``limit``, ``order``, ``error`` (N/mm).
    """
    from benchmarks import halfspace_punch as hp

    values = [hp.rectangle_stiffness(length_mm, width_mm, E_KPA, NU, n) for n in levels]
    limit, order, error = hp.richardson(values)
    return {"levels": list(levels), "values": values, "limit": limit, "order": order,
            "error": error}


def block_extrapolation(sizes_mm, limits):
    """Least-squares ``K(H) = K_inf + c / H``: (K_inf, c, max residual), N/mm."""
    x = 1.0 / np.asarray(sizes_mm, float)
    design = np.stack([np.ones_like(x), x], 1)
    coef, *_ = np.linalg.lstsq(design, np.asarray(limits, float), rcond=None)
    residual = np.asarray(limits) - design @ coef
    return float(coef[0]), float(coef[1]), float(np.max(np.abs(residual)))


def block_extrapolation2(sizes_mm, limits):
    """``K(H) = K_inf + c1 / H + c2 / H^2`` (least squares, >= 3 blocks): K_inf, N/mm."""
    x = 1.0 / np.asarray(sizes_mm, float)
    design = np.stack([np.ones_like(x), x, x * x], 1)
    coef, *_ = np.linalg.lstsq(design, np.asarray(limits, float), rcond=None)
    return float(coef[0])


def main(argv=None):
    """Print the three tables (Markdown)."""
    from benchmarks import halfspace_punch as hp
    from benchmarks.machine_info import cpu_model

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--length", type=float, default=4.0)
    parser.add_argument("--width", type=float, default=2.0)
    parser.add_argument("--sizes", default="10,20,40", help="block heights H, mm")
    parser.add_argument("--h-min", default="0.25,0.1768,0.125", help="mm, coarse to fine")
    parser.add_argument("--bem-levels", default="8,16,32,64")
    args = parser.parse_args(argv)
    sizes = [float(v) for v in args.sizes.split(",")]
    factors = [float(v) for v in args.h_min.split(",")]
    L, B = args.length, args.width
    print(f"Rigid frictionless {L:g} x {B:g} mm punch, E {E_KPA:g} kPa, nu {NU:g}; "
          f"{cpu_model()}, 1 rank\n")

    ref = halfspace_reference(L, B, [int(v) for v in args.bem_levels.split(",")])
    k_ref = ref["limit"]
    k_gaz = hp.gazetas_stiffness(L, B, E_KPA, NU)
    print("| half-space BEM panels (quarter) | K (N/mm) | vs limit |")
    print("|---|---|---|")
    for n, k in zip(ref["levels"], ref["values"], strict=True):
        m = n * max(2, round(n * B / L))
        print(f"| {n} x {m // n} ({m}) | {k:.6f} | {100 * (k / k_ref - 1):+.3f} % |")
    print(f"| Richardson (order {ref['order']:.2f}) | **{k_ref:.6f}** | "
          f"+- {100 * ref['error'] / k_ref:.3f} % |")
    print(f"| Gazetas (1991) | {k_gaz:.6f} | {100 * (k_gaz / k_ref - 1):+.2f} % |\n")
    a = np.sqrt(L * B / np.pi)  # disc of the same area
    k_sn = hp.sneddon_stiffness(a, E_KPA, NU)
    disc = [hp.circle_stiffness(a, E_KPA, NU, n) for n in (8, 16, 32)]
    d_lim, d_order, _ = hp.richardson(disc)
    print(f"Same code on a disc of radius {a:.4f} mm (equal area): Sneddon {k_sn:.6f} N/mm; "
          + ", ".join(f"n = {n}: {100 * (k / k_sn - 1):+.3f} %"
                      for n, k in zip((8, 16, 32), disc, strict=True))
          + f"; Richardson (order {d_order:.2f}): {100 * (d_lim / k_sn - 1):+.4f} %\n")

    print("| H (mm) | block (mm) | h_min (mm) | dofs | K (N/mm) | vs BEM | s |")
    print("|---|---|---|---|---|---|---|")
    table = {}
    for size in sizes:
        for f in factors:
            k, dofs, seconds = fem_stiffness(size, f, length_mm=L, width_mm=B)
            table[size, f] = k
            print(f"| {size:g} | {2 * size:g} x {size:g} x {2 * size:g} | {f:.4g} | "
                  f"{dofs:,} | {k:.6f} | {100 * (k / k_ref - 1):+.2f} % | "
                  f"{seconds:.1f} |", flush=True)
    print("\n| H (mm) | K(h -> 0) (N/mm) | observed order | correction | vs BEM | "
          "order 1 assumed: vs BEM |")
    print("|---|---|---|---|---|---|")
    limits, limits1 = [], []
    ratio = factors[-2] / factors[-1]
    for size in sizes:
        seq = [table[size, f] for f in factors]
        lim, order, err = hp.richardson(seq, ratio=ratio)
        lim1 = hp.richardson(seq, ratio=ratio, order=1.0)[0]
        limits.append(lim)
        limits1.append(lim1)
        print(f"| {size:g} | {lim:.6f} | {order:.2f} | {100 * err / k_ref:.2f} % | "
              f"{100 * (lim / k_ref - 1):+.2f} % | {100 * (lim1 / k_ref - 1):+.2f} % |")
    if len(sizes) >= 2:
        k_inf, c, res = block_extrapolation(sizes, limits)
        print(f"\nHalf-space limit of the FEM (line in 1/H through {len(sizes)} blocks): "
              f"K = {k_inf:.6f} N/mm ({100 * (k_inf / k_ref - 1):+.2f} % vs BEM, "
              f"{100 * (k_inf / k_gaz - 1):+.2f} % vs Gazetas); block term "
              f"c / H = {100 * c / k_inf / sizes[-1]:.2f} % at H = {sizes[-1]:g} mm; "
              f"largest residual of the line {100 * res / k_ref:.2f} %")
        k1 = block_extrapolation(sizes, limits1)[0]
        print(f"With order 1 assumed in h: K = {k1:.6f} N/mm ({100 * (k1 / k_ref - 1):+.2f} % "
              "vs BEM)")
        if len(sizes) >= 3:
            for name, lims in (("observed order", limits), ("order 1", limits1)):
                k2 = block_extrapolation2(sizes, lims)
                print(f"Quadratic in 1/H ({name} in h): K = {k2:.6f} N/mm "
                      f"({100 * (k2 / k_ref - 1):+.2f} % vs BEM)")
        for drop in range(len(sizes)):
            if len(sizes) > 2:
                keep = [i for i in range(len(sizes)) if i != drop]
                kd = block_extrapolation([sizes[i] for i in keep], [limits[i] for i in keep])[0]
                print(f"Without H = {sizes[drop]:g} mm: K = {kd:.6f} N/mm "
                      f"({100 * (kd / k_ref - 1):+.2f} % vs BEM)")


if __name__ == "__main__":
    main()
