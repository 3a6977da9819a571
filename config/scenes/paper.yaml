# The paper's 12 zero-shot scenes (Table "Per-scene breakdown", Experiments / Setup and the
# "Geodesic paths" figure).  The paper gives the training scene exactly but describes the test
# scenes only in words ("centre, shifted, corner, near-boundary", "aligned, diagonal, vertical,
# unseen combination", "clustered and spread apart"); the coordinates below are our reading of
# those words, noted per scene.  Common to all: 3 x 3 world [-1.5, 1.5]^2, start (-1, -1),
# goal (1, 1), radius 0.3 (the only obstacle radius the paper states).  Every scene has an exact
# collision-free path and start/goal clear of every disc (checked in test/core/test_suites.py).
scenes:
  # "1 scene with 0 obstacles (goal only)".
  - name: goal_only
    bounds: [-1.5, 1.5, -1.5, 1.5]
    start: [-1.0, -1.0]
    goal: [1.0, 1.0]
    obstacles: []
  # "centre"; the path figure (a): "a single obstacle at the origin is smoothly circumvented".
  - name: 1obs_centre
    bounds: [-1.5, 1.5, -1.5, 1.5]
    start: [-1.0, -1.0]
    goal: [1.0, 1.0]
    obstacles:
      - [0.0, 0.0, 0.3]
  # "shifted": the centre obstacle moved off the origin (towards the goal and to one side of the
  # diagonal) so that it still cuts the start-goal line but asymmetrically (one cheaper side).
  - name: 1obs_shift
    bounds: [-1.5, 1.5, -1.5, 1.5]
    start: [-1.0, -1.0]
    goal: [1.0, 1.0]
    obstacles:
      - [0.3, 0.1, 0.3]
  # "corner": read as the obstacle pushed along the diagonal into the goal's corner of the map,
  # blocking the final approach (0.57 from the goal, so the goal stays clear).
  - name: 1obs_corner
    bounds: [-1.5, 1.5, -1.5, 1.5]
    start: [-1.0, -1.0]
    goal: [1.0, 1.0]
    obstacles:
      - [0.6, 0.6, 0.3]
  # "far" = "near-boundary" in the setup text: next to the top edge, away from the start-goal
  # line (the straight line is free; tests that a distant obstacle does not bend the path).
  - name: 1obs_far
    bounds: [-1.5, 1.5, -1.5, 1.5]
    start: [-1.0, -1.0]
    goal: [1.0, 1.0]
    obstacles:
      - [0.0, 1.1, 0.3]
  # "aligned": two obstacles in line with the start-goal diagonal, both on it; the path passes
  # both on the same side.
  - name: 2obs_aligned
    bounds: [-1.5, 1.5, -1.5, 1.5]
    start: [-1.0, -1.0]
    goal: [1.0, 1.0]
    obstacles:
      - [-0.4, -0.4, 0.3]
      - [0.4, 0.4, 0.3]
  # "diagonal"; path figure (b): "threading between two diagonally placed obstacles" - placed on
  # the anti-diagonal either side of the start-goal line, rim-to-rim gap 0.39 containing it.
  - name: 2obs_diagonal
    bounds: [-1.5, 1.5, -1.5, 1.5]
    start: [-1.0, -1.0]
    goal: [1.0, 1.0]
    obstacles:
      - [-0.35, 0.35, 0.3]
      - [0.35, -0.35, 0.3]
  # "vertical": stacked one above the other on x = 0, rim-to-rim gap 0.2; both cut the diagonal
  # slightly, so the path threads the gap with a small bend.
  - name: 2obs_vertical
    bounds: [-1.5, 1.5, -1.5, 1.5]
    start: [-1.0, -1.0]
    goal: [1.0, 1.0]
    obstacles:
      - [0.0, -0.4, 0.3]
      - [0.0, 0.4, 0.3]
  # "an unseen combination": a layout unlike the others and unlike training - point-symmetric
  # about the origin, one disc on each side of the diagonal, both cutting it: an S-shaped path.
  - name: 2obs_unseen
    bounds: [-1.5, 1.5, -1.5, 1.5]
    start: [-1.0, -1.0]
    goal: [1.0, 1.0]
    obstacles:
      - [-0.5, -0.2, 0.3]
      - [0.5, 0.2, 0.3]
  # "clustered"; path figure (c): "3 obstacles blocking the start-goal diagonal, forcing a wide
  # detour" / "a solid barrier" - three overlapping discs (centre spacing 0.49 < 0.6) in a row
  # across the diagonal; the path goes round an end of the barrier (length ratio ~1.15).
  - name: 3obs_cluster
    bounds: [-1.5, 1.5, -1.5, 1.5]
    start: [-1.0, -1.0]
    goal: [1.0, 1.0]
    obstacles:
      - [-0.35, 0.35, 0.3]
      - [0.0, 0.0, 0.3]
      - [0.35, -0.35, 0.3]
  # "spread apart"; path figure (d): "spread across the scene - the geodesic slaloms between
  # them, weaving through the narrowest corridor" - alternating sides of the diagonal along it,
  # corridors 0.165 and 0.116 wide; the exact shortest path passes them right, left, right.
  - name: 3obs_spread
    bounds: [-1.5, 1.5, -1.5, 1.5]
    start: [-1.0, -1.0]
    goal: [1.0, 1.0]
    obstacles:
      - [-0.6, -0.3, 0.3]
      - [0.15, -0.15, 0.3]
      - [0.3, 0.55, 0.3]
  # "Train (2 obs)": the training scene, given exactly in the paper.
  - name: train
    bounds: [-1.5, 1.5, -1.5, 1.5]
    start: [-1.0, -1.0]
    goal: [1.0, 1.0]
    obstacles:
      - [0.0, 0.0, 0.3]
      - [0.5, 0.5, 0.3]
