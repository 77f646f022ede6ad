"""Every dolfinx call that differs between 0.5.2 (Debian 12) and 0.9.0 (Debian 13).

Nothing else in :mod:`fem` branches on the dolfinx version. The branches use
feature tests, not version numbers:

* ``hasattr(dolfinx.fem, "functionspace")`` -- 0.7+ spaces and basix.ufl elements;
* ``hasattr(u.x, "petsc_vec")`` -- 0.8+ PETSc vector of a Function;
* ``hasattr(dolfinx.geometry, "bb_tree")`` -- 0.7+ point search (used by tests only).

It also keeps the form compiler quiet (:func:`quiet_jit`): on a cold cache, dolfinx's JIT
(ffcx + cffi + setuptools) prints its build log on the process's stdout/stderr and leaks
one open file per compiled module (a ``ResourceWarning``), whatever the caller asked for.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import os
import sys
import tempfile
import warnings

import dolfinx
import dolfinx.fem
import dolfinx.fem.petsc  # 0.9 does not load it with dolfinx.fem
import dolfinx.geometry
import dolfinx.io
import dolfinx.mesh
import numpy as np
import ufl

_JIT_FILE_LEAK = r"unclosed file <_io\.TextIOWrapper name='[^']*libffcx_[^']*\.c' mode='x'"
"""ffcx's ``get_cached_module`` opens the module's C file with ``open(name, "x")`` and drops it."""

# ffcx (imported by dolfinx) turns on logging.captureWarnings at import, which sends every
# warning of the process to the logging module instead of stderr; put Python's default back
logging.captureWarnings(False)


_UFL_ARRAY_METADATA = r"Applying str\(\) to a metadata value of type ndarray"
"""UFL 2024 (dolfinx 0.9) warns when it hashes a form whose measure carries an array,
which is how a custom quadrature rule (points and weights) is given to FFCx, and how
FFCx itself stores one (ffcx/analysis.py); ``str`` of these few-point arrays is exact."""


@contextlib.contextmanager
def quiet_jit():
    """Run a form/element compilation without its build log or its leaked-file warnings.

    The compiler's output (setuptools' logging on the root logger, Python-level prints, gcc
    on file descriptors 1 and 2) goes to a temporary file; it is replayed on stderr if the
    compilation raises, so a real compiler error stays visible. Only ffcx's own leaked
    C-file handle and UFL's note on array metadata (custom quadrature) are silenced;
    every other warning passes through. The root logger's
    handlers and level are restored (setuptools configures them on first use).
    """
    root = logging.getLogger()
    saved_handlers, saved_level = root.handlers[:], root.level
    with tempfile.TemporaryFile() as log, warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=_JIT_FILE_LEAK, category=ResourceWarning)
        warnings.filterwarnings("ignore", message=_UFL_ARRAY_METADATA, category=UserWarning)
        _flush(sys.stdout, sys.stderr)
        saved_fds = os.dup(1), os.dup(2)
        os.dup2(log.fileno(), 1)
        os.dup2(log.fileno(), 2)
        text = open(os.dup(log.fileno()), "w", buffering=1, errors="replace")  # noqa: SIM115
        failed = True
        try:
            with contextlib.redirect_stdout(text), contextlib.redirect_stderr(text):
                yield
            failed = False
        except KeyboardInterrupt:  # Ctrl-C, not a compiler error: no build log replayed
            failed = False
            raise
        finally:
            _flush(text)
            text.close()
            os.dup2(saved_fds[0], 1)
            os.dup2(saved_fds[1], 2)
            os.close(saved_fds[0])
            os.close(saved_fds[1])
            root.handlers[:] = saved_handlers
            root.setLevel(saved_level)
            if failed:
                log.seek(0)
                sys.stderr.write(log.read().decode(errors="replace"))


def _flush(*streams) -> None:
    for stream in streams:
        with contextlib.suppress(Exception):
            stream.flush()


def _install_quiet_jit() -> None:
    """Wrap ``dolfinx.jit.ffcx_jit`` (every form, element and expression goes through it)."""
    import dolfinx.jit

    jit = dolfinx.jit.ffcx_jit
    if getattr(jit, "_sonofem_quiet", False):
        return

    @functools.wraps(jit)
    def ffcx_jit(*args, **kwargs):
        with quiet_jit():
            return jit(*args, **kwargs)

    ffcx_jit._sonofem_quiet = True
    dolfinx.jit.ffcx_jit = ffcx_jit


_install_quiet_jit()

NEW_SPACES = hasattr(dolfinx.fem, "functionspace")
"""True for dolfinx >= 0.7 (``fem.functionspace`` and basix.ufl elements)."""

petsc = dolfinx.fem.petsc
"""The ``dolfinx.fem.petsc`` module (assembly into PETSc objects)."""


def _coordinate_domain():
    """The ufl domain of a straight-sided tetrahedral mesh in 3D."""
    if NEW_SPACES:
        import basix.ufl

        return ufl.Mesh(basix.ufl.element("Lagrange", "tetrahedron", 1, shape=(3,)))
    return ufl.Mesh(ufl.VectorElement("Lagrange", ufl.tetrahedron, 1))


def create_tet_mesh(comm, cells, points_mm):
    """Build a distributed tetrahedral mesh from explicit cells.

    Parameters
    ----------
    comm : MPI communicator
    cells : (C, 4) ndarray of int64
        Vertex indices of each tetrahedron (may be empty on all ranks but one).
    points_mm : (P, 3) ndarray of float
        Vertex coordinates in mm.

    Returns
    -------
    dolfinx.mesh.Mesh
    """
    cells = np.ascontiguousarray(cells, dtype=np.int64).reshape(-1, 4)
    points_mm = np.ascontiguousarray(points_mm, dtype=np.float64).reshape(-1, 3)
    # 0.5.2: (comm, cells, x, domain); 0.8/0.9: (comm, cells, x, e) with e a ufl.Mesh
    # (0.10 moved e before x: pass it positionally only to the two known orders)
    return dolfinx.mesh.create_mesh(comm, cells, points_mm, _coordinate_domain())


def vector_space(msh, degree: int):
    """Continuous Lagrange vector space of ``degree`` with 3 components."""
    if NEW_SPACES:
        return dolfinx.fem.functionspace(msh, ("Lagrange", degree, (3,)))
    return dolfinx.fem.VectorFunctionSpace(msh, ("Lagrange", degree))


def scalar_space(msh, degree: int):
    """Continuous Lagrange scalar space of ``degree`` (the vector space's node layout)."""
    if NEW_SPACES:
        return dolfinx.fem.functionspace(msh, ("Lagrange", degree))
    return dolfinx.fem.FunctionSpace(msh, ("Lagrange", degree))


def dg0_space(msh):
    """Piecewise-constant scalar space (one value per cell)."""
    if NEW_SPACES:
        return dolfinx.fem.functionspace(msh, ("DG", 0))
    return dolfinx.fem.FunctionSpace(msh, ("DG", 0))


def taylor_hood_space(msh):
    """Mixed Taylor-Hood space: P2 vector displacement x P1 pressure."""
    if NEW_SPACES:
        import basix.ufl

        cell = "tetrahedron"  # every mesh of this package
        mixed = basix.ufl.mixed_element(
            [
                basix.ufl.element("Lagrange", cell, 2, shape=(3,)),
                basix.ufl.element("Lagrange", cell, 1),
            ]
        )
        return dolfinx.fem.functionspace(msh, mixed)
    cell = msh.ufl_cell()
    mixed = ufl.MixedElement(
        [ufl.VectorElement("Lagrange", cell, 2), ufl.FiniteElement("Lagrange", cell, 1)]
    )
    return dolfinx.fem.FunctionSpace(msh, mixed)


def petsc_vec(u):
    """The PETSc vector behind a ``dolfinx.fem.Function`` (shares memory)."""
    if hasattr(u.x, "petsc_vec"):
        return u.x.petsc_vec
    return u.vector


def write_meshtags(xdmf, tags, msh) -> None:
    """Write cell tags to an open ``XDMFFile`` (0.9 also needs the geometry)."""
    if NEW_SPACES:
        xdmf.write_meshtags(tags, msh.geometry)
    else:
        xdmf.write_meshtags(tags)


def colliding_cells(msh, points_mm) -> np.ndarray:
    """(N,) int32: one local cell containing each point, -1 where none (generic tree search).

    Slow (a Python loop over points); used to cross-check the structured evaluator.
    """
    points_mm = np.ascontiguousarray(points_mm, dtype=np.float64).reshape(-1, 3)
    if hasattr(dolfinx.geometry, "bb_tree"):
        tree = dolfinx.geometry.bb_tree(msh, msh.topology.dim)
        candidates = dolfinx.geometry.compute_collisions_points(tree, points_mm)
    else:
        tree = dolfinx.geometry.BoundingBoxTree(msh, msh.topology.dim)
        candidates = dolfinx.geometry.compute_collisions(tree, points_mm)
    colliding = dolfinx.geometry.compute_colliding_cells(msh, candidates, points_mm)
    out = np.full(len(points_mm), -1, dtype=np.int32)
    for i in range(len(points_mm)):
        links = colliding.links(i)
        if len(links):
            out[i] = links[0]
    return out


def cell_vertices_mm(msh, cells) -> np.ndarray:
    """(C, 4, 3) vertex coordinates (mm) of the local tetrahedra ``cells`` (straight P1 geometry).

    The geometry dofmap is an ``AdjacencyList`` in 0.5 and an ndarray in 0.9.
    """
    dm = msh.geometry.dofmap
    table = np.asarray(dm.array).reshape(-1, 4) if hasattr(dm, "array") else np.asarray(dm)
    return msh.geometry.x[table[np.asarray(cells)]]


def dg0_cell_dofs(space, cells) -> np.ndarray:
    """(C,) index into a scalar DG0 function's array of each local cell in ``cells``."""
    dm = space.dofmap.list
    table = np.asarray(dm.array) if hasattr(dm, "array") else np.asarray(dm).reshape(-1)
    return table[np.asarray(cells)]


@functools.cache
def has_cholmod() -> bool:
    """True when PETSc can factorise with SuiteSparse's CHOLMOD.

    PETSc 3.18 (Debian 12) registers the package as ``suitesparse``, 3.22 (Debian 13) as
    ``cholmod``; both Debian builds have it. A build without it answers False.
    """
    from petsc4py import PETSc

    return any(PETSc.Sys.hasExternalPackage(name)
               for name in ("cholmod", "suitesparse", "SuiteSparse"))


# -- PETSc / petsc4py names ---------------------------------------------------------------
# Every PETSc enum value the package names, resolved here once: petsc4py renames some
# between releases (KSP_DIVERGED_PCSETUP_FAILED of PETSc 3.18, Debian 12, became
# KSP_DIVERGED_PC_FAILED in 3.19; both are -11), and a name missing on one release used
# to surface only in a failure path (issue 25). tests/test_fem_compat.py checks that each
# entry of PETSC_NAMES and PETSC_METHODS resolves on the running release, and that no
# module outside this one spells a PETSc enum.

PETSC_NAMES = {
    "KSP_DIVERGED_PC_FAILED": ("KSP.ConvergedReason", "DIVERGED_PC_FAILED",
                               "DIVERGED_PCSETUP_FAILED"),
    "SNES_DIVERGED_FNORM_NAN": ("SNES.ConvergedReason", "DIVERGED_FNORM_NAN"),
    "SNES_CONVERGED_FNORM_ABS": ("SNES.ConvergedReason", "CONVERGED_FNORM_ABS"),
    "SNES_DIVERGED_MAX_IT": ("SNES.ConvergedReason", "DIVERGED_MAX_IT"),
    "SNES_DIVERGED_LINEAR_SOLVE": ("SNES.ConvergedReason", "DIVERGED_LINEAR_SOLVE"),
    "MAT_SAME_NONZERO_PATTERN": ("Mat.Structure", "SAME_NONZERO_PATTERN", "SAME_NZ"),
    "MAT_SPD": ("Mat.Option", "SPD"),
    "INSERT": ("InsertMode", "INSERT", "INSERT_VALUES"),
    "ADD": ("InsertMode", "ADD", "ADD_VALUES"),
    "ADD_VALUES": ("InsertMode", "ADD_VALUES", "ADD"),
    "FORWARD": ("ScatterMode", "FORWARD", "SCATTER_FORWARD"),
    "REVERSE": ("ScatterMode", "REVERSE", "SCATTER_REVERSE"),
}
"""name here -> (petsc4py owner under ``PETSc``, candidate attribute names, first wins)."""

PETSC_METHODS = (
    "Mat.getMumpsIcntl", "Mat.setMumpsIcntl", "Mat.getMumpsInfog", "PC.getFactorMatrix",
    "PC.setFactorSolverType", "Sys.hasExternalPackage", "KSP.setConvergenceTest",
    "KSP.monitorCancel", "KSP.setMonitor", "SNES.setMonitor", "SNES.setConvergenceTest",
)
"""petsc4py methods the package calls whose presence differs between releases or builds."""


def _petsc_name(owner: str, *candidates: str):
    from petsc4py import PETSc

    obj = PETSc
    for part in owner.split("."):
        obj = getattr(obj, part)
    for name in candidates:
        if hasattr(obj, name):
            return getattr(obj, name)
    raise ImportError(f"petsc4py {_petsc4py_version()} has none of PETSc.{owner}."
                      f"{{{', '.join(candidates)}}}: add this release's name to "
                      "fem/compat.py PETSC_NAMES")


def _petsc4py_version() -> str:
    import petsc4py

    return getattr(petsc4py, "__version__", "?")


# resolved at import, so a release lacking a name fails on the first command, not in the
# failure path that needs it
globals().update({key: _petsc_name(*spec) for key, spec in PETSC_NAMES.items()})
