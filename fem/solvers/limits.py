"""How large a system the direct factorisations take: refused before the mesh beyond it.

The neo-Hookean model factorises its tangent (CHOLMOD in a serial run, MUMPS's LDL^T
otherwise or after a CHOLMOD failure). Measured (issue 25, thesis homogeneous scene,
``FEM.Preset "accurate"`` with the default rounded face): the contact band of 0.0625 mm
elements gives 1,940,715 P2 dofs; CHOLMOD's symbolic analysis stopped with error -3
("problem too large": more than 2^31 factor entries, 16 GiB of values at 8 bytes) after
5 minutes, and the MUMPS fallback then ran the 23 GB machine to 6.6 GB resident before it
was stopped, without a first Newton step. No dolfinx here.
"""

from __future__ import annotations

import numpy as np

from fem.evaluation.deformation import FemSolverError

MAX_DIRECT_DOFS = 1_000_000
"""Most unknowns a neo-Hookean tangent may have (the direct factorisation of each Newton
step). Between the thesis scene's sharp-patch ``accurate`` mesh (148,995 dofs) and the
rounded-face one that failed (1,940,715 dofs); the factor's size grows about as
``dofs^(4/3)`` on these 3D meshes, so 1M dofs is already about 8 GB of factor."""


def tensor_mesh_dofs(axes_mm, element: str) -> int:
    """Unknowns of the Kuhn-tetrahedra tensor mesh on node ``axes_mm`` (3 arrays).

    P1: 3 per vertex; P2: 3 per vertex and edge (the twice-refined lattice); TH: P2 plus
    one pressure per vertex.
    """
    n = np.array([len(a) for a in axes_mm], dtype=np.int64)
    vertices = int(np.prod(n))
    p2_nodes = int(np.prod(2 * n - 1))
    return {"P1": 3 * vertices, "P2": 3 * p2_nodes, "TH": 3 * p2_nodes + vertices}[element]


def check_direct_size(axes_mm, element: str, what: str, hint: str,
                      system: str = "the neo-Hookean tangent", error=FemSolverError) -> int:
    """Refuse (before the mesh) a system beyond :data:`MAX_DIRECT_DOFS`; returns its dofs.

    Parameters
    ----------
    axes_mm : sequence of 3 arrays
        The tensor mesh's node axes, mm.
    element : str
        ``P1``, ``P2`` or ``TH``.
    what, hint : str
        What makes the mesh that fine, and what to do instead.
    system : str
        What is factorised (the neo-Hookean tangent, the contact model's stiffness).
    error : callable
        The exception built from the message (``FemSolverError``, or a ``SceneError``
        factory naming the field).

    Raises
    ------
    FemSolverError (or ``error``'s type)
        Naming the dofs, the limit, ``what`` and ``hint``.
    """
    dofs = tensor_mesh_dofs(axes_mm, element)
    if dofs > MAX_DIRECT_DOFS:
        gib = 8 * 2**31 / 2**30
        raise error(
            f"{what}: {dofs:,} {element} dofs, more than the {MAX_DIRECT_DOFS:,} a direct "
            f"factorisation of {system} takes (measured at 1.9 million dofs: CHOLMOD's "
            f"factor over 2^31 entries, >= {gib:.0f} GiB, and MUMPS out of memory on a 23 GB "
            f"machine); {hint}")
    return dofs
