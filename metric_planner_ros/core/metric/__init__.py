"""Stage 2, the metric: G(s) = exp(Σ H_i(s)) from the scene (Alg. 1), its path cost, checkpoints.

Two implementations and only two: torch, the differentiable reference (``lie``, ``model``,
``cost``), and compiled numba kernels for inference (``fexp``, ``composer_kernel``,
``router_kernel``, ``expsym_kernel``), chosen per model by ``field.MetricField``. Imports
``world`` (nothing above it).
"""
