# A large warehouse: the MovingAI map warehouse-10-20-10-2-1 (161 x 63, copied in maps/),
# a fleet of 200 robots, random start -> goal trips (the map has no shelves), orders at 2,000
# per hour. One time unit is one second; shorten with --set world.horizon=... for quick runs.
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
  policy: dependency
