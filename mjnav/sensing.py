"""Limited sensing: each robot's sensor reading, and the observation its controller gets from it.

Robots are grouped by sensor type (`mjnav.sensors`); each group is sensed in one call. The
observation of robot i holds its own state and goal, and only the agents and obstacles its
sensor reported, with the clearance i must keep from each.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjnav.controllers.base import Observation
from mjnav.sensors import SENSORS, Sensor, Snapshot
from mjnav.spec import Scenario
from mjnav.worlds.base import World


@dataclass(frozen=True)
class Sensed:
    """Every robot's reading at one control step."""

    agents: np.ndarray  # (n, n + m) bool: robot i sensed agent j (robots, then movers)
    obstacles: list[np.ndarray]  # per robot: indices into world.obstacles


class Sensing:
    """The sensors of a scenario's robots and the observations built from their readings."""

    def __init__(self, scenario: Scenario, seed: int = 0) -> None:
        robots = scenario.robots
        self.n = len(robots)
        self.goals = np.array([r.goal.center for r in robots], dtype=float)
        self.goal_axes = [r.goal.axes for r in robots]
        self.sensors: list[Sensor] = []
        for k, kind in enumerate(sorted({r.sensor.type for r in robots})):
            members = np.array([i for i, r in enumerate(robots) if r.sensor.type == kind], dtype=int)
            specs = [robots[i].sensor for i in members]
            self.sensors.append(SENSORS.get(kind)(members, specs, seed=seed * 1_000_003 + k))
        safety = np.array([r.controller.safety_radius for r in robots])
        body = np.array([r.body.body_radius for r in robots])
        margin = np.array([r.controller.obstacle_margin for r in robots])
        mover_radius = np.array([m.radius for m in scenario.movers])
        # centre distance robot i keeps from agent j: r from robots, body + margin + radius from movers
        self.clearance = np.hstack([
            np.repeat(safety[:, None], self.n, axis=1),
            body[:, None] + margin[:, None] + mover_radius[None, :],
        ])

    def needs(self) -> set[str]:
        """World methods the sensors call beyond the basic state."""
        return {need for sensor in self.sensors for need in sensor.NEEDS}

    def sense(self, world: World, snap: Snapshot) -> Sensed:
        agents = np.zeros((self.n, len(snap.agents)), dtype=bool)
        obstacles: list[np.ndarray] = [np.empty(0, dtype=int)] * self.n
        for sensor in self.sensors:
            reading = sensor.sense(world, snap)
            agents[sensor.robots] = reading.agents
            for row, robot in enumerate(sensor.robots):
                obstacles[robot] = reading.obstacles[row]
        return Sensed(agents, obstacles)

    def observations(self, world: World, snap: Snapshot, sensed: Sensed) -> list[Observation]:
        """Each robot's own observation, built from what it sensed."""
        result = []
        for i in range(self.n):
            ids = np.flatnonzero(sensed.agents[i])
            result.append(Observation(
                time=snap.time,
                pose=snap.poses[i],
                velocity=snap.velocities[i],
                goal=self.goals[i],
                goal_axes=self.goal_axes[i],
                neighbor_ids=ids,
                neighbor_positions=snap.agents[ids],
                neighbor_velocities=snap.agent_velocities[ids],
                neighbor_clearance=self.clearance[i, ids],
                obstacles=world.obstacles.subset(sensed.obstacles[i]),
            ))
        return result
