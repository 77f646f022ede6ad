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
# # A phantom from an image volume (issue 17)
#
# Real studies start from a segmentation, not from cubes and spheres. Here the
# tissue is a labelled NIfTI volume (`examples/breast_volume.nii.gz`, made by
# `examples/make_breast_volume.py`): 1.2 mm of skin, subcutaneous fat in lobules
# separated by thin fibrous septa, glandular tissue below an undulating
# interface, and a lobulated tumour 12 mm under the skin. Each label carries its
# echogenicity and material (`examples/breast_volume.json`, Table 4.9's values).
# The probe is pushed 0 and 3 mm. Run it with
# `python notebooks/07_image_volume_phantom.py`; figures go to
# `$SONOFEM_NOTEBOOK_OUT` (default `notebooks/_out`).

# %%
import dataclasses
import time
import warnings

from sonofem import notebook  # (first: Jupyter compatibility, off-screen 3D)

# isort: split
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import fem  # noqa: E402
import phantoms  # noqa: E402
from phantoms.summary import summary  # noqa: E402
from sonofem import analysis, pipeline  # noqa: E402
from sonofem.io.frame import write_frame_grid  # noqa: E402

ROOT = notebook.REPO_ROOT
OUT = notebook.output_dir()
START = time.perf_counter()
DEPTHS_MM = [0.0, 3.0]

volume_file = ROOT / "examples" / "breast_volume.nii.gz"
if not volume_file.exists():  # the example script makes it (deterministic)
    import runpy

    runpy.run_path(str(ROOT / "examples" / "make_breast_volume.py"), run_name="not_main")[
        "write"](volume_file)
scene = phantoms.load_scene(ROOT / "examples" / "breast_volume.json")
# one linear solve, scaled (FEM.Model "linear"; the default "auto" would solve 3 mm
# neo-Hookean where the linear compression exceeds 0.07: notebook 06)
scene = dataclasses.replace(scene, fem=dataclasses.replace(scene.fem, model="linear"))
print(summary(scene))

# %% [markdown]
# ## The labels
#
# The imaging plane (x = 12.5 mm: lateral = world z, depth = -y), as the scene
# sees it: labels by
# nearest voxel, the echogenicity weight of each, and the Young's modulus the
# FEM cells take (each cell: the material at most of its 21 sub-samples).

# %%
vol = scene.phantom.objects[0]
z, y = np.meshgrid(np.linspace(0.05, 24.95, 250), np.linspace(0.05, 24.95, 250), indexing="ij")
plane = np.stack([np.full(z.size, 12.5), y.ravel(), z.ravel()], 1)
labels = vol.label_at(plane).reshape(z.shape)
weight = scene.phantom.weight(plane).reshape(z.shape)
counts = vol.voxel_counts
names = {m.label: m.name for m in vol.materials}
print("voxels per label:", {names[k]: counts[k] for k in sorted(names)})
# the volume covers the block: no label 0, and each label is where the script put it
assert 0 not in counts and set(counts) == {1, 2, 3, 4, 5}
assert np.all(labels[:, y[0] > 23.8] == 1)               # skin: the top 1.2 mm
assert labels[125, np.argmin(abs(y[0] - 13.0))] == 5     # tumour centre (12.5, 13, 12.5)
fig, axes = plt.subplots(1, 2, figsize=(9, 4))
axes[0].imshow(labels.T, origin="lower", extent=(0, 25, 0, 25), cmap="tab10", vmin=0, vmax=9)
axes[0].set_title("labels (imaging plane x = 12.5 mm)")
axes[1].imshow(weight.T, origin="lower", extent=(0, 25, 0, 25), cmap="gray")
axes[1].set_title("echogenicity weight")
for ax in axes:
    ax.set_xlabel("z (mm): lateral")
    ax.set_ylabel("y (mm)")
fig.tight_layout()
fig.savefig(OUT / "volume_labels.png", dpi=100)
plt.close(fig)

# %% [markdown]
# ## Frames at 0 and 3 mm
#
# One solve (full model: a segmentation has no mirror symmetry), scaled to 3 mm.

# %%
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always", fem.LinearRangeWarning)
    frames = pipeline.sweep(scene, DEPTHS_MM)
for message in sorted({str(w.message).split(":")[0] for w in caught
                       if issubclass(w.category, fem.LinearRangeWarning)}):
    print("LinearRangeWarning:", message)
print(f"frames done in {time.perf_counter() - START:.1f} s; force at 3 mm "
      f"{frames[1].force_n:.3f} N")
write_frame_grid({"labelled breast volume": frames}, OUT / "volume_bmode.png")

# %% [markdown]
# ## What the images show
#
# The skin (Value 100) is the bright band under the probe at both depths: the
# first millimetre is brighter than the glandular tissue 8-12 mm down (Value
# 20: 14 dB less). The tumour (Value 3, E 40 kPa) is dark, and comes towards the
# probe when it pushes, by less than the push.

# %%
skin_db = [analysis.band_mean_db(f.image, 0.0, 1.0) for f in frames]
gland_db = [analysis.band_mean_db(f.image, 8.0, 10.0) for f in frames]
print("first mm minus 8-10 mm:", [f"{a - b:.1f} dB" for a, b in zip(skin_db, gland_db,
                                                                    strict=True)])
# weights 100 vs 20 -> 14 dB; the 1 mm band is blurred by the PSF: > 8 dB
assert all(a - b > 8.0 for a, b in zip(skin_db, gland_db, strict=True))
centres = []
for fr in frames:
    inside = analysis.born_in(fr, "breast") & (
        vol.label_at(analysis.reference_positions_mm(scene.grid, fr.scatterers)) == 5)
    centres.append(float(np.mean(fr.probe_positions_mm[inside, 2])))
print("tumour centre depth below the probe:", [f"{c:.2f} mm" for c in centres])
# at rest: 25 - 13 = 12 mm (the lobulated shape's centroid within 0.2 mm);
# at 3 mm: closer, but by less than 3 mm (the tissue above compresses)
assert abs(centres[0] - 12.0) < 0.2
assert 12.0 - 3.0 < centres[1] < centres[0] - 0.5

# %%
print(f"notebook 07 done in {time.perf_counter() - START:.1f} s; figures in {OUT}")
