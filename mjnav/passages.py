"""Passages too narrow for two robots abreast: the stretches of a route where the way across is short.

A free cell of a route's grid is narrow where the way across, wall to wall, is shorter than
2 rho (the caller's rho: half the width two robots need to pass abreast). Connected narrow cells
form a stretch; a robot finds the first stretch along its route ahead (`passage_ahead`) and
which sensed robots stand in it (`in_stretch`). Who goes first is the controller's rule
(`mjnav.controllers.ma_clf_qp.aim.passage_contenders`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from mjnav.routes import Grid, Route


@dataclass(frozen=True)
class Passage:
    """The narrow stretch ahead on a robot's route."""

    label: int  # which connected stretch of narrow cells (`narrow_stretches`)
    middle: np.ndarray  # (2,) the centroid of all its cells: the same for robots from either side
    direction: np.ndarray  # (2,) unit, the way the robot goes through
    inside: bool  # the robot is in it already


_NARROW: dict[tuple[int, float], tuple[Grid, np.ndarray, np.ndarray]] = {}
_NARROW_KEPT = 16


def narrow_stretches(grid: Grid, rho: float) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) labels of the connected stretches of narrow cells (0: not narrow) and (labels + 1, 2)
    their centroids.

    A free cell is narrow where the way across, from its nearest footprint through the cell to the
    next footprint beyond, is shorter than 2 rho (found by stepping over the grid's distance field).
    """
    key = (id(grid), round(rho, 6))
    kept = _NARROW.get(key)
    if kept is not None and kept[0] is grid:
        return kept[1], kept[2]
    rows, cols = np.nonzero(grid.free & (grid.distance < rho))
    points = grid.origin + grid.resolution * np.column_stack([cols, rows])
    away = -grid.toward[rows, cols]
    room = 2 * rho - grid.distance[rows, cols]  # how far across a footprint must be for the cell to be narrow
    hit = np.zeros(len(rows), dtype=bool)
    for step in np.arange(grid.resolution, 2 * rho + grid.resolution, grid.resolution):
        probe = np.round((points + step * away - grid.origin) / grid.resolution).astype(int)
        on = (probe[:, 0] >= 0) & (probe[:, 0] < grid.shape[1]) & (probe[:, 1] >= 0) & (probe[:, 1] < grid.shape[0])
        blocked = np.zeros(len(rows), dtype=bool)
        blocked[on] = grid.distance[probe[on, 1], probe[on, 0]] <= 0.5 * grid.resolution
        hit |= blocked & (step <= room)
    narrow = np.zeros(grid.free.shape, dtype=bool)
    narrow[rows[hit], cols[hit]] = True
    labels, count = ndimage.label(narrow, structure=np.ones((3, 3)))
    centroids = np.zeros((count + 1, 2))
    if count:
        centre_rows_cols = np.array(ndimage.center_of_mass(narrow, labels, np.arange(1, count + 1)))
        centroids[1:] = grid.origin + grid.resolution * centre_rows_cols[:, ::-1]
    if len(_NARROW) >= _NARROW_KEPT:
        _NARROW.pop(next(iter(_NARROW)))
    _NARROW[key] = grid, labels, centroids
    return labels, centroids


def passage_ahead(route: Route, position: np.ndarray, rho: float, length: float) -> Passage | None:
    """The first narrow stretch along the route within `length`; None if there is none."""
    grid = route.grid
    node = grid.nearest_free(position)
    if node is None or not np.isfinite(route.cost[node]):
        return None
    labels, centroids = narrow_stretches(grid, rho)
    path = np.array(route.path(node, length))
    on_path = labels.ravel()[path]
    if not on_path.any():
        return None
    first = int(np.argmax(on_path > 0))
    label = int(on_path[first])
    after = np.flatnonzero(on_path[first:] != label)
    last = first + (int(after[0]) - 1 if after.size else len(path) - 1 - first)
    before, beyond = grid.centre(path[[max(first - 1, 0), min(last + 1, len(path) - 1)]])
    length = float(np.linalg.norm(beyond - before))
    if length < 1e-9:
        return None
    return Passage(label, centroids[label], (beyond - before) / length, inside=first == 0)


def in_stretch(grid: Grid, rho: float, passage: Passage, points: np.ndarray) -> np.ndarray:
    """(k,) whether each point stands in a cell of the passage's stretch."""
    cols, rows = np.round((points - grid.origin) / grid.resolution).astype(int).T
    on = (rows >= 0) & (rows < grid.shape[0]) & (cols >= 0) & (cols < grid.shape[1])
    labels = narrow_stretches(grid, rho)[0]
    inside: np.ndarray = on & (labels[np.clip(rows, 0, grid.shape[0] - 1), np.clip(cols, 0, grid.shape[1] - 1)]
                              == passage.label)
    return inside
