"""The offline part of the condensed probe response: mesh, factorisation, columns.

A sliding probe needs mesh nodes on the footprint's edges at every allowed
position, so :func:`footprint_axes` replaces the graded nodes under the union of
the footprints by a band through every footprint edge (equal steps no larger
than ``h_min_mm`` in between). :func:`compute_columns` factorises the stiffness
with only the bottom clamped (MUMPS, own options prefix) and solves it for a unit
force at every top-surface degree of freedom the footprints can touch, keeping
the solution rows on the top surface (the compliance ``G``) and on a region of the
value lattice (``Z``).
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, replace

import dolfinx.fem
import dolfinx.mesh
import numpy as np
import ufl
from mpi4py import MPI
from petsc4py import PETSc

from fem import compat
from fem.evaluation.lattice import TensorField, kuhn_tetrahedra, lattice_positions
from fem.linear.model import ELEMENT_DEGREE, displacement_form
from fem.mesh.probe import Probe
from fem.mesh.volume import Volume, build_axes
from fem.presets import MeshSizes
from fem.solvers.ksp import MUMPS_CHOLESKY, clear_options, make_ksp
from fem.solvers.load_steps import factorisation_estimate_s
from phantoms import interrupt
from phantoms.errors import SceneError
from phantoms.phantom import Phantom
from phantoms.scene import Grid

_TOL_MM = 1e-7
_prefix_counter = itertools.count()

FACTORISATIONS = {"count": 0}
"""Number of stiffness factorisations done in this process (tests check cache hits)."""


@dataclass(frozen=True)
class FootprintSet:
    """The probe footprints a precomputed response must serve.

    Attributes
    ----------
    centres_mm : tuple of (2,) tuples of float
        Footprint centres on the top face as (x, z), world mm.
    width_mm, elevation_mm : float
        Footprint size along the lateral axis and the other horizontal axis, mm.
    lateral_axis : int
        World axis of the lateral direction (0 or 2).
    """

    centres_mm: tuple
    width_mm: float
    elevation_mm: float
    lateral_axis: int = 2

    def probe(self, centre_xz_mm, top_mm: float) -> Probe:
        """The :class:`fem.Probe` at ``centre_xz_mm`` (x, z) on the face ``y = top_mm``."""
        x, z = (float(v) for v in centre_xz_mm)
        return Probe((x, float(top_mm), z), self.width_mm, self.elevation_mm, self.lateral_axis)

    def bounds_mm(self, top_mm: float) -> np.ndarray:
        """(2, 3) corners of the box enclosing every footprint, world mm."""
        corners = np.concatenate([self.probe(c, top_mm).bounds_mm() for c in self.centres_mm])
        return np.array([corners.min(0), corners.max(0)])

    def edges_mm(self, axis: int, top_mm: float) -> np.ndarray:
        """Sorted distinct footprint edge coordinates along world ``axis`` (0 or 2), mm."""
        ends = np.concatenate([self.probe(c, top_mm).bounds_mm()[:, axis] for c in self.centres_mm])
        ends = np.sort(ends)
        keep = np.concatenate([[True], np.diff(ends) > _TOL_MM])
        return ends[keep]

    def union_probe(self, grid: Grid) -> Probe:
        """A probe whose footprint covers every footprint (checked on the top face)."""
        top = float(grid.dimension_mm[1])
        lo, hi = self.bounds_mm(top)
        lat, elev = self.lateral_axis, 2 - self.lateral_axis
        centre = 0.5 * (lo + hi)
        probe = Probe((float(centre[0]), top, float(centre[2])), float(hi[lat] - lo[lat]),
                      float(hi[elev] - lo[elev]), lat)
        for c in self.centres_mm:
            self.probe(c, top).check(grid)
        return probe


def band_nodes(edges_mm, h_min_mm: float) -> np.ndarray:
    """Nodes through every edge, each gap split into equal steps of at most ``h_min_mm``."""
    edges = np.asarray(edges_mm, float)
    out = [edges[:1]]
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        n = max(1, int(np.ceil((b - a) / h_min_mm - 1e-9)))
        out.append(np.linspace(a, b, n + 1)[1:])
    return np.concatenate(out)


def footprint_axes(grid: Grid, phantom: Phantom, footprints: FootprintSet, sizes: MeshSizes,
                   symmetry_planes=None):
    """Node coordinates along x, y, z for a probe that may sit on any of ``footprints``.

    The graded axes of :func:`fem.mesh.axes.build_axes` for the union of the footprints,
    with the nodes inside the union replaced by :func:`band_nodes` through every
    footprint edge, so each footprint's edges are mesh nodes.

    Parameters
    ----------
    grid, phantom, footprints, sizes
    symmetry_planes : dict of int to float, optional
        World axis (0 or 2) -> plane (mm) through every footprint's centre: only the
        side above the plane is meshed, with a node on it.

    Returns
    -------
    tuple of 3 ndarray
        Increasing node coordinates in mm along x, y, z.
    """
    planes = dict(symmetry_planes or {})
    top = float(grid.dimension_mm[1])
    symmetry = (0 in planes, 2 in planes)
    axes = list(build_axes(grid, phantom, footprints.union_probe(grid), sizes, symmetry))
    for axis in (0, 2):
        edges = footprints.edges_mm(axis, top)
        if axis in planes:
            c = planes[axis]
            edges = np.unique(np.concatenate([[c], edges[edges > c + _TOL_MM]]))
        band = band_nodes(edges, sizes.h_min_mm)
        a = axes[axis]
        outside = a[(a < edges[0] - _TOL_MM) | (a > edges[-1] + _TOL_MM)]
        axes[axis] = np.unique(np.concatenate([outside, band]))
    return tuple(axes)


def cell_materials(axes_mm, phantom: Phantom, reflect=None, point_map=None) -> np.ndarray:
    """(C, 2) E (kPa) and nu at the midpoint of every Kuhn tetrahedron (pure NumPy).

    The same values :class:`fem.Volume` puts in its DG0 functions, in the order of
    :func:`fem.evaluation.lattice.kuhn_tetrahedra`; used for the cache key. With ``point_map``
    (a :class:`fem.mesh.turn.TurnMap`) the vertices are twisted first, as in the mesh.
    """
    points = np.stack(np.meshgrid(*axes_mm, indexing="ij"), -1).reshape(-1, 3)
    if point_map is not None:
        points = point_map.to_world(points)
    cells = kuhn_tetrahedra(tuple(len(a) - 1 for a in axes_mm), reflect)
    return np.stack(phantom.cell_materials(points[cells]), 1)  # midpoints, or label fractions


class TwistedVolume(Volume):
    """A :class:`fem.Volume` on given node axes, twisted by a given turn map.

    The mesh of a turned probe's path (:func:`fem.realtime.plan.plan_response`):
    the aligned path mesh turned about the path's centre, not about one
    footprint's. ``point_map`` is the :class:`fem.mesh.turn.TurnMap`; the other
    parameters are :class:`fem.Volume`'s (``axes_mm`` required, ``probe`` any
    footprint of the path: the FEM's footprint condition, world frame). The
    displacement lives on the aligned lattice (:attr:`point_map`), as for
    :class:`fem.Volume` of one turned probe.
    """

    def __init__(self, grid: Grid, phantom: Phantom, probe: Probe, sizes: MeshSizes, *,
                 point_map, axes_mm, mirror_xz_mm, comm=MPI.COMM_WORLD):
        self._twist = point_map
        super().__init__(grid, phantom, probe.reference(), sizes, axes_mm=axes_mm,
                         mirror_xz_mm=mirror_xz_mm, symmetry_planes={}, comm=comm)
        self.probe = probe  # the reference probe: the same footprint on the aligned lattice
        centre = point_map.to_reference(np.asarray(probe.centre_mm, float))[0]
        self.reference_probe = replace(probe.reference(),
                                       centre_mm=tuple(float(v) for v in centre))

    def _make_mesh(self, comm):
        self.point_map = self._twist
        return super()._make_mesh(comm)


def reference_coordinates(space, volume: Volume, degree: int) -> np.ndarray:
    """(M, 3) lattice (aligned-frame) coordinates of the nodes of ``space``, mm.

    The dof coordinates, or on a twisted mesh (``volume.point_map``) the vertices'
    reference coordinates as a P1 field interpolated into ``space`` (an edge node
    gets the mean of its ends, the aligned lattice's midpoint), snapped against
    round-off, as :class:`fem.FEM` does for one turned probe.
    """
    coords = space.tabulate_dof_coordinates()
    point_map = getattr(volume, "point_map", None)
    if point_map is None:
        return coords
    from fem.mesh.turn import snap_to_lattice

    v1 = compat.vector_space(volume.mesh, 1)
    ref1 = dolfinx.fem.Function(v1)
    vertices = v1.tabulate_dof_coordinates()
    ref1.x.array[:] = point_map.to_reference(vertices).ravel()[: ref1.x.array.size]
    ref = dolfinx.fem.Function(space)
    ref.interpolate(ref1)
    lattice = TensorField.lattice_axes(volume.axes_mm, degree)
    return snap_to_lattice(lattice, ref.x.array.reshape(-1, 3)[: len(coords)], tol_fraction=1e-3)


def lattice_dofs(space, axes_mm, degree: int, coords=None) -> np.ndarray:
    """(L0, L1, L2) node index of every value-lattice point (serial, blocked space).

    ``coords``: the nodes' lattice coordinates (default the dof coordinates; see
    :func:`reference_coordinates` for a twisted mesh).
    """
    lattice_axes = TensorField.lattice_axes(axes_mm, degree)
    shape = tuple(len(a) for a in lattice_axes)
    if coords is None:
        coords = space.tabulate_dof_coordinates()
    flat = lattice_positions(lattice_axes, coords)
    nodes = np.full(int(np.prod(shape)), -1, dtype=np.int64)
    nodes[flat] = np.arange(len(coords))
    if (nodes < 0).any():
        raise RuntimeError("some lattice points have no degree of freedom")
    return nodes.reshape(shape)


@dataclass(frozen=True)
class Columns:
    """The condensed operators of one precomputation.

    Attributes
    ----------
    compliance : (m, m) ndarray
        ``G = B^T K^-1 B`` on the top dofs, mm/N.
    region_response : (n_lat, m, n_rest) ndarray
        ``Z``: displacement (mm per N) at the region's lattice values, lateral
        lattice index first, then the top dof, then the other two lattice axes and
        the component.
    timings : dict of str to float
        ``assemble_s``, ``factor_s``, ``columns_s``.
    dofs : int
    """

    compliance: np.ndarray
    region_response: np.ndarray
    timings: dict
    dofs: int


def _bottom_clamped_matrix(volume: Volume, degree: int):
    msh = volume.mesh
    space = compat.vector_space(msh, degree)
    u, v = ufl.TrialFunction(space), ufl.TestFunction(space)
    a = dolfinx.fem.form(displacement_form(u, v, volume.youngs_modulus, volume.poisson_ratio))
    fdim = msh.topology.dim - 1
    msh.topology.create_connectivity(fdim, msh.topology.dim)
    y0 = volume.bounds_mm[0, 1]
    facets = dolfinx.mesh.locate_entities_boundary(msh, fdim, lambda x: np.abs(x[1] - y0) < 1e-9)
    dofs = dolfinx.fem.locate_dofs_topological(space, fdim, facets)
    zero = dolfinx.fem.Constant(msh, np.zeros(3, dtype=PETSc.ScalarType))
    bcs = [dolfinx.fem.dirichletbc(zero, dofs, space)]
    for axis, plane in volume.symmetry_planes.items():  # zero normal displacement
        on_plane = dolfinx.mesh.locate_entities_boundary(
            msh, fdim, lambda x, a=axis, c=plane: np.abs(x[a] - c) < 1e-9)
        sub = space.sub(axis)
        sym_dofs = dolfinx.fem.locate_dofs_topological(sub, fdim, on_plane)
        bcs.append(dolfinx.fem.dirichletbc(PETSc.ScalarType(0.0), sym_dofs, sub))
    A = compat.petsc.assemble_matrix(a, bcs=bcs)
    A.assemble()
    A.setOption(compat.MAT_SPD, True)
    return space, A


def _factorise(A):
    prefix = f"sonofem_condensed{next(_prefix_counter)}_"
    ksp, keys = make_ksp(MPI.COMM_SELF, A, prefix, MUMPS_CHOLESKY)
    dofs = A.getSize()[0]
    try:
        with interrupt.uninterruptible(  # a Ctrl-C stops after it (said at once)
                f"the factorisation of the {dofs:,}-dof bottom-clamped stiffness",
                factorisation_estimate_s(dofs)):
            ksp.setUp()
    except PETSc.Error as exc:
        raise SceneError(f"factorisation of the bottom-clamped stiffness failed ({exc}): "
                         "check that E > 0 everywhere and nu < 0.5", "FEM") from None
    finally:
        clear_options(keys)
    FACTORISATIONS["count"] += 1
    return ksp


def compute_columns(volume: Volume, element: str, top_dofs_fn, region_boxes, lateral_axis: int,
                    batch: int = 64) -> tuple[Columns, np.ndarray, np.ndarray]:
    """Factorise the bottom-clamped stiffness and condense it (serial).

    Parameters
    ----------
    volume : Volume
        On ``MPI.COMM_SELF``.
    element : str
        ``P1`` or ``P2``.
    top_dofs_fn : callable
        ``(coords (M, 3) mm) -> (m,) int`` indices of the top dof *values*
        ``3 * node + component`` into the coordinates' rows, in the order wanted.
    region_boxes : (3, 2) array_like of int
        First and last box index (inclusive, exclusive) of the region per axis.
    lateral_axis : int
    batch : int
        Right-hand sides per MUMPS solve.

    Returns
    -------
    columns : Columns
    top_values : (m,) ndarray of int
        What ``top_dofs_fn`` returned.
    top_coords_mm : (m, 3) ndarray
        Node position of each top dof, mm.
    """
    if volume.comm.size != 1:
        raise ValueError("the condensed probe response is computed serially: pass a "
                         "volume on MPI.COMM_SELF")
    degree = ELEMENT_DEGREE[element]
    timings = {}
    start = time.perf_counter()
    space, A = _bottom_clamped_matrix(volume, degree)
    timings["assemble_s"] = time.perf_counter() - start
    start = time.perf_counter()
    ksp = _factorise(A)
    timings["factor_s"] = time.perf_counter() - start
    start = time.perf_counter()
    coords = reference_coordinates(space, volume, degree)
    nodes = lattice_dofs(space, volume.axes_mm, degree, coords)
    top = np.asarray(top_dofs_fn(coords), dtype=np.int64)
    boxes = np.asarray(region_boxes, dtype=np.int64)
    sub = nodes[tuple(slice(degree * b0, degree * b1 + 1) for b0, b1 in boxes)]
    sub = np.moveaxis(sub, lateral_axis, 0)
    region_values = (3 * sub[..., None] + np.arange(3)).reshape(sub.shape[0], -1)  # (n_lat, rest)
    n = A.getSize()[0]
    m = len(top)
    compliance = np.empty((m, m))
    z = np.empty((region_values.shape[0], m, region_values.shape[1]))
    factor = ksp.getPC().getFactorMatrix()
    for j0 in range(0, m, batch):
        cols = top[j0 : j0 + batch]
        rhs = PETSc.Mat().createDense([n, len(cols)], comm=MPI.COMM_SELF)
        rhs.setUp()
        rhs.getDenseArray()[:] = 0.0
        rhs.getDenseArray()[cols, np.arange(len(cols))] = 1.0
        rhs.assemble()
        sol = PETSc.Mat().createDense([n, len(cols)], comm=MPI.COMM_SELF)
        sol.setUp()
        sol.assemble()
        factor.matSolve(rhs, sol)
        x = sol.getDenseArray()
        compliance[:, j0 : j0 + len(cols)] = x[top]
        z[:, j0 : j0 + len(cols), :] = x[region_values].transpose(0, 2, 1)
        rhs.destroy()
        sol.destroy()
    timings["columns_s"] = time.perf_counter() - start
    ksp.destroy()
    A.destroy()
    compliance = 0.5 * (compliance + compliance.T)  # symmetric up to round-off
    return Columns(compliance, z, timings, int(n)), top, coords[top // 3]
