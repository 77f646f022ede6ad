"""Converged reference displacements of the thesis scenes (Table 4.1 a/b, Table 4.9).

Writes tests/data/fem_reference_thesis.npz, used by tests/test_fem_regression.py and
benchmarks/bench_fem.py. Regenerate with (one process per scene keeps the peak
memory of the 0.5M-dof factorisations down; about 15 minutes on 2 cores):

    for s in homogeneous inclusion breast; do
        PYTHONPATH=. .venv/bin/python benchmarks/bench_fem_reference.py $s; done

and the locking reference (tests/data/fem_reference_locking.json, ~1 minute) with

    PYTHONPATH=. .venv/bin/python benchmarks/bench_fem_reference.py --locking

Each scene is solved with P2 on the quarter model at two resolutions, FINE and
CHECK; the file keeps FINE and records the largest FINE-CHECK difference in the
zone as ``<scene>_convergence_mm``, the evidence that FINE is converged.
"""

from __future__ import annotations

import gc
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # run as a script from anywhere

import phantoms  # noqa: E402
from fem.mesh.symmetry import detect_symmetry  # noqa: E402

OUT = ROOT / "tests" / "data" / "fem_reference_thesis.npz"
SCENES = {
    "homogeneous": "thesis_homogeneous.json",
    "inclusion": "thesis_inclusion.json",
    "breast": "breast_tumour.json",
}
DEPTH_MM = 2.5
FINE = {"element": "P2", "resolution": 0.4, "growth": 1.15, "h_max": 1.5}
CHECK = {"element": "P2", "resolution": 0.5, "growth": 1.2, "h_max": 2.0}


def zone_points(zone) -> np.ndarray:
    """(1040, 3) world points on a 13 x 5 x 16 lattice filling the acquisition zone, mm."""
    lateral = np.linspace(-zone.width_mm / 2, zone.width_mm / 2, 13)
    elevation = np.linspace(-zone.height_mm / 2, zone.height_mm / 2, 5)
    depth = np.linspace(0.0, zone.depth_mm, 16)
    probe = np.stack(np.meshgrid(lateral, elevation, depth, indexing="ij"), -1).reshape(-1, 3)
    return zone.probe_to_world(probe)


def solve_at(scene, level):
    """Deformation of ``scene`` at DEPTH_MM with the mesh sizes of ``level``."""
    from fem import presets
    from fem.linear.model import FEM
    from fem.mesh.probe import Probe
    from fem.mesh.volume import Volume

    sizes = presets.MeshSizes(0.5 * level["resolution"], level["h_max"], level["growth"])
    probe = Probe.from_zone(scene.zone, scene.grid)
    symmetry = detect_symmetry(scene, probe)
    volume = Volume(scene.grid, scene.phantom, probe, sizes, symmetry=symmetry)
    model = FEM(volume, element=level["element"])
    deformation = model.solve(DEPTH_MM)
    model.release()
    return deformation


def reference_scene(name):
    """Solve one scene at FINE and CHECK and store it in OUT (other scenes kept)."""
    scene = phantoms.load_scene(ROOT / "examples" / SCENES[name])
    points = zone_points(scene.zone)
    start = time.perf_counter()
    fine = solve_at(scene, FINE)
    t_fine = time.perf_counter() - start
    u_fine = fine.displacement_at(points)
    f_fine, dofs = fine.reaction_force_n, fine.dofs
    del fine
    gc.collect()
    check = solve_at(scene, CHECK)
    diff = float(np.linalg.norm(u_fine - check.displacement_at(points), axis=1).max())
    data = dict(np.load(OUT)) if OUT.exists() else {}
    data["depth_mm"] = DEPTH_MM
    data[f"{name}_points_mm"] = points
    data[f"{name}_displacement_mm"] = u_fine
    data[f"{name}_force_n"] = f_fine
    data[f"{name}_convergence_mm"] = diff
    data[f"{name}_dofs"] = dofs
    np.savez_compressed(OUT, **data)
    print(f"{name}: fine {dofs} dofs {t_fine:.1f} s, F = {f_fine:.5f} N "
          f"(check {check.dofs} dofs, F = {check.reaction_force_n:.5f} N), "
          f"max |fine - check| in zone = {1e3 * diff:.1f} um; wrote {OUT}", flush=True)


LOCKING_CUBE_MM = 10.0
"""Side of the bonded cube of the locking reference, mm."""


def bonded_cube_ratio(element, sizes, comm=None):
    """Bonded cube pushed 1 mm, nu = 0.499: reaction / (E A delta / H).

    The cube (side :data:`LOCKING_CUBE_MM`, E 1 kPa) is clamped at the bottom and its whole
    top face pushed 1 mm (bonded), quarter model; used by tests/test_fem.py too.

    Parameters
    ----------
    element : str
        ``P1``, ``P2`` or ``TH``.
    sizes : fem.presets.MeshSizes
    comm : MPI communicator, optional
        Default ``MPI.COMM_SELF``.

    Returns
    -------
    float
        The force ratio (1 for a free-slip column; larger for a bonded one).
    """
    import warnings

    from mpi4py import MPI

    from fem.linear.model import FEM
    from fem.mesh.probe import Probe
    from fem.mesh.volume import Volume

    side = LOCKING_CUBE_MM
    grid = phantoms.Grid((side,) * 3, 1.0, 1)
    phantom = phantoms.Phantom((), grid.dimension_mm, phantoms.Background(1.0, 1.0, 0.499))
    zone = phantoms.AcquisitionZone(side, side, 1.0, (side / 2, side, side / 2))
    vol = Volume(grid, phantom, Probe.from_zone(zone, grid), sizes, symmetry=(True, True),
                 comm=MPI.COMM_SELF if comm is None else comm)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", phantoms.SceneWarning)  # P1 locking warning (expected)
        d = FEM(vol, element=element, contact="bonded").solve(1.0)
    return d.reaction_force_n / (1.0e-3 * side * side * 1.0 / side)


def reference_locking():
    """Bonded 10 mm cube, nu = 0.499: Taylor-Hood force ratio on a uniform 1/3 mm mesh."""
    import json

    from fem.presets import MeshSizes

    h = 1.0 / 3.0
    ratio = bonded_cube_ratio("TH", MeshSizes(h, h, 1.5))
    out = ROOT / "tests" / "data" / "fem_reference_locking.json"
    out.write_text(json.dumps({
        "_comment": "Bonded cube (10 mm, E 1 kPa, nu 0.499, bottom clamped, top pushed 1 mm): "
                    "reaction / (E A delta / H), Taylor-Hood P2-P1, uniform 1/3 mm quarter "
                    "mesh. Regenerate: PYTHONPATH=. .venv/bin/python "
                    "benchmarks/bench_fem_reference.py --locking",
        "element": "TH", "h_mm": h, "force_ratio": ratio}, indent=2) + "\n")
    print(f"locking reference: TH h = {h:.4f} mm, F / (E A delta / H) = {ratio:.6f}; wrote {out}")


def main(argv):
    if "--locking" in argv:
        reference_locking()
        return
    if not argv:  # `make bench` runs every bench_*.py: this one takes ~15 min and 14 GB
        print("bench_fem_reference: pass scene names (" + " ".join(SCENES) + ") or --locking "
              "to regenerate tests/data/fem_reference_*; nothing done")
        return
    for name in argv:
        reference_scene(name)


if __name__ == "__main__":
    main(sys.argv[1:])
