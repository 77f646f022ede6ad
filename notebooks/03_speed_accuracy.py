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
# # Speed and accuracy (a short version of the benchmarks)
#
# Two knobs decide what a frame costs and how good it is:
#
# 1. the deformation model: element (P1, P2, Taylor-Hood P2-P1) and mesh preset
#    (`fast`, `balanced`, `accurate`; `fem/presets.py`). We time the solve of the
#    thesis's homogeneous scene at 2.5 mm and measure the displacement error
#    (a) at 1040 points filling the acquisition zone against the converged P2
#    reference `tests/data/fem_reference_thesis.npz` (533k dofs, made by
#    `benchmarks/bench_fem_reference.py`) and (b) at the zone's scatterers
#    (their reference positions) against the `accurate` preset;
# 2. the scatterer density (`SamplesPerCell`): envelope SNR against the 1.913 of
#    fully developed speckle, and the time of the scatterer and B-mode stages.
#
# The full tables are `benchmarks/bench_fem.py` (docs/bench-fem.md) and
# `benchmarks/bench_imaging.py`; this runs in about a minute. Times are single
# runs on a shared machine: indicative only, never asserted.

# %%
import os
import time
import warnings
from dataclasses import replace

os.environ.setdefault("MPLBACKEND", "Agg")

from sonofem import notebook  # noqa: E402  (first: Jupyter compatibility, off-screen 3D)

# isort: split
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import fem  # noqa: E402
import phantoms  # noqa: E402
from imaging import metrics  # noqa: E402
from sonofem import analysis, pipeline  # noqa: E402

ROOT = notebook.REPO_ROOT
OUT = notebook.output_dir()
START = time.perf_counter()

scene = phantoms.load_scene(ROOT / "examples" / "thesis_homogeneous.json")
scene = replace(scene, fem=replace(scene.fem, model="linear"))  # the linear model's accuracy
reference = np.load(ROOT / "tests" / "data" / "fem_reference_thesis.npz")
DEPTH_MM = float(reference["depth_mm"])  # 2.5 mm
ref_points = reference["homogeneous_points_mm"]
ref_u = reference["homogeneous_displacement_mm"]
ref_force = float(reference["homogeneous_force_n"])

# %% [markdown]
# ## Deformation model: time against displacement error

# %%
CONFIGS = [("P1", "fast"), ("P1", "balanced"), ("P2", "fast"), ("P2", "balanced"),
           ("TH", "fast"), ("TH", "balanced"), ("P2", "accurate")]


def with_fem(element, preset):
    """The scene with another element and preset."""
    return replace(scene, fem=replace(scene.fem, element=element, preset=preset))


solves = {}
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    for element in ("P1", "P2", "TH"):  # form compilation (cached on disk) is not timed
        fem.solve(with_fem(element, "fast"), depths=DEPTH_MM)
    for element, preset in CONFIGS:
        start = time.perf_counter()
        deformation = fem.solve(with_fem(element, preset), depths=DEPTH_MM)
        solves[element, preset] = (time.perf_counter() - start, deformation)
for message in sorted({str(w.message) for w in caught}):
    print("warning:", message)  # P1's locking warning: that is what is measured

# The zone's scatterers in the deformed frame, at their reference positions.
finest = solves["P2", "accurate"][1]
frame = pipeline.simulate(scene, deformation=finest)
born = analysis.reference_positions_mm(scene.grid, frame.scatterers)
u_finest = finest.displacement_at(born)

results = {}
print(f"{'element':7s} {'preset':9s} {'dofs':>7s} {'solve s':>8s} {'max err um':>10s} "
      f"{'rms um':>7s} {'at scatterers um':>16s} {'force N':>8s} {'vs ref':>7s}")
for (element, preset), (seconds, d) in solves.items():
    err = np.linalg.norm(d.displacement_at(ref_points) - ref_u, axis=1)
    err_scat = np.linalg.norm(d.displacement_at(born) - u_finest, axis=1)
    results[element, preset] = {
        "dofs": d.dofs, "seconds": seconds, "max_um": 1e3 * err.max(),
        "rms_um": 1e3 * np.sqrt(np.mean(err**2)), "scatterers_max_um": 1e3 * err_scat.max(),
        "force_n": d.reaction_force_n,
    }
    r = results[element, preset]
    print(f"{element:7s} {preset:9s} {r['dofs']:7d} {seconds:8.2f} {r['max_um']:10.1f} "
          f"{r['rms_um']:7.1f} {r['scatterers_max_um']:16.1f} {r['force_n']:8.3f} "
          f"{r['force_n'] / ref_force - 1:+7.1%}")
print(f"reference: {int(reference['homogeneous_dofs'])} dofs, force {ref_force:.3f} N, "
      f"converged to {1e3 * float(reference['homogeneous_convergence_mm']):.0f} um")

# %%
# Refining the P2 mesh converges: fast > balanced in error against the stored
# reference, and the balanced default meets its 50 um target in the zone; ours:
# about 88 and 20 um. The stored reference (h_min 0.2 mm) is itself off by about
# 20-25 um at the footprint's rim, where the strain is singular, so the accurate
# preset (h_min 0.0625 mm, finer than the reference there) cannot do better than
# that against it: ours 24 um. Its own error, 7.3 um, is measured against a
# 374k-dof reference with h_min 0.03 mm in docs/bench-tradeoff.md.
p2 = [results["P2", p]["max_um"] for p in ("fast", "balanced", "accurate")]
assert p2[0] > p2[1] and p2[0] > p2[2], p2
assert p2[1] < 50.0, p2
assert p2[2] < 25.0 + 7.3, p2  # the reference's rim error plus accurate's own
# Linear tetrahedra lock at nu = 0.49: P1 is several times worse than P2 on the
# same mesh and too stiff (force over the reference by tens of percent; ours
# +45 % on the balanced mesh, docs/bench-fem.md).
for preset in ("fast", "balanced"):
    assert results["P1", preset]["max_um"] > 3 * results["P2", preset]["max_um"], results
    assert results["P1", preset]["force_n"] > 1.2 * ref_force, results
# P2 and Taylor-Hood forces converge to the reference's 0.886 N: within 5 %.
for key in (("P2", "balanced"), ("P2", "accurate"), ("TH", "balanced")):
    assert abs(results[key]["force_n"] / ref_force - 1) < 0.05, (key, results[key])
# Finer meshes have more unknowns (deterministic, unlike the times).
assert results["P2", "fast"]["dofs"] < results["P2", "balanced"]["dofs"] < results[
    "P2", "accurate"]["dofs"]

# %% [markdown]
# ## Scatterer density: speckle statistics against time
#
# The reference frame (no deformation) of the same scene with `SamplesPerCell`
# from 1 to 243, measured in the homogeneous region above the inclusion
# (depth 1-9 mm, |lateral| <= 5 mm). Scatterers per resolution cell =
# SamplesPerCell / CellDim^3 x the PSF's resolution-cell volume.

# %%
SAMPLES = [1, 3, 9, 27, 81, 243]
density = {}
for n in SAMPLES:
    s = replace(scene, grid=replace(scene.grid, samples_per_cell=n))
    pipeline.simulate(s, deform=False, depth_mm=0.0)  # builds and caches the dart tile
    fr = pipeline.simulate(s, deform=False, depth_mm=0.0)  # probe on the surface
    img = fr.image
    rows = (img.rf_depth_mm >= 1.0) & (img.rf_depth_mm <= 9.0)
    cols = np.abs(img.rf_lateral_mm) <= 5.0
    region = img.envelope[np.ix_(rows, cols)]
    per_cell = n / scene.grid.cell_dim_mm**3 * img.psf.resolution_cell_volume_mm3
    density[n] = {
        "scatterers": len(fr.scatterers), "per_resolution_cell": per_cell,
        "snr": metrics.envelope_snr(region),
        "log_std_db": metrics.log_envelope_std_db(region) if region.min() > 0 else np.nan,
        "seconds": fr.timings_s["scatterers"] + fr.timings_s["bmode"],
    }
    d = density[n]
    print(f"SamplesPerCell {n:3d}: {d['scatterers']:7d} scatterers, "
          f"{per_cell:6.1f} per resolution cell, SNR {d['snr']:.3f}, "
          f"std(20 log A) {d['log_std_db']:.2f} dB, {1e3 * d['seconds']:6.1f} ms")

# %%
# Fully developed speckle at >= ~10 scatterers per resolution cell
# (shared/reference/imaging-notes.md): SNR 1.913, std(20 log10 A) 5.57 dB; within
# 8 % (one frame, a few hundred speckle spots).
for n in SAMPLES:
    if density[n]["per_resolution_cell"] >= 10:
        assert abs(density[n]["snr"] / metrics.RAYLEIGH_SNR - 1) < 0.08, (n, density[n])
        assert abs(density[n]["log_std_db"] / metrics.RAYLEIGH_LOG_STD_DB - 1) < 0.08, density[n]
# Too few scatterers: not fully developed, the envelope SNR falls well below Rayleigh
# (imaging-notes: 0.8 per resolution cell gave 1.1-1.3).
sparsest = density[SAMPLES[0]]
assert sparsest["per_resolution_cell"] < 2 and sparsest["snr"] < 1.6, sparsest
# The scatterer count is SamplesPerCell times the zone's volume (12 x 1 x 15 mm^3
# of 1 mm^3 cells); only the 30 half cells at the lateral borders vary, each by
# at most a binomial(n, 1/2): within 3 sigma = 3 sqrt(30 n / 4).
for n in SAMPLES:
    assert abs(density[n]["scatterers"] - n * 180) <= 3 * np.sqrt(7.5 * n), (n, density[n])

# %% [markdown]
# At the thesis's SamplesPerCell = 27 with the default PSF (7.5 MHz, sigma 0.05 x 0.17
# x 0.35 mm) there are only about 1.2 scatterers per resolution cell: the speckle
# is *not* fully developed (SNR about 1.3 instead of 1.91). About 250 per cell
# (10 per resolution cell) would be needed, at 9x the scatterers and still only
# tens of ms per frame.

# %%
fig, axes = plt.subplots(1, 2, figsize=(10, 4))
ax = axes[0]
for element, marker in (("P1", "o"), ("P2", "s"), ("TH", "^")):
    keys = [k for k in results if k[0] == element]
    ax.loglog([results[k]["seconds"] for k in keys], [results[k]["max_um"] for k in keys],
              marker + "-", label=element)
    for k in keys:
        ax.annotate(k[1], (results[k]["seconds"], results[k]["max_um"]), fontsize=7,
                    textcoords="offset points", xytext=(4, 4))
ax.axhline(50, color="grey", ls="--", lw=1, label="50 um target")
ax.set_xlabel("solve time (s)")
ax.set_ylabel("max displacement error in the zone (um)")
ax.set_title("deformation model, homogeneous scene, 2.5 mm", fontsize=9)
ax.legend(fontsize=8)
ax.grid(alpha=0.3, which="both")
ax = axes[1]
per_cell = [density[n]["per_resolution_cell"] for n in SAMPLES]
ax.semilogx(per_cell, [density[n]["snr"] for n in SAMPLES], "o-", label="envelope SNR")
ax.axhline(metrics.RAYLEIGH_SNR, color="grey", ls="--", lw=1, label="Rayleigh 1.913")
for n, x in zip(SAMPLES, per_cell, strict=True):
    ax.annotate(f"{n}/cell", (x, density[n]["snr"]), fontsize=7, textcoords="offset points",
                xytext=(4, -10))
ax.set_xlabel("scatterers per resolution cell")
ax.set_ylabel("envelope SNR")
ax.set_ylim(0, 2.3)
twin = ax.twinx()
twin.semilogx(per_cell, [1e3 * density[n]["seconds"] for n in SAMPLES], "s:", color="C3",
              label="scatterers + B-mode time")
twin.set_ylabel("time (ms)", color="C3")
ax.legend(fontsize=8, loc="lower right")
ax.set_title("scatterer density (SamplesPerCell)", fontsize=9)
fig.tight_layout()
fig.savefig(OUT / "speed_accuracy.png", dpi=100)
plt.close(fig)

# %%
print(f"notebook 03 done in {time.perf_counter() - START:.1f} s; figures in {OUT}")
