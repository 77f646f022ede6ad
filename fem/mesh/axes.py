"""The graded tensor mesh's node axes (no dolfinx): :func:`build_axes`.

Used by the mesh (:mod:`fem.mesh.volume`, :mod:`fem.mesh.contact_band`) and, before any
mesh, by the plan's solver decision (:func:`fem.plan.make_plan` counts the unknowns).
"""

from __future__ import annotations

import numpy as np

from fem.mesh.grading import Refinement, graded_axis
from fem.mesh.probe import Probe
from fem.presets import MeshSizes
from phantoms.phantom import Phantom
from phantoms.scene import Grid

_TOL_MM = 1e-9


def object_refinements(phantom: Phantom, axis: int, domain, sizes: MeshSizes):
    """Soft refinements along ``axis`` around the faces of every non-covering object."""
    out = []
    dim = phantom.dimension_mm
    boxes = []  # (lo, hi, elements across): a labelled volume refines around each label
    for obj in phantom.objects:
        if obj.shape == "Volume":
            boxes += [(lo, hi, 4.0) for lo, hi in obj.label_boxes_mm().values()]
        else:
            per = 4.0 if obj.shape == "Sphere" else 2.0  # spheres are staircased: finer
            boxes.append((*obj.bounds_mm(dim), per))
    for lo, hi, per in boxes:
        a, b = max(lo[axis], domain[0]), min(hi[axis], domain[1])
        if b <= a or (a <= domain[0] + _TOL_MM and b >= domain[1] - _TOL_MM):
            continue  # outside, or spans the whole axis: nothing to resolve along it
        size = float(np.clip((hi[axis] - lo[axis]) / per, sizes.h_min_mm, sizes.h_max_mm))
        out.append(Refinement(a, b, size, hard=False))
    return out


def build_axes(grid: Grid, phantom: Phantom, probe: Probe, sizes: MeshSizes,
               symmetry=(False, False)):
    """Node coordinates of the graded tensor mesh along x, y and z.

    Parameters
    ----------
    grid : Grid
        The block ``[0, dimension_mm]``.
    phantom : Phantom
        Objects whose faces get nodes and finer elements.
    probe : Probe
        Footprint whose edges become nodes, with elements of ``h_min_mm`` inside.
    sizes : MeshSizes
    symmetry : (2,) tuple of bool
        Keep only ``x >= centre`` (first) and ``z >= centre`` (second) of the probe.

    Returns
    -------
    tuple of 3 ndarray
        Increasing node coordinates in mm along x, y, z.
    """
    dim = np.asarray(grid.dimension_mm, float)
    lo_fp, hi_fp = probe.bounds_mm()
    axes = []
    for axis in range(3):
        lo = 0.0
        if axis != 1 and symmetry[axis // 2]:
            lo = float(probe.centre_mm[axis])
        domain = (lo, float(dim[axis]))
        growth = sizes.growth
        if axis == 1:
            probe_ref = [Refinement(dim[1], dim[1], sizes.h_min_mm)]
            growth = sizes.depth_growth or sizes.growth
        else:  # h_min at the footprint's edges (where the strain is singular), graded inside
            edges = [e for e in (lo_fp[axis], hi_fp[axis]) if e > lo + _TOL_MM]
            probe_ref = [Refinement(e, e, sizes.h_min_mm) for e in edges]
            # the probe's centre plane is a node plane (the mesh mirrors about it)
            centre = float(probe.centre_mm[axis])
            probe_ref.append(Refinement(centre, centre, sizes.h_max_mm))
        refs = probe_ref + object_refinements(phantom, axis, domain, sizes)
        axes.append(graded_axis(domain[0], domain[1], refs, sizes.h_max_mm, growth))
    return tuple(axes)
