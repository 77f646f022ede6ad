"""sonofem: B-mode ultrasound of soft tissue deformed by the probe.

The pipeline joins :mod:`phantoms` (the scene), :mod:`fem` (the deformation),
:mod:`scatterers` (what scatters and where it moved) and :mod:`imaging` (the
B-mode image). Importing this package does not import dolfinx.
"""

import os as _os
import sys as _sys

__version__ = "0.1.0"


def _one_blas_thread_for_scatterers(argv) -> bool:
    """``sonofem scatterers`` (SCUS's job: no BLAS in it) runs OpenBLAS with one thread.

    OpenBLAS (Debian's ``libopenblas0-pthread``) starts a thread per core when NumPy loads;
    their idling cost the command 0.12 s of CPU per process (0.31 against 0.18-0.19 s CPU
    for the same 0.19-0.21 s wall, 162k scatterers, quiet machine, 5 runs each). Set before
    NumPy is first imported (the console script imports this package first); a user's own
    ``OPENBLAS_NUM_THREADS`` is kept. True when it applies.
    """
    name = _os.path.basename(argv[0]) if argv else ""
    if argv[1:2] == ["scatterers"] and name in ("sonofem", "__main__.py", "-m"):
        _os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
        return True
    return False


_one_blas_thread_for_scatterers(list(_sys.argv))
