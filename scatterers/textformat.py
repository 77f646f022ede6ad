"""Text of number tables: C++'s default stream format (``%g``) or exact ``%.17g``.

SCUS writes its text files with C++'s default ``std::ostream`` formatting, which
is ``printf("%g")``: 6 significant digits, trailing zeros removed, exponent form
below 1e-4 and from 1e6 up. ``precision="full"`` writes ``%.17g``, which
round-trips every float64 exactly.

``%g`` into bytes (:func:`format_block_bytes`, what the files are written with) is
vectorised with NumPy (:mod:`scatterers.gformat`: 16-byte records, the zeros removed):
36 vs 94 ms of CPU for 648k numbers against one C-level ``%`` call per block, which
:func:`iter_table_text` and ``precision="full"`` still use (about 0.15 us per number,
2.3x faster than ``numpy.savetxt``).
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from scatterers.gformat import format_g_bytes

PRECISIONS = ("scus", "full")
#: Rows formatted per ``%`` call (bounds the temporary Python floats to ~20 MB).
BLOCK_ROWS = 1 << 16
_SPEC = {"scus": "%g", "full": "%.17g"}


def check_precision(precision: str) -> str:
    """Return ``precision`` if it is one of :data:`PRECISIONS`, else raise ``ValueError``."""
    if precision not in PRECISIONS:
        raise ValueError(
            f"precision must be one of {', '.join(PRECISIONS)} (scus: 6 significant digits "
            f"as SCUS writes; full: 17, exact), got {precision!r}"
        )
    return precision


def iter_table_text(table: np.ndarray, precision: str = "scus") -> Iterator[str]:
    r"""Text of the rows of ``table``, block by block.

    Parameters
    ----------
    table : (N, C) array_like of float
    precision : {"scus", "full"}
        ``scus``: ``%g`` (6 significant digits, C++'s default stream format, as
        SCUS writes); ``full``: ``%.17g`` (exact round trip).

    Yields
    ------
    str
        Rows of numbers separated by one space, each row ending in ``\n``.
    """
    spec = _SPEC[check_precision(precision)]
    table = np.asarray(table, dtype=np.float64)
    if table.ndim != 2:
        raise ValueError(f"expected a 2-D table of numbers, got shape {table.shape}")
    n, c = table.shape
    row = " ".join([spec] * c) + "\n"
    for start in range(0, n, BLOCK_ROWS):
        block = table[start : start + BLOCK_ROWS]
        yield (row * len(block)) % tuple(block.ravel().tolist())


def format_block_bytes(table: np.ndarray, precision: str = "scus") -> bytes:
    """ASCII bytes of the rows of ``table`` (at most :data:`BLOCK_ROWS` rows: one ``%`` call).

    The same characters as :func:`iter_table_text`; ``scus`` through
    :func:`scatterers.gformat.format_g_bytes` (any number of rows).
    """
    spec = _SPEC[check_precision(precision)].encode()
    table = np.asarray(table, dtype=np.float64)
    if table.ndim != 2:
        raise ValueError(f"expected a 2-D table of numbers, got shape {table.shape}")
    if precision == "scus":
        return format_g_bytes(table)
    row = b" ".join([spec] * table.shape[1]) + b"\n"
    return (row * len(table)) % tuple(table.ravel().tolist())


def format_table(table: np.ndarray, precision: str = "scus") -> str:
    """The whole text of :func:`iter_table_text` as one string."""
    return "".join(iter_table_text(table, precision))


def format_row(values, precision: str = "scus") -> str:
    """One row (no newline): ``values`` separated by one space."""
    spec = _SPEC[check_precision(precision)]
    return " ".join(spec % float(v) for v in values)
