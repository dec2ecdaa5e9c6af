# The case study of Cai, "Warehouse automation by logistic robotic networks" (Section 4).
#
# RECONSTRUCTION: the paper's Fig. 3 layout is not printed in the text. This 7 x 10 grid is
# reconstructed from the text's clues (DESIGN.md): 10 columns, 22 above 32 and 42 below it,
# 54 an aisle cell of a shelf row, 44 one above 54; start 7 in row 1, goal 70 in row 7; states
# 0 (waiting area) .. 71 (delivery). Robot 1 has the paper's Fig. 4 task (start 7, item 32,
# goal 70); robots 2-30 were drawn once with random.Random(20190101) (uniform start in row 1,
# shelf item, goal in row 7) and written here, so the file is the reference, not the seed.
#
# Sequence (paper Section 4): batches of 10 tasks at t = 0, 20, 40; then a box falls on cell
# 54, noticed by the robot heading to 44 (detect: robot).
name: case-study
description: Paper case study - 30 robots in three batches, then a fallen box on cell 54.
layout:
  map: |
    ..........
    .##.##.##.
    ..........
    .##.##.##.
    ..........
    .##.##.##.
    ..........
  access: above-below
dynamics: {gain: [1.0, 1.0], stop_distance: 0.1}
batches:
  - at: 0.0
    tasks:
      - {robot: 1, start: 7, item: 32, goal: 70}
      - {robot: 2, start: 10, item: 53, goal: 62}
      - {robot: 3, start: 10, item: 56, goal: 66}
      - {robot: 4, start: 8, item: 36, goal: 61}
      - {robot: 5, start: 2, item: 33, goal: 62}
      - {robot: 6, start: 8, item: 13, goal: 64}
      - {robot: 7, start: 9, item: 59, goal: 64}
      - {robot: 8, start: 1, item: 56, goal: 69}
      - {robot: 9, start: 1, item: 52, goal: 68}
      - {robot: 10, start: 5, item: 18, goal: 68}
  - at: 20.0
    tasks:
      - {robot: 11, start: 9, item: 32, goal: 61}
      - {robot: 12, start: 7, item: 18, goal: 61}
      - {robot: 13, start: 9, item: 38, goal: 61}
      - {robot: 14, start: 7, item: 39, goal: 62}
      - {robot: 15, start: 7, item: 55, goal: 66}
      - {robot: 16, start: 5, item: 55, goal: 66}
      - {robot: 17, start: 5, item: 38, goal: 64}
      - {robot: 18, start: 8, item: 18, goal: 70}
      - {robot: 19, start: 10, item: 56, goal: 66}
      - {robot: 20, start: 2, item: 19, goal: 64}
  - at: 40.0
    tasks:
      - {robot: 21, start: 1, item: 39, goal: 63}
      - {robot: 22, start: 2, item: 39, goal: 66}
      - {robot: 23, start: 9, item: 38, goal: 69}
      - {robot: 24, start: 7, item: 15, goal: 70}
      - {robot: 25, start: 3, item: 39, goal: 67}
      - {robot: 26, start: 8, item: 32, goal: 63}
      - {robot: 27, start: 9, item: 59, goal: 65}
      - {robot: 28, start: 8, item: 12, goal: 66}
      - {robot: 29, start: 3, item: 33, goal: 61}
      - {robot: 30, start: 10, item: 13, goal: 66}
events:
  - {at: 60.0, box: 54, detect: robot}
