"""Text of number tables: C++'s default stream format (``%g``) or exact ``%.17g``.

SCUS writes its text files with C++'s default ``std::ostream`` formatting, which
is ``printf("%g")``: 6 significant digits, trailing zeros removed, exponent form
below 1e-4 and from 1e6 up. ``precision="full"`` writes ``%.17g``, which
round-trips every float64 exactly.

Formatting is one C-level ``%`` call per block of :data:`BLOCK_ROWS` rows (no
Python loop over rows or numbers): about 0.15 us per number, 2.3x faster than
``numpy.savetxt``. A NumPy byte-table formatter (digits from 1000-entry tables,
fixed-width records, padding removed at the end) was measured slower on this
machine (110 vs 93 ms of CPU for 648k numbers), so it is not used.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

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

    The same characters as :func:`iter_table_text`; formatting into ``bytes`` is ~8 %
    cheaper than into ``str`` and needs no encoding on the way to the file.
    """
    spec = _SPEC[check_precision(precision)].encode()
    table = np.asarray(table, dtype=np.float64)
    if table.ndim != 2:
        raise ValueError(f"expected a 2-D table of numbers, got shape {table.shape}")
    row = b" ".join([spec] * table.shape[1]) + b"\n"
    return (row * len(table)) % tuple(table.ravel().tolist())


def format_table(table: np.ndarray, precision: str = "scus") -> str:
    """The whole text of :func:`iter_table_text` as one string."""
    return "".join(iter_table_text(table, precision))


def format_row(values, precision: str = "scus") -> str:
    """One row (no newline): ``values`` separated by one space."""
    spec = _SPEC[check_precision(precision)]
    return " ".join(spec % float(v) for v in values)
