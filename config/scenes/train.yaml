# The paper's training scene (Experiments / Setup): 2 obstacles at (0, 0) and (0.5, 0.5),
# start (-1, -1), goal (1, 1), in a 3 x 3 world; radius 0.3 (the paper's obstacle radius).
name: train
bounds: [-1.5, 1.5, -1.5, 1.5]   # xmin, xmax, ymin, ymax
start: [-1.0, -1.0]
goal: [1.0, 1.0]
obstacles:                        # x, y, radius; may be empty
  - [0.0, 0.0, 0.3]
  - [0.5, 0.5, 0.3]
