# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.7
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Homogeneous vs non-homogeneous tissue (thesis section 4.1)
#
# The scenes of thesis Table 4.1: a 25 mm cube of tissue (Value 1, E 50 kPa) with
# a 4 mm echogenic cube (Value 10) at its centre, of the same stiffness
# (`examples/thesis_homogeneous.json`) or 10 times stiffer
# (`examples/thesis_inclusion.json`). The probe is pushed 0, 2.5 and 4.5 mm.
#
# This notebook reproduces Figure 4.3 (B-mode with and without deformation),
# Figures 4.4 and 4.5 (displacement magnitude and deformed configurations in 3D),
# Figure 4.6 (probe-to-inclusion distance and inclusion length), the forces of
# Figure 4.4 and the scatterer counts of Table 4.7 / Figure 4.8, and asserts the
# key numbers. Run it with `python notebooks/01_homogeneous_vs_inclusion.py`;
# figures go to `$SONOFEM_NOTEBOOK_OUT` (default `notebooks/_out`).

# %%
import dataclasses
import os
import time
import warnings

os.environ.setdefault("PYVISTA_OFF_SCREEN", "true")
os.environ.setdefault("MPLBACKEND", "Agg")

from sonofem import notebook  # noqa: E402  (first: Jupyter compatibility, off-screen 3D)

# isort: split
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pyvista as pv  # noqa: E402

import fem  # noqa: E402
import phantoms  # noqa: E402
import scatterers  # noqa: E402
from sonofem import analysis, pipeline  # noqa: E402
from sonofem.io.frame import write_frame_grid  # noqa: E402

pv.OFF_SCREEN = True
ROOT = notebook.REPO_ROOT
OUT = notebook.output_dir()
START = time.perf_counter()

DEPTHS_MM = [0.0, 2.5, 4.5]
scenes = {
    "homogeneous": phantoms.load_scene(ROOT / "examples" / "thesis_homogeneous.json"),
    "inclusion": phantoms.load_scene(ROOT / "examples" / "thesis_inclusion.json"),
}
# the thesis's figures are linear elasticity: FEM.Model "linear" here (the default "auto"
# solves these depths neo-Hookean: notebook 06 compares the two models)
scenes = {name: dataclasses.replace(s, fem=dataclasses.replace(s.fem, model="linear"))
          for name, s in scenes.items()}

# %% [markdown]
# ## Frames (Figure 4.3)
#
# Row 1, the thesis's "previous work": the zone pushed into *undeformed* tissue
# (`deform=False`, no solve). Rows 2-3: one FEM solve per scene at the deepest
# depth, scaled to the others (linear elasticity).
#
# At 4.5 mm the linear model reports crushed elements (`min det(I + grad u) < 0`):
# a 12 x 1 mm footprint pushed 4.5 mm strains the tissue right under it by tens
# of percent, far beyond small strains. We record that warning instead of hiding
# it, and measure below which scatterers of the zone are affected.

# %%
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always", fem.LinearRangeWarning)
    reference = pipeline.sweep(scenes["homogeneous"], DEPTHS_MM, deform=False)
    deformed = {name: pipeline.sweep(scene, DEPTHS_MM) for name, scene in scenes.items()}
for message in sorted({str(w.message).split(":")[0] for w in caught
                       if issubclass(w.category, fem.LinearRangeWarning)}):
    print("LinearRangeWarning:", message)
# pipeline.sweep's depth-0 frame falls back to the scene's Indentation (2.5 mm):
# make the probe-on-the-surface frame explicitly.
for name, scene in scenes.items():
    if deformed[name][0].depth_mm != 0.0:
        deformed[name][0] = pipeline.simulate(scene, deform=False, depth_mm=0.0)
assert [fr.depth_mm for frames in (reference, *deformed.values()) for fr in frames] == DEPTHS_MM * 3
rows = {"no deformation": reference, **{f"deformed, {k}": v for k, v in deformed.items()}}
print(f"frames done in {time.perf_counter() - START:.1f} s")

# %% [markdown]
# Where the linear model is out of range: the local volume ratio
# `det(I + grad u)` at the reference position of every scatterer of the zone
# (`analysis.volume_ratio`, central differences; NaN for the few within 0.02 mm
# of the top face).

# %%
for name, frames in deformed.items():
    for fr in frames[1:]:
        born_at = analysis.reference_positions_mm(fr.scene.grid, fr.scatterers)
        ratio = analysis.volume_ratio(fr.deformation, born_at)
        crushed = ratio <= 0.2
        depth_of_crushed = fr.probe_positions_mm[crushed, 2]
        print(f"{name:12s} {fr.depth_mm} mm: median det {np.nanmedian(ratio):.3f}, "
              f"{crushed.sum()} of {len(ratio)} scatterers at det <= 0.2"
              + (f", all within {depth_of_crushed.max():.2f} mm of the probe face"
                 if crushed.any() else ""))
        # Measured: none at 2.5 mm; at 4.5 mm 0.7-0.8 % of the scatterers, all in
        # the first 0.35 mm under the probe face (tolerance: < 2 %, < 0.5 mm).
        assert crushed.mean() < (1e-9 if fr.depth_mm < 3 else 0.02), crushed.sum()
        assert not crushed.any() or depth_of_crushed.max() < 0.5, depth_of_crushed.max()
        assert abs(np.nanmedian(ratio) - 1) < 0.05  # nearly incompressible (nu 0.49)

# %%
write_frame_grid(rows, OUT / "fig4_3_bmode.png")

# %% [markdown]
# ## Forces (Figure 4.4 caption)
#
# The thesis needs 0.55 / 0.99 N (homogeneous) and 0.57 / 1.05 N (inclusion) at
# 2.5 / 4.5 mm. Ours are about 1.65 times larger. Why they differ:
#
# * **Units of E.** Table 4.1 says E = 0.05 kPa; with that modulus 2.5 mm would
#   need about 1 mN, not 0.55 N, so the thesis's forces only make sense for
#   E = 50 kPa (and 0.5 kPa -> 500 kPa for the inclusion), which is what our
#   scenes use. A misprint of the unit (MPa for kPa) would also explain it.
# * **Contact patch.** The force is carried by the nodes under the probe; how the
#   12 x 1 mm footprint is meshed (which nodes count as in contact, how the edge
#   singularity is resolved) changes the force by tens of percent. Our mesh is
#   graded to the footprint with the probe edges on mesh lines, and the probe
#   is frictionless (prescribed normal displacement).
# * **Element.** We use P2 tetrahedra, free of volumetric locking at nu = 0.49;
#   linear P1 tetrahedra lock and over-predict the force (by 45-60 % on our
#   meshes, notebook 03 and `docs/bench-fem.md`), so a P1 model is *stiffer*: the
#   wrong way to explain a lower thesis force. The thesis's contact patch or
#   boundary conditions must be softer than ours.
#
# A rough analytic check: a rigid flat circular punch of the footprint's area
# (radius a = sqrt(12/pi) = 1.95 mm) on a half-space needs
# F = 2 a E/(1 - nu^2) d = 0.64 N at d = 2.5 mm. The elongated footprint and the
# clamped bottom 25 mm down both stiffen it, so our 0.9 N is plausible and 0.55 N
# is on the soft side.

# %%
force = {name: np.array([fr.force_n or 0.0 for fr in frames]) for name, frames in deformed.items()}
THESIS_FORCE_N = {"homogeneous": (0.55, 0.99), "inclusion": (0.57, 1.05)}  # Figure 4.4 caption
print(f"{'scene':12s} {'depth mm':>8s} {'ours N':>8s} {'thesis N':>9s} {'ratio':>6s}")
for name in deformed:
    for d, ours, theirs in zip(DEPTHS_MM[1:], force[name][1:], THESIS_FORCE_N[name], strict=True):
        print(f"{name:12s} {d:8.1f} {ours:8.3f} {theirs:9.2f} {ours / theirs:6.2f}")
half_space_n = 2 * np.sqrt(12 / np.pi) * 50e-3 / (1 - 0.49**2) * 2.5

# Linear model: the 4.5/2.5 force ratio is 4.5/2.5 = 1.8 (the thesis's own
# numbers give 0.99/0.55 = 1.80 and 1.05/0.57 = 1.84).
for name in deformed:
    assert abs(force[name][2] / force[name][1] - 1.8) < 1e-9, force[name]
# The sweep scales one solve at 4.5 mm; an independent solve at 2.5 mm must give
# the same force and field (linearity of the model, not of the bookkeeping).
direct = fem.solve(scenes["homogeneous"], depths=2.5)
assert abs(direct.reaction_force_n / force["homogeneous"][1] - 1) < 1e-6, direct.reaction_force_n
probe_points = deformed["homogeneous"][1].zone.corners_mm()
scaled_u = deformed["homogeneous"][2].deformation.scaled(2.5 / 4.5).displacement_at(probe_points)
assert np.allclose(direct.displacement_at(probe_points), scaled_u, atol=1e-9)
# A stiffer inclusion needs more force for the same depth (thesis: +3.6 % at 2.5 mm,
# +6.1 % at 4.5 mm; ours +1 to +2 %, a 4 mm cube carries little of the load).
assert np.all(force["inclusion"][1:] > force["homogeneous"][1:] * 1.005), force
assert np.all(force["inclusion"][1:] < force["homogeneous"][1:] * 1.10), force
# Converged P2 reference (tests/data/fem_reference_thesis.npz, made by
# benchmarks/bench_fem_reference.py): 0.886 N (homogeneous) and 0.899 N
# (inclusion) at 2.5 mm; the default preset is within 6 % of it.
assert abs(force["homogeneous"][1] / 0.886 - 1) < 0.06, force
assert abs(force["inclusion"][1] / 0.899 - 1) < 0.06, force
# Half-space flat-punch estimate above: ours lies between 1x and 2x of it.
assert half_space_n < force["homogeneous"][1] < 2 * half_space_n, (half_space_n, force)

# %%
fig, ax = plt.subplots(figsize=(4.5, 3.2))
dd = np.linspace(0, 4.5, 10)
for (name, f), colour in zip(force.items(), ("C0", "C3"), strict=True):
    ax.plot(dd, f[2] / 4.5 * dd, "-", color=colour, label=f"{name} (ours)")
    ax.plot(DEPTHS_MM[1:], THESIS_FORCE_N[name], "s--", color=colour, mfc="none",
            label=f"{name} (thesis)")
ax.set_xlabel("probe displacement (mm)")
ax.set_ylabel("reaction force (N)")
ax.legend(fontsize=7)
ax.grid(alpha=0.3)
fig.tight_layout()
fig.savefig(OUT / "force_depth.png", dpi=100)
plt.close(fig)

# %% [markdown]
# ## Displacement magnitude in 3D (Figure 4.4)
#
# The displacement is evaluated on a 0.5 mm `pyvista.ImageData` lattice of the
# block and the block is cut along the image plane x = 12.5 mm, so the section
# through the inclusion shows. Red: large |u| (under the probe), blue: small.

# %%
LATTICE_MM = 0.5
n = int(round(25 / LATTICE_MM)) + 1
block = pv.ImageData(dimensions=(n, n, n), spacing=(LATTICE_MM,) * 3, origin=(0, 0, 0))
centre = np.array([12.5, 12.5, 12.5])


def displaced_block(deformation):
    """The lattice with point data ``u`` (mm) and ``|u|`` (mm)."""
    grid = block.copy()
    u = deformation.displacement_at(grid.points)
    assert np.isfinite(u).all(), "the lattice must lie inside the block"
    grid["u"] = u
    grid["|u| (mm)"] = np.linalg.norm(u, axis=1)
    return grid


CAMERA = [(70.0, 30.0, 36.0), (8.0, 11.0, 12.5), (0.0, 1.0, 0.0)]
plotter = pv.Plotter(shape=(2, 2), off_screen=True, window_size=(1100, 1000))
for r, name in enumerate(deformed):
    for c, fr in enumerate(deformed[name][1:]):
        plotter.subplot(r, c)
        grid = displaced_block(fr.deformation)
        half = grid.clip(normal="x", origin=centre)  # keeps x <= 12.5 mm: the image plane
        plotter.add_mesh(half, scalars="|u| (mm)", cmap="jet", clim=(0, fr.depth_mm),
                         scalar_bar_args={"title": "|u| (mm)" + " " * (2 * r + c), "n_labels": 4,
                                          "position_x": 0.2, "position_y": 0.02,
                                          "width": 0.6})
        inc = pv.Cube(center=centre, x_length=4, y_length=4, z_length=4)
        plotter.add_mesh(inc.extract_feature_edges(), color="white", line_width=2)
        plotter.add_text(f"{name}, {fr.depth_mm} mm, {fr.force_n:.2f} N", font_size=10)
        plotter.camera_position = CAMERA
plotter.screenshot(OUT / "fig4_4_displacement_magnitude.png")
plotter.close()

# %% [markdown]
# The inclusion in the stiff scene moves as a block: its top face moves much less
# than in the homogeneous scene (where the tissue above it and the cube itself
# compress) and its centre moves slightly less.

# %%
top, mid, bottom = ([12.5, y, 12.5] for y in (14.5, 12.5, 10.5))
u_y = {name: -frames[2].deformation.displacement_at([top, mid, bottom])[:, 1]
       for name, frames in deformed.items()}
for name, u in u_y.items():
    print(f"{name:12s} downward displacement at 4.5 mm: top {u[0]:.3f}, centre {u[1]:.3f}, "
          f"bottom {u[2]:.3f} mm; cube shortened by {u[0] - u[2]:.3f} mm")
# Thesis section 4.1.2: "points belonging to the small cube experience a lower
# displacement due to its increased rigidity"; ours at 4.5 mm: centre 0.754 vs
# 0.775 mm, top 0.81 vs 1.03 mm (tolerance: a 1 % margin).
assert u_y["inclusion"][1] < 0.99 * u_y["homogeneous"][1], u_y
assert u_y["inclusion"][0] < 0.9 * u_y["homogeneous"][0], u_y
# %%
y = np.linspace(25, 0, 251)
line = np.column_stack([np.full_like(y, 12.5), y, np.full_like(y, 12.5)])
fig, ax = plt.subplots(figsize=(4.5, 3.4))
for (name, frames), colour in zip(deformed.items(), ("C0", "C3"), strict=True):
    ax.plot(-frames[2].deformation.displacement_at(line)[:, 1], 25 - y, color=colour, label=name)
ax.axhspan(10.5, 14.5, color="grey", alpha=0.2, label="inclusion (reference)")
ax.invert_yaxis()
ax.set_xlabel("downward displacement -u_y (mm), probe at 4.5 mm")
ax.set_ylabel("depth below the undeformed surface (mm)")
ax.legend(fontsize=7)
ax.grid(alpha=0.3)
fig.tight_layout()
fig.savefig(OUT / "displacement_profile.png", dpi=100)
plt.close(fig)

# %%
# A 10x stiffer cube shortens about 5x less (ours: 0.08 vs 0.47 mm).
assert (u_y["inclusion"][0] - u_y["inclusion"][2]) < 0.3 * (u_y["homogeneous"][0]
                                                           - u_y["homogeneous"][2]), u_y

# %% [markdown]
# ## Deformed configurations (Figure 4.5)
#
# The block (cut at x = 12.5 mm) and the inclusion, warped by the displacement at
# 4.5 mm. In the homogeneous sample the top face of the cube bends under the
# probe; the stiff cube is displaced but keeps its shape.

# %%
inclusion_lattice = pv.ImageData(dimensions=(17, 17, 17), spacing=(0.25,) * 3,
                                 origin=(10.5, 10.5, 10.5))
plotter = pv.Plotter(shape=(1, 3), off_screen=True, window_size=(1500, 560))
panels = [("reference", None)] + [(f"deformed, {k}", v[2].deformation) for k, v in deformed.items()]
for c, (label, deformation) in enumerate(panels):
    plotter.subplot(0, c)
    outer = block.extract_surface(algorithm="dataset_surface")
    cube = inclusion_lattice.extract_surface(algorithm="dataset_surface")
    if deformation is not None:
        outer["u"] = deformation.displacement_at(outer.points)
        cube["u"] = deformation.displacement_at(cube.points)
        outer = outer.warp_by_vector("u")
        cube = cube.warp_by_vector("u")
    outer = outer.clip(normal="x", origin=centre)
    plotter.add_mesh(outer, color="wheat", opacity=0.35, show_edges=True, edge_color="grey")
    plotter.add_mesh(cube, color="firebrick", show_edges=True)
    if deformation is not None:  # where the cube was
        reference_cube = pv.Cube(center=centre, x_length=4, y_length=4, z_length=4)
        plotter.add_mesh(reference_cube.extract_feature_edges(), color="black", line_width=2)
    plotter.add_text(label + ("" if deformation is None else " (4.5 mm)"), font_size=10)
for c in range(3):
    plotter.subplot(0, c)
    plotter.camera_position = CAMERA
plotter.screenshot(OUT / "fig4_5_deformed_configurations.png")
plotter.close()

# %% [markdown]
# ## Probe-to-inclusion distance and inclusion length (Figure 4.6)
#
# Measured on the images: the depth profile of the central columns
# (`analysis.bright_extent_mm`, the rows more than 10 dB above the median), and
# cross-checked against the truth: the depth range of the scatterers *born in*
# the inclusion (their reference positions, rebuilt from their identities by
# `analysis.reference_positions_mm`, tested with the phantom's `component`).

# %%
at_45 = {label: frames[2] for label, frames in rows.items()}
measured = {}
for label, fr in at_45.items():
    top_img, bottom_img = analysis.bright_extent_mm(fr.image)
    top_true, bottom_true = analysis.scatterer_extent_mm(fr, analysis.born_in(fr, "inclusion"))
    measured[label] = (top_img, bottom_img, top_true, bottom_true)
    print(f"{label:24s} distance {top_img:5.2f} mm (true {top_true:5.2f}), "
          f"length {bottom_img - top_img:4.2f} mm (true {bottom_true - top_true:4.2f})")

# Reference positions are exact: on an undeformed frame they equal the positions.
ref_frame = reference[2]
assert np.array_equal(analysis.reference_positions_mm(ref_frame.scene.grid, ref_frame.scatterers),
                      ref_frame.scatterers.positions_mm)
# No deformation: the cube's top is 12.5 - 2 = 10.5 mm below the surface, so
# 10.5 - 4.5 = 6.0 mm below the probe, and it is 4.0 mm long (Table 4.1 geometry;
# the scatterers nearest the faces are < 0.05 mm inside them).
_, _, top_true, bottom_true = measured["no deformation"]
assert abs(top_true - 6.0) < 0.05 and abs(bottom_true - top_true - 4.0) < 0.1, measured
# Image vs truth: the -10 dB edges of the blurred inclusion sit within 0.35 mm of
# the true faces (half the 0.4 mm profile smoothing plus the PSF tails).
for label, (ti, bi, tt, bt) in measured.items():
    assert abs(ti - tt) < 0.35 and abs(bi - bt) < 0.35, (label, measured[label])
# With deformation the cube is farther from the probe than without (the tissue
# above compresses: thesis Fig. 4.6), and the stiff cube stays longer than the
# soft one (ours: true lengths 3.88 vs 3.51 mm; image lengths 4.2 vs 3.85 mm).
dist = {label: m[0] for label, m in measured.items()}
assert dist["deformed, homogeneous"] > dist["no deformation"] + 0.5, dist
assert dist["deformed, inclusion"] > dist["no deformation"] + 0.5, dist
length_true = {label: m[3] - m[2] for label, m in measured.items()}
length_img = {label: m[1] - m[0] for label, m in measured.items()}
assert length_true["deformed, inclusion"] > length_true["deformed, homogeneous"] + 0.2, length_true
assert length_img["deformed, inclusion"] > length_img["deformed, homogeneous"] + 0.2, length_img
# Truth vs FEM: the top face of the cube moved by u_y(top) computed above.
assert abs(measured["deformed, homogeneous"][2] - (6.0 + u_y["homogeneous"][0])) < 0.1
assert abs(measured["deformed, inclusion"][2] - (6.0 + u_y["inclusion"][0])) < 0.1

# %%
fig, axes = plt.subplots(1, 3, figsize=(10, 4.6))
for ax, (label, fr) in zip(axes, at_45.items(), strict=True):
    img = fr.image
    ti, bi, tt, bt = measured[label]
    extent = [img.lateral_mm[0], img.lateral_mm[-1], img.depth_mm[-1], img.depth_mm[0]]
    ax.imshow(img.bmode_db, cmap="gray", vmin=-img.settings.dynamic_range_db, vmax=0,
              extent=extent)
    ax.annotate("", xy=(-3, ti), xytext=(-3, 0), arrowprops={"arrowstyle": "<->", "color": "red"})
    ax.text(-2.8, ti / 2, f"{ti:.2f} mm", color="red", fontsize=9, va="center",
            bbox={"facecolor": "black", "alpha": 0.6, "edgecolor": "none"})
    ax.annotate("", xy=(3, bi), xytext=(3, ti), arrowprops={"arrowstyle": "<->", "color": "lime"})
    ax.text(3.2, (ti + bi) / 2, f"{bi - ti:.2f} mm", color="lime", fontsize=9, va="center",
            bbox={"facecolor": "black", "alpha": 0.6, "edgecolor": "none"})
    ax.set_title(f"{label}, 4.5 mm\ntrue: {tt:.2f} mm, {bt - tt:.2f} mm", fontsize=9)
    ax.set_xlabel("lateral (mm)")
    ax.set_ylabel("depth (mm)")
fig.tight_layout()
fig.savefig(OUT / "fig4_6_probe_to_inclusion.png", dpi=100)
plt.close(fig)

# %% [markdown]
# ## Scatterer counts per 1 mm^3 cell (Table 4.7, Figure 4.8)
#
# Counts per grid cell of the zone (cells aligned with the grid, `cell_counts`
# with `align="grid"`): "full" cells lie wholly in the zone, "partial" are the
# half cells at the lateral borders (and, once the zone moved by a non-integer
# depth, the top and bottom rows). The thesis fits a mixture of Gaussians; we
# report the plain mean and standard deviation of each group.

# %%
THESIS_COUNTS = {  # Table 4.7: total, full mean, full std, partial mean, partial std
    ("no deformation", 2.5): (4858, 27.0, 0.0, 13.5, 0.96),
    ("deformed, homogeneous", 2.5): (4952, 27.7, 2.62, 13.17, 3.98),
    ("deformed, inclusion", 2.5): (4924, 27.59, 2.61, 12.43, 3.18),
    ("no deformation", 4.5): (4858, 27.0, 0.0, 12.96, 2.15),
    ("deformed, homogeneous", 4.5): (5109, 28.54, 3.33, 13.04, 2.88),
    ("deformed, inclusion", 4.5): (5117, 28.67, 3.45, 12.61, 2.77),
}
counts = {}


def seed_totals(key, seeds=range(1, 9)):
    """Totals of the same deformed frame with FixedSeed 1..8 (no new solve, ~10 ms each)."""
    label, depth = key
    scene = scenes[label.split(", ")[1]]
    fr = next(f for f in rows[label] if f.depth_mm == depth)
    grids = [dataclasses.replace(scene.grid, fixed_seed=seed) for seed in seeds]
    u = fr.deformation.displacement_at
    return [len(scatterers.deformed_frame(g, scene.zone, u, 5.0)[0]) for g in grids]


print(f"{'configuration':24s} {'mm':>4s} {'total':>6s} {'full':>14s} {'partial':>14s}   thesis")
for label, frames in rows.items():
    for fr in frames[1:]:
        full = scatterers.cell_counts(fr.probe_positions_mm, fr.zone, 1.0, bins="full")
        part = scatterers.cell_counts(fr.probe_positions_mm, fr.zone, 1.0, bins="partial")
        counts[label, fr.depth_mm] = (full.total, full.mean, full.std, part.mean, part.std,
                                      full.counts)
        t = THESIS_COUNTS[label, fr.depth_mm]
        print(f"{label:24s} {fr.depth_mm:4.1f} {full.total:6d} {full.mean:6.2f} +- {full.std:4.2f}"
              f" {part.mean:6.2f} +- {part.std:4.2f}   {t[0]} {t[1]} +- {t[2]}, {t[3]} +- {t[4]}")

for key, (total, mean, std, pmean, _pstd, _) in counts.items():
    t_total, t_mean, t_std, _, _ = THESIS_COUNTS[key]
    if key[0] == "no deformation":
        # Stratified sampling: every full cell has exactly SamplesPerCell = 27
        # scatterers (thesis: 27.0 +- 0.0), the half cells about 13.5.
        assert mean == 27.0 and std == 0.0, key
        assert abs(pmean - 13.5) < 1.0, (key, pmean)
    else:
        # Compression packs scatterers into the zone: more than 27 per cell on
        # average, no longer uniform (thesis Fig. 4.8); ours within 1 scatterer
        # per cell of the thesis's mean and std (ours: 27.45-27.78 +- 2.7-3.5).
        assert 27.0 < mean and abs(mean - t_mean) < 1.0, (key, mean)
        assert abs(std - t_std) < 1.0, (key, std)
    # Totals within 2 % of Table 4.7 (ours: 4862-4872 reference). SCUS's dart tile is
    # one 27-point draw reused in every cell, so a deformed zone's total depends on
    # the seed (over 8 seeds a 2.6-3.1 % spread, std; docs/bench-scatterers.md): there
    # the mean over FixedSeed 1..8 is within 2 % of the table (measured: +0.6 % and
    # +1.2 % homogeneous), and this scene's seed within 3 spreads of that mean.
    if key[0] == "no deformation":
        assert abs(total / t_total - 1) < 0.02, (key, total)
    else:
        others = seed_totals(key)
        assert abs(np.mean(others) / t_total - 1) < 0.02, (key, others)
        assert abs(total - np.mean(others)) < 3 * np.std(others), (key, total, others)
# More compression, more scatterers in the zone (Table 4.7: 4952 -> 5109).
for label in deformed:
    assert counts[f"deformed, {label}", 4.5][0] > counts[f"deformed, {label}", 2.5][0] + 100

# %%
fig, axes = plt.subplots(1, 3, figsize=(11, 4.4), layout="constrained")
for ax, label in zip(axes, rows, strict=True):
    grid_counts = counts[label, 4.5][5]
    im = ax.imshow(grid_counts.T, cmap="viridis", vmin=0, vmax=40, aspect="equal")
    for (i, j), v in np.ndenumerate(grid_counts):
        ax.text(i, j, str(v), ha="center", va="center", fontsize=4.5, color="white")
    ax.set_title(f"{label}, 4.5 mm", fontsize=9)
    ax.set_xlabel("lateral cell")
    ax.set_ylabel("depth cell")
fig.colorbar(im, ax=axes, shrink=0.7, label="scatterers per cell")
fig.savefig(OUT / "fig4_8_cell_counts.png", dpi=110)
plt.close(fig)

# %%
print(f"notebook 01 done in {time.perf_counter() - START:.1f} s; figures in {OUT}")
