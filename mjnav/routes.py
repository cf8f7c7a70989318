"""Routes around static obstacles: a cost-to-go field on a grid over the robot's map.

A robot is given the static map of its world in advance (the obstacle footprints, not what it
senses). On it, a cell whose centre is closer than the robot's clearance to a footprint is
blocked; a move between free cells costs its length times (1 + `WALL_COST` x closeness to the
nearest wall + `LANE_COST` x closeness of the walls on its left), so routes keep to the middle
of open passages and, in narrow ones, to their right-hand half: opposite streams do not meet
head on. Dijkstra from the goal over the reversed moves (`scipy.sparse.csgraph`) gives every
free cell its cost-to-go and its next cell towards the goal, so the route from wherever the
robot is pushed is known without planning again.

The robot follows the route by aiming at the farthest point along it, within `lookahead` of
path length (or the goal itself), that a straight drive reaches for no more than the route
costs: a carrot that cuts corners only where that is free and never across the oncoming lane.
"""

from __future__ import annotations

import bisect
import functools
from dataclasses import dataclass

import numpy as np
from scipy import ndimage, sparse
from scipy.sparse import csgraph

from mjnav.obstacles import Obstacles

NEIGHBOURS = ((0, 1), (1, 0), (1, 1), (1, -1))  # (row, col) steps, each taken both ways
MOVES = tuple((sign * dr, sign * dc) for dr, dc in NEIGHBOURS for sign in (1, -1))
MOVE_HEADINGS = np.array([(dc, dr) for dr, dc in MOVES]) / np.hypot(*np.array(MOVES).T)[:, None]  # (moves, 2) x, y
WALL_BAND = 0.5  # m beyond the clearance over which a cell's closeness to a wall ramps to 0
WALL_COST = 2.0  # a move's cost factor grows by this much at the clearance
LANE_COST = 4.0  # ... and by this much more at the clearance of a wall on its left: keep right
MIN_CARROT = 0.4  # m: a nearer carrot could put the CLF's point inside its goal set, and stop the robot
SHORTCUT_SLACK = (0.05, 0.25)  # a straight shortcut is taken if it costs at most this fraction + metres more
PADDING = 1.0  # m of free space (beyond the clearance) around the map, the start and the goal
MAX_EVALUATIONS = 50_000_000  # cells x obstacles: a grid costing more to judge is refused
# A grid and its moves take about this much memory per cell while built (measured on long_wall: 0.6 GB at
# 0.6 M cells, 6.1 GB at 9.6 M): a grid of more cells than MAX_CELLS is refused before anything is allocated.
BYTES_PER_CELL = 650
MAX_CELLS = 2_000_000  # about 1.3 GB


@dataclass(frozen=True)
class Grid:
    """Cells of `resolution` over `origin` .. origin + shape * resolution, and their clearance."""

    origin: np.ndarray  # (2,) x, y of the centre of cell (0, 0)
    resolution: float
    shape: tuple[int, int]  # rows (y), cols (x)
    free: np.ndarray  # (rows, cols) bool: the robot's centre may be here
    distance: np.ndarray  # (rows, cols) m from the cell's centre to the nearest footprint
    toward: np.ndarray  # (rows, cols, 2) unit vector from the cell's centre to its nearest footprint point
    closeness: np.ndarray  # (rows, cols) 0 far from walls .. 1 at the clearance
    left_wall: np.ndarray  # (moves, rows, cols) closeness of the walls on the left of each of MOVES
    nearest: np.ndarray  # (rows * cols,) flat index of the nearest free cell (itself when free)

    def cell(self, point: np.ndarray) -> tuple[int, int] | None:
        """(row, col) of the cell holding `point`; None off the grid."""
        col, row = np.round((np.asarray(point) - self.origin) / self.resolution).astype(int)
        if 0 <= row < self.shape[0] and 0 <= col < self.shape[1]:
            return int(row), int(col)
        return None

    def centre(self, index: np.ndarray) -> np.ndarray:
        """World points of flat cell indices."""
        rows, cols = np.divmod(np.asarray(index), self.shape[1])
        centre: np.ndarray = self.origin + self.resolution * np.column_stack([cols, rows])
        return centre

    def flat(self, cell: tuple[int, int]) -> int:
        return cell[0] * self.shape[1] + cell[1]

    @functools.cached_property
    def any_free(self) -> bool:
        return bool(self.free.any())

    def nearest_free(self, point: np.ndarray) -> int | None:
        """The free cell closest to `point` (flat index; off the grid: from the nearest edge cell)."""
        if not self.any_free:
            return None
        col, row = np.round((np.asarray(point) - self.origin) / self.resolution).astype(int)
        row, col = int(np.clip(row, 0, self.shape[0] - 1)), int(np.clip(col, 0, self.shape[1] - 1))
        return int(self.nearest[self.flat((row, col))])

    def factor(self, move: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """A move's cost per metre at cells (rows, cols) along `move` (indices into MOVES); inf where blocked."""
        factor = cost_factor(self.closeness[rows, cols], self.left_wall[move, rows, cols])
        result: np.ndarray = np.where(self.free[rows, cols], factor, np.inf)
        return result

    def segment_costs(self, start: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """(k,) what driving straight from `start` to each of `ends` costs on the grid; inf across blocked cells."""
        offset = ends - start
        length = np.linalg.norm(offset, axis=1)
        samples = max(int(np.ceil(length.max(initial=0.0) / self.resolution)), 1) + 1
        t = np.linspace(0.0, 1.0, samples)
        points = start + offset[:, None, :] * t[None, :, None]  # (k, samples, 2)
        cols, rows = np.round((points - self.origin) / self.resolution).astype(int).transpose(2, 0, 1)
        inside = (rows >= 0) & (rows < self.shape[0]) & (cols >= 0) & (cols < self.shape[1])
        rows, cols = np.clip(rows, 0, self.shape[0] - 1), np.clip(cols, 0, self.shape[1] - 1)
        move = np.argmax(offset @ MOVE_HEADINGS.T, axis=1)[:, None]  # the move nearest each segment's heading
        factor = np.where(inside, self.factor(move, rows, cols), np.inf)
        # the trapezoid rule over the samples, each segment's own length
        cost: np.ndarray = length * 0.5 * (factor[:, 1:] + factor[:, :-1]).mean(axis=1)
        return cost


def grid_bounds(obstacles: Obstacles, points: np.ndarray, clearance: float, resolution: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """The grid's corners: the map's footprints and `points` (start, goal), padded, on a 1 m lattice.

    On the lattice, robots whose own start and goal lie within the map get the same bounds.
    """
    extent = np.empty((0, 2))
    if len(obstacles):
        reach = np.einsum("kij,kj->ki", np.abs(obstacles.axes), obstacles.half) + obstacles.radius[:, None]
        extent = np.vstack([obstacles.center - reach, obstacles.center + reach])
    every = np.vstack([extent, points])
    pad = PADDING + clearance
    low = np.floor((every.min(axis=0) - pad) / PADDING) * PADDING
    high = np.ceil((every.max(axis=0) + pad) / PADDING) * PADDING
    return low, high


def build_grid(obstacles: Obstacles, low: np.ndarray, high: np.ndarray, clearance: float, resolution: float
               ) -> Grid:
    """Cells over low .. high, each judged exactly against the footprints."""
    cols, rows = (int(n) + 1 for n in np.ceil((high - low) / resolution))  # Python ints: a far obstacle overflows int64
    _check_size(rows, cols, len(obstacles), resolution)
    xs, ys = low[0] + resolution * np.arange(cols), low[1] + resolution * np.arange(rows)
    centres = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    wall, distance = obstacles.nearest(centres)
    offset = np.nan_to_num(wall - centres)
    toward = (offset / np.maximum(np.linalg.norm(offset, axis=1), 1e-12)[:, None]).reshape(rows, cols, 2)
    distance = distance.reshape(rows, cols)
    left_wall = _left_walls(obstacles, centres, clearance).reshape(len(MOVES), rows, cols)
    closeness = np.clip((clearance + WALL_BAND - distance) / WALL_BAND, 0.0, 1.0)
    free = distance >= clearance
    # every cell's nearest free cell, once (a robot pushed near a wall is in a blocked cell)
    _, (near_rows, near_cols) = ndimage.distance_transform_edt(~free, return_indices=True)
    nearest = (near_rows * cols + near_cols).ravel()
    return Grid(low, resolution, (int(rows), int(cols)), free, distance, toward, closeness, left_wall, nearest)


def _check_size(rows: int, cols: int, obstacles: int, resolution: float) -> None:
    """Refuse a grid too large to judge or to hold, before allocating it."""
    grid = f"a route grid of {rows} x {cols} cells at {resolution:g} m"
    way_out = "use a coarser route_resolution, or route=\"none\""
    if rows * cols > MAX_CELLS:
        raise ValueError(f"{grid} would take about {rows * cols * BYTES_PER_CELL / 1e9:.3g} GB of memory, more "
                         f"than {MAX_CELLS} cells (mjnav.routes.MAX_CELLS): {way_out}")
    if rows * cols * max(obstacles, 1) > MAX_EVALUATIONS:
        raise ValueError(f"{grid} over {obstacles} obstacles exceeds {MAX_EVALUATIONS:.0e} cell-obstacle checks: "
                         f"{way_out}")


def edges(grid: Grid) -> sparse.csr_matrix:
    """8-connected moves between free cells, weighted by length, closeness to walls and lane.

    Moves are directed: one with a wall close on its left costs more (`LANE_COST`).
    """
    rows, cols = grid.shape
    index = np.arange(rows * cols).reshape(rows, cols)
    heads, tails, weights = [], [], []
    for move, (dr, dc) in enumerate(MOVES):
        r0, r1 = max(0, -dr), rows - max(0, dr)
        c0, c1 = max(0, -dc), cols - max(0, dc)
        a = (slice(r0, r1), slice(c0, c1))
        b = (slice(r0 + dr, r1 + dr), slice(c0 + dc, c1 + dc))
        ok = grid.free[a] & grid.free[b]
        if dr and dc:  # a diagonal never cuts a blocked corner
            ok &= grid.free[r0 + dr:r1 + dr, c0:c1] & grid.free[r0:r1, c0 + dc:c1 + dc]
        factor = cost_factor(grid.closeness, grid.left_wall[move])
        heads.append(index[a][ok])
        tails.append(index[b][ok])
        weights.append(grid.resolution * np.hypot(dr, dc) * 0.5 * (factor[a][ok] + factor[b][ok]))
    n = rows * cols
    return sparse.csr_matrix((np.concatenate(weights), (np.concatenate(heads), np.concatenate(tails))), shape=(n, n))


def cost_factor(closeness: np.ndarray, left_wall: np.ndarray) -> np.ndarray:
    """A move's cost per metre of path: 1 + WALL_COST c + LANE_COST c_left."""
    factor: np.ndarray = 1.0 + closeness * WALL_COST + LANE_COST * left_wall
    return factor


def _left_walls(obstacles: Obstacles, centres: np.ndarray, clearance: float) -> np.ndarray:
    """(moves, cells) for each of MOVES: max over footprints of closeness x how far left of the move it lies."""
    headings = MOVE_HEADINGS
    result = np.zeros((len(MOVES), len(centres)))
    if len(obstacles) == 0:
        return result
    chunk = max(1, 2**18 // len(obstacles))
    for start in range(0, len(centres), chunk):
        cells = centres[start:start + chunk]
        surface, distance = obstacles.closest_many(cells)
        offset = surface - cells[:, None, :]
        offset /= np.maximum(np.linalg.norm(offset, axis=2), 1e-12)[..., None]
        closeness = np.clip((clearance + WALL_BAND - distance) / WALL_BAND, 0.0, 1.0)  # (p, k)
        side = headings[:, None, None, 0] * offset[None, ..., 1] - headings[:, None, None, 1] * offset[None, ..., 0]
        result[:, start:start + chunk] = (closeness[None] * np.clip(side, 0.0, 1.0)).max(axis=2)
    return result


_GRIDS: dict[tuple[bytes, tuple[float, ...], float, float], tuple[Grid, sparse.csr_matrix]] = {}
_GRIDS_KEPT = 8


def shared_grid(obstacles: Obstacles, points: np.ndarray, clearance: float, resolution: float
                ) -> tuple[Grid, sparse.csr_matrix]:
    """The grid and its moves; robots with the same map, clearance and grid bounds share them.

    Sharing is only a saving: the grid depends on nothing but the key.
    """
    low, high = grid_bounds(obstacles, points, clearance, resolution)
    key = (_obstacles_key(obstacles), (*low, *high), clearance, resolution)
    if key not in _GRIDS:
        if len(_GRIDS) >= _GRIDS_KEPT:
            _GRIDS.pop(next(iter(_GRIDS)))
        grid = build_grid(obstacles, low, high, clearance, resolution)
        _GRIDS[key] = grid, edges(grid)
    return _GRIDS[key]


class Route:
    """The cost-to-go field towards one goal on a robot's map, and the carrot along it."""

    def __init__(self, obstacles: Obstacles, start: np.ndarray, goal: np.ndarray, clearance: float,
                 resolution: float, lookahead: float) -> None:
        self.goal = np.asarray(goal, dtype=float)
        self.lookahead = lookahead
        self.grid, self.graph = shared_grid(obstacles, np.vstack([start, goal]), clearance, resolution)
        self._walk: tuple[int, list[int], list[float]] | None = None  # the last `path` walk
        self._walk_length = 0.0
        self._solve(self.graph)

    def _solve(self, graph: sparse.csr_matrix) -> None:
        source = self.grid.nearest_free(self.goal)
        if source is None:
            self.source = -1
            self.cost, self.next = np.full(self.grid.free.size, np.inf), np.full(self.grid.free.size, -9999)
            return
        self.source = source
        # cost-to-go: distances from the goal over the moves reversed; a cell's predecessor is its next cell
        self.cost, self.next = csgraph.dijkstra(graph.T.tocsr(), directed=True, indices=source,
                                                return_predecessors=True)

    def reachable(self, position: np.ndarray) -> bool:
        node = self.grid.nearest_free(position)
        return node is not None and bool(np.isfinite(self.cost[node]))

    def cost_to_go(self, position: np.ndarray) -> float:
        """Route cost (length weighted by the walls' closeness) from the position to the goal; inf if unreachable.

        From a blocked cell or off the grid, plus the distance to the nearest free cell, so the cost
        still falls while the robot comes back.
        """
        node = self.grid.nearest_free(position)
        if node is None:
            return np.inf
        own = self.grid.cell(position)
        if own is not None and node == self.grid.flat(own):
            return float(self.cost[node])
        return float(self.cost[node] + np.linalg.norm(self.grid.centre(np.array([node]))[0] - position))

    def target(self, position: np.ndarray) -> np.ndarray:
        """Where to aim: the goal, or else the farthest point along the route, when driving straight
        there costs no more than the route does (so a shortcut never cuts across the oncoming lane)."""
        position = np.asarray(position, dtype=float)
        node = self.grid.nearest_free(position)
        if node is None or not np.isfinite(self.cost[node]):
            return self.goal  # no route: head straight for the goal (and stop safely if blocked)
        # pushed into a cell too near a wall, or off the grid: judge shortcuts from the nearest free cell
        own = self.grid.cell(position)
        seen_from = position if own is not None and node == self.grid.flat(own) else self.grid.centre(
            np.array([node]))[0]
        path = self.path(node, self.lookahead)
        points = np.vstack([self.grid.centre(np.array(path)), self.goal])
        route_cost = self.cost[node] - np.append(self.cost[path], 0.0)
        budget = route_cost * (1.0 + SHORTCUT_SLACK[0]) + SHORTCUT_SLACK[1]
        taken = np.flatnonzero(self.grid.segment_costs(seen_from, points) <= budget)
        best = int(taken[-1]) if taken.size else min(1, len(path) - 1)
        if best == len(path) or path[best] == self.source:  # the goal, or its own cell (too near a wall)
            return self.goal
        carrot = points[best]
        offset = carrot - position
        gap = float(np.linalg.norm(offset))
        if 1e-9 < gap < MIN_CARROT:  # as near as that, the way is the direction, not the point
            carrot = position + MIN_CARROT * offset / gap
        target: np.ndarray = carrot
        return target

    def path(self, node: int, length: float) -> list[int]:
        """Route nodes from `node` on, up to `length` metres of path (the goal's node ends it).

        The last walk is kept: the carrot and the passage priority (`aim.passage_contenders`) ask from the same
        node each step.
        """
        walk = self._walk
        if walk is None or walk[0] != node or (walk[2][-1] < length and self.next[walk[1][-1]] >= 0):
            # as far as anyone has asked for: the carrot and the passage priority ask different lengths
            self._walk_length = max(self._walk_length, length)
            walk = self._walk = (node, *self._walk_from(node, self._walk_length))
        _, path, travelled = walk
        return path[:bisect.bisect_left(travelled, length) + 1]

    def _walk_from(self, node: int, length: float) -> tuple[list[int], list[float]]:
        """Nodes from `node` until `length` metres are reached (or the goal), and the metres after each."""
        path, travelled = [node], [0.0]
        while travelled[-1] < length and self.next[path[-1]] >= 0:
            step = int(self.next[path[-1]])
            travelled.append(travelled[-1] + self.grid.resolution * (
                1.0 if abs(step - path[-1]) in (1, self.grid.shape[1]) else np.sqrt(2)))
            path.append(step)
        return path, travelled


def _obstacles_key(obstacles: Obstacles) -> bytes:
    return b"".join(np.ascontiguousarray(a).tobytes() for a in (
        obstacles.kind, obstacles.center, obstacles.axes, obstacles.half, obstacles.radius))
