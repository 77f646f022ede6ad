"""The probe and the mesh: footprint, faces, symmetry, graded axes, tagged tetrahedra.

- ``axes``: the graded tensor mesh's node axes (no dolfinx: the plan counts dofs)
- ``contact_band``: mesh axes refined where the rounded face touches
- ``grading``: graded 1-D node distributions
- ``probe``: Probe: the footprint on the top face
- ``probe_face``: the rigid face with rounded edges: what it prescribes, FEM.EdgeRadius
- ``slabs``: each MPI rank's slab of the tensor mesh's cells and points
- ``symmetry``: mirror symmetry of a scene about the probe's planes
- ``turn``: the mesh of a footprint turned about the surface normal
- ``volume``: Volume: the graded, material-tagged tetrahedral mesh
"""
