"""``sonofem scatterers``: SCUS's job alone, the zone's scatterers to a file.

Started as lightly as SCUS: :func:`sonofem.cli.main` hands ``sonofem scatterers ...``
to :func:`build_parser` here before building the other sub-commands' parsers, and
nothing here imports dolfinx, matplotlib, h5py (unless ``--mode HDF5``) or numba
(unless the zone is large enough for its kernels to pay for their import, see
:data:`scatterers.backend.AUTO_NUMBA_MIN_SCATTERERS`).

From the console the process ends as soon as the file is written
(:func:`sonofem.cli.main`: no interpreter teardown, ~20 ms of CPU with NumPy loaded) and
glibc keeps freed memory for reuse (:func:`_keep_freed_memory`); called with ``argv``
(tests, notebooks) neither applies.

Text output (RAW, PROJECTED, SPACE) is streamed chunk by chunk
(:func:`scatterers.iter_chunks` -> :func:`scatterers.io.write_chunks`): the rows
:func:`scatterers.write` writes of the whole extraction, in the memory of one chunk,
in chunk order (docs/bench-scatterers.md: peak memory and time against SCUS).
"""

from __future__ import annotations

import argparse
from pathlib import Path

MODES = ("RAW", "PROJECTED", "SPACE", "NPZ", "HDF5")
STREAM_CHUNK_SCATTERERS = 1 << 15
"""Scatterers per streamed chunk. Measured (whole process, median of 5, against SCUS on
the same scenes): peak memory 46 MiB at 162k and 755k scatterers (2^18 chunks: 65 and
78 MiB; 2^16: 49 and 51 MiB; SCUS 49 and 69 MiB) for the same CPU time within the
machine's noise. The file holds the same scatterers whatever the chunk; their order
(each chunk's interior cells first) follows the chunks."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``sonofem scatterers`` on the parser ``p``."""
    from sonofem.cliargs import DeprecatedForce

    p.add_argument("scene", help="scene JSON file")
    p.add_argument("-o", "--output", help="output file (default: the scene's OutFile.Name)")
    p.add_argument("--mode", choices=MODES, help="override the scene's OutFile.Mode")
    p.add_argument(
        "--precision",
        choices=("scus", "full"),
        default="scus",
        help="text files: scus = 6 significant digits as SCUS writes (default), full = 17 (exact)",
    )
    p.add_argument("--overwrite", action="store_true", help="replace an existing file")
    p.add_argument("--force", action=DeprecatedForce, nargs="?", default=None,
                   help="deprecated name of --overwrite")
    p.add_argument("--lenient", action="store_true",
                   help='unknown scene keys are warnings, not errors (as "Lenient": true)')
    p.set_defaults(func=run, exit_at_once=True)


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``sonofem scatterers`` alone (what :func:`sonofem.cli.main` uses)."""
    p = argparse.ArgumentParser(
        prog="sonofem scatterers",
        description="SCUS's job alone: the zone's scatterers to a file")
    add_arguments(p)
    return p


def run(args) -> int:
    """Extract the scene's zone and write it (exit status 0)."""
    from phantoms import load_scene
    from sonofem.io.output import check_output_file, write_failed

    if getattr(args, "console", False):  # a process of its own (not tests, notebooks)
        _keep_freed_memory()
    scene = load_scene(args.scene, lenient=args.lenient)
    mode = (args.mode or scene.outfile.mode).upper()
    path = Path(args.output or scene.outfile.name)
    check_output_file(path, overwrite=args.overwrite)  # before the extraction
    try:
        count = _extract_and_write(scene, mode, path, args.precision)
    except OSError as exc:  # disk full, or the folder changed since the check
        raise write_failed(path, exc) from None
    print(f"{count} scatterers -> {path} ({mode})")
    return 0


def _keep_freed_memory() -> None:
    """glibc: serve the chunks' NumPy arrays (128 KiB - 2 MiB) from the heap and keep it.

    By default glibc maps every array of 128 KiB and more afresh and unmaps it when
    freed, so each chunk and each formatted block pays one page fault per 4 KiB it
    touches. With the mmap threshold at 32 MiB and the trim threshold at 64 MiB the freed
    memory is reused: measured at 162k scatterers, 7.3k instead of 9.5k page faults,
    CPU and wall 0.978x (median of 41 alternating pairs, load 13), the same peak memory.
    A C library without ``mallopt`` is left as it is.
    """
    try:
        import ctypes

        libc = ctypes.CDLL(None)
        libc.mallopt(-3, 1 << 25)  # M_MMAP_THRESHOLD
        libc.mallopt(-1, 1 << 26)  # M_TRIM_THRESHOLD
    except (OSError, AttributeError):
        pass


def _extract_and_write(scene, mode: str, path: Path, precision: str) -> int:
    import scatterers
    from scatterers.io import TEXT_MODES, write_chunks
    from scatterers.weighting import evaluate_weight

    grid, zone, weight = scene.grid, scene.zone, scene.phantom.weight
    if mode not in TEXT_MODES:  # NPZ / HDF5 keep the identities: the whole extraction
        scat = scatterers.extract(grid, zone, weight=weight)
        scatterers.write(path, scat, zone, mode, grid_dimension_mm=grid.dimension_mm,
                         precision=precision)
        return len(scat)

    def chunks():
        for positions, amplitudes, _, _ in scatterers.iter_chunks(
                grid, zone, chunk_scatterers=STREAM_CHUNK_SCATTERERS):
            if weight is not None:  # as extract: amplitude *= weight (the same bits)
                amplitudes *= evaluate_weight(weight, positions)
            yield positions, amplitudes

    _, count = write_chunks(path, chunks(), zone, mode, grid_dimension_mm=grid.dimension_mm,
                            precision=precision)
    return count
