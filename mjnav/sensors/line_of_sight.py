"""`line_of_sight`: agents in range and in view; obstacles only where a scan ray hits them."""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from mjnav import params
from mjnav.params import Param
from mjnav.sensors.base import Reading, Sensor, Snapshot, in_range, register, rows_to_csr
from mjnav.worlds.base import World

MAX_RAYS = 3600
SIGHT_REACH = 1.0  # m: rays towards a candidate go this far past the radius, to hit its body


@register("line_of_sight")
class LineOfSightSensor(Sensor):
    """Senses agents in range and in view (the first thing a ray hits), obstacles through `rays` scan rays.

    An agent counts as seen when the ray from the robot's centre towards it hits it first; an
    obstacle hidden behind another stays unknown.
    """

    PARAMS: ClassVar[dict[str, Param]] = {
        "rays": Param("int", 36, "scan rays for obstacles, evenly spaced",
                      params.in_range(4, MAX_RAYS, "one ray cast per ray and robot every control step")),
    }
    NEEDS = ("cast_rays",)

    def sense(self, world: World, snap: Snapshot) -> Reading:
        positions = snap.poses[self.robots, :2]
        candidates = in_range(positions, self.radius, snap.agents, self.robots)
        rows, columns = [], []
        seen_obstacles = []
        for row, robot in enumerate(self.robots):
            ids = candidates.indices[candidates.indptr[row]:candidates.indptr[row + 1]]
            if len(ids):
                hits = world.cast_rays(int(robot), snap.agents[ids], self.radius[row] + SIGHT_REACH)
                seen = ids[hits.agent == ids]
                rows.append(np.full(len(seen), row))
                columns.append(seen)
            seen_obstacles.append(self._scan(world, int(robot), snap.poses[robot], row))
        sensed = rows_to_csr(np.concatenate([np.empty(0, dtype=int), *rows]),
                             np.concatenate([np.empty(0, dtype=int), *columns]), candidates.shape)
        return Reading(sensed, seen_obstacles)

    def _scan(self, world: World, robot: int, pose: np.ndarray, row: int) -> np.ndarray:
        if len(world.obstacles) == 0:
            return np.empty(0, dtype=int)
        rays = self.specs[row].params["rays"]
        angles = pose[2] + 2 * np.pi * np.arange(rays) / rays
        targets = pose[:2] + np.column_stack([np.cos(angles), np.sin(angles)])
        hits = world.cast_rays(robot, targets, self.radius[row])
        return np.unique(hits.obstacle[hits.obstacle >= 0])
