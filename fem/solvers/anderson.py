"""Anderson acceleration of a fixed point ``x = G(x)``, its vectors shared among MPI ranks.

The exact gap of :mod:`fem.linear.contact` is such a fixed point: ``x`` is where the top
nodes are across the face axis, ``G(x)`` where the contact solve with the face's tangent
planes taken at ``x`` puts them. Plain updates ``x <- G(x)`` converge linearly; on the
thesis scene rocked 30 degrees their error shrinks by only 0.44 / 0.57 / 0.63 / 0.66 per
update at 1.5 / 2.5 / 3.5 / 4.5 mm (issue 16; ``balanced``), so 4.5 mm needed 22 updates
from a 1.5 mm first change. Anderson's mixing (type II, mixing parameter 1: Walker & Ni
2011, "Anderson acceleration for fixed-point iterations", SIAM J. Numer. Anal. 49(4),
1715-1735, eq. (2.1)-(2.2)) takes the combination of the last ``depth + 1`` updates
whose residuals cancel best:

``gamma = argmin || f_k - dF gamma ||``,   ``x_{k+1} = G(x_k) - dG gamma``,

with ``dF``, ``dG`` the differences of consecutive residuals and images. The first update
(no history) is the plain one. The residual may be any vector that vanishes at the fixed
point and is, near it, a linear image of ``G(x) - x`` (here the change of the face's
position ``s`` at each node: the convergence test's own measure, blind to the nodes
whose ``s`` does not depend on ``x``, e.g. under the flat face).
"""

from __future__ import annotations

import numpy as np
from mpi4py import MPI


class AndersonMixer:
    """Anderson(``depth``) updates of an iterate shared among the ranks of ``comm``.

    Parameters
    ----------
    comm : mpi4py.MPI.Comm
        The ranks sharing the vectors; inner products of the residuals are summed over
        them, so every rank takes the same combination.
    depth : int
        Differences kept (``m``); 0 is the plain update.
    rcond : float
        Relative cut-off of the least-squares problem's singular values (a history of
        nearly parallel residuals is solved in the least-norm sense).
    """

    def __init__(self, comm=MPI.COMM_SELF, depth: int = 5, rcond: float = 1e-10):
        self.comm = comm
        self.depth = int(depth)
        self.rcond = float(rcond)
        self._f = []  # residuals (owned rows only), newest last
        self._g = []  # images G(x), newest last
        self.mixed = 0

    def update(self, image, residual) -> np.ndarray:
        """The next iterate from ``G(x_k)`` (``image``, any shape) and the residual at ``x_k``.

        Parameters
        ----------
        image : ndarray
            ``G(x_k)`` on this rank (owned and ghost entries alike).
        residual : (M,) ndarray
            This rank's share of the residual (each entry counted on one rank only).

        Returns
        -------
        ndarray
            ``x_{k+1}``, the shape of ``image``.
        """
        g = np.array(image, dtype=float, copy=True)
        self._f.append(np.asarray(residual, dtype=float).ravel().copy())
        self._g.append(g)
        if len(self._f) > self.depth + 1:
            del self._f[0], self._g[0]
        if len(self._f) < 2:
            return g
        d_f = np.column_stack([b - a for a, b in zip(self._f[:-1], self._f[1:], strict=True)])
        gram = self.comm.allreduce(d_f.T @ d_f, op=MPI.SUM)
        rhs = self.comm.allreduce(d_f.T @ self._f[-1], op=MPI.SUM)
        gamma = np.linalg.lstsq(gram, rhs, rcond=self.rcond**2)[0]
        out = g.copy()
        for j, c in enumerate(gamma):
            out -= c * (self._g[j + 1] - self._g[j])
        self.mixed += 1
        return out
