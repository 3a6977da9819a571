"""The package's numba cache is dropped when any source changes (numba alone checks only a kernel's own file)."""
from __future__ import annotations

import os

import numba
import pytest

from metric_planner_ros.core import compile as C


def _tree(tmp_path):
    root = tmp_path / "pkg"
    (root / "sub").mkdir(parents=True)
    (root / "a.py").write_text("x = 1\n")
    (root / "sub" / "b.py").write_text("y = 2\n")
    return root


def _fill(dirs):
    for d in dirs:
        d.mkdir(parents=True, exist_ok=True)
        for name in ("k-1.py311.nbi", "k-1.py311.1.nbc", "m.cpython-311.pyc"):
            (d / name).write_text("cached")


def _cached(dirs):
    return sorted(f.name for d in dirs for f in d.iterdir() if f.suffix in (".nbi", ".nbc"))


def test_cached_kernels_are_dropped_once_per_change_of_any_source(tmp_path, monkeypatch):
    monkeypatch.setattr(numba.config, "CACHE_DIR", "")
    root = _tree(tmp_path)
    dirs = C.kernel_cache_dirs(root)
    assert dirs == [root / "__pycache__", root / "sub" / "__pycache__"]
    _fill(dirs)
    assert C.drop_stale_kernels(root, dirs)                     # no stamp yet: unknown sources, dropped
    assert _cached(dirs) == []
    assert all((d / "m.cpython-311.pyc").exists() for d in dirs)   # only numba's files
    assert (dirs[0] / "numba_sources.sha256").read_text() == C.sources_digest(root)
    _fill(dirs)
    assert not C.drop_stale_kernels(root, dirs)                 # same sources: kept
    assert len(_cached(dirs)) == 4
    (root / "sub" / "b.py").write_text("y = 3\n")               # a callee's file changes, the caller's does not
    assert C.drop_stale_kernels(root, dirs)
    assert _cached(dirs) == []
    _fill(dirs)
    (root / "sub" / "c.py").write_text("")                      # a new source file counts too
    assert C.drop_stale_kernels(root, dirs)
    assert _cached(dirs) == []


def test_with_numba_cache_dir_the_folders_are_numbas_own_under_it(tmp_path, monkeypatch):
    root = _tree(tmp_path)
    cache = tmp_path / "cache"
    monkeypatch.setattr(numba.config, "CACHE_DIR", str(cache))
    dirs = C.kernel_cache_dirs(root)
    assert len(dirs) == 2 and all(d.parent == cache for d in dirs)
    assert [d.name.split("_")[0] for d in dirs] == ["pkg", "sub"]
    _fill(dirs)
    assert C.drop_stale_kernels(root, dirs) and _cached(dirs) == []


def test_the_package_stamps_its_own_sources_on_import():
    stamp = C.kernel_cache_dirs(C._CORE)[0] / "numba_sources.sha256"
    if not os.access(stamp.parent, os.W_OK):
        pytest.skip(f"{stamp.parent} is not writable: numba caches elsewhere")
    assert stamp.read_text() == C.sources_digest(C._CORE)
