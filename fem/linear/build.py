"""A scene's linear model: :func:`build` (``fem.build``).

Preset, footprint and symmetry from ``scene.fem``, then the mesh and the assembled system
(:class:`fem.linear.model.FEM`), not solved.
"""

from __future__ import annotations

from mpi4py import MPI

from fem import presets
from fem.linear.model import FEM
from fem.mesh.probe import Probe
from fem.mesh.symmetry import detect_symmetry
from fem.mesh.volume import Volume
from fem.plan import linear_solver
from phantoms.scene import Scene


def build(scene: Scene, *, comm=MPI.COMM_WORLD, **overrides) -> FEM:
    """The :class:`fem.FEM` model of a scene (mesh built, system assembled, not solved).

    Parameters
    ----------
    scene : phantoms.Scene
        Grid, zone, phantom and ``scene.fem`` settings.
    comm : MPI communicator
    **overrides
        Fields of :class:`phantoms.FemSettings` to replace (``element``, ...).
    """
    from dataclasses import replace

    settings = replace(scene.fem, **overrides) if overrides else scene.fem
    r = presets.resolve(settings)
    probe = Probe.from_zone(scene.zone, scene.grid, r.footprint_mm)
    symmetry = detect_symmetry(scene, probe) if r.symmetry else (False, False)
    solver = decide_solver(replace(scene, fem=settings), r, comm)  # before the mesh
    volume = Volume(scene.grid, scene.phantom, probe, r.sizes, symmetry=symmetry, comm=comm)
    return FEM(volume, element=r.element, contact=r.contact, solver=solver)


def decide_solver(scene: Scene, resolved, comm) -> str:
    """The plan's solver (:func:`fem.plan.linear_solver`), rank 0's on every rank.

    ``auto`` reads this node's free memory, which differs between ranks: every rank takes
    rank 0's choice. A switch to an iterative solver is said in one stderr line.
    """
    import sys

    decision = linear_solver(scene, resolved, ranks=comm.size)
    solver = comm.bcast(decision.solver, root=0)
    if comm.rank == 0 and resolved.solver == "auto" and solver != "mumps":
        print(f"sonofem: FEM.Solver {decision.reason}", file=sys.stderr, flush=True)
    return solver
