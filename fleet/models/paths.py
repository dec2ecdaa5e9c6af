"""Shortest paths over a layout's aisle cells: distance rows, and the DAGs of all shortest paths.

:class:`GridPaths` computes breadth-first distances from many cells at once and caches them.
:func:`shortest_path_layers` expands the DAGs of all shortest paths of many legs (source cell,
target cell) at once, a layer of every leg per numpy step: building a thousand robots'
automata this way costs a few hundred array operations instead of a Python loop over every
state (:func:`fleet.models.batch.build_models`).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import breadth_first_order, dijkstra

from fleet.errors import ModelSizeError
from fleet.models.layout import AISLE, Layout
from fleet.types import Cell

__all__ = ["INF", "DIRECTIONS", "GridPaths", "Layers", "grid_graph", "shortest_path_layers"]

INF = int(np.iinfo(np.int32).max)
"""Distance of an unreachable cell."""
_FEW = 4
"""Fewest sources whose distance rows :func:`_bfs_rows` computes level by level (161 x 63 map,
one source: 0.5 ms by Dijkstra, 1.2 ms by levels; 16 sources: 0.7 and 0.5 ms each)."""
DIRECTIONS = (1, 3, 5, 7)
"""Event codes (N, E, S, W) of the rows of :attr:`Layout.neighbour_table`."""


class GridPaths:
    """Breadth-first distances over the passable aisle cells of a layout.

    Cells in ``blocked`` (fallen boxes, failed robots) and non-aisle cells are impassable. Rows of
    distances are computed in batches and cached, so building many models is cheap.
    """

    def __init__(self, layout: Layout, blocked: Iterable[Cell] = (), *,
                 max_rows: int | None = None) -> None:
        self.layout = layout
        self.blocked = frozenset(int(c) for c in blocked)
        n = layout.size
        passable = np.zeros(n + 2, dtype=bool)
        passable[1 : n + 1] = layout.kinds == AISLE
        for c in self.blocked:
            if 1 <= c <= n:
                passable[c] = False
        self.passable = passable
        nbr = layout.neighbour_table
        src, dst = [], []
        cells = np.flatnonzero(passable)
        for d in range(4):  # both directions of every edge: a directed search needs no copy
            v = nbr[d, cells]
            ok = (v > 0) & passable[v]
            src.append(cells[ok])
            dst.append(v[ok])
        s, t = np.concatenate(src), np.concatenate(dst)
        # (float64 weights: scipy's searches take that type, and would copy any other per call)
        self._graph = csr_matrix((np.ones(len(s)), (s, t)), shape=(n + 2, n + 2))
        self._rows: dict[Cell, np.ndarray] = {}
        if max_rows is not None and max_rows < 1:
            raise ValueError(f"GridPaths: max_rows {max_rows} must be at least 1")
        self.max_rows = max_rows if max_rows is not None else max(16, 2**25 // (4 * len(passable)))
        """How many rows the cache keeps (default: about 32 MB of them, at least 16: a row of
        the largest layout is 16 MB)."""

    def prefetch(self, sources: Iterable[Cell]) -> None:
        """Compute and cache the distance rows of ``sources``.

        The cache keeps :attr:`max_rows` rows, so that one instance can serve a long run of
        model building: rows prefetched again move to the back (a hit in :meth:`dist` does
        not move its row), and the rows prefetched least recently make room for new ones. The
        rows of ``sources`` stay (a request larger than the cache keeps them all, and the next
        miss brings the cache back to its size, from the oldest rows), as their caller reads
        them next. The rows one request computes are one block (:meth:`stacked` reads it in
        place); once some of them are dropped, the others are copied out of it."""
        wanted = dict.fromkeys(int(c) for c in sources)  # (in the order asked)
        rows = self._rows
        for c in wanted:
            if c in rows:
                rows[c] = rows.pop(c)
        todo = sorted(wanted.keys() - rows.keys())
        excess = len(rows) + len(todo) - self.max_rows
        if todo and excess > 0:
            gone = [c for c in rows if c not in wanted][:excess]
            blocks = {id(base) for c in gone if (base := rows[c].base) is not None}
            for c in gone:
                del rows[c]
            # (a row kept from a block some of whose rows went holds the whole block: copied
            # out, so that what the cache holds stays about its rows)
            for c, row in rows.items():
                if id(row.base) in blocks:
                    rows[c] = row.copy()
        # (one block for all the rows of a request, filled 256 sources at a time: the rows of
        # a build's targets are then read in place, see :meth:`stacked`)
        block = np.empty((len(todo), len(self.passable)), dtype=np.int32)
        for i in range(0, len(todo), 256):
            chunk = todo[i : i + 256]
            _bfs_rows(self._graph, chunk, out=block[i : i + 256])
        for c, row in zip(todo, block, strict=True):
            self._rows[c] = row

    def stacked(self, sources: Sequence[Cell]) -> tuple[np.ndarray, np.ndarray]:
        """The distance rows of ``sources`` as one 2-d array, and the row of each source in it.

        The rows computed by one :meth:`prefetch` are one block: when all of ``sources`` come
        from one block, the block itself is returned (no copy of megabytes of rows); otherwise
        a stack of the rows. The array is the cache's: read it, never write to it.
        """
        rows = [self.dist(c) for c in sources]
        base = rows[0].base if rows else None
        if (isinstance(base, np.ndarray) and base.ndim == 2 and base.flags.c_contiguous
                and base.shape[1] == len(self.passable)
                and all(r.base is base for r in rows)):
            at = np.array([r.__array_interface__["data"][0] for r in rows], dtype=np.int64)
            return base, (at - base.__array_interface__["data"][0]) // base.strides[0]
        return np.stack(rows), np.arange(len(rows))

    def dist(self, source: Cell) -> np.ndarray:
        """Distances from ``source`` to every cell (:data:`INF` where unreachable)."""
        row = self._rows.get(source)
        if row is None:
            self.prefetch([source])
            row = self._rows[source]
        return row


def grid_graph(layout: Layout, blocked: Iterable[Cell] = ()) -> Any:
    """The layout's passable aisle cells as a :class:`networkx.Graph`, for one's own analyses
    (centrality of aisles, cuts, paths): a node per cell number with its ``row`` and ``col``
    (1-based), an edge between grid neighbours; cells in ``blocked`` left out.

    Examples
    --------
    >>> from fleet.models.layout import parse_ascii
    >>> g = grid_graph(parse_ascii(["...", ".#.", "..."]))
    >>> g.number_of_nodes(), g.number_of_edges(), g.nodes[4]
    (8, 8, {'row': 2, 'col': 1})
    """
    import networkx as nx

    paths = GridPaths(layout, blocked)
    cells = np.flatnonzero(paths.passable)
    g = nx.Graph()
    g.add_nodes_from((int(c), {"row": (int(c) - 1) // layout.cols + 1,
                               "col": (int(c) - 1) % layout.cols + 1}) for c in cells)
    for d in (1, 2):  # east and south: each edge once
        v = layout.neighbour_table[d, cells]
        ok = (v > 0) & paths.passable[v]
        g.add_edges_from(zip(cells[ok].tolist(), v[ok].tolist(), strict=True))
    return g


def _bfs_rows(graph: csr_matrix, sources: list[Cell], out: np.ndarray | None = None
              ) -> np.ndarray:
    """Distance rows (int32, :data:`INF` where unreachable) from each of ``sources``, written
    into ``out`` if given (an int32 array of ``len(sources)`` rows).

    scipy's ``shortest_path`` returns float rows and took twice as long; its
    ``breadth_first_order`` gives each source's visiting order and predecessors, from which
    all depths follow at once: in one visiting order a node's parent comes earlier, and the
    parents' positions never decrease, so each level ends where the children of the level
    before end: at the number of positions whose parent comes before that level's end (one
    cumulative count over every source's order, read once per level for all sources of a
    batch). For fewer than :data:`_FEW` sources scipy's Dijkstra with unit weights is faster
    (a level costs a few array operations here, shared by every source of a batch).
    """
    n = graph.shape[0]
    rows = np.empty((len(sources), n), dtype=np.int32) if out is None else out
    if len(sources) < _FEW:
        d = dijkstra(graph, directed=True, indices=sources, unweighted=True)
        rows[:] = np.where(np.isfinite(d), d, INF).reshape(len(sources), n)
        return rows
    # (int32 positions where they fit: less memory to read in the levels' counts)
    pos = np.int32 if len(sources) * n < 2**31 else np.int64
    rank = np.empty(n, dtype=pos)
    orders, parents, offsets = [], [], [0]
    for s in sources:
        order, pred = breadth_first_order(graph, s, directed=True, return_predecessors=True)
        at = offsets[-1]
        rank[order] = np.arange(at, at + len(order), dtype=pos)
        parent = np.empty(len(order), dtype=pos)
        parent[0] = at - 1  # the root: before its own first child's parent
        parent[1:] = rank[pred[order[1:]]]
        orders.append(order)
        parents.append(parent)
        offsets.append(at + len(order))
    # before[p]: how many positions have their parent before p (the root's parent is p - 1)
    before = np.cumsum(np.bincount(np.concatenate(parents) + 1, minlength=offsets[-1] + 1))
    start, stop = np.asarray(offsets[:-1]), np.asarray(offsets[1:])
    bounds = [start, start + 1]  # level 0 is the root
    while True:
        ends = np.minimum(before[bounds[-1]], stop)
        if (ends == bounds[-1]).all():
            break
        bounds.append(ends)
    runs = np.diff(np.stack(bounds), axis=0).T  # level lengths: a row per source
    levels = np.arange(runs.shape[1], dtype=np.int32)
    rows.fill(INF)
    for row, order, run in zip(rows, orders, runs, strict=True):
        row[order] = np.repeat(levels, run)
    return rows


@dataclass(frozen=True)
class Layers:
    """The DAGs of all shortest paths of many legs, as flat arrays.

    A leg's states are numbered from 0 (its source) layer by layer, each layer in cell order,
    its target last: ``state_leg``, ``state_local``, ``state_cell`` and ``state_level``
    (distance to the target) list them a layer of every leg at a time, each leg's states in
    that order. Edges run one step closer to the target: ``edge_leg``, ``edge_from``,
    ``edge_dir`` (index into :data:`DIRECTIONS`) and ``edge_to``, listed a layer at a time,
    each layer's direction by direction (so a state's edges come in direction order).
    """

    state_leg: np.ndarray
    state_local: np.ndarray
    state_cell: np.ndarray
    state_level: np.ndarray
    edge_leg: np.ndarray
    edge_from: np.ndarray
    edge_dir: np.ndarray
    edge_to: np.ndarray


def shortest_path_layers(
    neighbours: np.ndarray, rows: np.ndarray, row_of: np.ndarray, src: np.ndarray, *,
    max_states: int | None = None, owners: np.ndarray | None = None,
) -> Layers:
    """Expand the DAG of all shortest paths of every leg ``k``: from cell ``src[k]`` to the
    target whose distance row is ``rows[row_of[k]]`` (every source must reach its target).

    The same DAG as a walk that steps from each layer to every neighbour one closer to the
    target, done for all legs together: each step is a few array operations over the current
    layers of every leg. More than ``max_states`` states in all raises
    :class:`~fleet.errors.ModelSizeError` as soon as a layer passes it, naming the robot
    ``owners[k]`` of the largest leg so far (``owners``: a robot id per leg).

    Examples
    --------
    >>> from fleet.models.layout import parse_ascii
    >>> lay = parse_ascii(["...", "...", "..."])
    >>> p = GridPaths(lay)
    >>> L = shortest_path_layers(lay.neighbour_table, p.dist(9)[None, :], np.array([0]),
    ...                          np.array([1]))
    >>> L.state_cell.tolist(), L.state_level.tolist()
    ([1, 2, 4, 3, 5, 7, 6, 8, 9], [4, 3, 3, 2, 2, 2, 1, 1, 0])
    """
    legs = len(src)
    width = rows.shape[1]
    flat = rows.reshape(-1)
    base = row_of.astype(np.int64) * width
    length = flat[base + src].astype(np.int64)
    if (length >= INF).any():
        raise ValueError("shortest_path_layers: a source does not reach its target")
    count = np.ones(legs, dtype=np.int64)  # states numbered so far, per leg
    total = legs
    s_leg: list[np.ndarray] = [np.arange(legs)]
    s_local: list[np.ndarray] = [np.zeros(legs, np.int64)]
    s_cell: list[np.ndarray] = [src]
    s_level: list[np.ndarray] = [length]
    e_leg: list[np.ndarray] = []
    e_from: list[np.ndarray] = []
    e_dir: list[np.ndarray] = []
    e_to: list[np.ndarray] = []
    f_leg = np.flatnonzero(length > 0)
    f_local, f_cell, f_level = np.zeros(len(f_leg), np.int64), src[f_leg], length[f_leg]
    while len(f_leg):
        # A layer's steps, direction by direction. A frontier is in (leg, cell) order and a
        # step moves every cell by the same offset, so each direction's keys come sorted: the
        # stable sort that merges the four runs is close to linear.
        f_base = base[f_leg]
        picked = [np.flatnonzero(flat[f_base + neighbours[d][f_cell]] == f_level - 1)
                  for d in range(4)]
        at = np.concatenate(picked)
        step_dir = np.repeat(np.arange(4), [len(p) for p in picked])
        step_leg = f_leg[at]
        key = step_leg * width + neighbours[step_dir, f_cell[at]]
        order = np.argsort(key, kind="stable")
        ordered = key[order]
        first = np.ones(len(ordered), dtype=bool)
        first[1:] = ordered[1:] != ordered[:-1]
        new = ordered[first]
        inverse = np.empty(len(key), dtype=np.int64)
        inverse[order] = np.cumsum(first) - 1
        n_leg, n_cell = new // width, new % width
        # (a new state's number in its leg: the states before it, plus its place in the
        # layer, counted from where its leg's run begins: legs come sorted)
        place = np.arange(len(new))
        run = np.ones(len(new), dtype=bool)
        run[1:] = n_leg[1:] != n_leg[:-1]
        n_local = count[n_leg] + place - np.maximum.accumulate(np.where(run, place, 0))
        n_level = np.empty(len(new), dtype=np.int64)
        n_level[inverse] = f_level[at] - 1
        count += np.bincount(n_leg, minlength=legs)
        total += len(new)
        if max_states is not None and total > max_states:
            big = int(np.argmax(count))
            raise ModelSizeError.of(total, max_states,
                                    int(owners[big]) if owners is not None else None,
                                    int(count[big]))
        for out, part in zip((s_leg, s_local, s_cell, s_level, e_leg, e_from, e_dir, e_to),
                             (n_leg, n_local, n_cell, n_level, step_leg, f_local[at], step_dir,
                              n_local[inverse]),
                             strict=True):
            out.append(part)
        more = n_level > 0
        f_leg, f_local, f_cell, f_level = n_leg[more], n_local[more], n_cell[more], n_level[more]
    return _gather(s_leg, s_local, s_cell, s_level, e_leg, e_from, e_dir, e_to)


def _gather(*parts: list[np.ndarray]) -> Layers:
    return Layers(*(np.concatenate(p) if p else np.zeros(0, np.int64) for p in parts))
