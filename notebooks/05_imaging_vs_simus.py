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
# # The beam of a real linear array: the convolution model against SIMUS
#
# `Imaging.Probe: "L11-5v"` gives the fast convolution model a depth-dependent
# PSF: lateral width from the array's elements (transmit aperture and focus, dynamic
# receive at its F-number), elevation from the element height and the lens (Fresnel
# integral), axial width from the line's pulse-echo spectrum at each depth (formulas and sources in
# `imaging/beam.py` and `imaging/pulse.py`).
# `Imaging.Model: "simus"` runs MUST's SIMUS (pymust) and delay-and-sum on the
# same scatterers. This notebook compares the two on a small case (point targets
# and a small speckle patch, under a minute); the full comparison is
# `benchmarks/bench_simus.py` (docs/bench-simus.md).
#
# Run as a script, it writes its figures to `$SONOFEM_NOTEBOOK_OUT` (default
# `notebooks/_out`) and checks the point-target widths.

# %%
import io
import time

from sonofem import notebook  # (first: Jupyter compatibility, off-screen 3D)

# isort: split
import matplotlib.pyplot as plt
import numpy as np

import imaging
from imaging import metrics
from imaging.beam import FWHM_PER_SIGMA
from imaging.simus import simulate_simus
from phantoms.probes import settings_for_probe

OUT = notebook.output_dir()
# scan lines 0.1 mm apart, 3 RF columns each (0.3 mm, one element pitch, undersamples
# the 0.33 mm beam: point widths then depend on where the points fall, issue 30)
SIMUS = settings_for_probe("L11-5v", transmit_focus_mm=15.0, model="simus", line_pitch_mm=0.1,
                           columns_per_line=3)
CONV = settings_for_probe("L11-5v", transmit_focus_mm=15.0)
DEPTHS = (5.0, 10.0, 15.0, 20.0, 25.0)

# %% [markdown]
# ## Point targets at 5-25 mm
#
# One focused transmit per scan line (0.1 mm apart) at 15 mm, F# 2; dynamic
# receive at F# 1.5.

# %%
points = np.array([[0.0, 0.0, z] for z in DEPTHS])
start = time.perf_counter()
s_img = simulate_simus(points, np.ones(5), width_mm=2.0, depth_mm=27.0, settings=SIMUS,
                       stream=io.StringIO())
simus_s = time.perf_counter() - start
c_img = imaging.simulate_bmode(points, np.ones(5), width_mm=2.0, depth_mm=27.0, settings=CONV)


def widths(image):
    dz, dx = image.rf_spacing_mm
    out = []
    for z in DEPTHS:
        rows = np.flatnonzero(abs(image.rf_depth_mm - z) < 1.0)
        sub = image.envelope[rows]
        i, j = np.unravel_index(np.argmax(sub), sub.shape)
        i += rows[0]
        out.append((metrics.fwhm(image.envelope[i], dx),
                    metrics.fwhm(image.envelope[i - 30:i + 31, j], dz)))
    return np.array(out)


s_w, c_w = widths(s_img), widths(c_img)
print(f"SIMUS: {simus_s:.1f} s for 5 points")
print("depth mm | lateral SIMUS / conv. | axial SIMUS / conv. (mm)")
for z, (sl, sa), (cl, ca) in zip(DEPTHS, s_w, c_w, strict=True):
    print(f"{z:8g} | {sl:.3f} / {cl:.3f} ({100 * (cl / sl - 1):+.0f} %) | "
          f"{sa:.3f} / {ca:.3f} ({100 * (ca / sa - 1):+.0f} %)")

# %%
z = np.linspace(1.0, 27.0, 200)
sx, sy, _ = c_img.psf.beam.at(z)
fig, ax = plt.subplots(figsize=(6.4, 3.6), layout="constrained")
ax.plot(z, FWHM_PER_SIGMA * sx, label="model: lateral FWHM")
ax.plot(z, FWHM_PER_SIGMA * sy, label="model: elevation FWHM")
ax.plot(DEPTHS, s_w[:, 0], "o", label="SIMUS: lateral")
ax.plot(DEPTHS, c_w[:, 0], "x", label="convolution: lateral")
ax.plot(DEPTHS, s_w[:, 1], "s", label="SIMUS: axial")
beam = c_img.psf.beam  # focused: the line's own pulse at each depth (imaging/pulse.py)
ax.plot(z, FWHM_PER_SIGMA * np.interp(z, beam.depth_mm, beam.sigma_axial_table_mm), ":",
        c="k", label="model: axial FWHM")
ax.set_xlabel("Depth (mm)")
ax.set_ylabel("FWHM (mm)")
ax.set_ylim(0, 1.6)
ax.legend(fontsize=7, ncol=2)
fig.savefig(OUT / "beam_widths.png", dpi=120)

# %% [markdown]
# ## A speckle patch around the focus
#
# A 2 mm wide zone, 800 scatterers between 11 and 19 mm (about 0.7 per
# resolution cell: not yet fully developed speckle; the benchmark uses 10).

# %%
rng = np.random.default_rng(3)
n = 800
patch = np.column_stack([rng.uniform(-2.0, 2.0, n), rng.uniform(-0.5, 0.5, n),
                         rng.uniform(11.0, 19.0, n)])
amp = rng.standard_normal(n)
start = time.perf_counter()
s_patch = simulate_simus(patch, amp, width_mm=2.0, depth_mm=20.0, settings=SIMUS,
                         stream=io.StringIO())
simus_patch_s = time.perf_counter() - start
start = time.perf_counter()
c_patch = imaging.simulate_bmode(patch, amp, width_mm=2.0, depth_mm=20.0, settings=CONV)
conv_patch_s = time.perf_counter() - start
print(f"speckle patch: SIMUS {simus_patch_s:.1f} s, convolution {1e3 * conv_patch_s:.1f} ms")

fig, axes = plt.subplots(1, 2, figsize=(5.0, 4.8), layout="constrained", sharey=True)
for ax, image, title in ((axes[0], s_patch, "SIMUS + DAS"), (axes[1], c_patch, "convolution")):
    env = image.envelope / image.envelope.max()
    ax.imshow(20 * np.log10(np.maximum(env, 1e-3)), cmap="gray", vmin=-40, vmax=0,
              extent=(image.rf_lateral_mm[0], image.rf_lateral_mm[-1],
                      image.rf_depth_mm[-1], image.rf_depth_mm[0]), aspect="equal",
              interpolation="bilinear")
    ax.set_ylim(19.5, 10.5)
    ax.set_xticks([-1, 0, 1])
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("Lateral (mm)")
axes[0].set_ylabel("Depth (mm)")
fig.savefig(OUT / "speckle_side_by_side.png", dpi=120)

# %% [markdown]
# ## Checks
#
# Issue 14's target: point-target FWHM within 15 % of SIMUS at every depth. The
# model's focused beam is the element sum of the array (`imaging.beam.focused_lateral_field`:
# the near field of the 7.5 mm transmit aperture before its focus, each element's
# elevation focusing at its own distance), so it holds at 10 mm too, where the earlier
# Gaussian-beam model was 21 % too narrow (docs/bench-simus.md).

# %%
ratio = c_w / s_w
print("convolution / SIMUS:", np.round(ratio, 3).tolist())
assert (np.abs(ratio - 1) < 0.15).all(), ratio  # lateral and axial, every depth
