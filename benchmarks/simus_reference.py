"""An independent, shift-invariant SIMUS reference for one focused scan line (issue 30).

Written on pymust directly (``getparam``, ``txdelay``, ``simus``, ``rf2iq``, ``dasmtx``),
not through ``imaging/simus.py`` (the backend under test). One scan line at ``x = 0``:
L11-5v, a sub-array of :data:`ELEMENTS` elements centred on the line, transmit focused
at :data:`FOCUS_MM` with the sub-aperture ``focus / F#_tx`` (F# 2: 25 elements),
uniform apodisation; dynamic receive at F# 1.5 (``dasmtx``). The array is uniform, so
the line's response to a point at lateral offset ``d`` is the image of that point at
lateral ``-d``: moving a point under the fixed line samples the point-spread function
of a scan with a transmit for every column (shift invariant, no line-pitch aliasing).

Two traps of pymust are avoided without the backend's code:

* **gain**: ``simus`` chooses its frequency step from the call's largest
  scatterer-element distance and its RF scales with that step; every call here
  carries the same zero-amplitude *anchor* scatterer (:data:`ANCHOR_MM`), farther from
  every element than any real scatterer, so the largest distance, hence the step and
  the gain, is the anchor's in every call;
* **2-D**: ``simus`` drops the elevation model when every ``|y| < 1 nm``; the anchor
  sits 1 um off the plane.

Echoes of points at different depths in one call add (SIMUS is linear); their cross
terms vanish where the echoes do not overlap (points >= 1 mm apart in depth: the
pulse is about 0.2 mm long).
"""

from __future__ import annotations

import math
import warnings

import numpy as np

PROBE = "L11-5v"
FOCUS_MM = 15.0
F_NUMBER_TRANSMIT = 2.0
F_NUMBER_RECEIVE = 1.5
#: Sub-array (odd): the receive aperture at 27 mm (F# 1.5: 18 mm, 60 elements) plus one.
ELEMENTS = 61
#: Zero-amplitude anchor (lateral, elevation, depth), mm: sets every call's frequency step.
ANCHOR_MM = (0.0, 1e-3, 32.0)
#: Line samples: 0 to this depth, step lambda / 8.
LINE_DEPTH_MM = 27.0


def _pymust():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import pymust
    return pymust


class Line:
    """One focused scan line at ``x = 0`` (module docstring)."""

    def __init__(self):
        pm = self.pm = _pymust()
        p = pm.getparam(PROBE)
        p.Nelements = ELEMENTS
        p.fs = 4.0 * p.fc
        p.fnumber = F_NUMBER_RECEIVE
        self.param = p
        xe = (np.arange(ELEMENTS) - (ELEMENTS - 1) / 2.0) * p.pitch
        self.delays = np.asarray(pm.txdelay(0.0, FOCUS_MM * 1e-3, p), dtype=float).reshape(1, -1)
        d_tx = FOCUS_MM / F_NUMBER_TRANSMIT * 1e-3
        self.apodisation = (np.abs(xe) <= d_tx / 2 + 1e-9).astype(float).reshape(1, -1)
        lam = p.c / p.fc * 1e3  # mm
        self.depth_mm = np.arange(0.0, LINE_DEPTH_MM, lam / 8.0)
        self.wavelength_mm = lam
        t_max = 2.0 * math.hypot(ANCHOR_MM[2], ELEMENTS * p.pitch * 1e3) * 1e-3 / p.c
        self.n_t = int(math.ceil(t_max * p.fs)) + 16
        das_delays = np.where(self.apodisation > 0, self.delays, np.nan)
        q = self.param.copy()
        q.pop("TXdelay", None)  # txdelay stored the delays; dasmtx takes them as an argument
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self.matrix = pm.dasmtx(np.zeros((self.n_t, ELEMENTS), dtype=complex),
                                    np.zeros_like(self.depth_mm), self.depth_mm * 1e-3,
                                    das_delays, q)

    def iq(self, points_mm, amplitudes=None) -> np.ndarray:
        """Beamformed I/Q of the line, ``(len(depth_mm),)`` complex, for points in mm."""
        pts = np.asarray(points_mm, dtype=float).reshape(-1, 3)
        rc = np.ones(len(pts)) if amplitudes is None else np.asarray(amplitudes, dtype=float)
        pts = np.vstack([pts, ANCHOR_MM])
        rc = np.append(rc, 0.0)
        p = self.param.copy()
        p.TXapodization = self.apodisation
        o = self.pm.utils.Options()
        o.ParPool = False
        rf, _ = self.pm.simus(pts[:, 0] * 1e-3, pts[:, 1] * 1e-3, pts[:, 2] * 1e-3, rc,
                              self.delays, p, o)
        rf = np.asarray(rf, dtype=float)
        out = np.zeros((self.n_t, ELEMENTS))
        m = min(self.n_t, rf.shape[0])
        out[:m] = rf[:m]
        iq = self.pm.rf2iq(out, self.param)
        return np.asarray(self.matrix @ iq.flatten(order="F")).ravel()
