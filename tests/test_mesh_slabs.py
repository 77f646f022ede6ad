"""Each rank's slab of the tensor mesh (fem.mesh.slabs): the slabs make up the whole mesh.

Expected values: the whole lattice and the whole Kuhn split of
:func:`fem.evaluation.lattice.kuhn_tetrahedra` (exact integer equality), for 1 to 7
ranks and more ranks than box layers.
"""

import numpy as np
import pytest

from fem.evaluation.lattice import kuhn_tetrahedra
from fem.mesh.slabs import layer_range, slab


@pytest.mark.parametrize("size", [1, 2, 3, 7])
def test_slabs_concatenate_to_the_whole_mesh(size):
    axes = (np.array([0.0, 0.5, 1.5, 3.0, 4.0, 6.0]), np.array([0.0, 1.0, 2.5]),
            np.array([0.0, 0.25, 1.0, 2.0]))
    n = tuple(len(a) - 1 for a in axes)
    reflect = (np.array([1, 1, 0, 0, 0], bool), np.zeros(2, bool), np.array([1, 0, 0], bool))
    parts = [slab(axes, reflect, size, rank) for rank in range(size)]
    cells = np.concatenate([c for c, _ in parts])
    points = np.concatenate([p for _, p in parts])
    whole = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    assert np.array_equal(points, whole)  # contiguous blocks, in rank order
    assert np.array_equal(cells, kuhn_tetrahedra(n, reflect))
    # balanced to one layer of boxes: no rank holds the mesh alone
    layers = [np.subtract(*layer_range(n[0], size, r)[::-1]) for r in range(size)]
    assert sum(layers) == n[0] and max(layers) - min(layers) <= 1


def test_more_ranks_than_layers_leaves_the_last_ranks_empty():
    axes = (np.array([0.0, 1.0, 2.0]), np.array([0.0, 1.0]), np.array([0.0, 1.0]))
    parts = [slab(axes, None, 4, r) for r in range(4)]
    assert [len(c) for c, _ in parts] == [6, 6, 0, 0]
    assert [len(p) for _, p in parts] == [4, 8, 0, 0]  # the far plane goes with the last slab
    assert all(c.shape[1] == 4 and p.shape[1] == 3 for c, p in parts)
