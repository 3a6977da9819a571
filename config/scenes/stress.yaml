# The paper's compositional stress tests (Table "Compositional stress tests"): dense scenes with
# 4-6 obstacles and two overlapping pairs ("centre-to-centre distances of 0.25 and 0.5 units,
# with obstacle radius 0.3 producing physical overlap").  The paper names the dense layouts only
# (box, row, cross, mixed, plain, grid); coordinates are our reading.  All radii 0.3 (no layout
# needed smaller discs to stay feasible); start (-1, -1), goal (1, 1), bounds [-1.5, 1.5]^2.
# Every scene has an exact collision-free path (checked in test/core/test_suites.py).
scenes:
  # 4 discs at the corners of a 0.9 x 0.9 square centred at the origin (gaps 0.3 between
  # neighbours); two corners sit on the start-goal diagonal.
  - name: dense4_box
    bounds: [-1.5, 1.5, -1.5, 1.5]
    start: [-1.0, -1.0]
    goal: [1.0, 1.0]
    obstacles:
      - [-0.45, -0.45, 0.3]
      - [0.45, -0.45, 0.3]
      - [-0.45, 0.45, 0.3]
      - [0.45, 0.45, 0.3]
  # 4 discs in a row along y = 0 across the whole map, rim-to-rim gaps 0.1 (and 0.15 to the
  # side walls): a fence with narrow gates.
  - name: dense4_row
    bounds: [-1.5, 1.5, -1.5, 1.5]
    start: [-1.0, -1.0]
    goal: [1.0, 1.0]
    obstacles:
      - [-1.05, 0.0, 0.3]
      - [-0.35, 0.0, 0.3]
      - [0.35, 0.0, 0.3]
      - [1.05, 0.0, 0.3]
  # 5 discs in a plus sign, arms overlapping the centre disc (spacing 0.55 < 0.6): one solid
  # cross; the path must go round two arm ends.
  - name: dense5_cross
    bounds: [-1.5, 1.5, -1.5, 1.5]
    start: [-1.0, -1.0]
    goal: [1.0, 1.0]
    obstacles:
      - [0.0, 0.0, 0.3]
      - [0.55, 0.0, 0.3]
      - [-0.55, 0.0, 0.3]
      - [0.0, 0.55, 0.3]
      - [0.0, -0.55, 0.3]
  # 5 discs mixing overlapping pairs and isolated discs, irregularly placed around the diagonal.
  - name: dense5_mixed
    bounds: [-1.5, 1.5, -1.5, 1.5]
    start: [-1.0, -1.0]
    goal: [1.0, 1.0]
    obstacles:
      - [-0.55, -0.2, 0.3]
      - [-0.2, -0.6, 0.3]
      - [0.1, 0.1, 0.3]
      - [0.65, 0.2, 0.3]
      - [0.2, 0.7, 0.3]
  # "Dense 6": 6 discs scattered irregularly over the central region (narrowest gap 0.03).
  - name: dense6_plain
    bounds: [-1.5, 1.5, -1.5, 1.5]
    start: [-1.0, -1.0]
    goal: [1.0, 1.0]
    obstacles:
      - [-0.6, -0.2, 0.3]
      - [-0.1, -0.6, 0.3]
      - [0.0, 0.05, 0.3]
      - [0.6, -0.15, 0.3]
      - [-0.35, 0.6, 0.3]
      - [0.45, 0.55, 0.3]
  # 6 discs on a regular 3 x 2 grid (x in {-0.7, 0, 0.7}, y in {-0.35, 0.35}), rim-to-rim
  # gaps 0.1 in both directions.
  - name: dense6_grid
    bounds: [-1.5, 1.5, -1.5, 1.5]
    start: [-1.0, -1.0]
    goal: [1.0, 1.0]
    obstacles:
      - [-0.7, -0.35, 0.3]
      - [0.0, -0.35, 0.3]
      - [0.7, -0.35, 0.3]
      - [-0.7, 0.35, 0.3]
      - [0.0, 0.35, 0.3]
      - [0.7, 0.35, 0.3]
  # Overlapping pair, centre separation 0.50, centred at the origin and placed across the
  # start-goal diagonal (centres on the anti-diagonal at +-0.25 * (1, -1) / sqrt(2)).
  - name: overlap_050
    bounds: [-1.5, 1.5, -1.5, 1.5]
    start: [-1.0, -1.0]
    goal: [1.0, 1.0]
    obstacles:
      - [0.17677669529663687, -0.17677669529663687, 0.3]
      - [-0.17677669529663687, 0.17677669529663687, 0.3]
  # Overlapping pair, centre separation 0.25, placed the same way (+-0.125 * (1, -1) / sqrt(2)).
  - name: overlap_025
    bounds: [-1.5, 1.5, -1.5, 1.5]
    start: [-1.0, -1.0]
    goal: [1.0, 1.0]
    obstacles:
      - [0.08838834764831843, -0.08838834764831843, 0.3]
      - [-0.08838834764831843, 0.08838834764831843, 0.3]
