"""The trajectory checker's sampled positions against each move's closed form, one at a time.

Oracle: :func:`fleet.physical.moves.move_position`, the position of a robot within one move.
The checker samples all moves of a window at once; at every sample inside a move it must give
that move's position, and between moves where the robot stopped.
"""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from fleet.physical.dynamics import PointMass
from fleet.physical.moves import Move, Timing, move_position
from fleet.physical.trajectory import sample_positions


@settings(max_examples=100, deadline=None)
@given(data=st.data(), gain=st.sampled_from([(1.0, 1.0), (1.0, 1.6)]),
       t_start=st.sampled_from([0.0, 3.0]))
def test_sampled_positions_are_each_moves_closed_form(data, gain, t_start):
    pm = PointMass(gain, 0.1)
    timing = Timing(pm)
    steps = {1: (0.0, -1.0), 3: (1.0, 0.0), 5: (0.0, 1.0), 7: (-1.0, 0.0)}
    moves: list[Move] = []
    for r in (1, 2, 3):
        x, t = (float(3 * r), 5.0), data.draw(st.floats(0.0, 2.0))
        speed = data.draw(st.sampled_from([1.0, 0.7, 1.3]))
        for n in range(data.draw(st.integers(0, 5))):
            d = data.draw(st.sampled_from(sorted(steps)))
            x1 = (round(x[0]) + steps[d][0], round(x[1]) + steps[d][1])
            dur, stop = timing(x, x1, speed)
            start = t + data.draw(st.sampled_from([0.0, 0.0, 0.37]))
            moves.append(Move(n, r, 10 * r + d, 1, 2, start, start, start + dur, x, x1, speed,
                              stop))
            x, t = stop, start + dur
    initial = {r: (float(3 * r), 5.0) for r in (1, 2, 3)}
    times, pos = sample_positions(moves, pm, [1, 2, 3], t_end=12.0, dt=0.05, initial=initial,
                                  delivery=10**6, t_start=t_start)
    for k, r in enumerate((1, 2, 3)):
        mine = sorted((mv for mv in moves if mv.robot == r), key=lambda mv: mv.start)
        for j, t in enumerate(times.tolist()):
            inside = [mv for mv in mine if mv.start <= t <= mv.report]
            if inside:
                want = move_position(pm, inside[-1], t)
            else:
                done = [mv for mv in mine if mv.report < t]
                want = (done[-1].stop if done and done[-1].stop is not None else
                        done[-1].x1 if done else initial[r])
            assert math.dist(pos[j, k], want) < 1e-9, (r, t)
