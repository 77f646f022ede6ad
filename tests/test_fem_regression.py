"""fem: the default preset against converged reference displacements of the thesis scenes.

Reference: tests/data/fem_reference_thesis.npz, P2 on the quarter model with
h_min 0.2 mm (0.32-0.36M dofs), written by benchmarks/bench_fem_reference.py (its
docstring has the command); each scene's ``*_convergence_mm`` entry is the largest
difference in the zone to the next coarser level (7-14 um), showing that it is
converged; an independently graded 0.53M-dof solution agreed within 10 um.
"""

from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

import fem
from tests.test_fem import thesis_scene

pytestmark = pytest.mark.filterwarnings(
    # dolfinx 0.5.2's FFCx JIT leaves its cache file open while compiling a new form
    "ignore:Exception ignored in.*libffcx:pytest.PytestUnraisableExceptionWarning"
)
REFERENCE = np.load(Path(__file__).parent / "data" / "fem_reference_thesis.npz")
FILES = {
    "homogeneous": "thesis_homogeneous.json",
    "inclusion": "thesis_inclusion.json",
    "breast": "breast_tumour.json",
}
# measured with the balanced preset (docs/bench-fem.md): max error 19.5, 18.4 and 11.3 um,
# force +1.7%, +1.9% and +1.4% (the force converges slowly: singular footprint edges)
TOLERANCE_UM = {"homogeneous": 30.0, "inclusion": 30.0, "breast": 20.0}
FORCE_REL = 0.03


def test_reference_is_converged():
    # the reference differs from the next coarser level by far less than the target 50 um
    for name in FILES:
        assert float(REFERENCE[f"{name}_convergence_mm"]) < 0.025, name


@pytest.mark.parametrize("name", list(FILES))
def test_balanced_preset_against_reference(name):
    d = fem.solve(thesis_scene(FILES[name]), depths=float(REFERENCE["depth_mm"]),
                  comm=MPI.COMM_SELF)
    u = d.displacement_at(REFERENCE[f"{name}_points_mm"])
    err_um = 1e3 * np.linalg.norm(u - REFERENCE[f"{name}_displacement_mm"], axis=1).max()
    assert err_um < TOLERANCE_UM[name]
    force = float(REFERENCE[f"{name}_force_n"])
    assert d.reaction_force_n == pytest.approx(force, rel=FORCE_REL)
