"""Tests of scatterers/: deformation update, file formats, Table 4.7 counts, bad input."""

from __future__ import annotations

import os
from dataclasses import replace

import numpy as np
import pytest

import scatterers as sc
from phantoms import AcquisitionZone, Grid, SceneError

SEED = 19011998


def thesis_grid(**kw) -> Grid:
    return replace(Grid((25.0, 25.0, 25.0), 1.0, 27, "dart", SEED, True), **kw)


def thesis_zone() -> AcquisitionZone:
    return AcquisitionZone(12.0, 1.0, 15.0, (12.5, 25.0, 12.5), -90.0, (0.0, 0.0, 1.0))


def key(s: sc.Scatterers) -> np.ndarray:
    return s.cell_index * 1000 + s.sample_index


def by_key(s: sc.Scatterers) -> sc.Scatterers:
    return s.select(np.argsort(key(s), kind="stable"))


def whole_block(grid: Grid) -> sc.Scatterers:
    dx, dy, dz = grid.dimension_mm
    return sc.extract(grid, AcquisitionZone(dz, dx, dy, (dx / 2, dy, dz / 2)))


def compression(depth_mm: float, dims=(25.0, 25.0, 25.0)):
    """Smooth analytic field: the top pushed down by ``depth_mm`` (u_y = -depth (y/Y)^2),
    with lateral bulging u_x = 0.2 depth (x/X - 1/2) (y/Y), u_z likewise. Bound per axis:
    (0.1 depth, depth, 0.1 depth) mm (analytic maxima over the block)."""
    X, Y, Z = dims

    def u(p):
        p = np.asarray(p, float)
        t = p[:, 1] / Y
        return np.stack(
            [
                0.2 * depth_mm * (p[:, 0] / X - 0.5) * t,
                -depth_mm * t**2,
                0.2 * depth_mm * (p[:, 2] / Z - 0.5) * t,
            ],
            axis=1,
        )

    return u, np.array([0.1, 1.0, 0.1]) * depth_mm


# --- displacement ------------------------------------------------------------------


def test_rigid_field_moves_every_scatterer_by_the_vector():
    # Analytic: p + v, bit for bit (one float addition per coordinate).
    ref = sc.extract(thesis_grid(), thesis_zone())
    v = np.array([0.25, -1.5, 0.125])
    moved = sc.displace(ref, lambda p: np.broadcast_to(v, p.shape))
    np.testing.assert_array_equal(moved.positions_mm, ref.positions_mm + v)
    np.testing.assert_array_equal(moved.amplitudes, ref.amplitudes)
    np.testing.assert_array_equal(key(moved), key(ref))


def test_zero_field_changes_nothing():
    # u = 0: the deformed frame is the reference extraction, bit for bit, same zone.
    ref = sc.extract(thesis_grid(), thesis_zone())
    frame, zone_def = sc.deformed_frame(thesis_grid(), thesis_zone(), np.zeros_like, 0.0)
    assert zone_def == thesis_zone()
    np.testing.assert_array_equal(by_key(frame).positions_mm, by_key(ref).positions_mm)
    np.testing.assert_array_equal(by_key(frame).amplitudes, by_key(ref).amplitudes)


def test_rigid_field_frame_equals_brute_force():
    # The block translated by v (|v_y| = 2 mm down): the probe follows by |v| (.) d =
    # (0, -2, 0) mm; the frame must be every displaced scatterer inside the moved zone
    # and inside the block, by a scan of the whole block.
    grid = thesis_grid()
    v = np.array([0.3, -2.0, -0.4])

    def weight(p):  # echogenicity varying in space: must be taken at the reference position
        return 1.0 + p[:, 1]

    frame, zone_def = sc.deformed_frame(
        grid, thesis_zone(), lambda p: np.broadcast_to(v, p.shape), np.abs(v), weight
    )
    np.testing.assert_allclose(zone_def.position_mm, (12.5, 23.0, 12.5), atol=1e-12)
    every = whole_block(grid)
    moved = every.positions_mm + v
    keep = zone_def.contains(moved) & np.all((moved >= 0) & (moved <= 25.0), axis=1)
    np.testing.assert_array_equal(np.sort(key(frame)), np.sort(key(every)[keep]))
    np.testing.assert_array_equal(
        by_key(frame).positions_mm, moved[keep][np.argsort(key(every)[keep])]
    )
    weighted = every.amplitudes * weight(every.positions_mm)
    np.testing.assert_array_equal(
        by_key(frame).amplitudes, weighted[keep][np.argsort(key(every)[keep])]
    )


def test_scatterers_leaving_the_block_are_dropped():
    # A zone hanging 3 mm over the z = 0 face and the tissue shifted 1 mm toward it:
    # scatterers pushed to z < 0 are in the moved zone but out of the block: dropped.
    grid = thesis_grid()
    zone = AcquisitionZone(12.0, 1.0, 15.0, (12.5, 25.0, 3.0))
    v = np.array([0.0, -0.5, -1.0])
    frame, zone_def = sc.deformed_frame(
        grid, zone, lambda p: np.broadcast_to(v, p.shape), np.abs(v)
    )
    every = whole_block(grid)
    moved = every.positions_mm + v
    in_zone = zone_def.contains(moved)
    in_block = np.all((moved >= 0) & (moved <= 25.0), axis=1)
    assert (in_zone & ~in_block).sum() > 100  # 1 mm x 1 mm x 15 mm x 27 / mm^3 ~ 405
    np.testing.assert_array_equal(np.sort(key(frame)), np.sort(key(every)[in_zone & in_block]))
    assert frame.positions_mm[:, 2].min() >= 0.0


def test_compression_frame_equals_brute_force_and_gains_scatterers():
    # A non-uniform field: the augmented zone (step 2) must not miss any scatterer
    # that lands in the deformed zone (steps 3-5); checked against the whole block.
    grid = thesis_grid()
    u, umax = compression(4.5)
    frame, zone_def = sc.deformed_frame(grid, thesis_zone(), u, umax)
    # step 4, thesis equation: p_def = p_ref + |u(p_ref)| (.) d, u_y(top) = -4.5 mm.
    np.testing.assert_allclose(zone_def.position_mm, (12.5, 20.5, 12.5), atol=1e-12)
    every = whole_block(grid)
    moved = every.positions_mm + u(every.positions_mm)
    keep = zone_def.contains(moved) & np.all((moved >= 0) & (moved <= 25.0), axis=1)
    np.testing.assert_array_equal(np.sort(key(frame)), np.sort(key(every)[keep]))
    # Compression packs more tissue into the zone (thesis Table 4.7: 4858 -> 5109 at 4.5 mm).
    ref = sc.extract(grid, thesis_zone())
    assert len(frame) > len(ref) * 1.03


@pytest.mark.parametrize("probe_shift", ["thesis", "norm"])
def test_tilted_probe_frame_equals_brute_force(probe_shift):
    # A probe tilted by 20 degrees (about z) and 10 degrees (about x) at 0.5 mm cells:
    # the margins |R|^T umax must still cover every scatterer that lands in the zone.
    grid = thesis_grid(cell_dim_mm=0.5, samples_per_cell=8)
    zone = AcquisitionZone(8.0, 1.5, 10.0, (12.5, 25.0, 12.5), -90.0, (0.0, 0.0, 1.0))
    from scipy.spatial.transform import Rotation

    turn = Rotation.from_euler("zx", [20.0, 10.0], degrees=True) * Rotation.from_matrix(
        zone.rotation
    )
    vec = turn.as_rotvec()
    zone = replace(
        zone,
        angle_deg=float(np.rad2deg(np.linalg.norm(vec))),
        axis=tuple(vec / np.linalg.norm(vec)),
    )
    u, umax = compression(3.0)
    frame, zone_def = sc.deformed_frame(grid, zone, u, umax, probe_shift=probe_shift)
    shift = np.asarray(zone_def.position_mm) - zone.position_mm
    np.testing.assert_allclose(
        shift, sc.probe_offset(u(np.array([zone.position_mm])), zone.depth_direction, probe_shift)
    )
    every = whole_block(grid)
    moved = every.positions_mm + u(every.positions_mm)
    keep = zone_def.contains(moved) & np.all((moved >= 0) & (moved <= 25.0), axis=1)
    assert keep.sum() > 1000
    np.testing.assert_array_equal(np.sort(key(frame)), np.sort(key(every)[keep]))


def test_too_small_bound_is_detected_and_widened():
    # Passing half the true bound: the frame is recomputed with a wider zone, same result.
    grid = thesis_grid()
    u, umax = compression(3.0)
    right, _ = sc.deformed_frame(grid, thesis_zone(), u, umax)
    low, _ = sc.deformed_frame(grid, thesis_zone(), u, umax / 4)
    np.testing.assert_array_equal(np.sort(key(low)), np.sort(key(right)))


def test_probe_offset_rules():
    # Thesis: |u| (.) d element-wise; "norm": ||u|| d. Equal for d along a world axis.
    u = np.array([0.3, -2.5, 0.4])
    d = np.array([0.0, -1.0, 0.0])
    np.testing.assert_allclose(sc.probe_offset(u, d, "thesis"), [0.0, -2.5, 0.0])
    np.testing.assert_allclose(sc.probe_offset(u, d, "norm"), [0.0, -np.linalg.norm(u), 0.0])
    tilt = np.array([0.6, -0.8, 0.0])
    np.testing.assert_allclose(sc.probe_offset(u, tilt, "thesis"), [0.18, -2.0, 0.0])


def test_augmented_zone_margin_in_local_axes():
    # |R|^T umax: for the thesis zone (depth = -y, elevation = +x, lateral = +z) the
    # margins are (lateral, elevation, depth) = (umax_z, umax_x, umax_y).
    aug = sc.augmented_zone(thesis_zone(), (0.1, 2.0, 0.3))
    assert aug.width_mm == pytest.approx(12.6) and aug.height_mm == pytest.approx(1.2)
    assert aug.depth_mm == pytest.approx(19.0)
    np.testing.assert_allclose(aug.position_mm, (12.5, 27.0, 12.5), atol=1e-12)


def test_nan_displacement():
    ref = sc.extract(thesis_grid(), thesis_zone())

    def holes(p):
        out = np.zeros_like(p)
        out[p[:, 1] < 12.0] = np.nan  # e.g. the mesh does not reach below y = 12
        return out

    with pytest.raises(ValueError, match="NaN or inf at .* points"):
        sc.displace(ref, holes)
    dropped = sc.displace(ref, holes, nan_policy="drop")
    assert len(dropped) == int((ref.positions_mm[:, 1] >= 12.0).sum())
    frame, _ = sc.deformed_frame(thesis_grid(), thesis_zone(), holes, 0.0)
    assert len(frame) == len(dropped)
    with pytest.raises(ValueError, match="nan_policy='drop'"):
        sc.deformed_frame(thesis_grid(), thesis_zone(), holes, 0.0, nan_policy="raise")
    with pytest.raises(ValueError, match="probe position"):
        sc.deformed_frame(thesis_grid(), thesis_zone(), lambda p: np.full_like(p, np.nan), 0.0)


@pytest.mark.parametrize(
    "bad",
    [lambda p: np.zeros(len(p)), lambda p: np.zeros((len(p), 2)), lambda p: np.zeros((3,))],
)
def test_displacement_with_wrong_shape(bad):
    ref = sc.extract(thesis_grid(), thesis_zone())
    with pytest.raises(ValueError, match=r"displacement_at must map \(N, 3\)"):
        sc.displace(ref, bad)
    with pytest.raises(ValueError, match=r"displacement_at must map \(N, 3\)"):
        sc.deformed_frame(thesis_grid(), thesis_zone(), bad, 1.0)


def test_bad_bound_and_weight():
    with pytest.raises(ValueError, match="max_abs_displacement_mm"):
        sc.deformed_frame(thesis_grid(), thesis_zone(), np.zeros_like, -1.0)
    with pytest.raises(ValueError, match="max_abs_displacement_mm"):
        sc.deformed_frame(thesis_grid(), thesis_zone(), np.zeros_like, (1.0, 2.0))
    with pytest.raises(ValueError, match=r"weight must map"):
        sc.extract(thesis_grid(), thesis_zone(), weight=lambda p: np.ones((len(p), 1)))
    with pytest.raises(ValueError, match="weight returned a non-finite"):
        sc.extract(thesis_grid(), thesis_zone(), weight=lambda p: np.full(len(p), np.nan))


# --- grid settings ------------------------------------------------------------------


def test_cell_dim_not_dividing_dimension_is_refused():
    with pytest.raises(
        SceneError, match=r"Grid.CellDim.*does not divide Dimension.x.*never rounded"
    ):
        sc.extract(thesis_grid(cell_dim_mm=0.3), thesis_zone())
    # dividing within 1e-9: accepted (0.1 mm cells on 25 mm: 250 cells)
    assert sc.cells_per_axis(thesis_grid(cell_dim_mm=0.1)) == (250, 250, 250)


@pytest.mark.parametrize("samples", [0, -3, 2.5])
def test_samples_per_cell_below_one_is_refused(samples):
    with pytest.raises(SceneError, match="Grid.SamplesPerCell"):
        sc.extract(thesis_grid(samples_per_cell=samples), thesis_zone())


def test_unknown_sampler_and_bad_sizes():
    with pytest.raises(SceneError, match="Grid.Sampler.*dart"):
        sc.tile("DT", 27, SEED)
    with pytest.raises(SceneError, match="Grid.CellDim"):
        sc.cells_per_axis(thesis_grid(cell_dim_mm=0.0))
    with pytest.raises(SceneError, match=r"Grid.Dimension.y"):
        sc.cells_per_axis(thesis_grid(dimension_mm=(25.0, -1.0, 25.0)))


def test_zone_with_no_volume_is_refused():
    with pytest.raises(SceneError, match="AcquisitionZone.Dimension.Height"):
        sc.extract(thesis_grid(), replace(thesis_zone(), height_mm=0.0))


def test_float_samples_per_cell_is_accepted():
    # 27.0 from a JSON number: same scatterers as 27.
    a = sc.extract(thesis_grid(samples_per_cell=27.0), thesis_zone())
    b = sc.extract(thesis_grid(), thesis_zone())
    np.testing.assert_array_equal(a.amplitudes, b.amplitudes)


def test_zone_wholly_outside_is_refused():
    far = thesis_zone().moved((0.0, 40.0, 0.0))  # 40 mm above the block
    with pytest.raises(SceneError, match="AcquisitionZone.Position.*wholly outside"):
        sc.extract(thesis_grid(), far)
    # beside the block (40 mm along +z): refused as well
    with pytest.raises(SceneError, match="wholly outside"):
        sc.extract(thesis_grid(), thesis_zone().moved((0.0, 0.0, 40.0)))


# --- files -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def frame():
    grid = thesis_grid()
    return grid, thesis_zone(), sc.extract(grid, thesis_zone(), weight=lambda p: 1 + p[:, 0])


def g6(values) -> str:
    # C++'s default stream format is printf("%g") (6 significant digits): reference/scus.md.
    return " ".join(f"{v:g}" for v in values)


def test_raw_file_is_scus_raw(tmp_path, frame):
    # reference/scus.md: RAW rows are "-lateral elevation depth amplitude", %g, no header.
    grid, zone, s = frame
    path = sc.write(tmp_path / "s.txt", s, zone, "RAW")
    lines = path.read_text().splitlines()
    lat, elev, depth = s.in_probe_frame(zone)[0]
    assert lines[0] == g6([-lat, elev, depth, s.amplitudes[0]]) and len(lines) == len(s)
    back = sc.read(path, zone=zone)
    # 6 significant digits of values below 25 mm: half a unit in the 6th digit <= 5e-5 mm
    np.testing.assert_allclose(back.positions_mm, s.positions_mm, rtol=0, atol=5e-5)
    np.testing.assert_allclose(back.amplitudes, s.amplitudes, rtol=5e-6, atol=5e-6)
    assert np.all(back.cell_index == -1)
    exact = sc.read(sc.write(tmp_path / "f.txt", s, zone, "RAW", precision="full"), zone=zone)
    np.testing.assert_allclose(exact.positions_mm, s.positions_mm, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(exact.amplitudes, s.amplitudes)


# Probe-element boxes of SCUS's header for W = 20, H = 2, n = 10 (reference/scus.md,
# computed by hand): kerf = 1, dec = 0.25, a = -9.75, b = 11, so s_i = -9.8796875 +
# 2.075 i and e_i = -8.5828125 + 2.075 i. Zone at (10, 20, 15), Angle -90 about z:
# world = (10 + elevation, 20 - depth, 15 + lateral).
POSE = AcquisitionZone(20.0, 2.0, 10.0, (10.0, 20.0, 15.0), -90.0, (0.0, 0.0, 1.0))
BOX0 = [  # box 0: s = 5.1203125, e = 6.4171875 (world z)
    "9 20.75 5.12031", "9 20.9 5.12031", "11 20.9 5.12031", "11 20.75 5.12031",
    "9 20.75 6.41719", "9 20.9 6.41719", "11 20.9 6.41719", "11 20.75 6.41719",
]
BOX9_LAST = "11 20.75 25.0922"  # e_9 = 10.0921875 -> z = 25.0921875


@pytest.mark.parametrize("mode", ["SPACE", "PROJECTED"])
def test_space_and_projected_headers_are_scus_headers(tmp_path, mode):
    s = sc.extract(thesis_grid(), thesis_zone())
    path = sc.write(tmp_path / "s.txt", s, POSE, mode, grid_dimension_mm=(25, 25, 25))
    lines = path.read_text().splitlines()
    assert lines[:3] == [mode[0].lower(), "25 25 25", "10"]
    assert lines[3:11] == BOX0 and lines[82] == BOX9_LAST
    assert len(lines) == 83 + len(s)
    # the analytic corners, to single precision: SCUS computes them in float (and so
    # does sonofem, scatterers/scusfloat.py), 5.1203125 coming out as 5.1203129
    np.testing.assert_allclose(
        sc.element_box_corners(POSE)[[0, 7, 79]],
        [[9, 20.75, 5.1203125], [11, 20.75, 6.4171875], [11, 20.75, 25.0921875]],
        rtol=0, atol=2e-6,
    )
    row = s.positions_mm[0] if mode == "SPACE" else s.in_probe_frame(POSE)[0][::-1]
    assert lines[83] == g6([*row, s.amplitudes[0]])  # PROJECTED: depth elevation lateral
    header = sc.read_header(path)
    assert (header.mode, header.layout, header.rows_start) == (mode, "scus", 83)
    np.testing.assert_array_equal(header.dimension_mm, [25, 25, 25])
    back = sc.read(path, zone=POSE)
    np.testing.assert_allclose(back.positions_mm, s.positions_mm, rtol=0, atol=5e-5)


def test_space_full_precision_round_trips_exactly(tmp_path, frame):
    grid, zone, s = frame
    path = sc.write(
        tmp_path / "s.txt", s, zone, "SPACE", grid_dimension_mm=grid.dimension_mm, precision="full"
    )
    back = sc.read(path)
    np.testing.assert_array_equal(back.positions_mm, s.positions_mm)
    np.testing.assert_array_equal(back.amplitudes, s.amplitudes)
    with pytest.raises(ValueError, match="precision must be one of scus, full"):
        sc.write(tmp_path / "x.txt", s, zone, "RAW", precision="high")


def scus_header(letter: str) -> str:
    # SCUS's layout (reference/scus.md): letter, dims, number of boxes, 8 n corner lines.
    return "\n".join([letter, "100 100 100", "10", *(["1 2 3"] * 80)]) + "\n"


def test_reads_files_laid_out_as_scus_writes_them(tmp_path):
    # One scatterer at world (10.5, 18, 12) in POSE: lateral -3, elevation 0.5, depth 2
    # (world = (10 + elevation, 20 - depth, 15 + lateral)), amplitude 1.5.
    want = [[10.5, 18.0, 12.0]]
    files = {
        "space.txt": scus_header("s") + "10.5 18 12 1.5\n",
        "proj.txt": scus_header("p") + "2 0.5 -3 1.5\n",  # depth elevation lateral
        "raw.txt": "3 0.5 2 1.5\n",  # -lateral elevation depth
    }
    for name, text in files.items():
        (tmp_path / name).write_text(text)
        back = sc.read(tmp_path / name, zone=POSE)
        np.testing.assert_allclose(back.positions_mm, want, rtol=0, atol=1e-12, err_msg=name)
        assert back.amplitudes.tolist() == [1.5]
    dims, corners = sc.read_space_header(tmp_path / "space.txt")
    assert dims.tolist() == [100, 100, 100] and corners.shape == (80, 3)
    # sonofem's RAW before issue 15 wrote +lateral: the same row means lateral +3.
    legacy = sc.read(tmp_path / "raw.txt", zone=POSE, legacy_raw=True)
    np.testing.assert_allclose(legacy.positions_mm, [[10.5, 18.0, 18.0]], rtol=0, atol=1e-12)


def test_reads_sonofem_files_from_before_issue_15(tmp_path):
    # Old layout: SPACE = s, dims, 8 zone corners, rows; PROJECTED = p, rows (17 digits).
    corners = "\n".join(["0 0 0"] * 8)
    (tmp_path / "s.txt").write_text(f"s\n25 25 25\n{corners}\n10.5 18 12 1.5\n")
    (tmp_path / "p.txt").write_text("p\n2 0.5 -3 1.5\n")
    for name in ("s.txt", "p.txt"):
        assert sc.read_header(tmp_path / name).layout == "sonofem-0"
        back = sc.read(tmp_path / name, zone=POSE)
        np.testing.assert_allclose(back.positions_mm, [[10.5, 18.0, 12.0]], rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("hello\n1 2 3 4\n", "line 1 is 'hello'"),
        ("s\n100 100\n10\n", "after 's' expected SCUS's header"),
        ("s\n100 100 100\nten\n", "line 3 should be the number of probe-element boxes"),
        ("s\n100 100 100\n2\n1 2 3\n1 2\n", "line 5 should hold a box corner"),
        (scus_header("s") + "1 2 3\n", "expected 4 numbers per line"),
        ("1 2 3 4\n1 2 3\n", "expected 4 numbers per line"),
    ],
)
def test_unrecognised_text_files_are_refused_clearly(tmp_path, text, message):
    (tmp_path / "bad.txt").write_text(text)
    with pytest.raises(ValueError, match=message):
        sc.read(tmp_path / "bad.txt", zone=POSE)


@pytest.mark.parametrize("name", ["s.npz", "s.h5"])
def test_binary_files_keep_everything(tmp_path, frame, name):
    grid, zone, s = frame
    mode = "NPZ" if name.endswith("npz") else "HDF5"
    path = sc.write(tmp_path / name, s, zone, mode)
    back = sc.read(path)
    for field in ("positions_mm", "amplitudes", "cell_index", "sample_index"):
        np.testing.assert_array_equal(getattr(back, field), getattr(s, field))
    assert sc.read_zone(path) == zone
    # a pose given as a Rotation list (a turn about y, then a rock about x) comes back equal
    turned = replace(zone, then=((30.0, (0.0, 1.0, 0.0)), (10.0, (1.0, 0.0, 0.0))))
    path = sc.write(tmp_path / f"turned_{name}", s, turned, mode)
    assert sc.read_zone(path) == turned
    np.testing.assert_allclose(sc.read_zone(path).rotation, turned.rotation, atol=0)


def test_writes_are_atomic(tmp_path, frame, monkeypatch):
    grid, zone, s = frame
    target = tmp_path / "s.txt"
    target.write_text("old\n")
    with pytest.raises(ValueError, match="grid_dimension_mm"):
        sc.write(target, s, zone, "SPACE")  # refused before anything is written
    assert target.read_text() == "old\n"

    import scatterers.io as sio

    calls = []

    def boom(*args):  # the second block of rows fails, after the first was written
        calls.append(1)
        if len(calls) == 2:
            raise RuntimeError("disk full")
        return sio_rows(*args)

    sio_rows = sio._rows
    monkeypatch.setattr(sio, "BLOCK_ROWS", 1000)
    monkeypatch.setattr(sio, "_rows", boom)
    with pytest.raises(RuntimeError, match="disk full"):
        sc.write(target, s, zone, "RAW")
    assert target.read_text() == "old\n"
    assert os.listdir(tmp_path) == ["s.txt"]  # no temporary left behind
    with pytest.raises(ValueError, match="OutFile.Mode"):
        sc.write(target, s, zone, "VTK")


def test_empty_frame_round_trip(tmp_path):
    zone = thesis_zone()
    for mode in ("RAW", "SPACE", "PROJECTED", "NPZ"):
        path = sc.write(
            tmp_path / f"e.{mode.lower()}",
            sc.Scatterers.empty(),
            zone,
            mode,
            grid_dimension_mm=(25, 25, 25),
        )
        assert len(sc.read(path, mode=mode, zone=zone)) == 0


# --- Table 4.7 ---------------------------------------------------------------------


def test_cell_counts_of_the_thesis_zone(frame):
    grid, zone, s = frame
    probe = s.in_probe_frame(zone)
    full = sc.cell_counts(probe, zone, bins="full")
    # 11 full columns x 15 rows hold exactly 27 (model), 2 x 15 half cells at the border.
    assert int((full.counts == 27).sum()) == 11 * 15
    assert (full.mean, full.std) == (27.0, 0.0)
    everything = sc.cell_counts(probe, zone)
    assert everything.total == len(s) and everything.counts.sum() == len(s)
    # zone-aligned bins: 12 x 15 whole bins, each overlapping two half cells.
    aligned = sc.cell_counts(probe, zone, align="zone")
    assert aligned.counts.shape == (12, 15) and aligned.total == len(s)
    assert aligned.mean == pytest.approx(len(s) / 180)
    with pytest.raises(ValueError, match="bins must be"):
        sc.cell_counts(probe, zone, bins="border")


def test_cell_counts_after_compression_are_no_longer_uniform():
    # Thesis Table 4.7, 4.5 mm: full cells 28.54 +- 3.33 (homogeneous FEM). Our analytic
    # field is not the FEM one, so only the qualitative effect is checked: more than 27 on
    # average (compression) and a spread of at least one scatterer.
    grid = thesis_grid()
    u, umax = compression(4.5)
    s, zone_def = sc.deformed_frame(grid, thesis_zone(), u, umax)
    counts = sc.cell_counts(s.in_probe_frame(zone_def), zone_def, bins="full")
    assert counts.mean > 27.5 and counts.std > 1.0


def test_cli_writes_scus_space_and_reads_back(tmp_path):
    # `sonofem scatterers` on the SCUS sphere example: SCUS's header (s, dims, 10, 80
    # corners), %g rows; read back within the printed precision (5e-5 mm below 25 mm).
    from phantoms import load_scene
    from sonofem.cli import main

    example = os.path.join(os.path.dirname(__file__), "..", "examples", "scus_sphere.json")
    out = tmp_path / "s.txt"
    assert main(["scatterers", example, "-o", str(out), "--mode", "SPACE"]) == 0
    lines = out.read_text().splitlines()
    assert lines[:3] == ["s", "25 25 25", "10"]
    scene = load_scene(example)
    want = sc.extract(scene.grid, scene.zone, weight=scene.phantom.weight)
    back = sc.read(out)
    assert len(back) == len(want) == len(lines) - 83
    np.testing.assert_allclose(back.positions_mm, want.positions_mm, rtol=0, atol=5e-5)
    assert main(["scatterers", example, "-o", str(out), "--mode", "SPACE"]) == 2  # exists
    # issue 12: --overwrite replaces it, like run/sweep (--force is the deprecated alias)
    assert main(["scatterers", example, "-o", str(out), "--mode", "RAW", "--overwrite"]) == 0
    assert len(out.read_text().splitlines()) == len(want)  # RAW: no header


@pytest.mark.parametrize("mode", ["RAW", "PROJECTED", "SPACE"])
def test_scus_text_files_round_trip_unchanged(tmp_path, frame, mode):
    # A file in SCUS's layout, read and written again, is the same text byte for byte:
    # %g of a parsed 6-digit number gives the same digits back (6 < 15 significant
    # digits of a double), and the header is recomputed from the same zone and grid.
    grid, zone, s = frame
    first = sc.write(tmp_path / "a.txt", s, zone, mode, grid_dimension_mm=grid.dimension_mm)
    back = sc.read(first, zone=zone)
    again = sc.write(tmp_path / "b.txt", back, zone, mode, grid_dimension_mm=grid.dimension_mm)
    assert again.read_bytes() == first.read_bytes()


def test_cli_scatterers_imports_only_what_it_needs(tmp_path):
    # `sonofem scatterers` end to end must stay under SCUS's 0.30 s (docs/bench-
    # scatterers.md): no dolfinx, matplotlib, scipy.stats (~0.3 s), scipy.ndimage
    # (~0.15 s) or numba (~0.3 s, NumPy backend below 5M scatterers) on its path.
    import subprocess
    import sys

    example = os.path.join(os.path.dirname(__file__), "..", "examples", "scus_sphere.json")
    code = (
        "import sys; from sonofem.cli import main; "
        f"assert main(['scatterers', {example!r}, '-o', {str(tmp_path / 's.txt')!r}]) == 0; "
        "heavy = ('dolfinx', 'matplotlib', 'scipy.stats', 'scipy.ndimage', 'numba'); "
        "print([m for m in heavy if m in sys.modules])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]"
