# A working day on the reconstructed case-study layout (see case_study.yaml): a fleet of 30
# robots, orders arriving as a Poisson process at 240 per hour with ABC item popularity, boxes
# falling about twice an hour (cleared after 2 minutes on average) and robot failures at 0.05
# per robot-hour while moving. One time unit is one second. The horizon is 8 hours; shorten it
# with `--set world.horizon=600`.
name: baseline-day
description: 30 robots, 8 h, Poisson orders with ABC popularity, boxes and failures.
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
world:
  fleet: 30
  horizon: 28800
  arrival_rate: 240
  popularity: abc
  abc: [0.8, 0.15, 0.05]
  box_rate: 2
  clear_mean: 120
  failure_rate: 0.05
  return_mean: 10
  batching_window: 0
  time_unit_seconds: 1
  policy: dependency
