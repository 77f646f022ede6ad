"""How the tissue deforms: dolfinx elasticity of the block under the probe.

Public API: :func:`solve` (a scene at one or several depths or forces: the one entry point),
:func:`make_plan` (how a scene will be solved, decided before any mesh), :func:`build`
(a scene's linear model), :class:`FEM`, :class:`Volume`, :class:`Probe`,
:class:`Deformation` (``displacement_at`` needs no dolfinx), :class:`FemSolverError`,
:class:`LinearRangeWarning`, :class:`MeshSizes`, :class:`Preset`, :mod:`fem.presets`.

The names are loaded on first use: ``import fem.plan`` or ``import fem.evaluation`` does not
import dolfinx (tests/test_layout.py checks).

The code is in parts; a module imports only from its own part and the parts before it
(tests/test_layout.py checks every import, function-level ones included; docs/architecture.md):

1. ``compat.py``: the only module with dolfinx-version-specific calls;
2. ``presets.py``: accuracy/cost presets (element, mesh sizes, solver);
3. ``evaluation/``: results without dolfinx: fields on the Kuhn lattice, :class:`Deformation`;
4. ``mesh/``: the probe (footprint, turned and rounded faces), mirror symmetry, the graded
   and material-tagged tetrahedral :class:`Volume`, the contact band of the rounded face;
5. ``plan.py``: the one model decision (:class:`fem.plan.Plan`), no dolfinx;
6. ``solvers/``: Newton through PETSc SNES with load stepping, MUMPS diagnostics;
7. ``linear/``: linear elasticity (:class:`FEM`, :func:`build`), unilateral contact;
8. ``realtime/``: the precomputed (condensed) probe response of sliding probes, its cache;
9. ``hyperelastic/``: the neo-Hookean model, its mixed Taylor-Hood form, force sweeps;
10. ``models.py`` (the neo-Hookean builder, ``auto``'s runtime check), ``api.py`` (a scene's
    plan run: :func:`solve`) and this file;
11. ``reduced/``: the precomputed neo-Hookean probe response of a sliding, pressing probe
    (snapshots over slide x depth, interpolated online), its cache.

Each subpackage's ``__init__.py`` lists its modules.
"""

import importlib

_NAMES = {
    "solve": "fem.api",
    "make_plan": "fem.plan",
    "Plan": "fem.plan",
    "Deformation": "fem.evaluation.deformation",
    "FemSolverError": "fem.evaluation.deformation",
    "LinearRangeWarning": "fem.evaluation.deformation",
    "build": "fem.linear.build",
    "FEM": "fem.linear.model",
    "Probe": "fem.mesh.probe",
    "detect_symmetry": "fem.mesh.symmetry",
    "Volume": "fem.mesh.volume",
    "MeshSizes": "fem.presets",
    "Preset": "fem.presets",
}


def __getattr__(name):
    """Load a public name on first use (PEP 562): dolfinx only when a model needs it."""
    if name in _NAMES:
        value = getattr(importlib.import_module(_NAMES[name]), name)
        globals()[name] = value
        return value
    if name in ("presets", "plan", "models", "api", "compat", "evaluation", "mesh", "linear",
                "hyperelastic", "realtime", "solvers"):
        return importlib.import_module(f"fem.{name}")
    raise AttributeError(f"module 'fem' has no attribute {name!r}")


def __dir__():
    return sorted(__all__)


__all__ = [
    "FEM",
    "Deformation",
    "FemSolverError",
    "LinearRangeWarning",
    "MeshSizes",
    "Plan",
    "Preset",
    "Probe",
    "Volume",
    "build",
    "detect_symmetry",
    "make_plan",
    "presets",
    "solve",
]
