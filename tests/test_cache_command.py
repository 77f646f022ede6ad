"""The cache of precomputed responses: size bound, least-recently-used eviction, and
``sonofem cache list|clear`` (issue 26). Small synthetic entries written by
:func:`fem.realtime.cache.save`; no dolfinx."""

import os
import subprocess
import sys

import numpy as np
import pytest

from fem.realtime import cache
from tests.conftest import ROOT

MB = 10**6


def _entry(folder, prefix, name, nbytes, mtime):
    key = f"{name:0>64}"
    path = cache.entry_path(key, folder, prefix=prefix)
    path.parent.mkdir(parents=True, exist_ok=True)
    cache.save(path, key, {"a": np.zeros(nbytes // 8)}, {})
    os.utime(path, (mtime, mtime))
    return path, key


def test_least_recently_used_entries_go_first(tmp_path, monkeypatch):
    monkeypatch.setenv(cache.MAX_GB_VAR, "0.0035")  # 3.5 MB: three 1 MB entries fit, not four
    now = 1.7e9
    a, key_a = _entry(tmp_path, "probe_response", "a", MB, now - 300)
    b, _ = _entry(tmp_path, "reduced_response", "b", MB, now - 200)
    c, _ = _entry(tmp_path, "probe_response", "c", MB, now - 100)
    assert cache.entries(tmp_path) == [c, b, a]  # most recently used first
    assert cache.load(a, key_a) is not None  # a read marks it used: now the newest
    assert cache.entries(tmp_path)[0] == a
    d, _ = _entry(tmp_path, "reduced_response", "d", MB, now)  # over the bound: b goes
    assert not b.exists() and a.exists() and c.exists() and d.exists()
    other = tmp_path / "notes.txt"  # not an entry: never counted nor removed
    other.write_text("x" * MB)
    assert cache.evict(tmp_path, keep=(d,), limit=0) == [c, a]  # the one just written stays
    assert cache.entries(tmp_path) == [d] and other.exists()


def test_size_bound_from_the_environment(monkeypatch):
    monkeypatch.delenv(cache.MAX_GB_VAR, raising=False)
    assert cache.max_bytes() == cache.DEFAULT_MAX_BYTES
    monkeypatch.setenv(cache.MAX_GB_VAR, "2.5")
    assert cache.max_bytes() == 2_500_000_000
    from phantoms import SceneError

    for bad in ("-1", "lots", "nan"):
        monkeypatch.setenv(cache.MAX_GB_VAR, bad)
        with pytest.raises(SceneError, match="is not a size in GB"):
            cache.max_bytes()


def _cli(*args, folder, **env):
    return subprocess.run([sys.executable, "-m", "sonofem.cli", "cache", *args],
                          capture_output=True, text=True, cwd=ROOT,
                          env={**os.environ, "SONOFEM_CACHE_DIR": str(folder), **env})


def test_cli_lists_and_clears(tmp_path):
    a, _ = _entry(tmp_path, "probe_response", "a", 2 * MB, 1.7e9 - 100)
    b, _ = _entry(tmp_path, "reduced_response", "b", MB, 1.7e9)
    res = _cli("list", folder=tmp_path)
    assert res.returncode == 0, res.stderr
    out = res.stdout.splitlines()
    assert str(tmp_path) in out[0]
    assert "reduced neo-Hookean" in out[1] and b.name in out[1]  # most recently used first
    assert "linear probe response" in out[2] and a.name in out[2]
    assert out[3].startswith("2 entries, 3.0 MB of the 10 GB bound")
    res = _cli("clear", folder=tmp_path)
    assert res.returncode == 0 and "removed 2 entries (3.0 MB)" in res.stdout
    assert cache.entries(tmp_path) == []
    res = _cli("list", folder=tmp_path, SONOFEM_CACHE_MAX_GB="lots")
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert "SONOFEM_CACHE_MAX_GB='lots' is not a size in GB" in res.stderr
