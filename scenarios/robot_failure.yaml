# A robot breaks down in an aisle (paper 3.3): on the reconstructed case-study layout, ten robots
# serve one batch; robot 3 fails at t = 6 in the cell it is then in. Its cell becomes an
# obstacle, a rescue robot (the next free number) leaves the waiting area, drives into that cell
# and carries robot 3 to delivery; robot 3's order, not yet picked, goes to another new robot, so
# no order is lost. The layout is the same reconstruction as case_study.yaml. (Later, with more
# robots in the top corridor, a failure in cell 24 strands robots that would have to reverse past
# each other, which the models never do: their orders are then reported impossible.)
name: robot-failure
description: Robot 3 fails at t=6; a rescue robot removes it and its order is reassigned.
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
      - {robot: 2, start: 2, item: 12, goal: 61}
      - {robot: 3, start: 4, item: 35, goal: 64}
      - {robot: 4, start: 9, item: 59, goal: 69}
      - {robot: 5, start: 1, item: 53, goal: 62}
      - {robot: 6, start: 10, item: 18, goal: 67}
      - {robot: 7, start: 5, item: 36, goal: 66}
      - {robot: 8, start: 3, item: 56, goal: 63}
      - {robot: 9, start: 8, item: 39, goal: 68}
      - {robot: 10, start: 6, item: 15, goal: 65}
events:
  - {at: 6.0, failure: 3}
