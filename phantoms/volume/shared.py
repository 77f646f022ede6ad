"""An image volume read once per node under MPI: the other ranks map it (shared memory).

Under ``mpirun`` every rank loads the scene. A labelled volume (a 512 x 512 x 300 label map
is 79 MB as uint8; a CT volume in float32 four times that) would then be read, decoded
and held once per rank. :func:`read_once_per_node` reads it on the first rank of each node
only, into an MPI-3 shared-memory window (``MPI.Win.Allocate_shared`` on the node's
communicator); the node's other ranks map that memory read-only. Serial runs, and runs
where mpi4py was not imported or MPI not initialised, read as before: this module imports
no MPI of its own accord and no dolfinx.
"""

from __future__ import annotations

import sys
from dataclasses import replace

import numpy as np

_WINDOWS = []
"""The shared windows in use (kept alive with the arrays that map them)."""


def _world():
    """``MPI.COMM_WORLD`` when mpi4py is loaded, MPI initialised and there are ranks."""
    mpi = sys.modules.get("mpi4py.MPI")
    if mpi is None or not mpi.Is_initialized() or mpi.Is_finalized():
        return None, None
    world = mpi.COMM_WORLD
    return (mpi, world) if world.size > 1 else (None, None)


def read_once_per_node(read):
    """``read()`` on one rank per node; the node's other ranks share its array.

    Parameters
    ----------
    read : callable
        Returns an object with a ``data`` ndarray field (a dataclass such as
        :class:`phantoms.volume.files.RawVolume`); may raise.

    Returns
    -------
    The object ``read()`` returned; on the node's other ranks the same object with
    ``data`` a read-only view of the node's shared copy.

    Notes
    -----
    A failure on the reading rank (a missing or bad file) makes every rank of the node
    call ``read()`` itself, so each raises the same error (a collective call cannot be
    left waiting).
    """
    mpi, world = _world()
    if mpi is None:
        return read()
    node = world.Split_type(mpi.COMM_TYPE_SHARED)
    try:
        if node.size == 1:
            return read()
        value, failed = None, False
        if node.rank == 0:
            try:
                value = read()
            except Exception:  # noqa: BLE001 - re-raised below, on every rank
                failed = True
        if node.bcast(failed, root=0):
            return read()  # raises: on the reading rank again, on the others the same
        data = np.ascontiguousarray(value.data) if node.rank == 0 else None
        meta = node.bcast((replace(value, data=None), data.shape, data.dtype.str)
                          if node.rank == 0 else None, root=0)
        head, shape, dtype = meta
        nbytes = int(np.prod(shape)) * np.dtype(dtype).itemsize
        win = mpi.Win.Allocate_shared(nbytes if node.rank == 0 else 0, 1, comm=node)
        buf, _ = win.Shared_query(0)
        shared = np.ndarray(shape, dtype=dtype, buffer=buf)
        if node.rank == 0:
            shared[...] = data
        node.Barrier()
        shared.setflags(write=False)
        _WINDOWS.append(win)
        return replace(head, data=shared)
    finally:
        node.Free()
