"""Numerics at the extremes (issue 7): incompressibility, stiffness contrast, tiny and
huge depths, probes at the edge of the block, extreme scatterer densities.

Each test states where its expected value comes from; the measured values quoted in
the comments were obtained on the 2-core development machine with the code here.
"""

import dataclasses
import json

import h5py
import numpy as np
import pytest
from mpi4py import MPI

import fem
import phantoms as ph
from fem import FEM, MeshSizes, Probe, Volume
from sonofem import analysis, cli, pipeline

from .conftest import EXAMPLES

pytestmark = pytest.mark.filterwarnings(
    # dolfinx 0.5.2's FFCx JIT leaves its cache file open while compiling a new form
    "ignore:Exception ignored in.*libffcx:pytest.PytestUnraisableExceptionWarning"
)
COMM = MPI.COMM_SELF
BLOCK_MM = (10.0, 10.0, 10.0)
UNDER_PROBE_MM = np.array([[5.0, 9.0, 5.0], [5.0, 8.0, 5.0], [5.0, 6.0, 5.0]])  # 1, 2, 4 mm deep


COARSE = MeshSizes(0.5, 2.0, 1.5)


def block_model(nu=0.49, objects=(), sizes=COARSE, element="P2"):
    """A 10 mm cube pushed by a centred 4 x 2 mm probe, quarter model."""
    grid = ph.Grid(BLOCK_MM, 1.0, 1)
    phantom = ph.Phantom(tuple(objects), BLOCK_MM, ph.Background(1.0, 50.0, nu))
    probe = Probe.from_zone(ph.AcquisitionZone(4.0, 2.0, 1.0, (5.0, 10.0, 5.0)), grid)
    volume = Volume(grid, phantom, probe, sizes, symmetry=(True, True), comm=COMM)
    return FEM(volume, element=element)


@pytest.fixture(scope="module")
def thesis_fast():
    scene = ph.load_scene(EXAMPLES / "thesis_homogeneous.json")  # linear-model numbers
    return dataclasses.replace(scene, fem=dataclasses.replace(scene.fem, preset="fast",
                                                              model="linear"))


def write_scene(tmp_path, name, edit=None):
    """thesis_homogeneous.json with the fast preset and the linear model, edited by ``edit``."""
    data = json.loads((EXAMPLES / "thesis_homogeneous.json").read_text())
    data["FEM"]["Preset"] = "fast"  # keeps the thesis's 12 x 1 mm FEM.Footprint
    data["FEM"]["Model"] = "linear"  # the forces checked are the linear model's
    if edit is not None:
        edit(data)
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(data))
    return path


def run_cli(*argv):
    return cli.main([str(a) for a in argv])


# -- incompressibility ----------------------------------------------------------------------

@pytest.mark.slow  # ~7 s per nu: three meshes up to 45k dofs
@pytest.mark.parametrize("nu, element", [(0.3, "P2"), (0.45, "P2"), (0.49, "P2"),
                                         (0.499, "P2"), (0.4999, "P2"), (0.5, "TH")])
def test_displacement_under_probe_converges_up_to_incompressible(nu, element):
    # issue 7: u_y 1, 2 and 4 mm under the probe changes < 1% between the two finest of
    # three meshes (h_min 0.4, 0.28, 0.2 mm); measured <= 0.4% for every nu (P2 does not
    # lock at 0.4999, TH is exact at 0.5). MUMPS residual: measured ~3e-15.
    u, residuals = [], []
    for resolution in (1.0, 0.7, 0.5):
        model = block_model(nu, sizes=MeshSizes(0.4, 2.0, 1.3).scaled(resolution),
                            element=element)
        u.append(model.solve(0.1).displacement_at(UNDER_PROBE_MM)[:, 1])
        residuals.append(model.relative_residual)
    change = np.abs(u[2] / u[1] - 1)
    assert change.max() < 0.01, change
    assert max(residuals) < 1e-8, residuals
    assert np.all(u[2] < 0) and np.all(u[2] > -0.1)  # pushed down, less than the probe


# -- stiffness contrast ----------------------------------------------------------------------

INCLUSION_POINTS_MM = np.array([[x, y, z] for x in (4.2, 5.0, 5.8) for y in (5.2, 6.0, 6.8)
                                for z in (4.2, 5.0, 5.8)])  # inside the 2 mm cube at (5, 6, 5)


def strain_norm(deformation, points_mm, step_mm=0.05):
    """(N,) Frobenius norm of sym(grad u) by central differences."""
    grad = np.empty((len(points_mm), 3, 3))
    for axis in range(3):
        offset = np.zeros(3)
        offset[axis] = step_mm
        grad[:, :, axis] = (deformation.displacement_at(points_mm + offset)
                            - deformation.displacement_at(points_mm - offset)) / (2 * step_mm)
    return np.linalg.norm(0.5 * (grad + grad.transpose(0, 2, 1)), axis=(1, 2))


def contrast_solve(contrast):
    inclusion = ph.GeomObject("Cube", (5.0, 6.0, 5.0), 2.0, 10.0, 50.0 * contrast, 0.49,
                              "inclusion")
    model = block_model(objects=[inclusion])
    return model, model.solve(0.5)


@pytest.fixture(scope="module")
def homogeneous_strain():
    return strain_norm(contrast_solve(1.0)[1], INCLUSION_POINTS_MM).max()


@pytest.mark.parametrize("contrast, max_strain_ratio", [(1e-3, None), (1e3, 0.02), (1e6, 0.01)])
def test_stiffness_contrast(contrast, max_strain_ratio, homogeneous_strain):
    # issue 7: no NaN, residual < 1e-8 (measured 1e-15, 5e-14, 6e-11), and the very stiff
    # inclusion moves almost rigidly: its strain relative to the same region at contrast 1
    # falls like 1/contrast (measured 8.7e-3 at 1e3, 8.8e-6 at 1e6; bound 1% at 1e6)
    model, deformation = contrast_solve(contrast)
    assert np.isfinite(deformation.unit.field.values).all()
    assert model.relative_residual < 1e-8
    ratio = strain_norm(deformation, INCLUSION_POINTS_MM).max() / homogeneous_strain
    if max_strain_ratio is None:  # a soft inclusion is squeezed more (measured 1.74 x)
        assert ratio > 1.2
    else:
        assert ratio < max_strain_ratio
        # it still moves: the whole inclusion goes down (rigid translation, > 0.05 mm of 0.5)
        assert np.all(deformation.displacement_at(INCLUSION_POINTS_MM)[:, 1] < -0.05)


# -- depth 0, tiny and huge depths --------------------------------------------------------------

def test_depth_zero_cli_is_bit_identical_to_no_deform(tmp_path):
    # issue 7: depth 0 is the undeformed reference; Indentation 0, Force 0 and
    # --no-deform must give the same bits (tests/test_pipeline.py checks the sweep frame)
    def zero_force(d):
        d.pop("Indentation")
        d["Force"] = 0

    depth0 = write_scene(tmp_path, "depth0", lambda d: d.update(Indentation=0))
    force0 = write_scene(tmp_path, "force0", zero_force)
    runs = [(depth0, ()), (depth0, ("--no-deform",)), (force0, ())]
    images = []
    for i, (scene, extra) in enumerate(runs):
        assert run_cli("run", scene, "-o", tmp_path / f"out{i}", "--quiet", *extra) == 0
        with h5py.File(tmp_path / f"out{i}" / "frame.h5") as h5:
            images.append((h5["bmode"][()], h5["envelope"][()], h5.attrs["depth_mm"]))
        assert not (tmp_path / f"out{i}" / "displacement.xdmf").exists()  # nothing solved
    for bmode, envelope, depth in images[1:]:
        assert depth == 0.0
        assert np.array_equal(bmode, images[0][0]) and np.array_equal(envelope, images[0][1])


def test_micrometre_depth_scales_linearly_to_round_off(thesis_fast):
    # linear model: u(1e-6 mm) = 1e-6 u(1 mm); end to end, the scatterers move by
    # 1e-6 u1(born) up to the round-off of positions ~25 mm: 25 * 2.2e-16 / 1e-6 = 6e-9
    unit = fem.solve(thesis_fast, depths=1.0, comm=COMM)
    tiny = fem.solve(thesis_fast, depths=1e-6, comm=COMM)
    points = np.array([[12.5, 24.0, 12.5], [12.0, 20.0, 9.0], [13.0, 15.0, 17.0]])
    np.testing.assert_allclose(tiny.displacement_at(points) / 1e-6, unit.displacement_at(points),
                               rtol=1e-12, atol=1e-15)
    assert tiny.reaction_force_n / 1e-6 == pytest.approx(unit.reaction_force_n, rel=1e-12)
    frame = pipeline.simulate(thesis_fast, deformation=tiny)
    born = analysis.reference_positions_mm(thesis_fast.grid, frame.scatterers)
    moved = (frame.scatterers.positions_mm - born) / 1e-6
    np.testing.assert_allclose(moved, unit.displacement_at(born), rtol=0, atol=2e-8)


def test_ten_mm_into_25_mm_warns_linear_model_out_of_range(thesis_fast):
    # fem.evaluation.deformation.MIN_JACOBIAN: det(I + grad u) < 0.2 -> LinearRangeWarning; at 10 mm
    # the footprint edges invert (measured min det = -8.0); at 2.5 mm it is 0.56
    with pytest.warns(fem.LinearRangeWarning, match="linear model is out of range"):
        frame = pipeline.simulate(thesis_fast, depth_mm=10.0)
    assert frame.deformation.min_jacobian < 0.0
    assert np.isfinite(frame.image.bmode_db).all()  # still an image, never a crash
    assert fem.solve(thesis_fast, depths=2.5, comm=COMM).min_jacobian > 0.5


# -- the probe at the edge of the block ------------------------------------------------------------

def test_probe_touching_the_edge_of_the_top_face_runs(tmp_path):
    # footprint z in [0, 12] mm: on the face (edge included); the push needs less force
    # than the centred probe's 0.926 N (docs/bench-fem.md, P2 fast): the tissue beside
    # the probe is missing on one side (measured 0.751 N)
    scene = write_scene(tmp_path, "edge", lambda d: d["AcquisitionZone"]["Position"].update(z=6))
    assert run_cli("run", scene, "-o", tmp_path / "out", "--quiet") == 0
    with h5py.File(tmp_path / "out" / "frame.h5") as h5:
        force = h5.attrs["force_N"]
    assert 0.5 < force < 0.926


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["AcquisitionZone"]["Position"].update(z=3),  # footprint z in [-3, 9]
     r"AcquisitionZone.Position: the probe footprint spans z = \[-3, 9\] mm, off the top face"),
    (lambda d: d["AcquisitionZone"]["Rotation"].update(Angle=-50),  # tilted by 40 degrees
     # issue 16: tilts up to 30 degrees are pressed; 40 is refused with a writable pose
     r"AcquisitionZone.Rotation: the FEM pushes .* 40 degrees off world -y; more than the 30 "
     r"degrees of tilt .*; write \"Rotation\""),
    (lambda d: (d["AcquisitionZone"]["Dimension"].update(Width=30), d.pop("FEM")),  # zone
     # wider than the face, no FEM.Footprint (the example's 12 x 1 mm would fit)
     r"AcquisitionZone.Dimension: the probe footprint spans z = \[-2.5, 27.5\] mm, off the "
     r"top face \[0, 25\] mm; shrink"),
    (lambda d: d["FEM"].update(Footprint={"Width": 30, "Height": 1}),  # footprint > face
     r"FEM.Footprint: the probe footprint spans z = \[-2.5, 27.5\] mm, off the top face "
     r"\[0, 25\] mm; shrink"),
], ids=["off-edge", "tilted-40deg", "zone-wider-than-face", "footprint-wider-than-face"])
def test_probe_off_the_face_is_a_clear_scene_error(tmp_path, capsys, edit, message):
    # defined behaviour: exit status 2 (cli.EXIT_USAGE) with one line naming the field
    scene = write_scene(tmp_path, "bad", edit)
    assert run_cli("run", scene, "-o", tmp_path / "out", "--quiet") == cli.EXIT_USAGE
    err = capsys.readouterr().err
    assert err.startswith("sonofem: error: ") and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    import re

    assert re.search(message, err), err
    assert not (tmp_path / "out").exists()  # nothing written


# -- scatterer densities and zones crossing the block ------------------------------------------

THESIS_ZONE_MM3 = 12 * 1 * 15


@pytest.mark.parametrize("samples_per_cell, cell_dim_mm, expected, tolerance", [
    # zone x [12, 13], z [6.5, 18.5], y [10, 25]: 165 whole 1 mm cells hold exactly n
    # (dart), the 30 lateral half cells binomial(n, 1/2): 3 sigma = 3 sqrt(30 n / 4)
    (1, 1.0, 180, 3 * np.sqrt(7.5)),
    (343, 1.0, 343 * 180, 3 * np.sqrt(7.5 * 343)),
    # 0.1 mm cells: the zone is made of whole cells: exactly 1000 / mm^3 (rounding of
    # the cell faces at the zone edges allowed: 0.1%)
    (1, 0.1, 1000 * 180, 180),
    # 5 mm cells: 9 cells cut by the zone (fractions 0.2 and 0.14); expected 27 / 125 x 180
    # = 38.9, binomial sd sqrt(sum 27 p (1 - p)) = 5.7: 3 sigma
    (27, 5.0, 27 / 125 * 180, 3 * 5.7),
])
def test_scatterer_count_is_volume_times_density(thesis_fast, samples_per_cell, cell_dim_mm,
                                                 expected, tolerance):
    scene = dataclasses.replace(thesis_fast, grid=dataclasses.replace(
        thesis_fast.grid, samples_per_cell=samples_per_cell, cell_dim_mm=cell_dim_mm))
    frame = pipeline.simulate(scene, deform=False, depth_mm=0.0)
    assert abs(len(frame.scatterers) - expected) <= tolerance
    assert frame.image.bmode_db.shape == (150, 120) and np.isfinite(frame.image.bmode_db).all()


def test_zone_crossing_the_side_of_the_block(thesis_fast, tmp_path):
    # lateral world z from -3 to 9 mm: the 9 x 1 x 15 mm inside the block is made of whole
    # 1 mm cells, exactly 27 scatterers each: 27 x 135 = 3645; nothing is imaged beyond the
    # PSF's reach (sigma_lateral 0.17 mm) outside the block
    zone = dataclasses.replace(thesis_fast.zone, position_mm=(12.5, 25.0, 3.0))
    frame = pipeline.simulate(dataclasses.replace(thesis_fast, zone=zone), deform=False,
                              depth_mm=0.0)
    assert len(frame.scatterers) == 27 * 135
    assert frame.probe_positions_mm[:, 0].min() >= -3.0
    env, lateral = frame.image.envelope, frame.image.rf_lateral_mm
    assert env[:, lateral <= -4.0].max() < 1e-9 * env.max()
    assert env[:, lateral >= 0.0].mean() > 0.05 * env.max()  # the inside is imaged
    # deforming it is refused (the footprint leaves the top face: the probe tests); the
    # CLI's --no-deform pushes the zone 2.5 mm into undeformed tissue: y [7.5, 22.5] cuts
    # 2 x 9 cells in half: 27 x 135 +- 3 sqrt(18 x 27 / 4) = 33
    scene = write_scene(tmp_path, "side", lambda d: d["AcquisitionZone"]["Position"].update(z=3))
    assert run_cli("run", scene, "-o", tmp_path / "nd", "--quiet", "--no-deform") == 0
    with h5py.File(tmp_path / "nd" / "frame.h5") as h5:
        assert len(h5["scatterers/amplitudes"]) == pytest.approx(27 * 135, abs=33)
