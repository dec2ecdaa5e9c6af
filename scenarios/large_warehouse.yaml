# A large warehouse: the MovingAI map warehouse-10-20-10-2-1 (161 x 63, copied in maps/),
# a fleet of 200 robots, random start -> goal trips (the map has no shelves), orders at 2,000
# per hour. One time unit is one second; shorten with --set world.horizon=... for quick runs.
# The dispatcher releases orders to idle robots every 5 s (batching_window), as a warehouse
# system releases work in short waves: each release is one replan of the fleet, and a 5 s wave
# adds about 2.5 s to an order's latency of about 3 minutes (BENCHMARKS.md, large warehouse).
name: large-warehouse
description: 200 robots on the MovingAI warehouse-10-20-10-2-1 map, Poisson orders.
layout:
  movingai: maps/warehouse-10-20-10-2-1.map
world:
  fleet: 200
  horizon: 3600
  arrival_rate: 2000
  box_rate: 2
  clear_mean: 120
  failure_rate: 0.02
  return_mean: 20
  time_unit_seconds: 1
  batching_window: 5
  policy: dependency
