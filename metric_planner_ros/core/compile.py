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
``NUMBA_CACHE_DIR``): the first start after an install compiles (~15 s on a 2-core machine),
later starts load it. numba is a requirement of the planner (``requirements.txt`` pins it); the
network itself (``metric.model``, training) needs only torch.
"""
from __future__ import annotations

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
