"""A precomputed large-deformation (neo-Hookean) probe response for real-time frames.

- ``kernel``: numba kernel: weighted sum of snapshot lattices at points
- ``response``: ReducedResponse: probe-frame snapshots over (slide, depth), interpolated
- ``train``: the offline part: training and validation paths, estimate, budget
- ``cache``: the on-disk cache of trained responses
"""
