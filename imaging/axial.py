"""Axial convolution with a kernel that changes with the scatterer's depth.

The convolution model's map holds, row by row, the (laterally spread) weights of the
scatterers at each RF depth; the echo of a scatterer at depth ``z_j`` is spread along
depth by its own kernel ``k_j(u) = exp(-u^2 / 2 s_j^2 + j beta_j u^2)``
(:attr:`imaging.beam.Beam.sigma_axial_table_mm`, ``axial_chirp_rad_mm2``; ``s_j^2 =
sigma_j^2 - dz^2 / 8`` corrects the variance the linear splat adds, as
:func:`imaging.bmode._gaussian_kernel`). The sum ``out_i = sum_j k_j(z_i - z_j) map_j``
is a banded matrix product: a numba loop (one thread: 3.4 ms for the thesis image's
632 x 183 grid, 2.2 ms the FFT with one kernel, minima at load 14), else blocks of
:data:`BLOCK_ROWS` output rows, one dense product each (BLAS: as fast on one thread,
but BLAS's own threads made it 24-98 ms on the loaded 2-core machine).
"""

from __future__ import annotations

import functools
import math
import warnings

import numpy as np

#: Output rows per dense block of the banded product.
BLOCK_ROWS = 64

#: The kernels reach this many of the largest sigma.
KERNEL_HALF_WIDTH_SIGMA = 4.0


@functools.cache
def _compiled():
    """The numba-compiled :func:`_banded_loop`, or None without numba (imported on first use)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            from numba import njit
    except ImportError:  # pragma: no cover - exercised when numba is absent
        return None
    return njit(cache=True, nogil=True, error_model="numpy", fastmath=True)(_banded_loop)


def _banded_loop(out, band, source, pad, h):
    """``out[i] = sum_o band[i, o] source[pad + i + o - h]`` (compiled by numba)."""
    n, m = out.shape
    for i in range(n):
        for o in range(2 * h + 1):
            b = band[i, o]
            row = pad + i + o - h
            for c in range(m):
                out[i, c] += b * source[row, c]


def kernel_half_width(sigma_max_mm: float, step_mm: float) -> int:
    """Rows on either side of a scatterer the widest kernel reaches."""
    return math.ceil(KERNEL_HALF_WIDTH_SIGMA * sigma_max_mm / step_mm)


def depth_dependent_convolve(source, depth_mm, step_mm: float, pad: int, n: int, beam, *,
                             use_numba: bool = True):
    """Convolve ``source`` along depth with each source row's kernel; crop to ``n`` rows.

    Parameters
    ----------
    source : (n + 2 pad, m) ndarray of complex
        The map, its rows at depths ``depth_mm`` (padded: ``pad`` rows each side).
    depth_mm : (n + 2 pad,) ndarray of float, mm
    step_mm : float, mm
        Row step.
    pad, n : int
    beam : imaging.beam.Beam
        With ``sigma_axial_table_mm`` and ``axial_chirp_rad_mm2`` (interpolated at each
        row's depth, clamped to the table).
    use_numba : bool
        The compiled loop when numba is installed (else the blocked products).

    Returns
    -------
    (n, m) ndarray of complex
        Rows ``pad .. pad + n - 1`` of the convolution.
    """
    sigma = np.interp(depth_mm, beam.depth_mm, beam.sigma_axial_table_mm)
    beta = np.interp(depth_mm, beam.depth_mm, beam.axial_chirp_rad_mm2)
    h = min(kernel_half_width(float(sigma.max()), step_mm), pad)
    variance = sigma**2 - step_mm**2 / 8.0
    offsets = np.arange(-h, h + 1)
    u = -step_mm * offsets  # z_i - z_j for the source row j = i + offset
    rows = np.arange(pad, pad + n)
    j = rows[:, None] + offsets[None, :]  # (n, 2h + 1) source rows, all inside the map
    band = np.exp((-0.5 / variance[j] + 1j * beta[j]) * u * u)
    kernel = _compiled() if use_numba else None
    if kernel is not None:
        out = np.zeros((n, source.shape[1]), dtype=complex)
        kernel(out, band, np.ascontiguousarray(source, dtype=complex), pad, h)
        return out
    out = np.empty((n, source.shape[1]), dtype=complex)
    local = np.arange(BLOCK_ROWS)
    for a in range(0, n, BLOCK_ROWS):
        b = min(a + BLOCK_ROWS, n)
        m = b - a
        block = np.zeros((m, m + 2 * h), dtype=complex)
        block[local[:m, None], local[:m, None] + offsets[None, :] + h] = band[a:b]
        out[a:b] = block @ source[pad + a - h:pad + b + h]
    return out
