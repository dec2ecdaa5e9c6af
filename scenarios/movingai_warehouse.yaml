# MovingAI benchmark warehouse-10-20-10-2-1 (161 x 63, 5,699 free cells; movingai.com/benchmarks).
# The map and the first 200 agents of warehouse-10-20-10-2-1-random-1.scen are copied into maps/.
# Tasks are start -> goal (the MovingAI scenarios have no items); robots wait off the grid, enter
# at their start cell and leave at their goal, as at delivery. Any free cell may be a start or goal.
name: movingai-warehouse
description: 100 robots on the MovingAI warehouse-10-20-10-2-1 map, entering from off the grid.
layout:
  movingai: maps/warehouse-10-20-10-2-1.map
batches:
  - at: 0.0
    movingai_scen: {file: maps/warehouse-10-20-10-2-1-random-1-first200.scen, count: 100}
