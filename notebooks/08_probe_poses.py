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
# # Probe poses: turned, rocked and fanned probes with real contact (issue 16)
#
# `AcquisitionZone.Rotation` as a list of rotations about world axes: the base pose,
# a turn on the skin (about y), a rock or fan (about a horizontal axis). `FEM.Patch`
# chooses how the probe presses: `"prescribed"` imposes the footprint's displacement
# (the face's plane for a tilted probe), `"contact"` solves unilateral frictionless
# contact with the rigid face rounded by `FEM.EdgeRadius` (the patch is part of the
# solution). A small block keeps each solve to seconds; the figures go to
# `$SONOFEM_NOTEBOOK_OUT` (default `notebooks/_out`).

# %%
import warnings

from sonofem import notebook  # (first: Jupyter compatibility, off-screen 3D)

# isort: split
import matplotlib.pyplot as plt  # noqa: E402
from mpi4py import MPI  # noqa: E402

import fem  # noqa: E402
import phantoms  # noqa: E402

OUT = notebook.output_dir()
BASE = {"Angle": -90, "Axis": {"x": 0, "y": 0, "z": 1}}


def block(rotation, patch, radius=1.0):
    """16 x 8 x 16 mm block (E 10 kPa, nu 0.3) under a 6 x 2 mm face at the top centre."""
    return phantoms.parse_scene({
        "Grid": {"Dimension": {"x": 16, "y": 8, "z": 16}, "CellDim": 1, "SamplesPerCell": 1,
                 "WeightingObject": {"Type": "Phantom", "GeomObj": [],
                                     "Background": {"Value": 1, "E": 10, "nu": 0.3}}},
        "AcquisitionZone": {"Dimension": {"Width": 6, "Height": 1, "Depth": 4},
                            "Position": {"x": 8, "y": 8, "z": 8}, "Rotation": rotation},
        "FEM": {"Preset": "fast", "Footprint": {"Width": 6, "Height": 2}, "Patch": patch,
                "EdgeRadius": radius, "Resolution": 2.0,
                "Model": "linear"},  # both patches on the linear block (contact is linear)
    })


# %% [markdown]
# ## What `validate` prints for a turned and rocked probe

# %%
from phantoms.summary import summary  # noqa: E402

pose = [BASE, {"Angle": 30, "Axis": {"x": 0, "y": 1, "z": 0}},
        {"Angle": 15, "Axis": {"x": 1, "y": 0, "z": 0}}]
print("\n".join(line for line in summary(block(pose, "contact")).splitlines()
                if line.startswith(("zone", "probe", "pose", "footprint"))))

# %% [markdown]
# ## Rocking: the contact patch is the part of the face that touches
#
# 0.5 mm past first touch. The prescribed face holds the face's plane on the whole
# footprint, both ways: where the plane is still above the skin it pulls the tissue up.

# %%
rows = []
frames = {}
for deg in (0.0, 15.0, 30.0):
    rotation = [BASE, {"Angle": deg, "Axis": {"x": 1, "y": 0, "z": 0}}]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c = fem.solve(block(rotation, "contact"), depths=0.5, comm=MPI.COMM_SELF)
        p = fem.solve(block(rotation, "prescribed"), depths=0.5, comm=MPI.COMM_SELF)
    frames[deg] = c
    rows.append((deg, c.reaction_force_n, c.contact_width_mm, c.max_penetration_mm,
                 p.reaction_force_n))
print("rock deg | contact N | width mm | max penetration mm | prescribed N")
for r in rows:
    print(f"{r[0]:8g} | {r[1]:9.5f} | {r[2]:8.2f} | {r[3]:18.1e} | {r[4]:12.5f}")
# the patch shrinks as the probe rocks, and no node enters the face by more than 1e-6 mm
assert rows[0][2] > rows[1][2] > rows[2][2] > 0
assert all(r[3] <= 1e-6 for r in rows)

# %% [markdown]
# ## The contact pressure along the lateral axis
#
# Nodal pressures of the touching top nodes (P2: vertices and edge midpoints carry
# different nodal values, hence the two bands). The level probe is solved on a quarter
# of the block (its symmetry planes), so its samples cover lateral >= 0 only; the rocked
# probe touches with its low end (+3 mm).

# %%
fig, ax = plt.subplots(figsize=(6, 3.5))
for deg, c in frames.items():
    s = c.pressure_samples  # reference x, y, z (mm) and nodal pressure (N/mm^2)
    zone = block([BASE, {"Angle": deg, "Axis": {"x": 1, "y": 0, "z": 0}}], "contact").zone
    lateral = zone.world_to_probe(s[:, :3])[:, 0]
    ax.plot(lateral, 1e3 * s[:, 3], ".", ms=3, label=f"rock {deg:g} deg")
ax.set_xlabel("lateral (mm)")
ax.set_ylabel("contact pressure (kPa)")
ax.legend()
fig.tight_layout()
fig.savefig(OUT / "probe_poses_pressure.png", dpi=120)
print(OUT / "probe_poses_pressure.png")
