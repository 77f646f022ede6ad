"""Anderson acceleration (fem.solvers.anderson) on a linear fixed point with a known answer.

On ``x = G(x) = M x + b`` in n dimensions, Anderson's type-II mixing with depth >= n is
GMRES on ``(I - M) x = b`` (Walker & Ni 2011, section 2.2), so it reaches the fixed point
``x* = (I - M)^-1 b`` after n + 1 updates, to rounding; the plain update shrinks the error
only by the spectral radius (here 0.95) per step.
"""

import numpy as np
from mpi4py import MPI

from fem.solvers.anderson import AndersonMixer


def _problem():
    rng = np.random.default_rng(7)
    q, _ = np.linalg.qr(rng.standard_normal((4, 4)))
    m = q @ np.diag([0.95, 0.9, 0.8, 0.5]) @ q.T
    b = rng.standard_normal(4)
    return m, b, np.linalg.solve(np.eye(4) - m, b)


def _iterate(depth, updates):
    m, b, exact = _problem()
    mixer = AndersonMixer(MPI.COMM_SELF, depth=depth)
    x = np.zeros(4)
    for _ in range(updates):
        image = m @ x + b
        x = mixer.update(image, image - x)
    return np.linalg.norm(x - exact) / np.linalg.norm(exact), mixer


def test_anderson_reaches_a_linear_fixed_point_in_n_plus_one_updates():
    # n = 4: the iterate after 6 updates (one plain, five mixed) is x* to rounding (1e-10
    # allows for the least-squares solve); plain updates are still > 50 % off after 6
    # (0.95^6 = 0.74 along the slowest direction)
    err, mixer = _iterate(depth=5, updates=6)
    assert err < 1e-10 and mixer.mixed == 5
    plain, _ = _iterate(depth=0, updates=6)
    assert plain > 0.5


def test_depth_zero_is_the_plain_update():
    # no history to mix: x_{k+1} = G(x_k) exactly (same floats as the plain iteration)
    m, b, _ = _problem()
    mixer = AndersonMixer(MPI.COMM_SELF, depth=0)
    x = y = np.zeros(4)
    for _ in range(5):
        image = m @ x + b
        x = mixer.update(image, image - x)
        y = m @ y + b
    assert np.array_equal(x, y) and mixer.mixed == 0
