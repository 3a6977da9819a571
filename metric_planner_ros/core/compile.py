"""numba, and the two ways this package compiles a kernel (a leaf: imports nothing of the package).

Every compiled kernel of the planner (``metric.fexp``, ``metric.composer_kernel``,
``metric.router_kernel``, ``metric.expsym_kernel``, ``plan.collision``, ``plan.graph``,
``plan.search``, ``plan.smoother``) is decorated with one of:

* ``njit_fast``: fast-math (reassociation, no NaN/inf semantics), only where it buys
  vectorisation: the Composer, the lattice metric and ``fexp``. Their inputs and intermediates
  are finite by construction (fexp clamps its argument; the cut-off threshold is a finite number).
  Without "reassoc" the exp runs ~1.7x slower; with it its error grows by ~3e-17 |x|.
* ``njit``: IEEE semantics, for everything else (graph, Dijkstra with its inf distances,
  refinement with its isfinite checks, exact costs).

Both cache the machine code on disk (numba's cache: ``__pycache__`` beside the sources, or
``NUMBA_CACHE_DIR``): the first start after an install compiles (27 s for a disc plan, 47 s for a map
plan on a 2-core machine, README), later starts load it. numba keys a cached kernel by its own file's
time stamp only, so a kernel that calls one of another file (the map A* calls the search heap's) would
keep running the old callee after that file changed (a ``git pull``); ``drop_stale_kernels`` drops every cached kernel
of the package when any of its sources changed. numba is a requirement of the planner
(``requirements.txt`` pins it); the network itself (``metric.model``, training) needs only torch.
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path

try:
    import numba
except ImportError as exc:  # pragma: no cover - requirements.txt installs numba
    raise ImportError("metric_planner_ros's planner needs numba (pip install -r requirements.txt, which pins "
                      f"numba==0.68.1): {exc}") from exc

FASTMATH = True
njit_fast = numba.njit(fastmath=FASTMATH, cache=True, nogil=True, error_model="numpy")
njit = numba.njit(cache=True, nogil=True, error_model="numpy")
njit_inline = numba.njit(inline="always", cache=True, nogil=True, error_model="numpy")   # small helpers, inlined
njit_inline_fast = numba.njit(inline="always", fastmath=FASTMATH, cache=True, nogil=True, error_model="numpy")


def kernel_cache_dirs(root: Path) -> list[Path]:
    """The folders where numba caches the kernels of the sources under ``root``: each source folder's
    ``__pycache__``, or its subfolder of ``NUMBA_CACHE_DIR`` (numba's own naming)."""
    from numba.core.caching import InTreeCacheLocator
    folders = sorted({p.parent for p in root.rglob("*.py")})
    if numba.config.CACHE_DIR:
        return [Path(numba.config.CACHE_DIR) / InTreeCacheLocator.get_suitable_cache_subpath(str(d / "m.py"))
                for d in folders]
    return [d / "__pycache__" for d in folders]


def sources_digest(root: Path) -> str:
    """sha256 of every source under ``root`` (relative paths and contents)."""
    h = hashlib.sha256()
    for p in sorted(root.rglob("*.py")):
        h.update(str(p.relative_to(root)).encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()


def drop_stale_kernels(root: Path, cache_dirs: list[Path]) -> bool:
    """Delete numba's cached kernels (``*.nbi``, ``*.nbc``) in ``cache_dirs`` unless the digest of the sources under
    ``root`` equals the one stamped at the last drop (``numba_sources.sha256`` in the first folder); stamp the
    current one. Returns whether it dropped them. A folder it cannot write is left as it is."""
    digest = sources_digest(root)
    stamp = cache_dirs[0] / "numba_sources.sha256"
    try:
        if stamp.read_text() == digest:
            return False
    except OSError:
        pass
    for d in cache_dirs:
        for f in list(d.glob("*.nbi")) + list(d.glob("*.nbc")):
            try:
                f.unlink()
            except OSError:
                pass
    try:
        stamp.parent.mkdir(parents=True, exist_ok=True)
        tmp = stamp.with_name(f"{stamp.name}.{os.getpid()}")
        tmp.write_text(digest)
        os.replace(tmp, stamp)
    except OSError:
        pass
    return True


_CORE = Path(__file__).resolve().parent
try:
    drop_stale_kernels(_CORE, kernel_cache_dirs(_CORE))
except OSError:  # pragma: no cover - an unreadable tree: numba's own checks still apply
    pass
