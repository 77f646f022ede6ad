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
# # Large deformation: the linear model against neo-Hookean (issue 13)
#
# The thesis presses its probe 2.5 and 4.5 mm into a 25 mm block (10 and 18 %):
# far beyond small strains. `FEM.Model: "neo-hookean"` solves the compressible
# neo-Hookean solid with the same `E` and `nu` (its small-strain limit is the
# linear model; `fem/hyperelastic/model.py`, and the mixed P2-P1 form for nu >= 0.499,
# `fem/hyperelastic/mixed.py`). Here both models solve the scenes of thesis
# Tables 4.1 (homogeneous block, stiff inclusion) and 4.9 (breast with skin, fat
# and a tumour) with the same sharp 12 x 1 mm footprint, so that they differ only
# by the material model, at 0.5-4.5 mm:
#
# * force-depth curves,
# * where the scatterers of the zone move differently (um),
# * B-mode side by side, and how alike they are (normalised cross-correlation).
#
# **Modes.** The full run (default) uses the `fast` preset, depths 0.5, 1, ...,
# 4.5 mm and all three scenes: the neo-Hookean load paths take minutes on a
# 2-core machine (measured at load 8-11: 90 s homogeneous, 92 s inclusion, 142 s
# breast, 339 s in all; its tables are `docs/bench-model-bmode.md`).
# `SONOFEM_NOTEBOOK_QUICK=1` runs a quick version (element sizes x 2, depths 0.5,
# 1.5, 2.5 mm, homogeneous and breast scenes only; about 30 s), the one `make test`
# runs (`tests/test_notebook_06.py`). Its coarse mesh halves the differences at
# 2.5 mm (221 against 436 um on the homogeneous block): read the full run's numbers.
# Run as a script: `python notebooks/06_large_deformation.py` (add
# `SONOFEM_NOTEBOOK_QUICK=1` for the quick one); figures go to
# `$SONOFEM_NOTEBOOK_OUT` (default `notebooks/_out`).

# %%
import dataclasses
import os
import time

from sonofem import notebook  # (first: Jupyter compatibility, off-screen 3D)

# isort: split
import matplotlib.pyplot as plt
import numpy as np

import phantoms
from sonofem.io.frame import write_frame_grid
from sonofem.model_compare import compare_models, markdown_table

ROOT = notebook.REPO_ROOT
OUT = notebook.output_dir()
START = time.perf_counter()
QUICK = os.environ.get("SONOFEM_NOTEBOOK_QUICK", "") == "1"

if QUICK:
    RESOLUTION = 2.0  # FEM.Resolution: element sizes x 2 (h_min 1 mm under the probe)
    DEPTHS_MM = [0.5, 1.5, 2.5]
    SCENES = {"homogeneous": "thesis_homogeneous.json", "breast": "breast_tumour.json"}
else:
    RESOLUTION = None  # the fast preset as it is (h_min 0.5 mm)
    DEPTHS_MM = [0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5]
    SCENES = {"homogeneous": "thesis_homogeneous.json", "inclusion": "thesis_inclusion.json",
              "breast": "breast_tumour.json"}
SHOW_MM = DEPTHS_MM[-3::2] if QUICK else [2.5, 4.5]  # B-mode panels


def load(name):
    scene = phantoms.load_scene(ROOT / "examples" / name)
    settings = dataclasses.replace(scene.fem, preset="fast", resolution=RESOLUTION)
    return dataclasses.replace(scene, fem=settings)


scenes = {key: load(name) for key, name in SCENES.items()}
print("quick mode" if QUICK else "full mode", DEPTHS_MM)

# %% [markdown]
# ## Both models, one load path each
#
# The linear model is solved once and scaled; the neo-Hookean path is walked once
# through every depth (Newton with MUMPS, load steps cut when a step fails; if the
# sharp footprint's rim stops it, the table ends at the depth it reached).

# %%
results = {}
for key, scene in scenes.items():
    t = time.perf_counter()
    results[key] = compare_models(scene, DEPTHS_MM, edge_radius_mm=0.0)
    r = results[key]
    print(f"{key}: linear {r.seconds['linear']:.1f} s, neo-Hookean path "
          f"{r.seconds['neo-hookean']:.1f} s, frames {r.seconds['frames']:.1f} s"
          + (f"; stopped: {r.stopped}" if r.stopped else ""))
    print(markdown_table(key, r))

# %% [markdown]
# ## Force-depth curves
#
# Linear: a straight line (one stiffness). Neo-Hookean: the force at each depth of
# the load path. The forces stay close (full run: within 2 % to 4 mm on the Table
# 4.1 scenes, 4 % lower at 4.5 mm); the breast's neo-Hookean force grows faster
# (+12 % at 4.5 mm: its soft fat layer under the skin stiffens as it is crushed).

# %%
fig, ax = plt.subplots(figsize=(6, 4))
for (key, r), colour in zip(results.items(), ("C0", "C1", "C2"), strict=False):
    d = [row["depth_mm"] for row in r.rows]
    ax.plot(d, [row["force_linear_n"] for row in r.rows], "--", color=colour,
            label=f"{key}, linear")
    ax.plot(d, [row["force_nh_n"] for row in r.rows], "o-", color=colour,
            label=f"{key}, neo-Hookean")
ax.set_xlabel("probe depth (mm)")
ax.set_ylabel("force (N)")
ax.legend(fontsize=8)
ax.grid(alpha=0.3)
fig.tight_layout()
fig.savefig(OUT / "large_deformation_force_depth.png", dpi=120)

# %% [markdown]
# ## How far apart the scatterers are
#
# For every scatterer of the zone (its reference position), the distance between
# where the two models put it, max and RMS over the zone. The difference grows
# about as the depth squared (the models agree to first order); the dotted line is
# the balanced preset's 50 um accuracy target, the rule of `FEM.Model: "auto"`.

# %%
fig, ax = plt.subplots(figsize=(6, 4))
for (key, r), colour in zip(results.items(), ("C0", "C1", "C2"), strict=False):
    d = [row["depth_mm"] for row in r.rows]
    ax.semilogy(d, [row["max_um"] for row in r.rows], "o-", color=colour, label=f"{key}, max")
    ax.semilogy(d, [row["rms_um"] for row in r.rows], "s--", color=colour, label=f"{key}, RMS")
ax.axhline(50.0, color="k", ls=":", lw=1)
ax.set_xlabel("probe depth (mm)")
ax.set_ylabel("|u_neo-Hookean - u_linear| (um)")
ax.legend(fontsize=8)
ax.grid(alpha=0.3, which="both")
fig.tight_layout()
fig.savefig(OUT / "large_deformation_difference.png", dpi=120)

# %% [markdown]
# Where in the zone: the difference at the deepest depth reached, over the image
# plane (lateral vs depth below the probe face at rest; the 1 mm elevation
# thickness is projected). It is largest below the footprint's edges (the rim,
# where the strain concentrates) and, in the homogeneous block, in a band 2-4 mm
# below the face; smallest at the top centre, which both models hold at the same
# prescribed depth, and towards the clamped bottom.

# %%
fig, axes = plt.subplots(1, len(results), figsize=(4.2 * len(results), 4), squeeze=False)
for ax, (key, r) in zip(axes[0], results.items(), strict=True):
    deepest = r.depths_mm[-1]
    diff = r.difference_um[deepest]
    order = np.argsort(diff)  # largest on top
    p = r.probe_points_mm[order]
    im = ax.scatter(p[:, 0], p[:, 2], c=diff[order], s=2, cmap="magma")
    ax.invert_yaxis()
    ax.set_aspect("equal")
    ax.set_title(f"{key}, {deepest:g} mm")
    ax.set_xlabel("lateral (mm)")
    ax.set_ylabel("depth at rest (mm)")
    fig.colorbar(im, ax=ax, label="um")
fig.tight_layout()
fig.savefig(OUT / "large_deformation_where.png", dpi=120)

# %% [markdown]
# ## B-mode side by side
#
# Each scene at two depths, linear (upper row) and neo-Hookean (lower row), the
# same scatterers and imaging settings. NCC: zero-mean normalised
# cross-correlation of the two B-modes (dB), 1 for identical images.

# %%
rows = []
for key, r in results.items():
    keep = [i for i, d in enumerate(r.depths_mm) if d in SHOW_MM]
    ncc = [f"NCC {r.rows[i]['ncc']:.3f}" for i in keep]
    rows.append((f"{key}, linear", [r.frames["linear"][i] for i in keep]))
    rows.append((f"{key}, neo-Hookean", [r.frames["neo-hookean"][i] for i in keep], ncc))
write_frame_grid(rows, OUT / "large_deformation_bmode.png")

# %% [markdown]
# ## What the full run shows
#
# (`fast` preset, sharp footprint, `docs/bench-model-bmode.md`.) The zone's
# scatterers move differently in the two models by 15 um (max) at 0.5 mm, 52 um
# at 1 mm, 436-443 um at 2.5 mm and 1.33-1.36 mm at 4.5 mm on the Table 4.1
# scenes; on the breast 6 / 25 / 140 / 336 um. The balanced preset's 50 um target
# is crossed at about 1 mm (Table 4.1) and 1.5 mm (breast). The B-modes stay alike
# to about 1 mm (NCC >= 0.98) and decorrelate beyond: NCC 0.77 / 0.77 / 0.90 at
# 2.5 mm and 0.59 / 0.57 / 0.51 at 4.5 mm (homogeneous / inclusion / breast): the
# thesis's 4.5 mm images are not the linear model's images of the same tissue.
#
# ## Checks
#
# * At 0.5 mm the models agree: forces within 1.5 % (measured 0.4 % on the
#   homogeneous block), scatterers within 30 um (measured 15 um, `fast`).
# * The difference grows faster than the depth (about as its square): from the
#   first to the last depth the max grows by more than (depth ratio)^1.5.
# * The B-modes decorrelate with depth: NCC falls from the first to the last depth.

# %%
hom = results["homogeneous"]
first, last = hom.rows[0], hom.rows[-1]
assert abs(first["force_ratio"] - 1) < 0.015, first["force_ratio"]
assert first["max_um"] < 30.0, first["max_um"]
growth = last["max_um"] / first["max_um"]
assert growth > (last["depth_mm"] / first["depth_mm"]) ** 1.5, growth
for r in results.values():
    assert r.rows[-1]["ncc"] < r.rows[0]["ncc"] <= 1.0
key_numbers = {"max_first_um": first["max_um"], "max_last_um": last["max_um"],
               "ncc_last": last["ncc"], "force_ratio_last": last["force_ratio"],
               "depth_last": last["depth_mm"]}
print(key_numbers)
print(f"notebook done in {time.perf_counter() - START:.1f} s")
