"""sonofem: B-mode ultrasound of soft tissue deformed by the probe.

The pipeline joins :mod:`phantoms` (the scene), :mod:`fem` (the deformation),
:mod:`scatterers` (what scatters and where it moved) and :mod:`imaging` (the
B-mode image). Importing this package does not import dolfinx.
"""

__version__ = "0.1.0"
