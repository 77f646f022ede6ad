"""Issue 29: the vectorised ``%g`` (scatterers/gformat.py) writes exactly Python's ``%g``.

The expected bytes are Python's own ``b"%g" % value`` (C's ``printf("%g")``, which
SCUS's C++ streams use: 6 significant digits, trailing zeros removed, exponent form
below 1e-4 and from 1e6 up), row by row as ``scatterers.textformat`` wrote them
before; a file SCUS wrote is compared byte for byte in tests/test_scus_compat.py.
"""

from __future__ import annotations

import numpy as np
import pytest

from scatterers import gformat
from scatterers.gformat import format_g_bytes
from scatterers.textformat import format_block_bytes


def python_g(table) -> bytes:
    table = np.asarray(table, dtype=np.float64)
    return b"".join(b" ".join(b"%g" % v for v in row) + b"\n" for row in table)


def edge_values() -> np.ndarray:
    vals = [0.0, -0.0, 1.0, 0.5, 0.125, 0.1, 0.2, 0.3, 48.995, 100.75, 1e5, 999999.0,
            999999.4, 999999.5, 999999.6, 1e6, 9.999995, 9.9999949, 9.9999951, 1e-4,
            9.999995e-5, 9.99999e-5, 1e-5, 2.5e-5, 1.0000005, 1.0000015, 100.00005,
            12345.65, 1234565.0, 123456789.0, 1e22, 1e-22, 1e23, 3e-17, 5e-324, 1e300,
            np.inf, np.nan, 0.00012345, 0.0012345, 0.012345]
    for e in range(-8, 9):
        p = 10.0**e
        vals += [p, np.nextafter(p, 0), np.nextafter(p, np.inf), p * 0.9999995,
                 p * 9.999995, p * 9.9999950000001, p * 1.000005]
    vals = np.array(vals)
    return np.concatenate([vals, -vals])


@pytest.mark.parametrize("share", [1.0, gformat.FALLBACK_SHARE])
def test_edge_values_are_python_g(monkeypatch, share):
    # share 1: the vector pass however many numbers it sets aside (here ~30 %);
    # the default share hands such a block to Python's % whole
    monkeypatch.setattr(gformat, "FALLBACK_SHARE", share)
    v = edge_values()
    v = v[: len(v) // 4 * 4].reshape(-1, 4)
    assert format_g_bytes(v) == python_g(v)


@pytest.mark.parametrize("scale", [1e-4, 1e-3, 1.0, 1e3, 1e5])
def test_seven_digit_decimals_and_ties_are_python_g(scale):
    # 7-digit decimals (the 7th digit decides) and exact ..5 ties at 6 digits, in the
    # five fixed-notation decades SCUS's files use
    rng = np.random.default_rng(7)
    seven = rng.integers(1_000_000, 9_999_999, 4_000) * scale
    ties = (rng.integers(100_000, 999_999, 4_000) * 10 + 5) * scale
    v = np.concatenate([seven, ties]) * np.where(rng.random(8_000) < 0.5, -1, 1)
    table = v.reshape(-1, 4)
    assert format_g_bytes(table) == python_g(table)


def test_scatterer_tables_and_wide_exponents_are_python_g():
    # a SPACE table (mm positions, Gaussian amplitudes) over several internal blocks,
    # and numbers spread over 1e-9 .. 1e9 (exponent form for the small and large ones)
    rng = np.random.default_rng(3)
    n = gformat.BLOCK_NUMBERS // 2 + 123
    space = np.column_stack([rng.uniform(0, 100, n), rng.uniform(90, 101, n),
                             rng.uniform(0, 100, n), rng.normal(size=n)])
    assert format_g_bytes(space) == python_g(space)
    wide = (rng.normal(size=6_000) * 10.0 ** rng.integers(-9, 10, 6_000)).reshape(-1, 3)
    assert format_g_bytes(wide) == python_g(wide)


def test_random_bit_patterns_are_python_g(monkeypatch):
    # any float64 (NaN, inf, subnormals, every exponent) through the vector pass
    monkeypatch.setattr(gformat, "FALLBACK_SHARE", 1.0)
    rng = np.random.default_rng(11)
    bits = rng.integers(0, 2**64, 8_000, dtype=np.uint64, endpoint=False).view(np.float64)
    near = (rng.random(8_000) + 0.5) * 10.0 ** rng.integers(-6, 8, 8_000)  # fixed and not
    table = np.concatenate([bits, near]).reshape(-1, 4)
    assert format_g_bytes(table) == python_g(table)


def test_mostly_exponent_block_and_shapes():
    tiny = np.random.default_rng(5).uniform(0, 1e-5, (500, 4))  # every number exponent form
    assert format_g_bytes(tiny) == python_g(tiny)
    column = np.linspace(-3, 3, 7)[:, None]
    assert format_g_bytes(column) == python_g(column) == b"-3\n-2\n-1\n0\n1\n2\n3\n"
    assert format_g_bytes(np.empty((0, 4))) == b""
    with pytest.raises(ValueError, match="2-D"):
        format_g_bytes(np.zeros(3))


def test_block_bytes_full_precision_unchanged():
    v = np.array([[0.1, 1 / 3, -2.5e-7, 12345.678901234567]])
    assert format_block_bytes(v, "full") == b"0.10000000000000001 0.33333333333333331 " \
        b"-2.4999999999999999e-07 12345.678901234567\n"
    assert format_block_bytes(v) == python_g(v)
