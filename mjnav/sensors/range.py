"""`range`: everything within the sensing radius, walls or not."""

from __future__ import annotations

import numpy as np

from mjnav.sensors.base import Reading, Sensor, Snapshot, in_range, register
from mjnav.worlds.base import World


@register("range")
class RangeSensor(Sensor):
    """Senses every agent and obstacle within `radius` of the robot's centre; nothing occludes."""

    def sense(self, world: World, snap: Snapshot) -> Reading:
        positions = snap.poses[self.robots, :2]
        agents = in_range(positions, self.radius, snap.agents, self.robots)
        if len(world.obstacles) == 0:
            return Reading(agents, [np.empty(0, dtype=int) for _ in self.robots])
        within = world.obstacles.closest_many(positions)[1] <= self.radius[:, None]
        return Reading(agents, [np.flatnonzero(row) for row in within])
