"""Elastography sequences: the true motion against the FEM, the tracker against the truth.

Criteria of issue 18 on the thesis Table 4.1 scenes at 0.5 % frame-to-frame compression
(a 0.1 mm step around 2 mm of indentation), away from the zone's edges (depth 1-14 mm,
|lateral| <= 5 mm).
"""

import h5py
import numpy as np
import pytest

import phantoms
from fem.evaluation.lattice import sample_centroids_mm
from sonofem import elastography, pipeline
from sonofem.cli import main
from sonofem.io import elastography as elastography_io
from tests.conftest import EXAMPLES

DEPTHS = (1.95, 2.05)  # a 0.1 mm step around 2 mm


@pytest.fixture(scope="module")
def solved():
    """Each Table 4.1 scene solved once at 2.05 mm (linear: every depth scales it)."""
    from dataclasses import replace

    import fem

    out = {}
    for name in ("homogeneous", "inclusion"):
        scene = phantoms.load_scene(EXAMPLES / f"thesis_{name}.json")
        scene = replace(scene, fem=replace(scene.fem, model="linear"))  # pinned: base scales
        out[name] = (scene, fem.solve(scene, depths=DEPTHS[-1]))
    return out


@pytest.fixture(scope="module")
def sequences(solved):
    return {name: elastography.simulate_sequence(scene, DEPTHS, base=base)
            for name, (scene, base) in solved.items()}


def _inner(seq):
    z, x = np.meshgrid(seq.depth_mm, seq.lateral_mm, indexing="ij")
    return (z >= 1) & (z <= 14) & (np.abs(x) <= 5)


@pytest.mark.parametrize("name", ["homogeneous", "inclusion"])
def test_tracker_axial_displacement_matches_truth(sequences, name):
    # issue 18 criterion: median |error| <= 5 um and |bias| <= 2 um (measured on the inclusion
    # scene: 0.09 um / +0.08 um, docs/bench-elastography.md)
    seq = sequences[name]
    err = (seq.estimated_displacement_mm[0, 0] - seq.true_displacement_mm[0, 0])[_inner(seq)]
    assert np.isfinite(err).all()
    assert np.median(np.abs(err)) <= 5e-3
    assert abs(np.median(err)) <= 2e-3
    # the motion is really there: tens of um at depth (0.5 % of up to 15 mm)
    assert np.abs(seq.true_displacement_mm[0, 0][_inner(seq)]).max() > 0.04


def test_inclusion_strain_ratio(sequences, solved):
    # issue 18 criterion: the estimate's inclusion/background strain ratio within 20 % of the
    # true ratio (measured +2.8 %). Inclusion: tissue within 1.25 mm of the 4 mm cube's centre;
    # background: the same tissue depths (y 11-14 mm), 3.5-5.5 mm lateral
    seq = sequences["inclusion"]
    z, x = np.meshgrid(seq.depth_mm, seq.lateral_mm, indexing="ij")
    tissue = elastography.true_motion(seq.frames[0], seq.frames[1],
                                      np.stack([x, 0 * x, z], -1)).tissue_mm
    inclusion = np.all(np.abs(tissue[..., 1:] - 12.5) <= 1.25, axis=-1)
    background = (tissue[..., 1] >= 11) & (tissue[..., 1] <= 14) & (np.abs(x) >= 3.5) & (
        np.abs(x) <= 5.5)
    ratio = {}
    for kind, strain in (("true", seq.true_strain[0]), ("estimated", seq.estimated_strain[0])):
        ratio[kind] = np.median(strain[inclusion]) / np.median(strain[background])
    assert ratio["true"] < 0.3  # 10x stiffer: strain about 5x lower (0.19 measured)
    assert abs(ratio["estimated"] / ratio["true"] - 1) <= 0.2


def test_true_strain_integrates_to_true_displacement(sequences):
    # the truth is self-consistent: the depth integral of the true strain (composite 2-point
    # Gauss on 128 sub-intervals per RF sample: the strain jumps by up to 0.02 across element
    # faces near the probe, 16 sub-intervals left 6e-6 mm there) equals the change of the
    # true axial displacement between RF samples, to 1e-6 mm along whole columns (issue 18)
    seq = sequences["inclusion"]
    columns = [10, 69]
    gauss = 0.5 + np.array([-0.5, 0.5]) / np.sqrt(3)
    sub = 128
    z = seq.depth_mm
    rows = np.arange(1, len(z) - 1)  # row 0 is the probe face (no tissue above it)
    t = ((np.arange(sub)[:, None] + gauss[None, :]) / sub).ravel()  # (2 sub,) in (0, 1)
    dz = z[1] - z[0]
    zq = (z[rows][:, None] + dz * t[None, :]).ravel()
    for c in columns:
        xq = np.full_like(zq, seq.lateral_mm[c])
        m = elastography.true_motion(seq.frames[0], seq.frames[1],
                                     np.stack([xq, 0 * xq, zq], -1))
        integral = m.axial_strain.reshape(len(rows), -1).mean(axis=1) * dz
        change = np.diff(seq.true_displacement_mm[0, 0][rows[0]:, c])
        err = np.cumsum(integral) - np.cumsum(change)
        assert np.abs(err).max() <= 1e-6


def test_small_step_strain_is_the_fem_strain(solved):
    # at 0 -> 0.01 mm the true axial strain is the FEM's e_yy = du_y/dy (probe depth = -y):
    # compared with fem's own P2 gradient at element centroids (exact there), 1e-6 relative
    scene, base = solved["homogeneous"]
    step = 0.01
    frames = [pipeline.simulate(scene, deform=False, depth_mm=0.0),
              pipeline.simulate(scene, deformation=base.scaled(step / base.depth_mm))]
    field = base.unit.field
    centroids = sample_centroids_mm(field)
    grad = field.gradient_samples()  # per mm of depth
    pick = ((centroids[:, 0] >= 12.5) & (centroids[:, 0] <= 13.0) & (centroids[:, 1] >= 11)
            & (centroids[:, 1] <= 24) & (centroids[:, 2] >= 12.5) & (centroids[:, 2] <= 18))
    assert pick.sum() > 100
    probe = frames[0].zone.world_to_probe(centroids[pick])
    m = elastography.true_motion(frames[0], frames[1], probe)
    expected = step * grad[pick, 1, 1]
    np.testing.assert_allclose(m.axial_strain, expected, rtol=1e-6, atol=1e-6 * np.abs(
        expected).max())


def test_sequence_h5_layout(sequences, tmp_path):
    # issue 18's file layout, shapes (K = 2 frames) and the depths/forces of the frames
    seq = sequences["inclusion"]
    paths = elastography_io.write_sequence(seq, tmp_path)
    assert {p.name for p in paths} == {"sequence.h5", "strain_000.png", "sequence.gif"}
    nz, nx = len(seq.depth_mm), len(seq.lateral_mm)
    with h5py.File(tmp_path / "sequence.h5") as h5:
        assert h5["frames/rf"].shape == (2, nz, nx)
        # I/Q: the baseband the image was made from, so exactly rf = Re(iq e^{ikz}) and
        # |iq| = the envelope (imaging.bmode.image_from_baseband), to round-off
        iq, k = h5["frames/iq"][()], h5["frames/iq"].attrs["carrier_rad_mm"]
        assert iq.shape == (2, nz, nx) and np.iscomplexobj(iq)
        carrier = np.exp(1j * k * h5["axes/depth_mm"][()])[None, :, None]
        peak = np.abs(iq).max()
        np.testing.assert_allclose((iq * carrier).real, h5["frames/rf"][()], atol=1e-12 * peak)
        np.testing.assert_allclose(np.abs(iq[0]), seq.frames[0].image.envelope, atol=1e-12 * peak)
        assert h5["truth/displacement_mm"].shape == (1, 2, nz, nx)
        assert h5["estimate/displacement_mm"].shape == (1, 2, nz, nx)
        assert h5["truth/strain"].shape == h5["estimate/strain"].shape == (1, nz, nx)
        np.testing.assert_allclose(h5["frames/depth_mm"][:], DEPTHS)
        # linear model: force proportional to depth (0.90 N at 2.5 mm on this scene, README)
        force = h5["frames/force_n"][:]
        np.testing.assert_allclose(force[1] / force[0], DEPTHS[1] / DEPTHS[0], rtol=1e-9)
        assert 0.6 < force[0] < 0.8
        assert "inclusion" in h5.attrs["scene"] and "pymust" in h5.attrs["versions"]
        assert h5["estimate"].attrs["strain_kernel_mm"] > 0


def test_truth_only_sequence_has_no_estimate_group(sequences, tmp_path):
    # --no-track (track=False): the truth is written, no estimate group (not an empty one)
    import dataclasses

    seq = dataclasses.replace(sequences["homogeneous"], estimated_displacement_mm=None,
                              estimated_strain=None, correlation=None, tracking={})
    elastography_io.write_sequence_h5(seq, tmp_path / "sequence.h5")
    with h5py.File(tmp_path / "sequence.h5") as h5:
        assert "estimate" not in h5 and h5["truth/strain"].shape[0] == 1


def test_large_step_warns_with_decorrelation(solved):
    # a 1.6 mm step (8 % of the indentation) decorrelates the speckle: measured correlation ~0
    scene, base = solved["homogeneous"]
    with pytest.warns(elastography.TrackingWarning, match=r"correlation -?0\.\d\d"):
        seq = elastography.simulate_sequence(scene, (0.4, 2.0), base=base)
    assert seq.correlation[0] < 0.8


@pytest.mark.parametrize(("depths", "match"), [
    ("2", "at least 2 frames"),
    ("2,1.9", "must increase"),
    ("2,2", "must increase"),
])
def test_cli_bad_depths_exit_2(depths, match, tmp_path, capsys):
    # refused before any solve, one line, nothing written
    out = tmp_path / "out"
    code = main(["elastography", str(EXAMPLES / "thesis_homogeneous.json"), "--depths", depths,
                 "-o", str(out), "--quiet"])
    assert code == 2
    err = capsys.readouterr().err
    assert "--depths" in err and match in err and "Traceback" not in err
    assert not out.exists()


def test_cli_writes_the_sequence(tmp_path, capsys):
    # the command end to end: 3 frames -> 2 pairs; every file printed exists, nothing staged
    out = tmp_path / "seq"
    code = main(["elastography", str(EXAMPLES / "thesis_homogeneous.json"), "--depths",
                 "1.9:2.1:0.1", "-o", str(out), "--quiet", "--model", "linear"])
    assert code == 0
    printed = capsys.readouterr().out.split()
    assert sorted(printed) == sorted(str(out / n) for n in (
        "sequence.h5", "strain_000.png", "strain_001.png", "sequence.gif"))
    assert all((out / n).stat().st_size > 0 for n in ("sequence.h5", "sequence.gif"))
    assert [p.name for p in tmp_path.iterdir()] == ["seq"]  # no staging folder left
    with h5py.File(out / "sequence.h5") as h5:
        np.testing.assert_allclose(h5["frames/depth_mm"][:], [1.9, 2.0, 2.1])
        assert h5["estimate/strain"].shape[0] == 2
        assert h5.attrs["fem_model"] == "linear"


def test_rim_layer_mask_is_the_layer_around_the_faces_outline():
    # the thesis scene's 12 x 1 mm face (FEM.Footprint): points
    # within fem.evaluation.deformation.RIM_LAYER_MM (0.25 mm) of its outline at depth 0,
    # distances by hand: (6, 0, 0) on the rim, (5.9, 0, 0.1) 0.14 mm, (6.2, 0, 0) 0.2 mm,
    # (6, 0, 0.3) 0.3 mm, (0, 0, 0) 0.5 mm (the elevation edge), (0, 0, 1) 1.1 mm
    scene = phantoms.load_scene(EXAMPLES / "thesis_homogeneous.json")
    points = np.array([[6, 0, 0], [-5.9, 0, 0.1], [6.2, 0, 0], [6, 0, 0.3], [0, 0, 0],
                       [0, 0, 1.0], [0, 0.6, 0.2]], float)
    mask = elastography.rim_layer_mask(scene, points)
    assert mask.tolist() == [True, True, True, False, False, False, True]
