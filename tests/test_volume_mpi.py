"""A labelled volume under MPI is read once per node (phantoms.volume.shared).

Run: mpirun -n 2 .venv/bin/python tests/mpi_pytest.py tests/test_volume_mpi.py
Both ranks of this one-node run share the first rank's label map. Expected values: the
file's own contents (read again on each rank, alone), one read on the node.
"""

import json

import numpy as np
import pytest
from mpi4py import MPI

import phantoms as ph
from phantoms.volume import files, keys
from tests.conftest import EXAMPLES
from tests.mpi_pytest import MPI_TEST_MARKS

pytestmark = MPI_TEST_MARKS
WORLD = MPI.COMM_WORLD


def _volume(scene):
    return next(o for o in scene.phantom.objects if o.shape == "Volume")


def test_label_volume_is_read_once_per_node(monkeypatch):
    calls = []

    def counting(*args, **kwargs):
        calls.append(args[0])
        return files.read_volume(*args, **kwargs)

    monkeypatch.setattr(keys, "read_volume", counting)
    scene = ph.load_scene(EXAMPLES / "breast_volume.json")
    node = WORLD.Split_type(MPI.COMM_TYPE_SHARED)
    reads = node.allgather(len(calls))
    node.Free()
    assert reads == [1] + [0] * (len(reads) - 1)  # the node's first rank only
    labels = _volume(scene).labels.data
    assert not labels.flags.writeable
    alone = files.read_volume(EXAMPLES / "breast_volume.nii.gz").data  # the file itself
    assert labels.dtype == np.uint8 and np.array_equal(labels, alone)
    # the same materials on every rank at the same points
    pts = np.random.default_rng(2).uniform(0.0, 25.0, (2000, 3))
    e = scene.phantom.youngs_modulus_kpa(pts)
    assert np.array_equal(WORLD.bcast(e, root=0), e)


def test_missing_volume_fails_on_every_rank(tmp_path):
    data = json.loads((EXAMPLES / "breast_volume.json").read_text())
    data["Grid"]["WeightingObject"]["GeomObj"][0]["File"] = "/nonexistent/sonofem_labels.nii.gz"
    with pytest.raises(ph.SceneError, match="file not found") as err:
        ph.parse_scene(data, source=str(tmp_path / "scene.json"))
    assert "File" in str(err.value)
    WORLD.Barrier()  # every rank got here: none is left in a collective call
