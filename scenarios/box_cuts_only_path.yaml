# A fallen box cuts the only way to the left half of the delivery row.
#
# Row 4 is a wall with two gaps: cell 22 (column 1) leads to the left goals 29-31 and cell 28
# (column 7) to the right goals 33-35; the bottom row is split by a wall at column 4. At t=3 a box
# falls on 22 and is noticed at once (under the rounds policy the plan changes when the round
# under way ends, its moves reported: t=4.7 here). Robots 1-3 (left goals) can no longer finish: each is
# reported as impossible and, if it is on the grid, leaves by the nearest goal it can still
# reach; robots 4-6 (right goals) deliver as planned.
name: box-cuts-only-path
description: A box on the only passage to the left goals makes those tasks impossible; the rest go on.
layout:
  map: |
    .......
    .#.#.#.
    .......
    .@@@@@.
    ...@...
  access: above-below
batches:
  - at: 0.0
    tasks:
      - {robot: 1, start: 2, item: 9, goal: 29}
      - {robot: 2, start: 4, item: 11, goal: 30}
      - {robot: 3, start: 6, item: 13, goal: 31}
      - {robot: 4, start: 1, item: 9, goal: 33}
      - {robot: 5, start: 3, item: 11, goal: 34}
      - {robot: 6, start: 7, item: 13, goal: 35}
events:
  - {at: 3.0, box: 22, detect: immediate}
