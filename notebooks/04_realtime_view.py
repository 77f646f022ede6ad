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
# # Real-time view: slide and push the probe, see the B-mode
#
# The thesis's deformation step took about 16 s per image. Here the block's response
# to the probe is precomputed once (factorised stiffness, condensed onto the top
# surface; cached on disk in `$SONOFEM_CACHE_DIR` or `~/.cache/sonofem`), so a new
# depth or lateral position costs a small dense solve, a superposition, the scatterer
# update and the B-mode: milliseconds.
#
# In Jupyter with `ipywidgets`, the last cell shows two sliders. Run as a script,
# it renders a few positions to PNG in `$SONOFEM_NOTEBOOK_OUT` (default
# `notebooks/_out`) and checks the per-frame time.

# %%
import os
import time
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

import h5py  # noqa: F401  (before dolfinx: the two must share one HDF5)
import numpy as np

import imaging
import phantoms
from sonofem import notebook, realtime

T0 = time.perf_counter()
ROOT = notebook.REPO_ROOT
scene = phantoms.load_scene(ROOT / "examples" / "thesis_homogeneous.json")
# P2, 0.5 mm under the probe; linear: the real-time response is the linear model's
scene = replace(scene, fem=replace(scene.fem, preset="fast", model="linear"))
STEP_MM = 0.5
OFFSETS_MM = np.arange(-3.0, 3.0 + 1e-9, STEP_MM)  # lateral slide of the probe, mm
MAX_DEPTH_MM = 2.5

# %% [markdown]
# The precompute (about 10 s the first time, a fraction of a second from
# the cache afterwards):

# %%
start = time.perf_counter()
response = realtime.probe_response(scene, OFFSETS_MM, max_depth_mm=MAX_DEPTH_MM)
print(f"response: {response.dofs:,} dofs, {response.compliance.shape[0]} top dofs, "
      f"{response.nbytes / 1e6:.0f} MB, from cache: {response.from_cache}, "
      f"{time.perf_counter() - start:.1f} s")


# %%
def render(depth_mm: float = 2.0, lateral_mm: float = 0.0):
    """The deformed frame with the probe ``lateral_mm`` off the scene's position, ``depth_mm`` in.

    ``lateral_mm`` is rounded to the path step (the footprint edges must be mesh nodes).
    """
    lateral = STEP_MM * round(float(lateral_mm) / STEP_MM)
    centre = realtime.footprint_centres(scene, [lateral])[0]
    return realtime.frame_at(scene, response, centre, float(depth_mm))


def show(frame, ax=None):
    """Draw a frame's B-mode (dB) with mm axes on a matplotlib axis."""
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(4, 5))
    img = frame.image
    extent = (img.lateral_mm[0], img.lateral_mm[-1], img.depth_mm[-1], img.depth_mm[0])
    ax.imshow(img.bmode_db, cmap="gray", extent=extent, vmin=-img.settings.dynamic_range_db,
              vmax=0)
    force = 0.0 if frame.force_n is None else frame.force_n
    ax.set_title(f"depth {frame.depth_mm:.2f} mm, force {force:.2f} N")
    ax.set_xlabel("lateral (mm)")
    ax.set_ylabel("depth (mm)")
    return ax


# %%
def interactive():
    """Sliders for depth and lateral position (needs ipywidgets); None without it."""
    try:
        import ipywidgets
    except ImportError:
        print("ipywidgets is not installed: call show(render(depth_mm, lateral_mm))")
        return None
    return ipywidgets.interact(
        lambda depth_mm, lateral_mm: show(render(depth_mm, lateral_mm)),
        depth_mm=ipywidgets.FloatSlider(value=1.0, min=0.0, max=MAX_DEPTH_MM, step=0.1),
        lateral_mm=ipywidgets.FloatSlider(value=0.0, min=OFFSETS_MM[0], max=OFFSETS_MM[-1],
                                          step=STEP_MM),
    )


# %%
def render_to_png(out_dir, cases=((0.0, 0.0), (1.0, -3.0), (2.5, 0.0), (2.5, 3.0))):
    """Render (depth, lateral) cases to PNG; return the per-frame times in s."""
    out = Path(out_dir)
    times = []
    for depth, lateral in cases:
        start = time.perf_counter()
        frame = render(depth, lateral)
        times.append(time.perf_counter() - start)
        imaging.save_png(frame.image, out / f"realtime_d{depth:.1f}_x{lateral:+.1f}.png",
                         title=f"depth {depth} mm, lateral {lateral:+} mm")
    return np.array(times)


# %% [markdown]
# The condensed force at the scene's own position against the pipeline's full solve
# (its symmetric quarter model: a different mesh of the same sizes, so close but not
# equal; 0.03 % apart in `docs/bench-realtime.md`):

# %%
def force_check(depth_mm=2.5):
    """(condensed, pipeline) reaction force in N at the scene's position."""
    import fem

    condensed = render(depth_mm, 0.0).force_n
    return condensed, fem.solve(scene, depths=depth_mm).reaction_force_n


# %%
if "get_ipython" in globals():  # in Jupyter: the sliders
    interactive()
else:  # as a script: a few frames to PNG, and the checks
    render(1.0, 0.0)  # warm-up (imports, PSF kernels)
    out_dir = notebook.output_dir()
    times = render_to_png(out_dir)
    print(f"per-frame time: median {1e3 * np.median(times):.1f} ms, max {1e3 * times.max():.1f} ms "
          f"({len(times)} frames, PNGs in {out_dir})")
    # speed is not asserted here (a shared machine is noisy): the 40 ms target is
    # benchmarked in benchmarks/bench_realtime.py and recorded in docs/benchmarks.md
    f_condensed, f_full = force_check()
    print(f"force at 2.5 mm: condensed {f_condensed:.4f} N, pipeline {f_full:.4f} N")
    assert abs(f_condensed / f_full - 1.0) < 0.01  # same sizes, different mesh: within 1 %
    print(f"done in {time.perf_counter() - T0:.1f} s")
