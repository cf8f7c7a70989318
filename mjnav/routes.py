"""Routes around static obstacles: a cost-to-go field on a grid over the robot's map.

A robot is given the static map of its world in advance (the obstacle footprints, not what it
senses). On it, a cell whose centre is closer than the robot's clearance to a footprint is
blocked; a move between free cells costs its length times (1 + `wall_cost` x closeness to the
nearest wall), so routes keep to the middle of passages. Dijkstra from the goal
(`scipy.sparse.csgraph`) gives every free cell its cost-to-go and its next cell towards the
goal, so the route from wherever the robot is pushed is known without planning again.

The robot follows the route by aiming at the farthest cell along it, within `lookahead` of
path length, that it can reach in a straight line over free cells: a carrot that cuts corners
only where that is free. `replan` adds a cost around given points (robots that have blocked
the way for long) and solves again, so a jammed passage is avoided when another exists.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from mjnav.obstacles import Obstacles

NEIGHBOURS = ((0, 1), (1, 0), (1, 1), (1, -1))  # (row, col) steps; the graph is undirected
WALL_BAND = 0.5  # m beyond the clearance over which a cell's closeness to a wall ramps to 0
PADDING = 1.0  # m of free space around the map, the start and the goal
MAX_CELLS = 4_000_000  # a finer grid than this is refused (memory, planning time)
BLOCKED_COST = 4.0  # extra cost factor around a replanning blocker


@dataclass(frozen=True)
class Grid:
    """Cells of `resolution` over `origin` .. origin + shape * resolution, and their clearance."""

    origin: np.ndarray  # (2,) x, y of the centre of cell (0, 0)
    resolution: float
    shape: tuple[int, int]  # rows (y), cols (x)
    free: np.ndarray  # (rows, cols) bool: the robot's centre may be here
    closeness: np.ndarray  # (rows, cols) 0 far from walls .. 1 at the clearance

    def cell(self, point: np.ndarray) -> tuple[int, int]:
        col, row = np.round((np.asarray(point) - self.origin) / self.resolution).astype(int)
        return int(np.clip(row, 0, self.shape[0] - 1)), int(np.clip(col, 0, self.shape[1] - 1))

    def centre(self, index: np.ndarray) -> np.ndarray:
        """World points of flat cell indices."""
        rows, cols = np.divmod(np.asarray(index), self.shape[1])
        centre: np.ndarray = self.origin + self.resolution * np.column_stack([cols, rows])
        return centre

    def flat(self, cell: tuple[int, int]) -> int:
        return cell[0] * self.shape[1] + cell[1]

    def nearest_free(self, point: np.ndarray) -> int | None:
        """The free cell closest to `point` (flat index), None when nothing is free."""
        cell = self.cell(point)
        if self.free[cell]:
            return self.flat(cell)
        candidates = np.flatnonzero(self.free)
        if len(candidates) == 0:
            return None
        return int(candidates[np.argmin(np.linalg.norm(self.centre(candidates) - point, axis=1))])

    def visible(self, start: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """(k,) whether each straight segment start -> ends[k] stays on free cells of the grid."""
        length = np.linalg.norm(ends - start, axis=1)
        samples = max(int(np.ceil(length.max(initial=0.0) / (0.5 * self.resolution))), 1) + 1
        t = np.linspace(0.0, 1.0, samples)
        points = start + (ends - start)[:, None, :] * t[None, :, None]  # (k, samples, 2)
        cols, rows = np.round((points - self.origin) / self.resolution).astype(int).transpose(2, 0, 1)
        inside = (rows >= 0) & (rows < self.shape[0]) & (cols >= 0) & (cols < self.shape[1])
        result: np.ndarray = np.all(inside & self.free[np.clip(rows, 0, self.shape[0] - 1),
                                                        np.clip(cols, 0, self.shape[1] - 1)], axis=1)
        return result


def build_grid(obstacles: Obstacles, points: np.ndarray, clearance: float, resolution: float) -> Grid:
    """The grid over the map's footprints and `points` (start, goal), padded; cells judged exactly."""
    extent = np.empty((0, 2))
    if len(obstacles):
        reach = np.einsum("kij,kj->ki", np.abs(obstacles.axes), obstacles.half) + obstacles.radius[:, None]
        extent = np.vstack([obstacles.center - reach, obstacles.center + reach])
    every = np.vstack([extent.reshape(-1, 2), points])
    low, high = every.min(axis=0) - PADDING, every.max(axis=0) + PADDING
    cols, rows = (np.ceil((high - low) / resolution).astype(int) + 1)
    if rows * cols > MAX_CELLS:
        raise ValueError(f"a route grid of {rows} x {cols} cells at {resolution:g} m exceeds {MAX_CELLS} cells: "
                         "use a coarser route_resolution")
    xs, ys = low[0] + resolution * np.arange(cols), low[1] + resolution * np.arange(rows)
    centres = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    distance = obstacles.distance(centres).reshape(rows, cols)
    closeness = np.clip((clearance + WALL_BAND - distance) / WALL_BAND, 0.0, 1.0)
    return Grid(low, resolution, (int(rows), int(cols)), distance >= clearance, closeness)


def edges(grid: Grid, extra: np.ndarray | None = None) -> sparse.csr_matrix:
    """8-connected moves between free cells, weighted by length and closeness to walls (and `extra`)."""
    rows, cols = grid.shape
    index = np.arange(rows * cols).reshape(rows, cols)
    weight_field = 1.0 + grid.closeness * 2.0 + (0.0 if extra is None else extra)
    heads, tails, weights = [], [], []
    for dr, dc in NEIGHBOURS:
        r0, r1 = max(0, -dr), rows - max(0, dr)
        c0, c1 = max(0, -dc), cols - max(0, dc)
        a = (slice(r0, r1), slice(c0, c1))
        b = (slice(r0 + dr, r1 + dr), slice(c0 + dc, c1 + dc))
        ok = grid.free[a] & grid.free[b]
        if dr and dc:  # a diagonal never cuts a blocked corner
            ok &= grid.free[r0 + dr:r1 + dr, c0:c1] & grid.free[r0:r1, c0 + dc:c1 + dc]
        length = grid.resolution * np.hypot(dr, dc)
        heads.append(index[a][ok])
        tails.append(index[b][ok])
        weights.append(length * 0.5 * (weight_field[a][ok] + weight_field[b][ok]))
    n = rows * cols
    return sparse.csr_matrix((np.concatenate(weights), (np.concatenate(heads), np.concatenate(tails))), shape=(n, n))


_GRIDS: dict[tuple[bytes, tuple[float, ...], float, float], tuple[Grid, sparse.csr_matrix]] = {}
_GRIDS_KEPT = 8


def shared_grid(obstacles: Obstacles, points: np.ndarray, clearance: float, resolution: float
                ) -> tuple[Grid, sparse.csr_matrix]:
    """The grid and its moves; robots with the same map, clearance and bounds share them.

    Sharing is only a saving: the grid depends on nothing but its arguments.
    """
    low = np.floor(points.min(axis=0) / PADDING) * PADDING  # bounds on a coarse lattice, so they repeat
    high = np.ceil(points.max(axis=0) / PADDING) * PADDING
    key = (_obstacles_key(obstacles), (*low, *high), clearance, resolution)
    if key not in _GRIDS:
        if len(_GRIDS) >= _GRIDS_KEPT:
            _GRIDS.pop(next(iter(_GRIDS)))
        grid = build_grid(obstacles, np.vstack([low, high]), clearance, resolution)
        _GRIDS[key] = grid, edges(grid)
    return _GRIDS[key]


class Route:
    """The cost-to-go field towards one goal on a robot's map, and the carrot along it."""

    def __init__(self, obstacles: Obstacles, start: np.ndarray, goal: np.ndarray, clearance: float,
                 resolution: float, lookahead: float) -> None:
        self.goal = np.asarray(goal, dtype=float)
        self.lookahead = lookahead
        self.grid, self.graph = shared_grid(obstacles, np.vstack([start, goal]), clearance, resolution)
        self.solve(self.graph)

    def solve(self, graph: sparse.csr_matrix) -> None:
        source = self.grid.nearest_free(self.goal)
        if source is None:
            self.cost, self.next = np.full(self.grid.free.size, np.inf), np.full(self.grid.free.size, -9999)
            return
        self.source = source
        self.cost, self.next = csgraph.dijkstra(graph, directed=False, indices=source, return_predecessors=True)

    def replan(self, blockers: np.ndarray, radius: float) -> None:
        """Solve again with cells within `radius` of the blockers made costly (not forbidden)."""
        centres = self.grid.centre(np.arange(self.grid.free.size))
        extra = np.zeros(self.grid.free.size)
        for point in np.atleast_2d(blockers):
            extra[np.linalg.norm(centres - point, axis=1) < radius] = BLOCKED_COST
        self.solve(edges(self.grid, extra.reshape(self.grid.shape)))

    def reachable(self, position: np.ndarray) -> bool:
        node = self.grid.nearest_free(position)
        return node is not None and bool(np.isfinite(self.cost[node]))

    def cost_to_go(self, position: np.ndarray) -> float:
        """Route length (weighted) from the position's cell to the goal; inf when unreachable."""
        node = self.grid.nearest_free(position)
        return float(self.cost[node]) if node is not None else np.inf

    def target(self, position: np.ndarray) -> np.ndarray:
        """Where to aim: the goal when it is in straight sight over free cells, else the carrot."""
        position = np.asarray(position, dtype=float)
        node = self.grid.nearest_free(position)
        if node is None or not np.isfinite(self.cost[node]):
            return self.goal  # no route: head straight for the goal (and stop safely if blocked)
        # pushed into a cell too near a wall (or off the grid): judge sight from the nearest free cell
        own_cell = node == self.grid.flat(self.grid.cell(position))
        seen_from = position if own_cell else self.grid.centre(np.array([node]))[0]
        if self.grid.visible(seen_from, self.goal[None])[0]:
            return self.goal
        path = self.path(node, self.lookahead)
        points = self.grid.centre(np.array(path))
        seen = np.flatnonzero(self.grid.visible(seen_from, points))
        if len(seen) == 0:
            step: np.ndarray = points[min(1, len(points) - 1)]
            return step
        if path[seen[-1]] == self.source:  # the goal's own cell is too near a wall: aim at the goal itself
            return self.goal
        target: np.ndarray = points[seen[-1]]
        return target


    def path(self, node: int, length: float) -> list[int]:
        """Route nodes from `node` on, up to `length` of path (the goal's node ends it)."""
        path = [node]
        steps = int(np.ceil(length / self.grid.resolution))
        while len(path) <= steps and self.next[path[-1]] >= 0:
            path.append(int(self.next[path[-1]]))
        return path


def _obstacles_key(obstacles: Obstacles) -> bytes:
    return b"".join(np.ascontiguousarray(a).tobytes() for a in (
        obstacles.kind, obstacles.center, obstacles.axes, obstacles.half, obstacles.radius))
