"""Stage 3, the plan: lattice, collision checker, edge costs, search, smoother and the planner pipeline.

One concept per module, like Nav2's smac planner: ``lattice`` (nodes and offsets), ``collision``
(the geometric guard, entry nodes), ``graph`` (edge costs), ``search`` (Dijkstra), ``smoother``
(continuous refinement), ``tolerance`` (goal tolerance), ``result`` (PlanResult) and ``planner``
(the pipeline that wires them). Imports ``metric`` and ``world``.
"""
