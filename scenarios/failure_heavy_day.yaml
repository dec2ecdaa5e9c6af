# A bad day on the reconstructed case-study layout: 30 robots, 8 hours, boxes falling ten
# times an hour (cleared after 5 minutes on average) and robots failing at 1 per robot-hour
# while moving; every failure sends a rescue robot and reassigns the order if it was not picked.
name: failure-heavy-day
description: 30 robots, 8 h, many fallen boxes and robot failures.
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
  arrival_rate: 200
  popularity: abc
  box_rate: 10
  clear_mean: 300
  failure_rate: 1.0
  return_mean: 10
  time_unit_seconds: 1
  policy: dependency
