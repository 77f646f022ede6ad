"""The files sonofem writes: frames, sequences, output folders, the scene's 3D view.

- ``frame``: ``frame.h5`` (arrays and provenance), ``bmode.png``, montages, the sweep's GIF
  and force-depth table (:func:`sonofem.io.frame.write_frame_h5`, ...)
- ``elastography``: an elastography sequence: ``sequence.h5``, strain PNGs, the B-mode/strain
  GIF (:func:`sonofem.io.elastography.write_sequence`)
- ``output``: output folders and files that never hold half-written results (staging folder
  renamed into place, checks before any work)
- ``view``: the 3D picture of a scene (``sonofem validate SCENE --view view.png``, pyvista)

Every file is written under a temporary name and renamed (:func:`phantoms.atomic.atomic_path`).
Importing this package imports none of its modules (``sonofem scatterers`` loads
``output`` alone, without h5py or matplotlib); none of them imports dolfinx
(tests/test_layout.py checks both). ``sonofem.frame_io`` and ``sonofem.elastography_io``
are the old names of ``frame`` and ``elastography``, deprecated aliases until sonofem 0.2.0.
"""
