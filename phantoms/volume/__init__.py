"""Image volumes as phantoms: labelled tissue maps and SCUS's DICOM weighting.

- ``voxels``: :class:`VoxelArray` (an image and its voxel -> mm affine),
  :class:`LabelMaterial`, :class:`LabelVolume` (GeomObj ``Volume``),
  :class:`ScusDicomWeighting` (``WeightingObject`` ``Dicom``)
- ``files``: reading DICOM series, NIfTI, npy and HDF5 images
- ``kernels``: numba trilinear/nearest lookups for large queries
- ``shared``: a volume read once per node under MPI (shared memory)
- ``keys``: the scene keys of image volumes (called by :mod:`phantoms.load`)
- ``summary``: the ``sonofem validate`` lines of a volume
"""
