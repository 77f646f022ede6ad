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
# # Breast tissue with a tumour (thesis section 4.2)
#
# The scene of thesis Table 4.9 (`examples/breast_tumour.json`): 1 mm of skin
# (Value 100, E 200 kPa) over 1 mm of fat (Value 5, E 1.5 kPa) over soft tissue
# (Value 20, E 10 kPa) holding a 2 mm-radius tumour (Value 3, E 40 kPa) at the
# block's centre, 12.5 mm below the surface. The probe is pushed 0, 2.5 and 4.5 mm.
#
# Figure 4.11: without deformation ("previous work") the zone is pushed into
# undeformed tissue, so at 2.5 and 4.5 mm the skin and fat are *above* the image
# and lost; with deformation the skin stays under the probe, the soft fat is
# squeezed and the tumour comes towards the probe, less than the probe went in.
# Run it with `python notebooks/02_breast_tumour.py`; figures go to
# `$SONOFEM_NOTEBOOK_OUT` (default `notebooks/_out`).

# %%
import dataclasses
import os
import time
import warnings

os.environ.setdefault("MPLBACKEND", "Agg")

from sonofem import notebook  # noqa: E402  (first: Jupyter compatibility, off-screen 3D)

# isort: split
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import fem  # noqa: E402
import phantoms  # noqa: E402
from sonofem import analysis, pipeline  # noqa: E402
from sonofem.io.frame import write_frame_grid  # noqa: E402

ROOT = notebook.REPO_ROOT
OUT = notebook.output_dir()
START = time.perf_counter()

DEPTHS_MM = [0.0, 2.5, 4.5]
scene = phantoms.load_scene(ROOT / "examples" / "breast_tumour.json")
# Figure 4.11 is linear elasticity: FEM.Model "linear" here. The default "auto" solves 2.5
# and 4.5 mm neo-Hookean (the fat is then squeezed, not crushed: `make demo`, notebook 06).
scene = dataclasses.replace(scene, fem=dataclasses.replace(scene.fem, model="linear"))

# %% [markdown]
# ## Frames (Figure 4.11)
#
# One solve at 4.5 mm, scaled to 2.5 mm. The probe-on-the-surface frame is the
# same in both rows (nothing is deformed yet).

# %%
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always", fem.LinearRangeWarning)
    no_deform = [pipeline.simulate(scene, deform=False, depth_mm=d) for d in DEPTHS_MM]
    deformed = [no_deform[0]] + pipeline.sweep(scene, DEPTHS_MM[1:])
for message in sorted({str(w.message).split(":")[0] for w in caught
                       if issubclass(w.category, fem.LinearRangeWarning)}):
    print("LinearRangeWarning:", message)
assert [f.depth_mm for f in no_deform + deformed] == DEPTHS_MM * 2
rows = {"no deformation (previous work)": no_deform, "with tissue deformation": deformed}
print(f"frames done in {time.perf_counter() - START:.1f} s; forces "
      + ", ".join(f"{f.depth_mm} mm: {f.force_n:.3f} N" for f in deformed[1:]))

# %%
write_frame_grid(rows, OUT / "fig4_11_bmode.png")

# %% [markdown]
# ## The skin and fat layers
#
# Mean intensity of the central columns in the first millimetre under the probe
# (the skin) against 3-8 mm (soft tissue above the tumour). Skin is Value 100
# and soft tissue Value 20: `20 log10(100/20) = 14` dB brighter.

# %%
SKIN_MM, TISSUE_MM = (0.0, 1.0), (3.0, 8.0)
contrast = {}
for label, frames in rows.items():
    for fr in frames:
        top = analysis.band_mean_db(fr.image, *SKIN_MM)
        below = analysis.band_mean_db(fr.image, *TISSUE_MM)
        contrast[label, fr.depth_mm] = top - below
        print(f"{label:32s} {fr.depth_mm:3.1f} mm: first mm {top:5.1f} dB, "
              f"3-8 mm {below:5.1f} dB, difference {top - below:5.1f} dB")

# Weights 100 vs 20 -> 14 dB (the image blurs the 1 mm band a little): with the
# skin under the probe the first millimetre is 10-17 dB brighter.
for d in DEPTHS_MM:
    assert 10.0 < contrast["with tissue deformation", d] < 17.0, (d, contrast)
# Without deformation the zone starts 2.5 / 4.5 mm down, in soft tissue: no band
# (speckle of the 0.4 mm-smoothed profile: within 3 dB).
for d in DEPTHS_MM[1:]:
    assert abs(contrast["no deformation (previous work)", d]) < 3.0, (d, contrast)

# %% [markdown]
# The truth, from the scatterers born in each layer (reference positions rebuilt
# from their identities): the stiff skin keeps its 1 mm, the very soft fat is
# squeezed to about half, which is far beyond small strains (the linear model
# says so too: see the warning above).

# %%
born_at = analysis.reference_positions_mm(scene.grid, deformed[2].scatterers)
ratio = analysis.volume_ratio(deformed[2].deformation, born_at)
crushed = ratio <= 0.2
print(f"4.5 mm: {crushed.sum()} of {len(ratio)} scatterers at det(I + grad u) <= 0.2, "
      f"deepest {deformed[2].probe_positions_mm[crushed, 2].max():.2f} mm")
# Measured: 18 of 5148, all in the squeezed fat (0.8-1.3 mm): < 1 %, above 1.5 mm.
assert crushed.mean() < 0.01 and deformed[2].probe_positions_mm[crushed, 2].max() < 1.5

# %%
layers = {}
for fr in deformed:
    layers[fr.depth_mm] = {name: analysis.scatterer_extent_mm(fr, analysis.born_in(fr, name))
                           for name in ("skin", "fat")}
    (s0, s1), (f0, f1) = layers[fr.depth_mm]["skin"], layers[fr.depth_mm]["fat"]
    print(f"{fr.depth_mm:3.1f} mm: skin {s0:.2f}-{s1:.2f} mm, fat {f0:.2f}-{f1:.2f} mm "
          f"({f1 - f0:.2f} mm thick)")
for fr in no_deform[1:]:
    assert not analysis.born_in(fr, "skin").any() and not analysis.born_in(fr, "fat").any()
# Skin: E 200 kPa, 20x stiffer than anything below: stays 1 mm thick (Table 4.9)
# within 0.05 mm (scatterers sit < 0.03 mm inside the faces).
for d in DEPTHS_MM:
    s0, s1 = layers[d]["skin"]
    assert s0 < 0.05 and abs(s1 - s0 - 1.0) < 0.05, (d, layers[d])
# Fat: 1 mm at rest; ours 0.69 mm at 2.5 mm and 0.47 mm at 4.5 mm: it thins as
# the probe goes in.
fat = [layers[d]["fat"][1] - layers[d]["fat"][0] for d in DEPTHS_MM]
assert abs(fat[0] - 1.0) < 0.05 and fat[0] > fat[1] + 0.15 > fat[2] + 0.3, fat

# %% [markdown]
# ## The tumour moves towards the probe
#
# Measured on the image: the depth range where the profile of the central
# columns (|lateral| <= 0.75 mm) is 8 dB below its median
# (`analysis.dark_extent_mm`, searched below 3 mm to skip the fat), and its
# midpoint. The truth: the mean depth of the scatterers born in the tumour.

# %%
tumour = {}
for label, frames in rows.items():
    for fr in frames:
        top, bottom = analysis.dark_extent_mm(fr.image, depth_range_mm=(3.0, 15.0),
                                              lateral_halfwidth_mm=0.75)
        inside = analysis.born_in(fr, "tumour")
        true_centre = float(np.mean(fr.probe_positions_mm[inside, 2]))
        tumour[label, fr.depth_mm] = ((top + bottom) / 2, true_centre, top, bottom)
        print(f"{label:32s} {fr.depth_mm:3.1f} mm: tumour {top:5.2f}-{bottom:5.2f} mm on the "
              f"image, centre {(top + bottom) / 2:5.2f} mm (true {true_centre:5.2f} mm)")

for key, (image_centre, true_centre, _, _) in tumour.items():
    # The dark band is symmetric about the sphere's centre: the image midpoint is
    # within 0.3 mm of the true centre (profile smoothing 0.4 mm).
    assert abs(image_centre - true_centre) < 0.3, (key, tumour[key])
    # No deformation: the centre is 12.5 - depth below the probe (Table 4.9 geometry;
    # the mean over the dart samples is within 0.08 mm of the centre: SCUS's dart tile
    # is one 27-point draw reused in every cell, and over FixedSeed 1..8 this mean is
    # off by 0.003 +- 0.024 mm, by 0.056 mm with the scene's seed 19011998).
    if key[0].startswith("no"):
        assert abs(true_centre - (12.5 - key[1])) < 0.08, (key, true_centre)
centres = [tumour["with tissue deformation", d][1] for d in DEPTHS_MM]
# It moves towards the probe as the probe goes in ...
assert centres[0] > centres[1] + 1.0 > centres[2] + 2.0, centres
# ... but less than the probe: the tissue in between compresses, so it is deeper
# than the no-deformation prediction (ours 10.64 vs 10.0 and 9.15 vs 8.0 mm).
for d, centre in zip(DEPTHS_MM[1:], centres[1:], strict=True):
    assert centre > 12.5 - d + 0.4, (d, centre)
# The same from the FEM: the centre moves down by u_y(12.5, 12.5, 12.5) while the
# probe face moves by the depth: depth below the probe = 12.5 - d + |u_y(centre)|.
# Measured from the undeformed frame's centre (centres[0]), so that the offset of the
# sample mean due to the dart tile (0.056 mm with this seed, see above) cancels.
u_centre = -deformed[2].deformation.displacement_at([[12.5, 12.5, 12.5]])[0, 1]
print(f"FEM: tumour centre moves {u_centre:.3f} mm for 4.5 mm of probe")
assert abs((centres[2] - centres[0]) - (-4.5 + u_centre)) < 0.05, (centres, u_centre)

# %%
fig, axes = plt.subplots(1, 2, figsize=(9, 4), sharey=True)
for ax, (label, frames) in zip(axes, rows.items(), strict=True):
    for fr, colour in zip(frames, ("k", "C0", "C3"), strict=True):
        depth, profile = analysis.depth_profile_db(fr.image)
        ax.plot(profile, depth, color=colour, lw=1, label=f"{fr.depth_mm} mm")
        centre = tumour[label, fr.depth_mm][1]
        ax.axhline(centre, color=colour, ls=":", lw=1)
    ax.axhspan(*SKIN_MM, color="gold", alpha=0.2, label="skin band (first mm)")
    ax.invert_yaxis()
    ax.set_title(label, fontsize=9)
    ax.set_xlabel("central-column intensity (dB)")
    ax.legend(fontsize=7, loc="lower left")
axes[0].set_ylabel("depth (mm); dotted: true tumour centre")
fig.tight_layout()
fig.savefig(OUT / "breast_depth_profiles.png", dpi=100)
plt.close(fig)

# %%
print(f"notebook 02 done in {time.perf_counter() - START:.1f} s; figures in {OUT}")
