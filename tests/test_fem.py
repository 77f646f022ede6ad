"""fem: mesh grading, structured evaluation, analytic and manufactured solutions, locking."""

import json
import warnings
from dataclasses import replace
from pathlib import Path

import dolfinx.fem
import numpy as np
import pytest
import ufl
from mpi4py import MPI
from petsc4py import PETSc

import fem
import phantoms as ph
from benchmarks.bench_fem_reference import bonded_cube_ratio
from fem import FEM, MeshSizes, Probe, Volume, compat, presets
from fem.evaluation.lattice import TensorField, jacobian_coefficients, kuhn_tetrahedra, min_jacobian
from fem.linear.model import displacement_form
from fem.mesh.grading import Refinement, graded_axis, size_function

pytestmark = pytest.mark.filterwarnings(
    # dolfinx 0.5.2's FFCx JIT leaves its cache file open while compiling a new form
    "ignore:Exception ignored in.*libffcx:pytest.PytestUnraisableExceptionWarning"
)
COMM = MPI.COMM_SELF
DATA = Path(__file__).parent / "data"


def block(dim=(4.0, 2.0, 6.0), e_kpa=10.0, nu=0.3, objects=(), footprint=None, centre=None):
    """Grid, phantom and probe of a block whose probe covers ``footprint`` (default: top face)."""
    grid = ph.Grid(tuple(dim), 1.0, 1)
    phantom = ph.Phantom(tuple(objects), grid.dimension_mm, ph.Background(1.0, e_kpa, nu))
    if footprint is None:
        footprint = (dim[2], dim[0])
    if centre is None:
        centre = (dim[0] / 2, dim[1], dim[2] / 2)
    zone = ph.AcquisitionZone(footprint[0], footprint[1], 1.0, tuple(centre))
    return grid, phantom, Probe.from_zone(zone, grid)


def quarter_block_volume(comm, nu=0.45):
    """8 x 4 x 8 mm block (E 10 kPa), 2 x 2 mm footprint, quarter model, coarse mesh (MPI tests)."""
    grid, phantom, probe = block(dim=(8.0, 4.0, 8.0), e_kpa=10.0, nu=nu, footprint=(2.0, 2.0))
    return Volume(grid, phantom, probe, MeshSizes(0.5, 2.0, 1.6), symmetry=(True, True), comm=comm)


def thesis_scene(name="thesis_homogeneous.json", **fem_settings):
    """An example scene with ``FEM`` fields replaced; ``FEM.Model`` pinned to ``"linear"``
    (the numbers checked with it are the linear model's) unless ``model=`` is given."""
    from tests.conftest import EXAMPLES

    scene = ph.load_scene(EXAMPLES / name)
    return replace(scene, fem=replace(scene.fem, **{"model": "linear", **fem_settings}))


# -- grading and the structured evaluator (pure NumPy) --------------------------------------


def test_graded_axis_keeps_breakpoints_and_grades():
    refs = [Refinement(12.0, 13.0, 0.25)]
    x = graded_axis(0.0, 25.0, refs, 4.0, 1.5)
    # the footprint edges are nodes, exactly (nodes on the footprint's edges)
    assert np.min(np.abs(x - 12.0)) == 0.0 and np.min(np.abs(x - 13.0)) == 0.0
    h = np.diff(x)
    # inside the footprint: 4 elements of 0.25 mm
    inside = (x[:-1] >= 12.0) & (x[1:] <= 13.0)
    np.testing.assert_allclose(h[inside], 0.25, rtol=1e-12)
    # nowhere larger than h_max, and neighbouring sizes grow by at most ~g
    assert h.max() <= 4.0 * (1 + 1e-9)
    assert np.max(h[1:] / h[:-1]) < 1.5 * 1.35 and np.max(h[:-1] / h[1:]) < 1.5 * 1.35
    # element sizes follow the target size function within a factor of 1.3
    mids = 0.5 * (x[1:] + x[:-1])
    ratio = h / size_function(mids, refs, 4.0, 1.5)
    assert 0.6 < ratio.min() and ratio.max() < 1.3


def test_kuhn_split_fills_boxes():
    # analytic: the 6 tetrahedra of a box have volume 1/6 of it each
    axes = [np.array([0.0, 1.0, 3.0]), np.array([0.0, 2.0]), np.array([0.0, 0.5, 1.0])]
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    tets = pts[kuhn_tetrahedra((2, 1, 2))]
    vol = np.abs(np.linalg.det(tets[:, 1:] - tets[:, :1])) / 6
    assert vol.sum() == pytest.approx(3.0 * 2.0 * 1.0, rel=1e-14)


@pytest.mark.parametrize("mirrored", [False, True])
@pytest.mark.parametrize("degree", [1, 2])
def test_lattice_reproduces_polynomials(degree, mirrored):
    rng = np.random.default_rng(0)
    axes = [np.sort(np.r_[0.0, rng.uniform(0, 3, 5), 3.0]), np.linspace(0, 2, 4), np.r_[0, 0.3, 1]]
    A = np.array([[0.1, 0.2, -0.3], [0.05, -0.1, 0.2], [0.3, 0.1, 0.0]])

    def exact(p):  # P1 reproduces linear fields, P2 also x^2 (analytic: polynomial exactness)
        return p @ A.T + (degree == 2) * 0.1 * p[..., [0]] ** 2 * np.array([1.0, 0.0, 0.0])

    lattice = np.stack(np.meshgrid(*TensorField.lattice_axes(axes, degree), indexing="ij"), -1)
    reflect = [np.arange(len(a) - 1) < 2 for a in axes] if mirrored else None
    field = TensorField(axes, degree, exact(lattice), reflect=reflect)
    p = rng.uniform(0, 1, (2000, 3)) * [3, 2, 1]
    np.testing.assert_allclose(field.evaluate(p), exact(p), atol=1e-13)
    assert np.isnan(field.evaluate(np.array([[3.1, 1.0, 0.5]]))).all()
    if degree == 1:  # the gradient of a linear field is A in every tetrahedron
        n_tets = 6 * np.prod(field.cells_per_axis)
        np.testing.assert_allclose(field.gradient_samples(), np.broadcast_to(A, (n_tets, 3, 3)),
                                   atol=1e-13)


def test_min_jacobian_polynomial_matches_determinant():
    # analytic: det(I + f G) expanded in f; compare with numpy's determinant
    g = np.random.default_rng(1).normal(size=(50, 3, 3)) * 0.3
    c = jacobian_coefficients(g)
    for f in (0.5, 1.0, 2.0):
        expected = np.linalg.det(np.eye(3) + f * g).min()
        assert min_jacobian(c, f) == pytest.approx(expected, abs=1e-13)


# -- the solver: analytic solutions -----------------------------------------------------------


@pytest.mark.parametrize("nu", [0.3, 0.49, 0.4999])
@pytest.mark.parametrize("element", ["P1", "P2"])
def test_uniaxial_compression_is_exact(element, nu):
    # analytic (fem-notes.md): frictionless compression, sliding bottom, free sides:
    # u = (nu eps x, -eps y, nu eps z) about the centre line, F = E A eps
    grid, phantom, probe = block(nu=nu)
    vol = Volume(grid, phantom, probe, MeshSizes(0.7, 2.0, 1.5), symmetry=(True, True), comm=COMM)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ph.SceneWarning)  # P1 locking warning at nu >= 0.45
        model = FEM(vol, element=element, bottom="sliding")
    depth = 0.02
    d = model.solve(depth)
    eps = depth / 2.0
    p = np.random.default_rng(2).uniform(0, 1, (500, 3)) * [4, 2, 6]
    exact = np.stack([nu * eps * (p[:, 0] - 2), -eps * p[:, 1], nu * eps * (p[:, 2] - 3)], 1)
    np.testing.assert_allclose(d.displacement_at(p), exact, rtol=0, atol=1e-9 * depth)
    force = 10.0e-3 * 4.0 * 6.0 * eps  # E in N/mm^2 x area mm^2 x strain
    assert d.reaction_force_n == pytest.approx(force, rel=1e-9)


def test_taylor_hood_uniaxial_at_nu_half():
    # analytic: incompressible uniaxial compression u = (eps x / 2, -eps y, eps z / 2), F = E A eps
    grid, phantom, probe = block(nu=0.5)
    vol = Volume(grid, phantom, probe, MeshSizes(1.0, 2.0, 1.5), symmetry=(True, True), comm=COMM)
    d = FEM(vol, element="TH", bottom="sliding").solve(0.02)
    p = np.random.default_rng(3).uniform(0, 1, (200, 3)) * [4, 2, 6]
    exact = np.stack([0.5 * 0.01 * (p[:, 0] - 2), -0.01 * p[:, 1], 0.5 * 0.01 * (p[:, 2] - 3)], 1)
    np.testing.assert_allclose(d.displacement_at(p), exact, atol=1e-11)
    assert d.reaction_force_n == pytest.approx(10.0e-3 * 24.0 * 0.01, rel=1e-9)


def test_structured_evaluation_matches_dolfinx_eval():
    # cross-check of the lattice evaluator against dolfinx's own point evaluation
    grid, phantom, probe = block(dim=(6.0, 4.0, 8.0), footprint=(3.0, 1.0), nu=0.45)
    vol = Volume(grid, phantom, probe, MeshSizes(0.5, 2.0, 1.6), comm=COMM)
    model = FEM(vol, element="P2")
    d = model.solve(0.3)
    p = np.random.default_rng(4).uniform(0, 1, (300, 3)) * [6, 4, 8]
    cells = compat.colliding_cells(vol.mesh, p)
    reference = model._solution.eval(p, cells) * 0.3
    np.testing.assert_allclose(d.displacement_at(p), reference, atol=1e-12)


def test_quarter_model_matches_full_model():
    # symmetry: the quarter model mirrored back equals the full model
    grid, phantom, probe = block(dim=(8.0, 6.0, 10.0), footprint=(4.0, 1.0), nu=0.49)
    sizes = MeshSizes(0.5, 2.0, 1.5)
    full = FEM(Volume(grid, phantom, probe, sizes, comm=COMM)).solve(1.0)
    quarter = FEM(Volume(grid, phantom, probe, sizes, symmetry=(True, True), comm=COMM)).solve(1.0)
    assert quarter.dofs < full.dofs / 3
    pts = np.random.default_rng(5).uniform(0, 1, (2000, 3)) * [8.0, 6.0, 10.0]
    # the full mesh is the quarter mesh mirrored (Kuhn split reflected below the probe's
    # planes), so the two solutions agree to round-off
    np.testing.assert_allclose(quarter.displacement_at(pts), full.displacement_at(pts),
                               rtol=0, atol=1e-10)
    assert quarter.reaction_force_n == pytest.approx(full.reaction_force_n, rel=1e-10)


def _mms_error(element, n):
    """L2 error of a manufactured solution on an n^3 Kuhn mesh of the unit cube."""
    axes = [np.linspace(0, 1, n + 1)] * 3
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    msh = compat.create_tet_mesh(COMM, kuhn_tetrahedra((n, n, n)), pts)
    degree = {"P1": 1, "P2": 2}[element]
    V = compat.vector_space(msh, degree)
    E, nu = 1.0, 0.3
    x = ufl.SpatialCoordinate(msh)
    u_exact = ufl.as_vector([ufl.sin(np.pi * x[0]) * ufl.sin(np.pi * x[1]) * x[2],
                             x[0] ** 2 * ufl.cos(np.pi * x[2]),
                             ufl.sin(np.pi * x[1]) * x[0] * x[2]])
    mu, lmbda = E / (2 * (1 + nu)), E * nu / ((1 + nu) * (1 - 2 * nu))

    def sigma(w):
        return 2 * mu * ufl.sym(ufl.grad(w)) + lmbda * ufl.div(w) * ufl.Identity(3)

    f = -ufl.div(sigma(u_exact))
    u, v = ufl.TrialFunction(V), ufl.TestFunction(V)
    a = dolfinx.fem.form(displacement_form(u, v, E, nu))
    L = dolfinx.fem.form(ufl.inner(f, v) * ufl.dx)
    u_bc = dolfinx.fem.Function(V)
    expr_pts = lambda p: np.stack([np.sin(np.pi * p[0]) * np.sin(np.pi * p[1]) * p[2],  # noqa: E731
                                   p[0] ** 2 * np.cos(np.pi * p[2]),
                                   np.sin(np.pi * p[1]) * p[0] * p[2]])
    u_bc.interpolate(expr_pts)
    msh.topology.create_connectivity(2, 3)
    facets = dolfinx.mesh.exterior_facet_indices(msh.topology)
    bc = dolfinx.fem.dirichletbc(u_bc, dolfinx.fem.locate_dofs_topological(V, 2, facets))
    A = compat.petsc.assemble_matrix(a, bcs=[bc])
    A.assemble()
    b = compat.petsc.assemble_vector(L)
    compat.petsc.apply_lifting(b, [a], bcs=[[bc]])
    b.ghostUpdate(addv=compat.ADD, mode=compat.REVERSE)
    compat.petsc.set_bc(b, [bc])
    ksp = PETSc.KSP().create(COMM)
    ksp.setOperators(A)
    ksp.setType("preonly")
    ksp.getPC().setType("lu")
    uh = dolfinx.fem.Function(V)
    ksp.solve(b, compat.petsc_vec(uh))
    uh.x.scatter_forward()
    err = ufl.inner(uh - u_exact, uh - u_exact) * ufl.dx(metadata={"quadrature_degree": 8})
    return np.sqrt(dolfinx.fem.assemble_scalar(dolfinx.fem.form(err)))


@pytest.mark.parametrize(("element", "rate"), [("P1", 2.0), ("P2", 3.0)])
def test_manufactured_solution_rates(element, rate):
    # analytic (fem-notes.md): L2 error O(h^2) for P1, O(h^3) for P2
    e_coarse, e_fine = _mms_error(element, 4), _mms_error(element, 8)
    assert np.log2(e_coarse / e_fine) == pytest.approx(rate, abs=0.3)


# -- locking, conditioning, the thesis scenes -----------------------------------------------------


def test_locking_default_element_vs_taylor_hood():
    # reference: Taylor-Hood on a finer (1/3 mm) mesh, tests/data/fem_reference_locking.json
    # (command in its _comment); fem-notes.md measured 1.243 on another mesh
    reference = json.loads((DATA / "fem_reference_locking.json").read_text())["force_ratio"]
    uniform = MeshSizes(0.5, 0.5, 1.5)  # the bonded bottom corners need resolution too
    ratio = bonded_cube_ratio(presets.balanced.element, uniform)
    assert ratio == pytest.approx(reference, rel=0.01)
    p1 = bonded_cube_ratio("P1", uniform)
    assert p1 > 1.25 * reference  # P1 locks: fem-notes.md measured +36% at 47k dofs


@pytest.mark.parametrize("contrast", [1e3, 1e6])
def test_stiffness_contrast_residual(contrast):
    # fem-notes.md: MUMPS reaches ~2e-10 at contrast 1e6, nu 0.49; the model refuses > 1e-8
    inclusion = ph.GeomObject("Cube", (2.0, 2.0, 3.0), 2.0, 1.0, 10.0 * contrast, 0.49)
    grid, phantom, probe = block(dim=(4.0, 4.0, 6.0), nu=0.49, objects=[inclusion],
                                 footprint=(2.0, 1.0))
    vol = Volume(grid, phantom, probe, MeshSizes(0.5, 1.0, 1.5), symmetry=(True, True), comm=COMM)
    model = FEM(vol, element="P2")
    d = model.solve(0.1)
    assert model.relative_residual < 1e-8
    assert np.isfinite(d.displacement_at(np.array([[2.0, 2.0, 3.0]]))).all()


def test_thesis_table_4_1_inclusion_resists():
    # thesis Figure 4.4 / Table 4.7: the stiff inclusion needs more force for the same
    # 2.5 mm (0.57 vs 0.55 N there) and its centre moves less
    hom = fem.solve(thesis_scene("thesis_homogeneous.json", preset="fast"), comm=COMM)
    inc = fem.solve(thesis_scene("thesis_inclusion.json", preset="fast"), comm=COMM)
    assert inc.reaction_force_n > 1.01 * hom.reaction_force_n
    centre = np.array([[12.5, 12.5, 12.5]])
    top_of_cube = np.array([[12.5, 14.5, 12.5]])
    bottom_of_cube = np.array([[12.5, 10.5, 12.5]])
    assert abs(inc.displacement_at(centre)[0, 1]) < abs(hom.displacement_at(centre)[0, 1])
    # the stiff cube is compressed less: its top-bottom approach is smaller
    squeeze = lambda d: (d.displacement_at(bottom_of_cube) - d.displacement_at(top_of_cube))[0, 1]  # noqa: E731
    assert squeeze(inc) < 0.5 * squeeze(hom)


def test_force_driven_and_scaling():
    # linear model: F(depth) = k depth; solve_force inverts it; scaled() rescales u exactly
    model = fem.build(thesis_scene(preset="fast"), comm=COMM)
    d = model.solve(1.0)
    by_force = model.solve_force(0.5)
    assert by_force.reaction_force_n == pytest.approx(0.5, rel=1e-12)
    assert by_force.depth_mm == pytest.approx(0.5 / d.reaction_force_n, rel=1e-12)
    p = np.array([[12.5, 20.0, 12.5], [12.0, 24.0, 9.0]])
    np.testing.assert_allclose(d.scaled(2.5).displacement_at(p), 2.5 * d.displacement_at(p),
                               rtol=1e-14)
    np.testing.assert_allclose(d.scaled(2.5).max_abs_displacement_mm[1], 2.5, rtol=1e-12)
    assert d.scaled(0.0).min_jacobian == 1.0
    # points on the faces (and the symmetry planes) are inside; 1 um outside is NaN
    faces = np.array([[0.0, 0.0, 0.0], [25.0, 25.0, 25.0], [12.5, 3.0, 12.5], [0.0, 12.0, 25.0]])
    assert np.isfinite(d.displacement_at(faces)).all()
    assert np.isnan(d.displacement_at(np.array([[25.001, 3.0, 3.0], [3.0, -0.001, 3.0]]))).all()
    # mirror symmetry of the folded evaluation: u_x odd in x - 12.5, u_y even
    q = np.array([[11.0, 22.0, 14.0], [14.0, 22.0, 14.0]])
    u = d.displacement_at(q)
    assert u[0, 0] == pytest.approx(-u[1, 0], abs=1e-15) and u[0, 1] == u[1, 1]


def test_min_jacobian_warns_for_deep_push():
    # the footprint edge strain grows with depth: det(I + grad u) falls below 0.2
    model = fem.build(thesis_scene(preset="fast"), comm=COMM)
    shallow = model.solve(0.5)
    assert 0.8 < shallow.min_jacobian < 1.0
    with pytest.warns(fem.LinearRangeWarning, match="out of range"):
        model.solve(8.0)


def test_write_xdmf(tmp_path):
    d = fem.solve(thesis_scene(preset="fast"), depths=1.5, comm=COMM)
    path = tmp_path / "deformation.xdmf"
    d.write_xdmf(path)
    text = path.read_text()
    assert 'Name="material"' in text and 'Name="displacement_mm"' in text
    assert path.with_suffix(".h5").stat().st_size > 1000


# -- presets and symmetry detection ---------------------------------------------------------


def test_presets_resolve():
    r = presets.resolve(ph.FemSettings())
    assert (r.element, r.solver) == ("P2", "auto")  # balanced: P2, solver by the plan
    fine = presets.resolve(ph.FemSettings(preset="accurate", resolution=0.5, element="TH"))
    assert fine.element == "TH"
    assert fine.sizes.h_min_mm == pytest.approx(0.5 * presets.accurate.sizes.h_min_mm)
    with pytest.raises(ph.SceneError, match="FEM.Preset"):
        presets.resolve(ph.FemSettings(preset="quick"))
    with pytest.raises(ph.SceneError, match="FEM.Resolution"):
        presets.resolve(ph.FemSettings(resolution=0.0))


def test_detect_symmetry():
    scene = thesis_scene()
    probe = Probe.from_zone(scene.zone, scene.grid)
    assert fem.detect_symmetry(scene, probe) == (True, True)
    moved = replace(scene, zone=scene.zone.moved((0.0, 0.0, 2.0)))
    assert fem.detect_symmetry(moved, Probe.from_zone(moved.zone, moved.grid)) == (True, False)
    off = ph.GeomObject("Sphere", (10.0, 12.5, 12.5), 2.0, 1.0, 40.0, 0.49)
    lopsided = replace(scene, phantom=replace(scene.phantom, objects=(*scene.phantom.objects, off)))
    assert fem.detect_symmetry(lopsided, probe) == (False, True)


def test_repeated_solve_reuses_factorisation():
    # a second solve with the same operator skips the factorisation (fem-notes.md: a
    # MUMPS re-solve costs a few percent of the factorisation) and gives the same field
    model = fem.build(thesis_scene(preset="fast"), comm=COMM)
    first = model.unit_solution()
    factor_s = model.timings["factor_s"]
    ksp = model._ksp
    again = model._solve_unit()
    assert model._ksp is ksp and model.timings["factor_s"] < 0.1 * factor_s
    np.testing.assert_array_equal(again.field.values, first.field.values)
