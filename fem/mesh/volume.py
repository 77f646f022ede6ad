"""The tissue block as a graded, material-tagged tetrahedral mesh."""

from __future__ import annotations

import time
import warnings

import dolfinx.fem
import dolfinx.mesh
import numpy as np
from mpi4py import MPI

from fem import compat
from fem.mesh.axes import build_axes  # noqa: F401 (re-exported: fem.mesh.volume.build_axes)
from fem.mesh.probe import Probe
from fem.mesh.slabs import slab
from fem.presets import MeshSizes
from phantoms.errors import SceneError, SceneWarning
from phantoms.phantom import Phantom
from phantoms.scene import Grid, kpa_to_n_per_mm2

_TOL_MM = 1e-9


def check_materials(phantom: Phantom, incompressible_ok: bool) -> None:
    """Raise :class:`phantoms.SceneError` for E <= 0, or nu outside (-1, 0.5) ((0, 0.5] for TH)."""
    for name, e, nu in phantom.materials():
        if not (np.isfinite(e) and e > 0):
            raise SceneError(f"Young's modulus must be > 0 kPa, got {e}", f"{name}.E")
        if incompressible_ok and not 0.0 < nu <= 0.5:  # TH uses 1 / lambda
            raise SceneError(f"Poisson ratio must be in (0, 0.5] for TH, got {nu}", f"{name}.nu")
        if not incompressible_ok and not -1.0 < nu < 0.5:
            hint = ' (nu = 0.5 needs FEM.Element "TH", Taylor-Hood)' if nu == 0.5 else ""
            raise SceneError(f"Poisson ratio must be in (-1, 0.5) for P1/P2, got {nu}{hint}",
                             f"{name}.nu")


def mirror_reflect(axes_mm, mirror_xz_mm):
    """Box layers with a mirrored Kuhn split for a mesh symmetric about planes x, z = c.

    Along x and z, the boxes whose midpoint lies below the plane are mirrored (none
    along y), see :func:`fem.evaluation.lattice.kuhn_tetrahedra`.

    Parameters
    ----------
    axes_mm : tuple of 3 ndarray
        Node coordinates along x, y, z, mm.
    mirror_xz_mm : (2,) float
        (x, z) of the mirror planes, mm.

    Returns
    -------
    tuple of 3 (n_i,) ndarray of bool
    """
    planes = (float(mirror_xz_mm[0]), -np.inf, float(mirror_xz_mm[1]))
    return tuple(0.5 * (np.asarray(a)[1:] + np.asarray(a)[:-1]) < c
                 for a, c in zip(axes_mm, planes, strict=True))


class Volume:
    """A graded tetrahedral mesh of the block with material tags and DG0 E, nu.

    Parameters
    ----------
    grid : Grid
    phantom : Phantom
    probe : Probe
    sizes : MeshSizes
    symmetry : (2,) tuple of bool
        Mesh only the half ``x >= probe x`` (first flag) and/or ``z >= probe z``.
    axes_mm : tuple of 3 ndarray, optional
        Node coordinates to use instead of the graded ones (e.g. a band of nodes
        through every footprint edge of a probe path, :mod:`fem.realtime.precompute`).
    mirror_xz_mm : (2,) float, optional
        (x, z) of the planes the Kuhn split is mirrored about; default the probe's centre.
    symmetry_planes : dict of int to float, optional
        World axis -> plane (mm) of a cut model whose ``axes_mm`` start on it;
        default from ``symmetry`` and the probe's centre.
    comm : MPI communicator

    Attributes
    ----------
    axes_mm : tuple of 3 ndarray
        Node coordinates of the tensor mesh (boxes split into 6 Kuhn tetrahedra).
    reflect : tuple of 3 ndarray of bool
        Per axis, the box layers whose split is mirrored (those below the probe's
        centre in x and z), see :func:`fem.evaluation.lattice.kuhn_tetrahedra`.
    mesh : dolfinx.mesh.Mesh
    cell_tags : dolfinx.mesh.MeshTags
        Per cell: 1 + index of the phantom component (0 for the background).
    youngs_modulus : dolfinx.fem.Function
        DG0, N/mm^2 (= MPa), taken at cell midpoints.
    poisson_ratio : dolfinx.fem.Function
        DG0.
    symmetry_planes : dict of int to float
        World axis -> coordinate (mm) of each symmetry plane of the cut model.
    timings : dict of str to float
        ``mesh_s``: time to build the mesh and materials, s.
    reference_probe : Probe
        The probe the node axes were built for (``probe`` aligned with its world axis).
    point_map : fem.mesh.turn.TurnMap or None
        Reference (aligned-lattice) -> world map of a turned probe's mesh.
    """

    def __init__(self, grid: Grid, phantom: Phantom, probe: Probe, sizes: MeshSizes, *,
                 symmetry=(False, False), axes_mm=None, mirror_xz_mm=None,
                 symmetry_planes=None, comm=MPI.COMM_WORLD):
        start = time.perf_counter()
        self.grid, self.phantom, self.probe, self.sizes = grid, phantom, probe, sizes
        if symmetry_planes is None:
            symmetry_planes = {
                axis: probe.centre_mm[axis]
                for axis, flag in zip((0, 2), symmetry, strict=True)
                if flag
            }
        self.symmetry_planes = {int(k): float(v) for k, v in symmetry_planes.items()}
        self.symmetry = (0 in self.symmetry_planes, 2 in self.symmetry_planes)
        # a turned footprint: the aligned probe's mesh, twisted (fem.mesh.turn)
        self.reference_probe = probe.reference()
        self.point_map = None
        if probe.turn_deg != 0.0:
            from fem.mesh.turn import TurnMap

            if self.symmetry_planes:
                raise SceneError("a turned probe has no symmetry planes: set FEM.Symmetry "
                                 "false", "FEM.Symmetry")
            self.point_map = TurnMap.for_probe(probe, grid.dimension_mm)
        if axes_mm is None:
            self.axes_mm = build_axes(grid, phantom, self.reference_probe, sizes, self.symmetry)
        else:
            self.axes_mm = tuple(np.asarray(a, float) for a in axes_mm)
        # boxes on the low side of the probe's planes get the mirrored Kuhn split, so
        # every footprint edge sees the same tetrahedra (the mesh is mirror-symmetric
        # about the probe): P2 is markedly less accurate at edges of the other orientation
        if mirror_xz_mm is None:
            mirror_xz_mm = (probe.centre_mm[0], probe.centre_mm[2])
        self.reflect = mirror_reflect(self.axes_mm, mirror_xz_mm)
        self.comm = comm
        self.mesh = self._make_mesh(comm)
        self._tag_cells()
        self.timings = {"mesh_s": time.perf_counter() - start}

    @property
    def cells_per_axis(self) -> tuple[int, int, int]:
        """Boxes along x, y, z (each split into 6 tetrahedra)."""
        return tuple(len(a) - 1 for a in self.axes_mm)

    @property
    def bounds_mm(self) -> np.ndarray:
        """(2, 3) lower and upper corners of the meshed (possibly cut) block, mm."""
        return np.array([[a[0] for a in self.axes_mm], [a[-1] for a in self.axes_mm]])

    def _make_mesh(self, comm):
        """Every rank builds its slab of the cells and points (:mod:`fem.mesh.slabs`)."""
        cells, points = slab(self.axes_mm, getattr(self, "reflect", None), comm.size,
                             comm.rank, getattr(self, "point_map", None))
        return compat.create_tet_mesh(comm, cells, points)

    def _tag_cells(self):
        msh = self.mesh
        tdim = msh.topology.dim
        cmap = msh.topology.index_map(tdim)
        cells = np.arange(cmap.size_local + cmap.num_ghosts, dtype=np.int32)
        midpoints = dolfinx.mesh.compute_midpoints(msh, tdim, cells)
        component = self.phantom.component(midpoints)
        self.cell_tags = dolfinx.mesh.meshtags(msh, tdim, cells, (component + 1).astype(np.int32))
        self.cell_tags.name = "material"
        dg0 = compat.dg0_space(msh)
        self.youngs_modulus = dolfinx.fem.Function(dg0, name="E_N_per_mm2")
        self.youngs_modulus.interpolate(
            lambda x: kpa_to_n_per_mm2(self.phantom.youngs_modulus_kpa(x.T))
        )
        self.poisson_ratio = dolfinx.fem.Function(dg0, name="nu")
        self.poisson_ratio.interpolate(lambda x: self.phantom.poisson_ratio(x.T))
        if self.phantom.volumes:  # label fractions over sub-samples (phantoms.phantom.CELL_RULE)
            e_kpa, nu = self.phantom.cell_materials(compat.cell_vertices_mm(msh, cells))
            dofs = compat.dg0_cell_dofs(dg0, cells)
            self.youngs_modulus.x.array[dofs] = kpa_to_n_per_mm2(e_kpa)
            self.poisson_ratio.x.array[dofs] = nu
        owned = component[: cmap.size_local]
        counts = np.bincount(owned + 1, minlength=len(self.phantom.objects) + 1)
        self.cell_counts = self.comm.allreduce(counts, op=MPI.SUM)
        self._warn_unresolved()

    def _warn_unresolved(self):
        dim = self.phantom.dimension_mm
        for i, obj in enumerate(self.phantom.objects):
            if obj.shape == "Volume":
                self._warn_unresolved_labels(obj)
                continue
            lo, hi = obj.bounds_mm(dim)
            if not obj.touches_grid(dim):
                continue
            across = self._across(lo, hi)
            if self.cell_counts[i + 1] == 0 or (across and min(across) < 2.0):
                label = obj.name or f"GeomObj[{i}]"
                warnings.warn(
                    f"{label} ({obj.shape}, size {obj.size_mm} mm) is not resolved by the mesh "
                    f"({min(across, default=0):.1f} cells across, {self.cell_counts[i + 1]} "
                    "cells tagged); lower FEM.Resolution or choose preset \"accurate\"",
                    SceneWarning,
                    stacklevel=3,
                )

    def _across(self, lo, hi) -> list[float]:
        """Per axis the box spans only partly: its extent / the largest cell overlapping it."""
        across = []
        for axis, a in enumerate(self.axes_mm):
            extent = hi[axis] - lo[axis]
            if extent >= a[-1] - a[0] - _TOL_MM:
                continue
            overlap = (a[1:] > lo[axis]) & (a[:-1] < hi[axis])
            if overlap.any():
                across.append(extent / np.diff(a)[overlap].max())
        return across

    def _warn_unresolved_labels(self, obj):
        names = {m.label: m.name for m in obj.materials}
        for label, (lo, hi) in obj.label_boxes_mm().items():
            across = self._across(lo, hi)
            if across and min(across) < 2.0:
                warnings.warn(
                    f"{obj.name}: label {label} ({names.get(label, '?')}, box "
                    f"{np.round(hi - lo, 2).tolist()} mm) is not resolved by the mesh "
                    f"({min(across):.1f} cells across): its cells take the material at most "
                    "of their sub-samples; lower FEM.Resolution or choose preset \"accurate\"",
                    SceneWarning,
                    stacklevel=4,
                )
