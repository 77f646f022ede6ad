"""Frames shared among MPI ranks: items divided round robin, results gathered in order.

Used after the one shared solve (or the precomputed probe response) by
:func:`sonofem.pipeline.sweep`, :func:`sonofem.realtime.probe_path_frames` and
:func:`sonofem.elastography.simulate_sequence`: rank ``r`` of ``N`` computes items
``r, r + N, ...`` and every rank gets the whole list, equal to the serial one.
"""

from __future__ import annotations

import dataclasses
import pickle


def share(comm, n: int, work, *, pack=None) -> list:
    """``[work(0), ..., work(n - 1)]``, each item computed by one rank of ``comm``.

    Parameters
    ----------
    comm : mpi4py communicator or None
        None or a single rank: everything here, in order.
    n : int
        Number of items.
    work : callable
        ``work(i)`` for ``i`` in ``range(n)``; its results must pickle after ``pack``.
    pack : callable, optional
        ``pack(result)``: what is sent to the other ranks (e.g. without the objects that
        do not pickle); the results a rank computed itself are returned as they are.

    Returns
    -------
    list
        ``n`` results, in order, on every rank.

    Raises
    ------
    Exception
        The first error of any rank, on every rank (no rank is left waiting for one
        that failed).
    """
    size, rank = (1, 0) if comm is None else (comm.size, comm.rank)
    if size == 1:
        return [work(i) for i in range(n)]
    mine, error = {}, None
    try:
        for i in range(rank, n, size):
            mine[i] = work(i)
        sent = {i: r if pack is None else pack(r) for i, r in mine.items()}
    except Exception as exc:  # noqa: BLE001 - re-raised below, on every rank
        error, sent = exc, {}
    parts = comm.allgather((sent, _portable(error)))
    if error is not None:
        raise error
    for _, other in parts:
        if other is not None:
            raise other  # another rank's error, as it was raised there
    done = {}
    for part, _ in parts:
        done.update(part)
    done.update(mine)
    return [done[i] for i in range(n)]


def _portable(error):
    """``error`` if it pickles, else a RuntimeError with its text (None stays None)."""
    if error is None:
        return None
    try:
        pickle.loads(pickle.dumps(error))
        return error
    except Exception:  # noqa: BLE001 - any unpicklable exception
        return RuntimeError(f"{type(error).__name__}: {error}")


@dataclasses.dataclass(frozen=True, eq=False)
class DeformationRecord:
    """What a frame's file records of its deformation, for a frame from another rank.

    Attributes
    ----------
    depth_mm : float
        Indentation, mm.
    reaction_force_n : float
        Probe force, N.
    file_attrs : dict
        The attributes :func:`sonofem.io.frame.write_frame_h5` writes for the deformation
        (``fem_model``, ``J_min``, ...), computed on the rank that had it; no displacement
        field (ranks that need ``displacement_at`` attach their own deformation).
    """

    depth_mm: float
    reaction_force_n: float
    file_attrs: dict

    @classmethod
    def of(cls, deformation) -> DeformationRecord:
        """The record of a ``fem`` deformation (linear, neo-Hookean or probe patch)."""
        from sonofem.io.frame import fem_attrs  # the one list of what a frame file records

        return cls(depth_mm=float(deformation.depth_mm),
                   reaction_force_n=float(deformation.reaction_force_n),
                   file_attrs=fem_attrs(deformation))


def portable_frame(frame):
    """``frame`` with its deformation replaced by a :class:`DeformationRecord` (pickles)."""
    if frame.deformation is None:
        return frame
    return dataclasses.replace(frame, deformation=DeformationRecord.of(frame.deformation))
