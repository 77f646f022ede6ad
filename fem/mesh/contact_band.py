"""The mesh of the neo-Hookean model: the linear model's graded axes, refined under the face.

With a rounded probe face (:mod:`fem.mesh.probe_face`) the contact region grows beyond
the footprint with the depth, by :func:`fem.mesh.probe_face.contact_margin_mm`. Its
edge moves across the surface, so the elements there must be small everywhere it
passes: the axes get a band of elements of ``contact_h_mm`` from the footprint out
to that margin (the footprint edges stay nodes of size ``h_min``).

:func:`fem.models.build_hyperelastic` uses the band only for the presets outside
:data:`fem.mesh.contact_band.ROUNDED_FACE_PRESETS` (``accurate``): for ``fast`` and ``balanced`` the
``fast`` axes without a band were measured within 20 um (zone scatterers) of the banded
mesh (docs/bench-hyperelastic.md); the band mesh is the reference of
``benchmarks/bench_hyperelastic.py --against-reference``.
"""

from __future__ import annotations

import numpy as np

from fem.mesh.axes import build_axes
from fem.mesh.axes import object_refinements as _object_refinements
from fem.mesh.grading import Refinement, graded_axis
from fem.mesh.probe import Probe
from fem.presets import MeshSizes
from phantoms.phantom import Phantom
from phantoms.scene import Grid

CONTACT_H_FACTOR = 2.0
"""Element size in the contact band, in units of the preset's ``h_min``."""

ROUNDED_FACE_PRESETS = {"fast": "fast", "balanced": "fast"}
"""Mesh sizes of the neo-Hookean model with a rounded face (``EdgeRadius > 0``), per preset:
the linear axes of the named preset, without a contact band. The rounded face has no rim
singularity, so ``balanced``'s 50 um target is met with the ``fast`` sizes: measured 22 um
max (zone scatterers) and 1.4 % force from the ``fast`` + contact band mesh (itself within
6 um and 0.5 % of a 0.7x finer one) at 0.5-4.5 mm on the thesis scene
(docs/bench-hyperelastic.md). Other presets (``accurate``) keep their sizes and the band."""


def contact_axes(grid: Grid, phantom: Phantom, probe: Probe, sizes: MeshSizes, symmetry,
                 margin_mm: float, contact_h_mm: float | None = None):
    """Node coordinates along x, y, z with a refined band ``margin_mm`` around the footprint.

    Parameters
    ----------
    grid, phantom, probe, sizes, symmetry
        As :func:`fem.mesh.axes.build_axes`.
    margin_mm : float
        Width of the contact band beyond the footprint's edges, mm (0: the linear
        model's axes).
    contact_h_mm : float, optional
        Element size in the band, mm (default ``CONTACT_H_FACTOR * h_min``).

    Returns
    -------
    tuple of 3 ndarray
    """
    base = build_axes(grid, phantom, probe, sizes, symmetry)
    if margin_mm <= 0:
        return base
    h = float(contact_h_mm or CONTACT_H_FACTOR * sizes.h_min_mm)
    h = min(h, sizes.h_max_mm)
    dim = np.asarray(grid.dimension_mm, float)
    lo_fp, hi_fp = probe.bounds_mm()
    axes = [None, base[1], None]
    for axis in (0, 2):
        lo = float(probe.centre_mm[axis]) if symmetry[axis // 2] else 0.0
        edges = [e for e in (lo_fp[axis], hi_fp[axis]) if e > lo + 1e-9]
        refs = [Refinement(e, e, sizes.h_min_mm) for e in edges]
        centre = float(probe.centre_mm[axis])
        refs.append(Refinement(centre, centre, sizes.h_max_mm))
        band_lo = max(lo, lo_fp[axis] - margin_mm)
        band_hi = min(dim[axis], hi_fp[axis] + margin_mm)
        refs.append(Refinement(band_lo, band_hi, h, hard=False))
        refs += _object_refinements(phantom, axis, (lo, float(dim[axis])), sizes)
        axes[axis] = graded_axis(lo, float(dim[axis]), refs, sizes.h_max_mm, sizes.growth)
    # depth: the band's elements near the surface too (the face's edge sinks with it)
    return tuple(axes)
