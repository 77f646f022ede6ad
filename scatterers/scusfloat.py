"""SCUS's single-precision arithmetic for the probe-element boxes of its text headers.

SCUS (reference/scus.md) holds the zone in ``float``: ``Position``, ``Width`` and
``Height``, and a quaternion made from ``Angle`` (degrees) and the normalised
``Axis``. Each header corner is that quaternion applied to a zone-frame point, plus
``Position``, every operation rounded to single precision. Written with 6
significant digits, a corner computed in double precision differs from SCUS's in
the last digit on about 4 % of the lines (issue 29: 122 of 3,320 lines over 40
poses). This module repeats the single-precision operations in the same order
(NumPy ``float32`` scalars: IEEE single, round to nearest, no fused multiply-add,
as SCUS's x86-64 build), so the written lines are SCUS's.

``sin`` and ``cos`` of the half angle are the C library's ``sinf``/``cosf`` (what
SCUS calls) when it can be loaded, else the double-precision value rounded to
single precision (the correctly rounded result, which glibc's ``sinf``/``cosf``
also return for all but rare arguments).
"""

from __future__ import annotations

import functools
import math

import numpy as np

f32 = np.float32
DEG_TO_RAD = f32(0.01745329251994329576923690768489)
"""Single-precision pi / 180, as SCUS's vector library rounds it."""
ELEMENT_BOX_FACE_MM = 0.15
"""Thickness of SCUS's element boxes along depth, mm (their depth from -0.75 to -0.90)."""


@functools.lru_cache(maxsize=1)
def _libm():
    try:
        import ctypes

        lib = ctypes.CDLL("libm.so.6")
        for name in ("sinf", "cosf"):
            getattr(lib, name).restype = ctypes.c_float
            getattr(lib, name).argtypes = [ctypes.c_float]
        return lib
    except (OSError, AttributeError):
        return None


def sin_cos_f32(x: np.float32) -> tuple[np.float32, np.float32]:
    """``sinf(x), cosf(x)`` of the C library, or the correctly rounded values."""
    lib = _libm()
    if lib is not None:
        return f32(lib.sinf(float(x))), f32(lib.cosf(float(x)))
    return f32(math.sin(float(x))), f32(math.cos(float(x)))


def quaternion_f32(angle_deg: float, axis) -> tuple[np.float32, ...]:
    """(w, x, y, z) of the rotation by ``angle_deg`` about ``axis``, in single precision."""
    half = f32(f32(angle_deg) * DEG_TO_RAD) * f32(0.5)
    ax, ay, az = (f32(v) for v in axis)
    dot = f32(f32(f32(ax * ax) + f32(ay * ay)) + f32(az * az))
    inv = f32(f32(1.0) / f32(np.sqrt(dot)))
    s, c = sin_cos_f32(half)
    return c, f32(f32(ax * inv) * s), f32(f32(ay * inv) * s), f32(f32(az * inv) * s)


def _cross(a, b):
    return (f32(f32(a[1] * b[2]) - f32(b[1] * a[2])),
            f32(f32(a[2] * b[0]) - f32(b[2] * a[0])),
            f32(f32(a[0] * b[1]) - f32(b[0] * a[1])))


def rotate_f32(q, v) -> tuple[np.float32, np.float32, np.float32]:
    """``q * v``: ``v + 2 (w (q x v) + q x (q x v))``, each operation in single precision."""
    w, qv = q[0], q[1:]
    uv = _cross(qv, v)
    uuv = _cross(qv, uv)
    two = f32(2.0)
    return tuple(f32(v[i] + f32(f32(f32(uv[i] * w) + uuv[i]) * two)) for i in range(3))


def element_box_corners_f32(width_mm, height_mm, position_mm, angle_deg, axis,
                            n_boxes: int = 10) -> np.ndarray:
    """(8 n, 3) world corners of SCUS's element boxes, mm, as SCUS computes them.

    See :func:`scatterers.io.element_box_corners` for the boxes' geometry. Parameters
    are the zone's ``Width``, ``Height``, ``Position`` (mm) and its one ``Rotation``.

    Returns
    -------
    (8 n, 3) ndarray of float64
        The single-precision values, exactly.
    """
    w, h = f32(width_mm), f32(height_mm)
    pos = tuple(f32(v) for v in position_mm)
    q = quaternion_f32(angle_deg, axis)
    nf = f32(n_boxes)
    kerf = f32(f32(w * f32(0.5)) / nf)
    dec = f32(f32(w * f32(0.125)) / nf)
    a = f32(f32(-w / f32(2.0)) + dec)
    b = f32(f32(w / f32(2.0)) + kerf)
    face = f32(-float(f32(ELEMENT_BOX_FACE_MM)) - 0.75)  # float - double, then to float
    near = f32(-0.75)
    half_h = f32(h / f32(2.0))
    out = []
    for i in range(0, 2 * n_boxes, 2):
        t0 = f32(f32(f32(i) - f32(0.125)) / f32(f32(2.0) * nf))
        t1 = f32(f32(f32(i) + f32(1.125)) / f32(f32(2.0) * nf))
        for t in (t0, t1):
            lat = f32(a + f32(t * f32(b - a)))
            for d, e in ((near, -half_h), (face, -half_h), (face, half_h), (near, half_h)):
                r = rotate_f32(q, (d, e, lat))
                out.append([f32(r[k] + pos[k]) for k in range(3)])
    return np.array(out, dtype=np.float32).astype(np.float64)
