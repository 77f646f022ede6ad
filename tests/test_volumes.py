"""Issue 17: tissue from image volumes (SCUS Dicom weighting, labelled volumes, bad input)."""

from __future__ import annotations

import copy
import json
import warnings

import numpy as np
import pytest

from phantoms import SceneError, SceneWarning, load_scene, parse_scene
from phantoms.volume.files import window

from .volume_files import sphere_labels, write_dicom_series, write_dicom_slice, write_nifti

# -- SCUS Dicom weighting ---------------------------------------------------------------

# g0[r, c] = 13 (5 r + c) except g0[3, 4] = 255; g1 = 13 (19 - 5 r - c) except g1[0, 0] = 255.
IDX = 5 * np.arange(4)[:, None] + np.arange(5)[None, :]
G0 = 13 * IDX
G0[3, 4] = 255
G1 = 13 * (19 - IDX)
G1[0, 0] = 255
G = [G0, G1, G0]
# stored 16-bit values base + step * g: each slice's own min-max window gives back g exactly
RAW = [0 + 1 * G[0], 500 + 3 * G[1], 7 + 10 * G[2]]
SPACING = (2.0, 1.5)  # PixelSpacing a\b: columns (z) 2 mm apart, rows (x) 1.5 mm
THICKNESS = 1.0


def scus_dicom_scene(files):
    """A SCUS settings file with a Dicom weighting object (block = the covered box)."""
    return {
        "Grid": {
            "Dimension": {"x": 6, "y": 3, "z": 10}, "CellDim": 1, "SamplesPerCell": 8,
            "Sampler": "dart", "FixedSeed": 7, "UseRot": True,
            "WeightingObject": {"Type": "Dicom", "Position": {"x": 0, "y": 0, "z": 0},
                                "Files": [str(f) for f in files]},
        },
        "AcquisitionZone": {
            "Dimension": {"Width": 4, "Height": 1, "Depth": 2},
            "Position": {"x": 3, "y": 3, "z": 5},
            "Rotation": {"Angle": -90, "Axis": {"x": 0, "y": 0, "z": 1}},
        },
        "OutFile": {"Mode": "SPACE", "Name": "out.txt"},
    }


@pytest.fixture
def dicom_series(tmp_path):
    return write_dicom_series(tmp_path / "series", RAW, SPACING, THICKNESS)


def test_window_maps_slice_min_max_to_0_255():
    # SCUS: slice minimum -> 0, maximum -> 255 (values between rounded to nearest)
    out = window(np.array([[10, 20], [30, 11]]))
    np.testing.assert_array_equal(out, [[0, 128], [255, 13]])  # 127.5 -> 128, 12.75 -> 13


# (x, y, z) mm -> weight by scus.md: row = x / 1.5, slice = y / 1, column = z / 2,
# trilinear between floor and ceiling, indices past the last one read 0, 0 outside the box
SCUS_POINTS = [
    ((1.5, 2.0, 6.0), 104.0),     # sample g2[1, 3] = 13 * 8
    ((1.5, 2.5, 6.0), 52.0),      # half-way to the slice past the last one (0)
    ((0.75, 0.5, 3.0), 123.5),    # (mean g0 over rows 0-1, cols 1-2 = 52, g1 = 195) / 2
    ((3.0, 0.25, 7.0), 149.5),    # 0.75 * (169 + 182) / 2 + 0.25 * (78 + 65) / 2
    ((5.25, 0.0, 0.0), 97.5),     # row 3.5: half of g0[3, 0] = 195, row 4 reads 0
    ((6.0, 1.0, 10.0), 0.0),      # the far corner of the box: indices 4, 1, 5 all past the end
    ((-0.1, 1.0, 1.0), 0.0),      # outside the covered box
    ((1.0, 3.5, 1.0), 0.0),
]


def test_scus_dicom_weights_at_chosen_points(dicom_series, tmp_path):
    scene = parse_scene(scus_dicom_scene(dicom_series), source=str(tmp_path / "s.json"))
    pts = np.array([p for p, _ in SCUS_POINTS])
    expected = np.array([w for _, w in SCUS_POINTS])
    np.testing.assert_allclose(scene.phantom.weight(pts), expected, atol=1e-9)
    # mechanics: the Background (default 50 kPa, nu 0.49) everywhere
    np.testing.assert_allclose(scene.phantom.youngs_modulus_kpa(pts), 50.0)


def test_scus_dicom_scene_file_with_relative_names(dicom_series, tmp_path):
    data = scus_dicom_scene([f"series/{f.name}" for f in dicom_series])
    data["Grid"]["WeightingObject"]["Background"] = {"E": 20, "nu": 0.45}
    path = tmp_path / "scus.json"
    path.write_text(json.dumps(data))
    scene = load_scene(path)  # relative to the scene file's folder
    assert scene.phantom.weight(np.array([[1.5, 2.0, 6.0]]))[0] == pytest.approx(104.0)
    assert scene.phantom.youngs_modulus_kpa(np.array([[1, 1, 1]]))[0] == pytest.approx(20.0)


def test_scus_dicom_amplitudes_are_draws_times_weight(dicom_series, tmp_path):
    import scatterers

    scene = parse_scene(scus_dicom_scene(dicom_series), source=str(tmp_path / "s.json"))
    s = scatterers.extract(scene.grid, scene.zone, weight=scene.phantom.weight)
    plain = scatterers.extract(scene.grid, scene.zone)
    assert len(s) == len(plain)
    assert abs(len(s) - 64) <= 16  # expected: zone 4 x 1 x 2 mm^3 at 8 per mm^3
    # same scatterers (SCUS streams), amplitude = N(0,1) draw x Dicom weight at the point
    np.testing.assert_allclose(s.amplitudes, plain.amplitudes * scene.phantom.weight(
        s.positions_mm), rtol=1e-12)


def test_dicom_covering_less_than_the_block_warns(dicom_series, tmp_path):
    data = scus_dicom_scene(dicom_series)
    data["Grid"]["Dimension"]["z"] = 12
    with pytest.warns(SceneWarning, match="weight is 0 outside it"):
        parse_scene(data, source=str(tmp_path / "s.json"))


def test_8bit_dicom_that_is_really_16bit(tmp_path):
    files = [write_dicom_slice(tmp_path / "bad.dcm", RAW[1], SPACING, THICKNESS, bits=16,
                               claim_bits=8)]
    with pytest.raises(SceneError, match="really 16-bit") as info:
        parse_scene(scus_dicom_scene(files), source="s.json")
    assert "bad.dcm" in str(info.value) and "\n" not in str(info.value)


def test_missing_dicom_file_is_named(tmp_path):
    with pytest.raises(SceneError, match="DICOM file not found: .*nothere.dcm"):
        parse_scene(scus_dicom_scene([tmp_path / "nothere.dcm"]), source="s.json")


# -- labelled volumes -------------------------------------------------------------------

LABELS = {"1": {"Name": "fat", "Value": 5, "E": 1.5, "nu": 0.49},
          "2": {"Name": "lesion", "Value": 30, "E": 40, "nu": 0.49}}


def volume_scene(file, **extra):
    """A 10 mm block whose GeomObj list holds one labelled volume (plus ``objects``)."""
    objects = extra.pop("objects", [])
    obj = {"Type": "Volume", "Name": "organ", "File": str(file), "Labels": LABELS, **extra}
    return {
        "Grid": {
            "Dimension": {"x": 10, "y": 10, "z": 10}, "CellDim": 1, "SamplesPerCell": 8,
            "WeightingObject": {"Type": "Phantom", "GeomObj": [obj, *objects],
                                "Background": {"Value": 1, "E": 10, "nu": 0.45}},
        },
        "AcquisitionZone": {"Dimension": {"Width": 6, "Height": 1, "Depth": 6},
                            "Position": {"x": 5, "y": 10, "z": 5}},
    }


def two_label_array():
    """(20, 20, 20) labels on 0.5 mm voxels: 1 below y = 6 mm, a label-2 ball (r 2 mm) in it."""
    lab = np.zeros((20, 20, 20), np.uint8)
    lab[:, :12, :] = 1
    lab[sphere_labels(lab.shape, (5, 3, 5), 2.0, (0.5, 0.5, 0.5)) == 1] = 2
    return lab


def parse_quiet(data, source):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SceneWarning)
        return parse_scene(data, source=source)


@pytest.fixture(params=["nifti", "npy", "hdf5", "dicom"])
def label_file(request, tmp_path):
    """The two-label volume in each format, placed on [0, 10] mm with 0.5 mm voxels."""
    lab = two_label_array()
    extra = {}
    if request.param == "nifti":  # affine: voxel centres at (index + 0.5) * 0.5 mm
        affine = np.diag([0.5, 0.5, 0.5, 1.0])
        affine[:3, 3] = 0.25
        path = write_nifti(tmp_path / "labels.nii.gz", lab, affine)
    elif request.param == "npy":
        path = tmp_path / "labels.npy"
        np.save(path, lab)
        extra = {"Spacing": {"x": 0.5, "y": 0.5, "z": 0.5}}
    elif request.param == "hdf5":
        import h5py

        path = tmp_path / "labels.h5"
        with h5py.File(path, "w") as h5:
            h5["labels"] = lab
        extra = {"Spacing": {"x": 0.5, "y": 0.5, "z": 0.5}, "Position": {"x": 5, "y": 5, "z": 5}}
    else:  # rows along x, slices along y, columns along z (SCUS's layout)
        path = tmp_path / "dicom"
        write_dicom_series(path, [lab[:, j, :] for j in range(lab.shape[1])], (0.5, 0.5), 0.5,
                           bits=8)
    return path, extra


# points (mm) and their label in two_label_array(): 1 below y = 6, 2 within 2 mm of (5, 3, 5)
LABEL_POINTS = [((5, 3, 5), 2), ((5, 4.9, 5), 2), ((5, 5.2, 5), 1), ((1, 1, 9), 1),
                ((1, 5.9, 1), 1), ((1, 6.1, 1), 0), ((5, 9.9, 5), 0)]


def test_label_volume_every_format_gives_the_labels(label_file, tmp_path):
    path, extra = label_file
    scene = parse_quiet(volume_scene(path, **extra), str(tmp_path / "s.json"))
    vol = scene.phantom.objects[0]
    pts = np.array([p for p, _ in LABEL_POINTS], float)
    np.testing.assert_array_equal(vol.label_at(pts), [lab for _, lab in LABEL_POINTS])
    # weights from the Labels table, Background (Value 1, E 10) where the label is 0
    table = {0: (1.0, 10.0), 1: (5.0, 1.5), 2: (30.0, 40.0)}
    want = np.array([table[lab] for _, lab in LABEL_POINTS])
    np.testing.assert_allclose(scene.phantom.weight(pts), want[:, 0])
    np.testing.assert_allclose(scene.phantom.youngs_modulus_kpa(pts), want[:, 1])
    assert vol.voxel_counts[0] + vol.voxel_counts[1] + vol.voxel_counts[2] == 20**3


def test_nifti_placement_follows_the_affine_and_position_overrides(tmp_path):
    lab = np.zeros((4, 4, 4), np.uint8)
    lab[1, 2, 3] = 1
    affine = np.diag([2.0, 1.0, 0.5, 1.0])
    affine[:3, 3] = (1.0, 2.0, 3.0)  # voxel [i, j, k] centre at (1 + 2 i, 2 + j, 3 + k / 2)
    path = write_nifti(tmp_path / "one.nii", lab, affine)
    scene = parse_quiet(volume_scene(path), "s.json")
    vol = scene.phantom.objects[0]
    # voxel [1, 2, 3] centre (3, 4, 4.5); its box extends half a voxel each way
    assert vol.label_at(np.array([[3, 4, 4.5], [3.9, 4.4, 4.7], [4.1, 4, 4.5]])).tolist() == [
        1, 1, 0]
    np.testing.assert_allclose(vol.labels.box_mm(), [[0, 1.5, 2.75], [8, 5.5, 4.75]])
    moved = parse_quiet(volume_scene(path, Position={"x": 5, "y": 5, "z": 5}), "s.json")
    # box centre moved from (4, 3.5, 3.75) to (5, 5, 5): voxel [1, 2, 3] now at (4, 5.5, 5.75)
    assert moved.phantom.objects[0].label_at(np.array([[4, 5.5, 5.75]]))[0] == 1


def test_overlap_rule_primitives_and_label_zero(tmp_path):
    path = tmp_path / "labels.npy"
    np.save(path, two_label_array())
    tumour = {"Type": "Sphere", "Name": "tumour", "Position": {"x": 5, "y": 3, "z": 5},
              "Size": 1, "Value": 3, "E": 80, "nu": 0.49}
    skin = {"Type": "ThickPlane", "Name": "skin", "Position": {"x": 5, "y": 6, "z": 5},
            "Size": 0.5, "Value": 100, "E": 200, "nu": 0.49}
    data = volume_scene(path, Spacing={"x": 0.5, "y": 0.5, "z": 0.5}, objects=[tumour, skin])
    ph = parse_quiet(data, "s.json").phantom
    pts = np.array([[5, 3, 5], [5, 4.5, 5], [1, 5.8, 1], [1, 5.0, 1], [1, 8, 1]], float)
    # smallest object wins: the 1 mm sphere inside label 2, the 0.5 mm slab (50 mm^3) over
    # label 1 (which fills 600 mm^3); label 0 above y = 6 leaves the Background (Value 1)
    np.testing.assert_allclose(ph.weight(pts), [3, 30, 100, 5, 1])
    np.testing.assert_allclose(ph.youngs_modulus_kpa(pts), [80, 40, 200, 1.5, 10])


def test_echogenicity_multiplies_the_label_value(tmp_path):
    lab = np.ones((10, 10, 10), np.uint8)
    echo = np.zeros((10, 10, 10), np.float32)
    echo[:] = np.arange(10, dtype=np.float32)[:, None, None]  # grows along x, 1 per voxel
    np.save(tmp_path / "l.npy", lab)
    np.save(tmp_path / "e.npy", echo)
    data = volume_scene(tmp_path / "l.npy", Echogenicity=str(tmp_path / "e.npy"),
                        EchogenicityScale=0.5)
    ph = parse_quiet(data, "s.json").phantom
    # 1 mm voxels, centres at x = i + 0.5: at x = 3.75 the echo is 3.25 (trilinear),
    # times the scale 0.5 times label 1's Value 5
    assert ph.weight(np.array([[3.75, 5, 5]]))[0] == pytest.approx(5 * 0.5 * 3.25)


def test_volume_is_held_once_not_copied(tmp_path):
    path = tmp_path / "labels.npy"
    np.save(path, two_label_array())
    scene = parse_quiet(volume_scene(path, Spacing={"x": 0.5, "y": 0.5, "z": 0.5}), "s.json")
    from sonofem.io.frame import scene_json

    vol = scene.phantom.objects[0]
    assert copy.deepcopy(scene).phantom.objects[0].labels is vol.labels
    assert vol.labels.data.dtype == np.uint8 and not vol.labels.data.flags.writeable
    assert len(scene_json(scene)) < 5000  # the 8000 voxels are not written out


# -- bad input: one line each -----------------------------------------------------------

def _error(data, source="s.json"):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SceneWarning)
        with pytest.raises(SceneError) as info:
            parse_scene(data, source=source)
    message = str(info.value)
    assert "\n" not in message
    return message


def test_missing_volume_file_is_named(tmp_path):
    msg = _error(volume_scene(tmp_path / "gone.nii.gz"))
    assert "GeomObj[0].File" in msg and "file not found" in msg and "gone.nii.gz" in msg


def test_unreadable_nifti_names_the_reader(tmp_path):
    bad = tmp_path / "broken.nii.gz"
    bad.write_bytes(b"not a nifti file")
    msg = _error(volume_scene(bad))
    assert "broken.nii.gz" in msg and "nibabel" in msg


def test_labels_without_material_are_listed(tmp_path):
    lab = two_label_array()
    lab[0, 0, 0], lab[1, 0, 0] = 7, 9
    np.save(tmp_path / "l.npy", lab)
    msg = _error(volume_scene(tmp_path / "l.npy"))
    assert "no material: 7 (1 voxels), 9 (1 voxels)" in msg and "GeomObj[0].Labels" in msg


def test_non_integer_label_map(tmp_path):
    np.save(tmp_path / "l.npy", two_label_array().astype(np.float32) + 0.3)
    msg = _error(volume_scene(tmp_path / "l.npy"))
    assert "non-integer values" in msg and "l.npy" in msg


def test_spacing_must_be_positive(tmp_path):
    np.save(tmp_path / "l.npy", two_label_array())
    msg = _error(volume_scene(tmp_path / "l.npy", Spacing={"x": 0.5, "y": 0, "z": 0.5}))
    assert "Spacing.y" in msg and "> 0" in msg


def test_volume_smaller_than_the_block_warns(tmp_path):
    np.save(tmp_path / "l.npy", two_label_array())  # 20 voxels of 0.25 mm: 5 mm of 10
    with pytest.warns(SceneWarning, match=r"covers 12% of the block: the other objects and "
                      "the Background fill the rest"):
        parse_scene(volume_scene(tmp_path / "l.npy", Spacing={"x": 0.25, "y": 0.25, "z": 0.25}),
                    source="s.json")


# -- sonofem validate: summary and view --------------------------------------------------

def _write_scene(tmp_path, data):
    path = tmp_path / "scene.json"
    path.write_text(json.dumps(data))
    return path


def test_validate_lists_labels_and_renders_the_view(tmp_path, capsys):
    from sonofem import cli

    np.save(tmp_path / "l.npy", two_label_array())
    scene = _write_scene(tmp_path, volume_scene("l.npy", Spacing={"x": 0.5, "y": 0.5, "z": 0.5}))
    png = tmp_path / "view.png"
    assert cli.main(["validate", str(scene), "--view", str(png)]) == 0
    out = capsys.readouterr().out
    lab = two_label_array()
    for k, name in ((1, "fat"), (2, "lesion")):  # voxel counts from the array itself
        assert f"label {k:<2} {name:<14} {int((lab == k).sum()):>11,} voxels" in out
    assert "20 x 20 x 20 voxels of 0.5 x 0.5 x 0.5 mm (uint8)" in out
    import matplotlib.image

    img = matplotlib.image.imread(png)[..., :3]
    red = (img[..., 0] > 0.9) & (img[..., 1] < 0.1) & (img[..., 2] < 0.1)
    blue = (img[..., 2] > 0.9) & (img[..., 0] < 0.1) & (img[..., 1] < 0.1)
    # the 6 x 1 mm footprint (red) and the zone's edges (blue) are drawn
    assert red.sum() > 100 and blue.sum() > 100
    rows = np.nonzero(red)[0]
    zone_rows = np.nonzero(blue)[0]
    assert np.median(rows) < np.median(zone_rows)  # the probe sits on top of its zone


def test_validate_bad_volume_exits_2_with_one_line(tmp_path, capsys):
    from sonofem import cli

    scene = _write_scene(tmp_path, volume_scene("missing.nii.gz"))
    assert cli.main(["validate", str(scene)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "missing.nii.gz" in err[0] and "Traceback" not in err[0]


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32])
def test_numba_and_scipy_lookups_agree(monkeypatch, dtype):
    from phantoms.volume.voxels import VoxelArray

    rng = np.random.default_rng(5)
    data = (rng.random((17, 9, 12)) * 200).astype(dtype)
    affine = np.array([[0.5, 0.1, 0, -1], [0, 0.7, 0, 2], [0, 0.05, 0.3, 0.5], [0, 0, 0, 1]])
    vox = VoxelArray(np.asfortranarray(data), affine)  # NIfTI arrays are Fortran-ordered
    lo, hi = vox.box_mm()
    pts = rng.uniform(lo - 1, hi + 1, (20_000, 3))
    out = {}
    for backend in ("scipy", "numba"):
        monkeypatch.setenv("SONOFEM_VOLUME_BACKEND", backend)
        out[backend] = (vox.nearest(pts), vox.trilinear(pts), vox.trilinear(pts, edge="zero"))
    # the same rule in both: labels identical, intensities to rounding (1e-9 of 200)
    np.testing.assert_array_equal(out["numba"][0], out["scipy"][0])
    np.testing.assert_allclose(out["numba"][1], out["scipy"][1], rtol=0, atol=1e-9)
    np.testing.assert_allclose(out["numba"][2], out["scipy"][2], rtol=0, atol=1e-9)


# -- the example anatomy ----------------------------------------------------------------

def _breast_module():
    import runpy

    from .conftest import EXAMPLES

    return runpy.run_path(str(EXAMPLES / "make_breast_volume.py"), run_name="not_main")


def test_breast_volume_script_makes_the_layers(tmp_path):
    mod = _breast_module()
    path = mod["write"](tmp_path / "breast.nii.gz", voxel_mm=0.5)
    data = volume_scene(path)  # 10 mm block is too small: use the example's labels
    from .conftest import EXAMPLES

    example = json.loads((EXAMPLES / "breast_volume.json").read_text())
    labels = example["Grid"]["WeightingObject"]["GeomObj"][0]["Labels"]
    data["Grid"]["Dimension"] = {"x": 25, "y": 25, "z": 25}
    data["Grid"]["WeightingObject"]["GeomObj"][0]["Labels"] = labels
    data["AcquisitionZone"]["Position"] = {"x": 12.5, "y": 25, "z": 12.5}
    scene = parse_scene(data, source=str(tmp_path / "s.json"))  # covers the block: no warning
    vol = scene.phantom.objects[0]
    counts = vol.voxel_counts
    assert sum(counts.values()) == 50**3 and 0 not in counts
    # skin: the top 1.2 mm -> the top 2 layers of 0.5 mm voxels whose centre is above 23.8 mm
    assert counts[1] == 2 * 50 * 50
    # tumour: radius 2.5 mm +- 15 % -> volume 4/3 pi 2.5^3 = 65 mm^3 within 25 %
    assert abs(counts[5] * 0.125 - 65.4) < 0.25 * 65.4
    # under the probe: skin, then fat or septum, then glandular, then the tumour at 13 mm
    col = vol.label_at(np.array([[12.5, y, 12.5] for y in (24.5, 22.0, 16.5, 13.0)]))
    assert col[0] == 1 and col[1] in (2, 3) and col[2] == 4 and col[3] == 5


def test_committed_breast_volume_matches_the_script():
    import nibabel as nib

    from .conftest import EXAMPLES

    mod = _breast_module()
    img = nib.load(str(EXAMPLES / "breast_volume.nii.gz"))
    # regenerate with: .venv/bin/python examples/make_breast_volume.py
    np.testing.assert_array_equal(np.asarray(img.dataobj), mod["breast_labels"](0.25, 7))
    np.testing.assert_allclose(img.affine, mod["affine"](0.25))


def test_summary_of_a_dicom_scene(dicom_series, tmp_path):
    from phantoms.summary import summary

    text = summary(parse_scene(scus_dicom_scene(dicom_series), source=str(tmp_path / "s.json")))
    # 3 slices of Rows 4 x Columns 5; box Rows b = 6, 3 x 1 mm, Columns a = 10 mm
    assert "SCUS Dicom: 3 slices of 4 x 5" in text and "box [0, 0, 0]..[6, 3, 10] mm" in text


def test_weighting_object_of_type_volume(tmp_path):
    np.save(tmp_path / "l.npy", two_label_array())
    data = volume_scene(tmp_path / "l.npy")
    obj = data["Grid"]["WeightingObject"]["GeomObj"][0]
    data["Grid"]["WeightingObject"] = {**obj, "Spacing": {"x": 0.5, "y": 0.5, "z": 0.5},
                                       "Background": {"Value": 2, "E": 20, "nu": 0.45}}
    ph = parse_quiet(data, "s.json").phantom
    # the one volume alone: label 2 at the ball's centre, label 0 -> this Background
    np.testing.assert_allclose(ph.weight(np.array([[5, 3, 5], [5, 9, 5]])), [30, 2])
    np.testing.assert_allclose(ph.youngs_modulus_kpa(np.array([[5, 9, 5]])), [20])


def test_hdf5_with_several_volumes_needs_dataset(tmp_path):
    import h5py

    with h5py.File(tmp_path / "two.h5", "w") as h5:
        h5["a"] = two_label_array()
        h5["b"] = two_label_array()
    msg = _error(volume_scene(tmp_path / "two.h5"))
    assert "holds 2 3D datasets (a, b)" in msg and "Dataset" in msg
    scene = parse_quiet(volume_scene(tmp_path / "two.h5", Dataset="b",
                                     Spacing={"x": 0.5, "y": 0.5, "z": 0.5}), "s.json")
    assert scene.phantom.objects[0].label_at(np.array([[5, 3, 5]]))[0] == 2  # the ball


def test_nifti_with_scaled_values_is_not_a_label_map(tmp_path):
    import nibabel as nib

    img = nib.Nifti1Image(two_label_array().astype(np.int16), np.eye(4))
    img.header.set_slope_inter(0.5, 0)  # stored 1, 2 read as 0.5, 1.0: non-integer labels
    nib.save(img, str(tmp_path / "scaled.nii"))
    msg = _error(volume_scene(tmp_path / "scaled.nii"))
    assert "scaled.nii is not a label map: it holds non-integer values (e.g. 0.5)" in msg


def test_view_of_a_dicom_scene(dicom_series, tmp_path):
    import matplotlib.image

    from sonofem.io.view import render_scene

    scene = parse_scene(scus_dicom_scene(dicom_series), source=str(tmp_path / "s.json"))
    img = matplotlib.image.imread(render_scene(scene, tmp_path / "d.png", size=(500, 400)))
    grey = np.ptp(img[..., :3], axis=2) < 0.02  # grey levels of the intensity slice ...
    dark = grey & (img[..., 0] < 0.6) & (img[..., 0] > 0.05)
    assert dark.sum() > 200  # ... are drawn (a white canvas has none)
