"""Predicted solver memory and ``FEM.Solver "auto"``'s choice: :func:`choose_solver`.

:func:`predicted_bytes` is the memory model of the FEM solvers (the plan's ``auto``
decision and its refusal of a scene too large for the machine call it; ``sonofem bench``
keeps its own copy of the MUMPS fit, sonofem/bench_configs.py):

- direct (``mumps``): the MUMPS fit of ``sonofem bench`` (docs/bench-tradeoff.md),
  ``242 MB x (dofs / 27,531)^1.32`` for P2, 1.2 x that for TH, plus :data:`RANK_BYTES`
  per rank. The factor's fill grows faster than the dofs: 1.9 GB at 134k dofs, about
  90 GB at 2.5M.
- iterative (``cg-gamg``, ``cg-hypre``): :data:`ITERATIVE_BYTES_PER_DOF` (mesh, dof maps,
  the assembled matrix and the multigrid hierarchy; linear in the dofs, the largest
  per-dof figure measured, on the organ scene) plus :data:`RANK_BYTES` per rank.

Both count every rank: under ``mpirun`` the total is spread over the ranks (and nodes).
No dolfinx here (the plan imports it).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

from phantoms.errors import SceneError

DIRECT = ("mumps",)
"""The direct solvers of ``FEM.Solver``."""
ITERATIVE = ("cg-hypre", "cg-gamg")
"""The iterative solvers of ``FEM.Solver`` (conjugate gradients with algebraic multigrid);
the first is ``auto``'s: BoomerAMG (strong threshold 0.7) took 79-99 CG iterations on the
organ scene from 114k to 915k dofs where GAMG took 450-1538, half GAMG's CPU time or less
and a quarter less memory; on the thesis scene (110k dofs) 88 against 267 iterations
(docs/organ-scale.md, "Tuning the multigrid")."""
AUTO = "auto"

DIRECT_BYTES_AT_27K = 242e6
DIRECT_EXPONENT = 1.32
DIRECT_REFERENCE_DOFS = 27_531
"""MUMPS's memory for a P2 system, ``242 MB x (dofs / 27,531)^1.32``: fitted to the peak
RSS minus the imports in docs/bench-tradeoff.md (13.9k dofs 96 MB, 27.5k 242 MB, 100k
1417 MB, 134k 1968 MB)."""
TH_FACTOR = 1.2
"""A Taylor-Hood system's factor against a P2 one of the same dofs."""
ITERATIVE_BYTES_PER_DOF = {"cg-gamg": 5_800.0, "cg-hypre": 3_600.0}
"""Peak resident memory per unknown of a P2 solve by CG + AMG (mesh, function spaces,
matrix, multigrid hierarchy, solution gather), bytes: (peak RSS of all ranks - their RSS
after the imports) / dofs, the largest measured, rounded up 5-10 %. GAMG: 2.2-2.3 kB on the
thesis scene (27k-431k dofs, one rank, benchmarks/bench_solvers.py, docs/bench-fem.md) but
5.0-5.5 kB on the organ scene (examples/organ_scale.json under mpirun -n 2: 5.1 / 5.3 /
5.6 / 5.5 kB at 225k / 364k / 915k / 3.5M dofs; 19.5 GB at 3.5M, docs/organ-scale.md);
BoomerAMG 3.0-3.2 kB (thesis) and 3.3-3.5 kB (organ: 114k-915k dofs, strong threshold 0.7;
the 3.5M-dof frame 5.54 + 5.5 GiB over its two ranks, 3.3 kB)."""
RANK_BYTES = 150e6
"""Per MPI rank: Python, dolfinx, PETSc, the scene and the compiled forms (92 MB measured
before the mesh, benchmarks/bench_solvers.py; 150 MB of imports in sonofem bench's fit)."""

DIRECT_FRACTION = 0.4
"""``auto`` keeps the direct solver while its predicted memory is at most this fraction of
the available memory (the MUMPS fit is within 10 % at the sizes measured, its workspace
may double on a retry (ICNTL(14)), and other processes share the machine)."""
MEMORY_FRACTION = 0.7
"""Most of the available memory the direct solver may be predicted to use; beyond it the
scene is refused before the mesh (its fit is an estimate, and MUMPS may double its
workspace on a retry)."""
ITERATIVE_FRACTION = 0.85
"""The same for the iterative solvers: their memory is the largest measured per dof (no
fill-in, no retry), so more of the machine may be used. The organ scene's 3.5M-dof solve
(predicted 20.6 GB, 19.5 GB measured) fits the 24.7 GB this machine has available."""


def predicted_bytes(dofs: int, element: str = "P2", solver: str = "mumps",
                    ranks: int = 1) -> float:
    """Predicted peak memory of a linear solve over all ranks, bytes.

    Parameters
    ----------
    dofs : int
        Global unknowns.
    element : str
        ``P1``, ``P2`` or ``TH``.
    solver : str
        ``mumps``, ``cg-gamg`` or ``cg-hypre``.
    ranks : int
        MPI ranks (each adds :data:`RANK_BYTES`).

    Returns
    -------
    float
        Bytes, summed over the ranks.
    """
    base = RANK_BYTES * max(int(ranks), 1)
    if solver in ITERATIVE:
        return base + ITERATIVE_BYTES_PER_DOF[solver] * float(dofs)
    if solver not in DIRECT:
        raise ValueError(f"no memory model for solver {solver!r}")
    factor = DIRECT_BYTES_AT_27K * (float(dofs) / DIRECT_REFERENCE_DOFS) ** DIRECT_EXPONENT
    return base + factor * (TH_FACTOR if element == "TH" else 1.0)


def available_bytes() -> float:
    """``MemAvailable`` of this node (``/proc/meminfo``), bytes.

    Without ``/proc`` (a bare chroot): the physical memory (``sysconf``); inf if unknown.
    """
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return float(line.split()[1]) * 1024.0
    except OSError:
        pass
    try:
        return float(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return math.inf


def ranks_per_node(ranks: int) -> int:
    """MPI ranks on this node: Open MPI's or MPICH's local size, else all ``ranks``."""
    for key in ("OMPI_COMM_WORLD_LOCAL_SIZE", "MPI_LOCALNRANKS", "MV2_COMM_WORLD_LOCAL_SIZE"):
        value = os.environ.get(key, "")
        if value.isdigit() and int(value) > 0:
            return min(int(value), max(int(ranks), 1))
    return max(int(ranks), 1)


@dataclass(frozen=True)
class Decision:
    """The solver ``auto`` (or the scene) chose, and why.

    Attributes
    ----------
    solver : str
        ``mumps``, ``cg-gamg`` or ``cg-hypre``.
    reason : str
        One line with the figures (dofs, GB predicted, GB available).
    predicted_gb : float
        The chosen solver's predicted memory over all ranks, GB.
    available_gb : float
        The memory of the ranks' nodes, GB (``MemAvailable`` x nodes).
    """

    solver: str
    reason: str
    predicted_gb: float
    available_gb: float


def choose_solver(dofs: int, element: str, requested: str = AUTO, *, ranks: int = 1,
                  available: float | None = None, direct_ok: bool = True,
                  what: str = "the linear system", iterative: str | None = None) -> Decision:
    """``FEM.Solver``'s value for a system of ``dofs``: ``auto`` decided from the memory.

    ``auto`` keeps the direct solver while its predicted memory is at most
    :data:`DIRECT_FRACTION` of the available memory (and ``direct_ok``), else takes the
    first of :data:`ITERATIVE` (BoomerAMG: the fewest iterations and the least memory).
    A solver predicted above :data:`MEMORY_FRACTION` of it (:data:`ITERATIVE_FRACTION` for
    the iterative ones) is refused, naming the figures and how many ranks (nodes) it
    would need.

    Parameters
    ----------
    dofs : int
    element : str
        ``P1``, ``P2`` or ``TH`` (TH has no iterative route: the direct one, or refused).
    requested : str
        ``auto`` or a solver name.
    ranks : int
        MPI ranks of the run.
    available : float, optional
        Bytes available per node (default :func:`available_bytes`).
    direct_ok : bool
        False when the direct solver is out anyway (a tangent above
        :data:`fem.solvers.limits.MAX_DIRECT_DOFS`).
    what : str
        The system, for the messages.
    iterative : str, optional
        ``auto``'s iterative solver (default the first of :data:`ITERATIVE`).

    Raises
    ------
    phantoms.SceneError
        ``FEM.Solver``: the scene does not fit the machine (before the mesh).
    """
    ranks = max(int(ranks), 1)
    per_node = available_bytes() if available is None else float(available)
    nodes = math.ceil(ranks / ranks_per_node(ranks))
    budget = per_node * nodes
    gb = 1e-9
    direct = predicted_bytes(dofs, element, DIRECT[0], ranks)
    where = (f"{budget * gb:.1f} GB available ({nodes} node{'s' * (nodes > 1)}, "
             f"{ranks} rank{'s' * (ranks > 1)})")
    if requested == AUTO:
        if direct_ok and direct <= DIRECT_FRACTION * budget:
            return Decision(DIRECT[0], f"auto: {dofs:,} {element} dofs, direct (mumps) "
                            f"predicted {direct * gb:.1f} GB <= {DIRECT_FRACTION:g} x {where}",
                            direct * gb, budget * gb)
        if element == "TH":
            raise SceneError(
                f"{what}: {dofs:,} TH dofs need about {direct * gb:.1f} GB with the direct "
                f"solver (the only one for TH), more than {DIRECT_FRACTION:g} x {where}; use "
                'FEM.Element "P2" (nu < 0.5) with an iterative solver, a coarser FEM.Preset '
                "or a larger FEM.Resolution, or more nodes", "FEM.Solver")
    name = (iterative or ITERATIVE[0]) if requested == AUTO else requested
    need = predicted_bytes(dofs, element, name, ranks)
    fraction = ITERATIVE_FRACTION if name in ITERATIVE else MEMORY_FRACTION
    if need > fraction * budget:
        per_rank = need / ranks
        nodes_needed = max(math.ceil(need / (fraction * per_node)), nodes + 1)
        ranks_needed = nodes_needed * ranks_per_node(ranks)
        raise SceneError(
            f"{what}: {dofs:,} {element} dofs need about {need * gb:.1f} GB with solver {name} "
            f"({per_rank * gb:.1f} GB per rank), more than {fraction:g} x {where}; it "
            f"needs about {nodes_needed} nodes like this one ({ranks_needed} ranks: mpirun -n "
            f"{ranks_needed} with a hostfile), or a coarser FEM.Preset or larger "
            "FEM.Resolution", "FEM.Solver")
    if requested != AUTO:
        return Decision(requested, f"FEM.Solver {requested}: {dofs:,} {element} dofs, "
                        f"predicted {need * gb:.1f} GB of {where}", need * gb, budget * gb)
    why = (f"direct (mumps) predicted {direct * gb:.1f} GB > {DIRECT_FRACTION:g} x {where}"
           if direct_ok else "too large for a direct factorisation")
    return Decision(name, f"auto: {dofs:,} {element} dofs, {why}: iterative {name} "
                    f"(predicted {need * gb:.1f} GB)", need * gb, budget * gb)
