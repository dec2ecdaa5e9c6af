# A realistic large warehouse: the MovingAI map warehouse-10-20-10-2-1 (161 x 63, copied in
# maps/) read with its inner obstacle blocks as shelves (items), each picked from an aisle cell
# next to it (access: adjacent). Robots start at workstations along the left edge (the aisle
# cells of column 2: they rise into the grid there) and deliver at workstations along the right
# edge (column 160), the start and goal nearest the item. Items are ordered by Zipf popularity
# (s = 1) at 1,200 orders per hour for 200 robots; boxes fall in the aisles and robots fail.
# The dispatcher releases orders every 5 s. One time unit is one second.
name: warehouse-shelves
description: 200 robots, shelf picking on the MovingAI warehouse map, workstations left and right.
layout:
  movingai: maps/warehouse-10-20-10-2-1.map
  shelves: true
  access: adjacent
  start_cells: left
  goal_cells: right
world:
  fleet: 200
  horizon: 3600
  arrival_rate: 1200
  popularity: zipf
  zipf_s: 1.0
  box_rate: 2
  clear_mean: 120
  failure_rate: 0.02
  return_mean: 20
  time_unit_seconds: 1
  batching_window: 5
  policy: dependency
