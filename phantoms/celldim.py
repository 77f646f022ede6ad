"""Cell sizes that divide the block exactly: the check and the suggestions it prints.

SCUS's cells tile the block ``[0, Dimension]``: ``CellDim`` must divide every
dimension. A value within a relative :data:`DIVIDE_TOL` of an exact divisor is
accepted (``0.666666666667`` for 2/3 mm). Suggestions are exact divisors, so a
suggested value is always accepted.
"""

from __future__ import annotations

import math

DIVIDE_TOL = 1e-9
"""Relative tolerance of "divides": ``|d / c - round(d / c)| <= DIVIDE_TOL * d / c``."""

_ROUND_DECIMALS = 4


def divides(dimension_mm: float, cell_mm: float) -> bool:
    """Whether ``cell_mm`` divides ``dimension_mm`` into a whole number (>= 1) of cells."""
    n = dimension_mm / cell_mm
    return round(n) >= 1 and abs(n - round(n)) <= DIVIDE_TOL * max(1.0, n) * (1 + 1e-6)


def common_divisor_mm(dimensions_mm) -> Fraction:  # noqa: F821 (lazy import)
    """Largest length dividing every dimension (exact, dimensions read to 1e-6 mm)."""
    from fractions import Fraction  # error messages only: not on every scene's start

    fr = [Fraction(d).limit_denominator(10**6) for d in dimensions_mm]
    den = math.lcm(*(f.denominator for f in fr))
    return Fraction(math.gcd(*(int(f * den) for f in fr)), den)


def _is_round(value: float) -> bool:
    scaled = value * 10**_ROUND_DECIMALS
    return abs(scaled - round(scaled)) <= 1e-9 * max(1.0, scaled)


def suggestions(dimensions_mm, cell_mm: float) -> list[float]:
    """Exact divisors of every dimension near ``cell_mm``: round ones first, then nearest.

    Returns
    -------
    list of float
        Up to four values in mm: the nearest divisors with at most four decimals
        below and above ``cell_mm``, then the nearest divisors of any form below
        and above (each an exact ``g / k`` for the common divisor ``g``).
    """
    g = common_divisor_mm(dimensions_mm)
    k_near = float(g) / cell_mm
    below_k = max(1, math.ceil(k_near))  # g / k <= cell
    above_k = max(1, math.floor(k_near))  # g / k >= cell
    exact = [float(g / below_k), float(g / above_k)]
    rounded = []
    for ks in (range(below_k, below_k + 10_000), range(above_k, 0, -1)):
        for k in ks:
            value = float(g / k)
            if _is_round(value):
                rounded.append(value)
                break
    out = []
    for v in rounded + exact:
        if all(abs(v - o) > 1e-12 * v for o in out):
            out.append(v)
    return out


def describe(values) -> str:
    """``"0.625, 1, 0.666666666667 or 0.714285714286"``: each printed so it is accepted."""
    text = [f"{v:.12g}" for v in values]
    return ", ".join(text[:-1]) + f" or {text[-1]}" if len(text) > 1 else text[0]
