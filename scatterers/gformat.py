r"""``printf("%g")`` of a table of numbers, vectorised with NumPy: the bytes SCUS writes.

The same bytes as ``(b"%g %g ...\n" * rows) % numbers`` (C++'s default stream
format, which SCUS's text files use; :mod:`scatterers.textformat`), at 2.5x less CPU
time (docs/scus-scenes.md, "Speed"). Every number gets a 16-byte record: the sign and
the ``0.000`` prefix of numbers below 1 in the first 8 bytes, the 6 significant digits
(trailing zeros removed), the decimal point and the separator in the last 8, the unused
bytes 0; the file's text is the records' bytes without the zeros.

The 6 digits are ``m = rint(|v| 10^(5 - x))`` with ``x`` the decimal exponent, exact
but for one rounding of the product (half an ulp of ``m``, below 1e-10). Numbers whose
``m`` is within 1e-6 of a tie (the exact binary value decides), numbers that ``%g``
writes with an exponent (below 1e-4, from 1e6 up after rounding) and infinities and NaN
are formatted by Python's ``%g`` one by one; a block where they are more than
:data:`FALLBACK_SHARE` of the numbers is formatted by Python's ``%`` whole.
"""

from __future__ import annotations

import numpy as np

BLOCK_NUMBERS = 1 << 14
"""Numbers formatted per vector pass. Blocks of 2^14 numbers (128 KiB per float64 array)
took 38 ms of CPU for 648k numbers, 2^15 and more 90-100 ms (fresh pages for every
temporary array once it is above glibc's 128 KiB mmap threshold)."""
FALLBACK_SHARE = 0.05
_U = np.uint64
#: "%03d" of 0..999 as little-endian bytes (the first digit in the lowest byte)
_DIGITS3 = np.array([int.from_bytes(b"%03d" % i, "little") for i in range(1000)], dtype=_U)
#: trailing zeros of "%03d" of 0..999
_ZEROS3 = np.array([3 - len(f"{i:03d}".rstrip("0")) for i in range(1000)], dtype=np.int8)
#: the low ``k`` bytes, k = 0..8
_KEEP = np.array([(1 << (8 * k)) - 1 for k in range(9)], dtype=_U)
_SHIFT = np.array([8 * k for k in range(9)], dtype=_U)
# The point after p digits (p = 1..5), index 7: no point. The digits above byte p move up
# one byte: (D & mask) | point | ((D >> right) << left).
_NO_POINT = 7
_P_MASK = np.array([(1 << (8 * p)) - 1 for p in range(7)] + [(1 << 64) - 1], dtype=_U)
_P_DOT = np.array([ord(".") << (8 * p) for p in range(7)] + [0], dtype=_U)
_P_RIGHT = np.array([8 * p for p in range(7)] + [56], dtype=_U)
_P_LEFT = np.array([8 * p + 8 for p in range(7)] + [0], dtype=_U)
# Sign and "0.", "0.0", "0.00", "0.000" for x = -1 .. -4; index 2 (x + 5) + negative,
# x = -5 .. 5 (x = -5: zero)
_PREFIX = np.array(
    [int.from_bytes((("-" if neg else "") + ("0." + "0" * (-x - 1) if x < 0 else "")).encode(),
                    "little") if x > -5 else (ord("-") if neg else 0)
     for x in range(-5, 6) for neg in (0, 1)], dtype=_U)
_POW10 = np.array([float(f"1e{k}") for k in range(11)])
_THRESHOLDS = np.array([float(f"1e{k}") for k in range(-4, 7)])


def format_g_bytes(table: np.ndarray) -> bytes:
    r"""ASCII bytes of the rows of ``table``, ``%g`` each, one space between, ``\n`` after.

    Parameters
    ----------
    table : (N, C) array_like of float

    Returns
    -------
    bytes
        Equal to ``(b" ".join([b"%g"] * C) + b"\n") * N % tuple(table.ravel())``.
    """
    table = np.asarray(table, dtype=np.float64)
    if table.ndim != 2:
        raise ValueError(f"expected a 2-D table of numbers, got shape {table.shape}")
    if table.shape[1] == 0:
        return b"\n" * len(table)
    rows = max(1, BLOCK_NUMBERS // table.shape[1])
    return b"".join(_block(table[start : start + rows]) for start in range(0, len(table), rows))


def _python(table: np.ndarray) -> bytes:
    row = b" ".join([b"%g"] * table.shape[1]) + b"\n"
    return (row * len(table)) % tuple(table.ravel().tolist())


def _block(table: np.ndarray) -> bytes:
    if not np.little_endian:  # the records' layout is little-endian
        return _python(table)
    n, c = table.shape
    v = table.ravel()
    a = np.abs(v)
    x = np.full(v.size, -5, dtype=np.int8)  # decimal exponent: -5 below 1e-4, 6 from 1e6
    for t in _THRESHOLDS:
        x += a >= t
    m = a * _POW10.take(5 - x, mode="clip")
    mr = np.rint(m)
    with np.errstate(invalid="ignore"):  # inf, nan: set aside (x is 6 or -5)
        odd = np.abs(np.abs(m - mr) - 0.5) < 1e-6  # near a tie: the exact value decides
    up = mr == 1e6  # 9.999995 -> 10
    x += up
    mr[up] = 1e5
    zero = a == 0
    odd |= (x < -4) | (x > 5) | (mr < 1e5) | (mr >= 1e6)
    odd &= ~zero
    bad = np.flatnonzero(odd)
    if bad.size > FALLBACK_SHARE * v.size:
        return _python(table)
    x[zero] = -5
    x[bad] = 0
    mr[bad] = 1e5
    mr[zero] = 0.0
    mi = mr.astype(np.int64)
    hi = mi // 1000
    lo = mi - hi * 1000
    digits = _DIGITS3.take(hi) | (_DIGITS3.take(lo) << _U(24))
    zeros_lo = _ZEROS3.take(lo)
    significant = 6 - np.where(zeros_lo == 3, 3 + _ZEROS3.take(hi), zeros_lo)
    x1 = x + 1
    keep = np.maximum(significant, x1)  # the integer part's zeros stay
    keep[zero] = 1
    digits &= _KEEP.take(keep)
    point = (x >= 0) & (significant > x1)
    p = np.where(point, x1, _NO_POINT)
    digits = ((digits & _P_MASK.take(p)) | _P_DOT.take(p)
              | ((digits >> _P_RIGHT.take(p)) << _P_LEFT.take(p)))
    sep = np.full((n, c), ord(" "), dtype=_U)
    sep[:, -1] = ord("\n")
    digits |= sep.ravel() << _SHIFT.take(keep + point)
    rec = np.empty((v.size, 2), dtype=_U)
    rec[:, 0] = _PREFIX.take(2 * (x + 5) + np.signbit(v))
    rec[:, 1] = digits
    for i in bad.tolist():
        text = b"%g" % v[i] + (b"\n" if i % c == c - 1 else b" ")
        word = int.from_bytes(text, "little")
        rec[i] = (word & 0xFFFFFFFFFFFFFFFF, word >> 64)
    out = rec.view(np.uint8).ravel()
    return out[out != 0].tobytes()
