"""fem.compat: the dolfinx calls that differ between 0.5.2 and 0.9.0."""

import dolfinx
import dolfinx.fem
import numpy as np
import pytest
import ufl
from mpi4py import MPI

from fem import compat
from fem.evaluation.lattice import kuhn_tetrahedra

# dolfinx 0.5.2's FFCx JIT leaves its cache file open while compiling a new form
# (ResourceWarning raised as unraisable); harmless, and absent once cached.
pytestmark = pytest.mark.filterwarnings(
    "ignore:Exception ignored in.*libffcx:pytest.PytestUnraisableExceptionWarning"
)


@pytest.fixture(scope="module")
def cube_mesh():
    """Unit cube as the 6 Kuhn tetrahedra of one box (serial)."""
    axes = [np.array([0.0, 1.0])] * 3
    points = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    return compat.create_tet_mesh(MPI.COMM_SELF, kuhn_tetrahedra((1, 1, 1)), points)


def test_feature_flag_matches_api():
    # fem-notes.md: fem.functionspace exists from 0.7 on (0.9 on Debian 13)
    assert compat.NEW_SPACES == hasattr(dolfinx.fem, "functionspace")
    assert hasattr(compat.petsc, "assemble_matrix")


def test_mesh_volume_and_cells(cube_mesh):
    # analytic: the 6 Kuhn tetrahedra fill the unit cube exactly
    vol = dolfinx.fem.assemble_scalar(dolfinx.fem.form(1.0 * ufl.dx(domain=cube_mesh)))
    assert vol == pytest.approx(1.0, abs=1e-14)
    assert cube_mesh.topology.index_map(3).size_local == 6


@pytest.mark.parametrize(("degree", "nodes"), [(1, 8), (2, 27)])
def test_vector_space_node_count(cube_mesh, degree, nodes):
    # analytic: P1 nodes = box vertices (8); P2 nodes = the 3 x 3 x 3 refined lattice (27)
    V = compat.vector_space(cube_mesh, degree)
    assert V.dofmap.index_map_bs == 3
    assert V.dofmap.index_map.size_global == nodes


def test_dg0_and_taylor_hood(cube_mesh):
    # analytic: DG0 has one dof per cell; TH = 27 P2 nodes x 3 + 8 P1 pressure nodes
    assert compat.dg0_space(cube_mesh).dofmap.index_map.size_global == 6
    W = compat.taylor_hood_space(cube_mesh)
    total = W.dofmap.index_map.size_global * W.dofmap.index_map_bs
    assert total == 27 * 3 + 8


def test_petsc_vec_shares_memory(cube_mesh):
    u = dolfinx.fem.Function(compat.vector_space(cube_mesh, 1))
    u.x.array[:] = 3.5
    assert compat.petsc_vec(u).getArray().sum() == pytest.approx(3.5 * 24, abs=1e-12)


def test_colliding_cells_finds_a_cell(cube_mesh):
    # the point (0.7, 0.2, 0.1) is inside the cube; (2, 0, 0) is not
    cells = compat.colliding_cells(cube_mesh, np.array([[0.7, 0.2, 0.1], [2.0, 0.0, 0.0]]))
    assert cells[0] >= 0 and cells[1] == -1


def test_write_meshtags(cube_mesh, tmp_path):
    cells = np.arange(6, dtype=np.int32)
    tags = dolfinx.mesh.meshtags(cube_mesh, 3, cells, cells + 1)
    tags.name = "material"
    path = tmp_path / "tags.xdmf"
    with dolfinx.io.XDMFFile(MPI.COMM_SELF, str(path), "w") as xdmf:
        xdmf.write_mesh(cube_mesh)
        compat.write_meshtags(xdmf, tags, cube_mesh)
    text = path.read_text()
    # the XDMF index names the tags grid and points at the HDF5 heavy data
    assert 'Name="material"' in text
    assert path.with_suffix(".h5").stat().st_size > 0


def test_every_petsc_name_exists_on_this_release():
    """Each PETSc enum and method fem.compat names resolves on the running petsc4py (issue
    25: KSP.ConvergedReason.DIVERGED_PC_FAILED is DIVERGED_PCSETUP_FAILED in 3.18, so the
    Newton failure path raised AttributeError on Debian 12). Values from PETSc's C headers:
    KSP_DIVERGED_PC_FAILED = -11, SNES_DIVERGED_LINEAR_SOLVE = -3 on every release."""
    from petsc4py import PETSc

    for key, (owner, *candidates) in compat.PETSC_NAMES.items():
        obj = PETSc
        for part in owner.split("."):
            obj = getattr(obj, part)
        assert any(hasattr(obj, name) for name in candidates), (key, owner, candidates)
        assert getattr(compat, key) == getattr(obj, next(n for n in candidates
                                                         if hasattr(obj, n)))
    for method in compat.PETSC_METHODS:
        obj = PETSc
        for part in method.split("."):
            obj = getattr(obj, part)
        assert callable(obj), method
    assert compat.KSP_DIVERGED_PC_FAILED == -11
    assert compat.SNES_DIVERGED_LINEAR_SOLVE == -3


def test_no_petsc_enum_spelled_outside_compat():
    """Every PETSc enum goes through fem.compat.PETSC_NAMES: no ``PETSc.<Class>.<Enum>``
    (or ``PETSc.InsertMode`` / ``ScatterMode``) in the package, its tests or benchmarks."""
    import pathlib
    import re

    root = pathlib.Path(__file__).resolve().parents[1]
    pattern = re.compile(r"PETSc\s*\.\s*(InsertMode|ScatterMode|NormType|"
                         r"[A-Z][A-Za-z]*\s*\.\s*(ConvergedReason|Structure|Option|Type|"
                         r"FailedReason))\b")
    offenders = []
    for folder in ("phantoms", "fem", "scatterers", "imaging", "sonofem", "tests",
                   "benchmarks", "examples"):
        for path in sorted((root / folder).rglob("*.py")):
            if path.name == "compat.py" and path.parent.name == "fem":
                continue
            if path.name == "test_fem_compat.py":
                continue
            for match in pattern.finditer(path.read_text()):
                offenders.append(f"{path.relative_to(root)}: {match.group(0)}")
    assert offenders == []


def test_newton_failure_under_cholmod_is_a_newton_failure():
    """A Newton solve that stops on its iteration limit under CHOLMOD raises NewtonFailure
    (which the load stepping cuts), not AttributeError (issue 25 finding 3: the reason test
    named KSP.ConvergedReason.DIVERGED_PC_FAILED, absent from petsc4py 3.18). Problem:
    -lap u + 50 u^3 = 100 on the unit cube, u = 0 on its boundary, one Newton iteration
    allowed from u = 0 (the cubic term keeps one iteration from converging)."""
    import dolfinx.mesh

    from fem.solvers.newton import NewtonFailure, NewtonSolver

    if not compat.has_cholmod():
        pytest.skip("this PETSc build has no CHOLMOD")
    msh = dolfinx.mesh.create_unit_cube(MPI.COMM_SELF, 4, 4, 4, dolfinx.mesh.CellType.tetrahedron)
    space = compat.scalar_space(msh, 1)
    facets = dolfinx.mesh.locate_entities_boundary(msh, 2, lambda x: np.full(x.shape[1], True))
    bc = dolfinx.fem.dirichletbc(0.0, dolfinx.fem.locate_dofs_topological(space, 2, facets),
                                 space)
    u = dolfinx.fem.Function(space)
    v, du = ufl.TestFunction(space), ufl.TrialFunction(space)
    residual = (ufl.inner(ufl.grad(u), ufl.grad(v)) + 50.0 * u**3 * v - 100.0 * v) * ufl.dx
    newton = NewtonSolver(residual, ufl.derivative(residual, u, du), u, max_iterations=1,
                          factor_solver="cholmod")
    newton.reuse_factor = False
    newton.set_bcs([bc])
    try:
        with pytest.raises(NewtonFailure, match=r"SNES reason -5 after 1 iterations"):
            newton.solve()
    finally:
        newton.destroy()
