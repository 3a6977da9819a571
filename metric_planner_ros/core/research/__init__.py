"""Research tooling above the product: training, evaluation, scene suites, results and figures.

Imports any stage (world, metric, plan); nothing in the product (``core.plan``, ``ros``) imports it.
"""
