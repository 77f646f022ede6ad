r"""``printf("%g")`` of a table of numbers, vectorised with NumPy: the bytes SCUS writes.

The same bytes as ``(b"%g %g ...\n" * rows) % numbers`` (C++'s default stream
format, which SCUS's text files use; :mod:`scatterers.textformat`) at 38 % of the CPU
time: 36 vs 94 ms for the 648k numbers of a 162k-scatterer SPACE file (median of 7,
machine at load 12; docs/scus-scenes.md, "Speed"). Every number gets a 16-byte record: the sign
and the ``0.000`` prefix of numbers below 1 in the first 8 bytes; the 6 significant
digits (trailing zeros removed), the decimal point and the separator in the last 8;
the unused bytes 0. The file's text is the records' bytes without the zeros.

The decimal exponent ``x`` comes from the binary one (the float's exponent bits) and one
comparison;
the 6 digits are ``m = rint(|v| 10^(5 - x))``, exact but for one rounding of the
product (half an ulp of ``m``, below 1e-10); the digits, with the point inserted, are
read from two tables of 3-digit groups. Numbers whose ``m`` is within 1e-6 of a tie
(the exact binary value decides), numbers that ``%g`` writes with an exponent (below
1e-4, from 1e6 up after rounding), infinities and NaN are formatted by Python's ``%g``
one by one; a block where they are more than :data:`FALLBACK_SHARE` of the numbers is
formatted by Python's ``%`` whole.
"""

from __future__ import annotations

import functools

import numpy as np

BLOCK_NUMBERS = 1 << 14
"""Numbers formatted per vector pass. For 648k numbers, blocks of 2^14 numbers (128 KiB per
float64 array) took 38 ms of CPU, 2^15 60-75 ms (fresh pages for the temporary arrays
above glibc's 128 KiB mmap threshold), 2^11 70-77 ms (the per-call cost of NumPy's ~40
operations)."""
FALLBACK_SHARE = 0.05
_U = np.uint64
_K_MIN, _K_MAX = -20, 25  # binary exponents around the fixed-notation decades


def _exponent_tables() -> tuple[np.ndarray, np.ndarray]:
    """x0 = floor(log10 2^k) and the double nearest 10^(x0 + 1), per biased exponent k + 1023.

    ``|v|`` in [2^k, 2^(k + 1)) spans less than a decade: its decimal exponent is x0, or
    x0 + 1 from 10^(x0 + 1) on. x0 from the digits of 2^k (no power of 2 above 1 is a
    power of 10): ``len(str(2^k)) - 1`` for k >= 0, ``-len(str(2^-k))`` below. Outside
    ``_K_MIN .. _K_MAX`` (exponent form; zero, subnormals, inf, NaN) x0 is -100 or 100.
    """
    x0 = np.full(2048, -100, dtype=np.int8)
    x0[_K_MAX + 1024 :] = 100
    nxt = np.full(2048, np.inf)
    for k in range(_K_MIN, _K_MAX + 1):
        x = len(str(2**k)) - 1 if k >= 0 else -len(str(2**-k))
        x0[k + 1023], nxt[k + 1023] = x, float(f"1e{x + 1}")
    return x0, nxt


_X0, _NEXT_POWER = _exponent_tables()
_POW10 = np.array([float(f"1e{k}") for k in range(10)])


def _bytes_at(chars: np.ndarray, positions) -> np.ndarray:
    """Little-endian words with ``chars[:, j]`` (ASCII codes) at byte ``positions[j]``."""
    words = np.zeros(len(chars), dtype=_U)
    for j, q in enumerate(positions):
        words |= chars[:, j].astype(_U) << _U(8 * q)
    return words


def _group_tables() -> tuple[np.ndarray, np.ndarray]:
    """The 3-digit groups as little-endian bytes with the point after ``p`` digits.

    Row ``p`` = 1..5 of the 6 digits has the point after digit p; rows 0 and 6, none.
    ``high[p, h] | low[p, l]``: the bytes of the digits of ``1000 h + l``, point included.
    """
    i = np.arange(1000)
    digits = np.stack([i // 100, i // 10 % 10, i % 10], axis=1) + ord("0")
    with_point = np.concatenate([digits, np.full((1000, 1), ord("."))], axis=1)
    high, low = [], []
    for p in range(7):
        if 1 <= p <= 3:  # the point in the high group (byte p); the low group from byte 4
            high.append(_bytes_at(with_point, [0, 1 + (p < 2), 2 + (p < 3), p]))
            low.append(_bytes_at(digits, [4, 5, 6]))
        elif p in (4, 5):  # the point in the low group (byte p)
            high.append(_bytes_at(digits, [0, 1, 2]))
            low.append(_bytes_at(with_point, [3, 4 + (p == 4), 6, p]))
        else:
            high.append(_bytes_at(digits, [0, 1, 2]))
            low.append(_bytes_at(digits, [3, 4, 5]))
    return np.concatenate(high), np.concatenate(low)


_HIGH, _LOW = _group_tables()
#: the tables' row offset (1000 p) of x + 1 digits before the point, x + 1 = 0 .. 6
_ROW = np.arange(7, dtype=np.int64) * 1000
_I = np.arange(1000)
_TRAILING = (_I % 10 == 0).astype(np.int8) + (_I % 100 == 0) + (_I == 0)
#: significant digits of 1000 h + l: by h when l == 0 (0 for h == 0), by l otherwise
_SIG_HIGH = 3 - _TRAILING
_SIG_LOW = 6 - _TRAILING
#: the low ``k`` bytes, k = 0..8
_KEEP = np.array([(1 << (8 * k)) - 1 for k in range(9)], dtype=_U)
#: the separator at byte k = 0..7: a space (index k), a newline (index 9 + k)
_SEP = np.array([ord(c) << (8 * k) if k < 8 else 0 for c in " \n" for k in range(9)], dtype=_U)
#: sign and "0.", "0.0", "0.00", "0.000" of x = -1 .. -4: index x + 4 (+ 10 if negative)
_PREFIX = np.array([int.from_bytes((s + ("0." + "0" * (-x - 1) if x < 0 else "")).encode(),
                                   "little") for s in ("", "-") for x in range(-4, 6)], dtype=_U)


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


@functools.lru_cache(maxsize=8)
def _last_column(n: int, c: int) -> np.ndarray:
    """9 for the numbers ending a row (newline), 0 for the others (space): (n c,) int64."""
    last = np.zeros((n, c), dtype=np.int64)
    last[:, -1] = 9
    last.flags.writeable = False
    return last.ravel()


def _block(table: np.ndarray) -> bytes:
    if not np.little_endian:  # the records' layout is little-endian
        return _python(table)
    n, c = table.shape
    v = table.ravel()
    a = np.abs(v)
    biased = v.view(np.int64) >> 52
    biased &= 0x7FF  # the binary exponent + 1023
    x = _X0.take(biased)
    x += a >= _NEXT_POWER.take(biased)  # the decimal exponent
    with np.errstate(invalid="ignore"):  # inf, nan (signalling ones too): set aside below
        m = a * _POW10.take(5 - x, mode="clip")
        mr = np.rint(m)
        odd = np.abs(np.abs(m - mr) - 0.5) < 1e-6  # near a tie: the exact value decides
        odd |= ~(m < 1e7)  # inf, nan
    up = np.flatnonzero(mr == 1e6)  # 9.999995 -> 10
    if up.size:
        x[up] += 1
        mr[up] = 1e5
    odd |= (x + 4).view(np.uint8) > 9  # exponent form: x < -4 or x > 5
    zero = np.flatnonzero(a == 0)
    if zero.size:  # "0" (x = 0, no significant digit), "-0"
        odd[zero] = False
        x[zero] = 0
    bad = np.flatnonzero(odd)
    if bad.size > FALLBACK_SHARE * v.size:
        return _python(table)
    if bad.size:
        x[bad] = 0
        mr[bad] = 1e5
    mi = mr.astype(np.int64)
    hi = mi // 1000
    lo = mi - hi * 1000
    sig = _SIG_LOW.take(lo)
    round_thousands = np.flatnonzero(lo == 0)
    if round_thousands.size:
        sig[round_thousands] = _SIG_HIGH.take(hi[round_thousands])
    x1 = x + 1  # digits before the point (x >= 0)
    row = _ROW.take(x1, mode="clip")
    digits = _HIGH.take(row + hi) | _LOW.take(row + lo)
    # bytes kept: the significant digits and the point, or the integer part's digits
    keep = np.where(sig > x1, sig + (x >= 0), x1)
    digits &= _KEEP.take(keep)
    digits |= _SEP.take(keep + _last_column(n, c))
    rec = np.empty((v.size, 2), dtype=_U)
    prefix = x + 4
    prefix += np.signbit(v).view(np.int8) * np.int8(10)
    rec[:, 0] = _PREFIX.take(prefix)
    rec[:, 1] = digits
    for i in bad.tolist():
        text = b"%g" % v[i] + (b"\n" if i % c == c - 1 else b" ")
        word = int.from_bytes(text, "little")
        rec[i] = (word & 0xFFFFFFFFFFFFFFFF, word >> 64)
    out = rec.view(np.uint8).ravel()
    return out[out != 0].tobytes()
