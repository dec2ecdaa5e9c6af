# The peak hour of a day on the reconstructed case-study layout: 30 robots, order rates per
# hour from a table (quiet, rising, peak at 480 per hour, falling), Zipf item popularity, and
# the batching window of 2 s gathering dispatches so that iSupCon recomputes less often.
# One time unit is one second; the horizon covers the four table hours.
name: peak-hour
description: 30 robots, hourly rate table peaking at 480 orders/h, Zipf popularity, batching.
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
  horizon: 14400
  rate_table: [120, 300, 480, 240]
  popularity: zipf
  zipf_s: 1.0
  box_rate: 1
  clear_mean: 120
  failure_rate: 0.02
  return_mean: 10
  batching_window: 2
  time_unit_seconds: 1
  policy: dependency
