"""Passages too narrow for two robots: one direction at a time, decided locally.

A stretch of a robot's route is narrow where the way across, wall to wall, is shorter than
2 rho, rho = clearance + r / 2 + l_a (+ MARGIN): two robots could not pass there with their
avoidance points the safety radius apart. Before it enters one, a robot looks at the robots it
senses that contend for the same stretch from the other side (inside it and not moving its way,
or beyond its middle and not moving away) and yields to any that is inside, or nearer the
middle (ties broken by position, the same way for both). A yielding robot waits beside the
mouth, off to its right, so the robots coming out have the way clear; when no contender has
priority it goes. Robots going the same way follow each other through. No robot is told
anything: both of a pair judge the same sensed positions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from mjnav.constants import MOVING  # a contender slower than this is standing (and still contends)
from mjnav.routes import Grid, Route

LOOK_AHEAD = 2.5  # m of route ahead searched for a narrow stretch
CONTEND_RANGE = 1.5  # m from the stretch's middle within which a robot beyond it contends
TIE = 0.05  # m: distances to the middle closer than this are a tie
WAIT_BACK = 0.3  # m: the waiting point is this far back from the mouth ...
WAIT_SIDE_FACTOR = 2.0  # ... and this many rho to the right of the route
MARGIN = 0.02  # m added to rho, so a passage exactly two robots wide counts as narrow
WAIT_RADIUS = 0.5  # m: a yielding robot this near its waiting point stands where it is
YIELD_HOLD_S = 1.0  # s a robot keeps yielding after its last reason to, so it does not dither


@dataclass(frozen=True)
class Passage:
    """The narrow stretch ahead on a robot's route."""

    label: int  # which connected stretch of narrow cells (`narrow_stretches`)
    entry: np.ndarray  # (2,) its first cell on the route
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


def passing_rho(clearance: float, safety_radius: float, avoid_lookahead: float) -> float:
    """Radius of the disc two robots need to pass abreast (centres kept `clearance` from walls)."""
    return clearance + 0.5 * safety_radius + avoid_lookahead + MARGIN


def passage_ahead(route: Route, position: np.ndarray, rho: float, length: float = LOOK_AHEAD) -> Passage | None:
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
    return Passage(label, grid.centre(path[first:first + 1])[0], centroids[label], (beyond - before) / length,
                   inside=first == 0)


def must_yield(passage: Passage, position: np.ndarray, others: np.ndarray, velocities: np.ndarray,
               in_stretch: np.ndarray) -> bool:
    """Whether a contender from the other side has the stretch first.

    others, velocities: (k, 2) sensed robots (cooperative, finite); in_stretch: (k,) whether each
    stands in this stretch's cells.
    """
    if passage.inside or len(others) == 0:
        return False
    offset = others - passage.middle
    distance = np.linalg.norm(offset, axis=1)
    with_us = velocities @ passage.direction > MOVING
    towards = np.sum(velocities * -offset, axis=1) / np.maximum(distance, 1e-9)
    beyond = (offset @ passage.direction > 0) & (distance < CONTEND_RANGE) & (towards > -MOVING)
    own = float(np.linalg.norm(position - passage.middle))
    nearer = (distance < own - TIE) | ((np.abs(distance - own) <= TIE) & (_tie_key(others) < _tie_key(position)))
    return bool(np.any((in_stretch | (beyond & nearer)) & ~with_us))


def waiting_point(route: Route, passage: Passage, rho: float) -> np.ndarray:
    """Beside the mouth on the robot's right, a little back: out of the way of robots coming out."""
    right = np.array([passage.direction[1], -passage.direction[0]])
    point = passage.entry - WAIT_BACK * passage.direction + WAIT_SIDE_FACTOR * rho * right
    node = route.grid.nearest_free(point)
    if node is None:
        return point
    free: np.ndarray = route.grid.centre(np.array([node]))[0]
    return free


def in_stretch(grid: Grid, rho: float, passage: Passage, points: np.ndarray) -> np.ndarray:
    """(k,) whether each point stands in a cell of the passage's stretch."""
    cols, rows = np.round((points - grid.origin) / grid.resolution).astype(int).T
    on = (rows >= 0) & (rows < grid.shape[0]) & (cols >= 0) & (cols < grid.shape[1])
    labels = narrow_stretches(grid, rho)[0]
    inside: np.ndarray = on & (labels[np.clip(rows, 0, grid.shape[0] - 1), np.clip(cols, 0, grid.shape[1] - 1)]
                              == passage.label)
    return inside


def _tie_key(points: np.ndarray) -> np.ndarray:
    points = np.asarray(points, dtype=float)
    key: np.ndarray = points[..., 0] + 1e-3 * points[..., 1]
    return key


def yield_point(route: Route, position: np.ndarray, rho: float, others: np.ndarray, velocities: np.ndarray
                ) -> tuple[bool, np.ndarray | None]:
    """Whether a narrow stretch lies ahead, and where to wait if a contender has it first (None: go on).

    others, velocities: (k, 2) the cooperative robots sensed (velocity NaN: taken as standing).
    """
    passage = passage_ahead(route, position, rho)
    if passage is None:
        return False, None
    known = np.all(np.isfinite(others), axis=1)
    others, velocities = others[known], np.nan_to_num(velocities[known])
    if passage.inside or len(others) == 0:  # it goes (`must_yield`)
        return True, None
    if not must_yield(passage, position, others, velocities, in_stretch(route.grid, rho, passage, others)):
        return True, None
    return True, waiting_point(route, passage, rho)


class PassageRule:
    """One robot's passage rule over time: yields for at least YIELD_HOLD_S once it has a reason to,
    and stands still once near its waiting point."""

    def __init__(self, rho: float, lookahead: float, period: float) -> None:
        self.rho, self.lookahead, self.period = rho, lookahead, period
        self.wait: np.ndarray | None = None
        self.hold_s = 0.0

    def aim(self, route: Route, pose: np.ndarray, others: np.ndarray, velocities: np.ndarray
            ) -> tuple[bool, np.ndarray | None]:
        """Whether a narrow stretch lies ahead, and the point to aim at while yielding (None: go)."""
        ahead, wait = yield_point(route, pose[:2], self.rho, others, velocities)
        if wait is not None:
            self.wait, self.hold_s = wait, YIELD_HOLD_S
        elif self.hold_s > 0 and ahead:
            self.hold_s -= self.period
        else:
            self.wait = None
        if self.wait is None or self.hold_s <= 0:
            return ahead, None
        if np.linalg.norm(self.wait - pose[:2]) >= WAIT_RADIUS:
            return ahead, self.wait
        # near the waiting point: aim at its own CLF point, so it stands where it is
        point: np.ndarray = pose[:2] + self.lookahead * np.array([np.cos(pose[2]), np.sin(pose[2])])
        return ahead, point
