import numpy as np
import pytest

from fleet.errors import LayoutError
from fleet.models.layout import SHELF, WALL, parse_ascii
from fleet.types import EAST, NORTH, SOUTH, WEST


def test_numbering_and_special_states(case_layout):
    lay = case_layout
    assert (lay.rows, lay.cols, lay.size) == (7, 10, 70)
    assert lay.waiting == 0 and lay.delivery == 71
    assert lay.cell(3, 2) == 22 and lay.rc(54) == (6, 4)
    # DESIGN.md clues: 22 is above 32, 42 below it; 44 is above 54; 54 is an aisle gap.
    assert lay.above(32) == 22 and lay.below(32) == 42 and lay.above(54) == 44
    assert lay.is_shelf(32) and lay.is_aisle(54)
    assert lay.allowed_starts() == list(range(1, 11))
    assert lay.allowed_goals() == list(range(61, 71))


def test_neighbours_respect_borders(case_layout):
    lay = case_layout
    assert lay.neighbour(1, NORTH) == 0 and lay.neighbour(1, WEST) == 0
    assert lay.neighbour(10, EAST) == 0 and lay.neighbour(11, NORTH) == 1
    assert lay.neighbour(70, SOUTH) == 0
    assert lay.direction(22, 32) == SOUTH and lay.direction(5, 4) == WEST
    with pytest.raises(LayoutError, match="not adjacent"):
        lay.direction(10, 11)


def test_kinds_and_roundtrip():
    lay = parse_ascii(["..@", ".#.", "..."])
    assert lay.kind(3) == WALL and lay.kind(5) == SHELF
    assert lay.to_ascii() == ["..@", ".#.", "..."]
    assert lay.access_cells(5) == [2, 6, 8, 4]
    assert np.count_nonzero(lay.kinds == 0) == 7


@pytest.mark.parametrize(
    ("rows", "message"),
    [
        ([".."], None),
        (["..", "..."], "row 2 has 3 characters"),
        (["..", ".?"], "unknown map character '\\?' at row 2, column 2"),
        ([], "no rows"),
    ],
)
def test_parse_errors(rows, message):
    if message is None:
        parse_ascii(rows)
        return
    with pytest.raises(LayoutError, match=message):
        parse_ascii(rows)


def test_start_cell_must_be_aisle():
    with pytest.raises(LayoutError, match="start cell 2 is not an aisle"):
        parse_ascii([".#.", "..."], start_cells=[2])
